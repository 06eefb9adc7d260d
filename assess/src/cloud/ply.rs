//! PLY scans (ascii, binary little and big endian): the `x`, `y`, `z` properties of the
//! `vertex` element. Hand-written: the header is a few lines of text and the data a fixed
//! record layout; the Rust PLY crate (ply-rs 0.1) is unmaintained.

use super::{Builder, Cloud};
use sylva_core::error::{Error, Result};

#[derive(Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

/// A scalar property type and its size in bytes.
#[derive(Clone, Copy)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    /// The value at the start of `b` (at least `size()` bytes).
    fn decode(self, b: &[u8], enc: Encoding) -> f64 {
        macro_rules! num {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b[..$n].try_into().unwrap();
                (if enc == Encoding::Big { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => num!(i16, 2),
            Scalar::U16 => num!(u16, 2),
            Scalar::I32 => num!(i32, 4),
            Scalar::U32 => num!(u32, 4),
            Scalar::F32 => num!(f32, 4),
            Scalar::F64 => num!(f64, 8),
        }
    }
}

/// A property: a scalar, or a list (count type, item type).
#[derive(Clone, Copy)]
enum Property {
    Scalar(Scalar),
    List(Scalar, Scalar),
}

struct Element {
    name: String,
    count: usize,
    properties: Vec<(String, Property)>,
}

/// The longest header read (a header is a few hundred bytes; a file without `end_header` in
/// this span is refused).
const MAX_HEADER: usize = 1 << 16;

pub(super) fn parse(bytes: &[u8], source: &str) -> Result<Cloud> {
    let bad = |m: String| Error::input(format!("{source}: {m}"));
    let Some(end) = find_end_header(bytes) else {
        return Err(bad(if bytes.starts_with(b"ply") {
            "no `end_header` line in the first 64 KiB (not a PLY file, or a damaged header)".into()
        } else {
            "not a PLY file (no `ply` magic line)".into()
        }));
    };
    let header = std::str::from_utf8(&bytes[..end.0]).map_err(|_| bad("the header is not text".into()))?;
    let mut lines = header.lines().map(str::trim);
    if lines.next() != Some("ply") {
        return Err(bad("not a PLY file (no `ply` magic line)".into()));
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for (n, line) in lines.enumerate() {
        let at = |m: String| Error::input(format!("{source}: header line {}: {m}", n + 2));
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.first().copied() {
            None | Some("comment") | Some("obj_info") | Some("end_header") => {}
            Some("format") => {
                encoding = Some(match words.get(1).copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::Little,
                    Some("binary_big_endian") => Encoding::Big,
                    other => {
                        return Err(at(format!(
                            "format `{}`: expected ascii, binary_little_endian or binary_big_endian",
                            other.unwrap_or("")
                        )));
                    }
                });
            }
            Some("element") => {
                let (Some(name), Some(count)) =
                    (words.get(1), words.get(2).and_then(|c| c.parse::<usize>().ok()))
                else {
                    return Err(at(format!("`{line}`: expected `element NAME COUNT`")));
                };
                elements.push(Element { name: name.to_string(), count, properties: Vec::new() });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(at("a property before any element".into()));
                };
                let ty = |w: Option<&&str>| w.and_then(|t| Scalar::parse(t));
                let (prop, name) = if words.get(1) == Some(&"list") {
                    match (ty(words.get(2)), ty(words.get(3)), words.get(4)) {
                        (Some(c), Some(i), Some(name)) => (Property::List(c, i), name),
                        _ => {
                            return Err(at(format!(
                                "`{line}`: expected `property list COUNT_TYPE ITEM_TYPE NAME`"
                            )));
                        }
                    }
                } else {
                    match (ty(words.get(1)), words.get(2)) {
                        (Some(t), Some(name)) => (Property::Scalar(t), name),
                        _ => {
                            return Err(at(format!(
                                "`{line}`: expected `property TYPE NAME` with TYPE one of char, uchar, short, ushort, int, uint, float, double"
                            )));
                        }
                    }
                };
                el.properties.push((name.to_string(), prop));
            }
            Some(other) => return Err(at(format!("unknown header keyword `{other}`"))),
        }
    }
    let Some(enc) = encoding else {
        return Err(bad("no `format` line in the header".into()));
    };
    let Some(vi) = elements.iter().position(|e| e.name == "vertex") else {
        return Err(bad("no `vertex` element".into()));
    };
    let mut xyz = [0usize; 3];
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        xyz[k] = match elements[vi].properties.iter().position(|(n, _)| n == axis) {
            Some(i) if matches!(elements[vi].properties[i].1, Property::Scalar(_)) => i,
            _ => return Err(bad(format!("the vertex element has no scalar `{axis}` property"))),
        };
    }
    let data = &bytes[end.1..];
    let mut reader = Data { data, pos: 0, enc, source };
    for el in &elements[..vi] {
        for _ in 0..el.count {
            reader.record(&el.properties, &mut |_, _| {})?;
        }
    }
    let vertex = &elements[vi];
    // Each record takes at least one byte a property (ascii: a digit or a separator).
    let min_record: usize = vertex
        .properties
        .iter()
        .map(|(_, p)| match (enc, p) {
            (Encoding::Ascii, _) => 2,
            (_, Property::Scalar(s)) => s.size(),
            (_, Property::List(c, _)) => c.size(),
        })
        .sum();
    if vertex.count.checked_mul(min_record).is_none_or(|b| b > data.len() - reader.pos) {
        return Err(bad(format!(
            "{} vertices declared, more than the file's {} bytes of data can hold (truncated or a damaged header)",
            vertex.count,
            data.len()
        )));
    }
    let mut b = Builder::new(None);
    let mut p = [0.0f64; 3];
    for _ in 0..vertex.count {
        reader.record(&vertex.properties, &mut |i, v| {
            if let Some(k) = xyz.iter().position(|&x| x == i) {
                p[k] = v;
            }
        })?;
        b.push(p);
    }
    Ok(b.finish())
}

