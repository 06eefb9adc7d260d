//! A TensorBoard event-file writer for scalars. Hand-rolled (about 60 lines) rather than
//! tensorboard-rs: that crate is unmaintained since 2022, pins protobuf 2.28 (RUSTSEC-2024-0437)
//! and panics on I/O errors, where sylva must report them. The format is TFRecord framing
//! (length, masked CRC-32C of the length, payload, masked CRC-32C of the payload) around
//! `Event` protobufs, which are encoded by hand: only four fields are ever written.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use sylva_env::error::{Error, Result};

/// Appends TFRecord-framed `Event`s to one TensorBoard event file.
pub struct EventWriter {
    path: PathBuf,
    out: BufWriter<File>,
}

fn masked_crc(data: &[u8]) -> u32 {
    let c = crc32c::crc32c(data);
    (c.rotate_right(15)).wrapping_add(0xa282_ead8)
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8 & 0x7f) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn bytes_field(field: u32, data: &[u8], out: &mut Vec<u8>) {
    varint(((field << 3) | 2) as u64, out);
    varint(data.len() as u64, out);
    out.extend_from_slice(data);
}

/// `Event { wall_time = 1, step = 2, file_version = 3 | summary = 5 }`.
fn event(wall_time: f64, step: u64, body: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut e = vec![0x09];
    e.extend_from_slice(&wall_time.to_le_bytes());
    e.push(0x10);
    varint(step, &mut e);
    body(&mut e);
    e
}

impl EventWriter {
    /// Create `dir/events.out.tfevents.<secs>.sylva` and write the file-version event.
    pub fn create(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir.display().to_string(), e))?;
        let now = wall_time();
        let path = dir.join(format!("events.out.tfevents.{}.sylva", now as u64));
        let f = File::create(&path).map_err(|e| Error::io(path.display().to_string(), e))?;
        let mut w = EventWriter { path, out: BufWriter::new(f) };
        let e = event(now, 0, |e| bytes_field(3, b"brain.Event:2", e));
        w.record(&e)?;
        Ok(w)
    }

    /// The event file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn record(&mut self, data: &[u8]) -> Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        let io = |e| Error::io(self.path.display().to_string(), e);
        let mut buf = Vec::with_capacity(data.len() + 16);
        buf.extend_from_slice(&len);
        buf.extend_from_slice(&masked_crc(&len).to_le_bytes());
        buf.extend_from_slice(data);
        buf.extend_from_slice(&masked_crc(data).to_le_bytes());
        self.out.write_all(&buf).map_err(io)
    }

    /// A `SessionLog { status: START }` at `step`: TensorBoard then drops the points an earlier
    /// process logged after it (a resumed run).
    pub fn restart(&mut self, step: u64) -> Result<()> {
        let e = event(wall_time(), step, |e| bytes_field(6, &[0x08, 0x01], e));
        self.record(&e)
    }

    /// One scalar: `Summary { value { tag = 1, simple_value = 2 } }`.
    pub fn scalar(&mut self, tag: &str, step: u64, value: f32) -> Result<()> {
        let mut v = Vec::new();
        bytes_field(1, tag.as_bytes(), &mut v);
        v.push(0x15);
        v.extend_from_slice(&value.to_le_bytes());
        let mut summary = Vec::new();
        bytes_field(1, &v, &mut summary);
        let e = event(wall_time(), step, |e| bytes_field(5, &summary, e));
        self.record(&e)
    }

    /// Write the buffered events to the file; errors on I/O failure.
    pub fn flush(&mut self) -> Result<()> {
        let p = self.path.display().to_string();
        self.out.flush().map_err(|e| Error::io(p, e))
    }
}

fn wall_time() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// Read back the scalars of an event file (tag, step, value), checking every CRC: for tests.
pub fn read_scalars(path: &Path) -> Result<Vec<(String, u64, f32)>> {
    let data = std::fs::read(path).map_err(|e| Error::io(path.display().to_string(), e))?;
    let bad = || Error::input(format!("{}: not a valid event file", path.display()));
    let mut out = Vec::new();
    let mut i = 0;
    while i < data.len() {
        let len_b = data.get(i..i + 8).ok_or_else(bad)?;
        let len = u64::from_le_bytes(len_b.try_into().unwrap()) as usize;
        let crc = u32::from_le_bytes(data.get(i + 8..i + 12).ok_or_else(bad)?.try_into().unwrap());
        if crc != masked_crc(len_b) {
            return Err(bad());
        }
        let body = data.get(i + 12..i + 12 + len).ok_or_else(bad)?;
        let crc =
            u32::from_le_bytes(data.get(i + 12 + len..i + 16 + len).ok_or_else(bad)?.try_into().unwrap());
        if crc != masked_crc(body) {
            return Err(bad());
        }
        i += 16 + len;
        // Parse: skip wall_time (9 bytes), read the step varint, then an optional summary.
        let mut j = 9;
        let (step, n) = read_varint(&body[j + 1..]).ok_or_else(bad)?;
        j += 1 + n;
        if body.get(j) != Some(&0x2a) {
            continue;
        }
        let (_, n) = read_varint(&body[j + 1..]).ok_or_else(bad)?;
        j += 1 + n;
        // Value: 0x0a len, tag: 0x0a len bytes, 0x15 f32.
        let (_, n) = read_varint(&body[j + 1..]).ok_or_else(bad)?;
        j += 1 + n;
        let (tl, n) = read_varint(&body[j + 1..]).ok_or_else(bad)?;
        j += 1 + n;
        let tag =
            String::from_utf8(body.get(j..j + tl as usize).ok_or_else(bad)?.to_vec()).map_err(|_| bad())?;
        j += tl as usize;
        let v = f32::from_le_bytes(body.get(j + 1..j + 5).ok_or_else(bad)?.try_into().unwrap());
        out.push((tag, step, v));
    }
    Ok(out)
}

fn read_varint(b: &[u8]) -> Option<(u64, usize)> {
    let mut v = 0u64;
    for (i, &x) in b.iter().enumerate().take(10) {
        v |= ((x & 0x7f) as u64) << (7 * i);
        if x & 0x80 == 0 {
            return Some((v, i + 1));
        }
    }
    None
}
