//! Every length an MCAP file declares, checked against the bytes that hold it before the `mcap`
//! crate reads the file: its parser reserves what a string or byte field declares (up to 4 GiB)
//! before it reads, and a chunk's declared uncompressed size before it inflates, so a damaged
//! length would ask for gigabytes. The layouts are the MCAP specification's records.

/// One field of a record's layout.
#[derive(Clone, Copy)]
enum F {
    /// Fixed-size integers, this many bytes.
    Fixed(usize),
    /// A string or byte array with a u32 length prefix.
    Str,
    /// A map of string pairs with a u32 byte-length prefix.
    StrMap,
    /// Bytes with a u32 or u64 byte-length prefix, without strings inside (fixed-size entries).
    Len32,
    /// Bytes with a u64 length prefix.
    Len64,
    /// The rest of the record.
    Rest,
}

fn layout(op: u8) -> Option<&'static [F]> {
    use F::*;
    Some(match op {
        0x01 => &[Str, Str],
        0x02 => &[Fixed(20)],
        0x03 => &[Fixed(2), Str, Str, Len32],
        0x04 => &[Fixed(4), Str, Str, StrMap],
        0x05 => &[Fixed(22), Rest],
        0x07 => &[Fixed(2), Len32],
        0x08 => &[Fixed(32), Len32, Fixed(8), Str, Fixed(16)],
        0x09 => &[Fixed(16), Str, Str, Len64, Fixed(4)],
        0x0A => &[Fixed(40), Str, Str],
        0x0B => &[Fixed(42), Len32],
        0x0C => &[Str, StrMap],
        0x0D => &[Fixed(16), Str],
        0x0E => &[Fixed(17)],
        0x0F => &[Fixed(4)],
        _ => return None,
    })
}

fn take<'a>(b: &mut &'a [u8], n: u64, what: &str) -> Result<&'a [u8], String> {
    if n > b.len() as u64 {
        return Err(format!("{what} declares {n} bytes where {} are left", b.len()));
    }
    let (head, tail) = b.split_at(n as usize);
    *b = tail;
    Ok(head)
}

fn u32_of(b: &mut &[u8], what: &str) -> Result<u64, String> {
    Ok(u32::from_le_bytes(take(b, 4, what)?.try_into().expect("4 bytes")) as u64)
}

fn u64_of(b: &mut &[u8], what: &str) -> Result<u64, String> {
    Ok(u64::from_le_bytes(take(b, 8, what)?.try_into().expect("8 bytes")))
}

/// Check a sequence of records (the file after its magic, or an uncompressed chunk's records).
pub fn check_records(mut b: &[u8]) -> Result<(), String> {
    while !b.is_empty() {
        let op = take(&mut b, 1, "a record's opcode")?[0];
        let len = u64_of(&mut b, "a record's length")?;
        let mut body = take(&mut b, len, &format!("record 0x{op:02x}"))?;
        if op == 0x06 {
            // Chunk: start, end, uncompressed size, crc, compression, records.
            take(&mut body, 16, "a chunk")?;
            let uncompressed = u64_of(&mut body, "a chunk")?;
            take(&mut body, 4, "a chunk")?;
            let n = u32_of(&mut body, "a chunk's compression")?;
            let compression = take(&mut body, n, "a chunk's compression")?.to_vec();
            let n = u64_of(&mut body, "a chunk's records")?;
            let records = take(&mut body, n, "a chunk's records")?;
            if compression.is_empty() {
                if uncompressed != n {
                    return Err(format!("an uncompressed chunk of {n} bytes that declares {uncompressed}"));
                }
                check_records(records)?;
            } else if uncompressed > 64 * n + (1 << 20) {
                return Err(format!(
                    "a chunk of {n} compressed bytes that declares {uncompressed} uncompressed (more than 64 times as many)"
                ));
            }
            continue;
        }
        let Some(fields) = layout(op) else { continue };
        let what = format!("record 0x{op:02x}");
        for f in fields {
            match f {
                F::Fixed(n) => {
                    take(&mut body, *n as u64, &what)?;
                }
                F::Str | F::Len32 => {
                    let n = u32_of(&mut body, &what)?;
                    take(&mut body, n, &what)?;
                }
                F::Len64 => {
                    let n = u64_of(&mut body, &what)?;
                    take(&mut body, n, &what)?;
                }
                F::StrMap => {
                    let n = u32_of(&mut body, &what)?;
                    let mut map = take(&mut body, n, &what)?;
                    while !map.is_empty() {
                        let n = u32_of(&mut map, &what)?;
                        take(&mut map, n, &what)?;
                    }
                }
                F::Rest => body = &[],
            }
        }
    }
    Ok(())
}

/// Check a whole MCAP file: its magic at both ends and every record between.
pub fn check(file: &[u8]) -> Result<(), String> {
    const MAGIC: &[u8] = b"\x89MCAP0\r\n";
    if file.len() < 16 || !file.starts_with(MAGIC) || !file.ends_with(MAGIC) {
        return Err("not an MCAP file (no magic at its start and end)".into());
    }
    check_records(&file[8..file.len() - 8])
}