/// (end of the header text, start of the data): the byte after `end_header` and its line end.
fn find_end_header(bytes: &[u8]) -> Option<(usize, usize)> {
    if !bytes.starts_with(b"ply") {
        return None;
    }
    let span = &bytes[..bytes.len().min(MAX_HEADER)];
    let key = b"end_header";
    let i = span.windows(key.len()).position(|w| w == key)?;
    let mut j = i + key.len();
    if span.get(j) == Some(&b'\r') {
        j += 1;
    }
    if span.get(j) != Some(&b'\n') {
        return None;
    }
    Some((i + key.len(), j + 1))
}

struct Data<'a> {
    data: &'a [u8],
    pos: usize,
    enc: Encoding,
    source: &'a str,
}

impl Data<'_> {
    fn truncated(&self) -> Error {
        Error::input(format!(
            "{}: truncated data (the header declares more than the file holds)",
            self.source
        ))
    }

    /// The next ascii token.
    fn token(&mut self) -> Result<f64> {
        let d = self.data;
        while self.pos < d.len() && d[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < d.len() && !d[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(self.truncated());
        }
        let t = std::str::from_utf8(&d[start..self.pos]).ok().and_then(|t| t.parse::<f64>().ok());
        t.ok_or_else(|| {
            Error::input(format!(
                "{}: `{}` at byte {start} of the data is not a number",
                self.source,
                String::from_utf8_lossy(&d[start..self.pos.min(start + 40)])
            ))
        })
    }

    fn scalar(&mut self, s: Scalar) -> Result<f64> {
        if self.enc == Encoding::Ascii {
            return self.token();
        }
        let b = self.data.get(self.pos..self.pos + s.size()).ok_or_else(|| self.truncated())?;
        self.pos += s.size();
        Ok(s.decode(b, self.enc))
    }

    /// Read one record, handing each scalar property's value (index, value) to `f`.
    fn record(&mut self, props: &[(String, Property)], f: &mut impl FnMut(usize, f64)) -> Result<()> {
        for (i, (_, p)) in props.iter().enumerate() {
            match *p {
                Property::Scalar(s) => {
                    let v = self.scalar(s)?;
                    f(i, v);
                }
                Property::List(c, item) => {
                    let n = self.scalar(c)?;
                    if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
                        return Err(Error::input(format!(
                            "{}: a list of {n} items (allowed 0 ..= 10⁶)",
                            self.source
                        )));
                    }
                    for _ in 0..n as usize {
                        self.scalar(item)?;
                    }
                }
            }
        }
        Ok(())
    }
}
