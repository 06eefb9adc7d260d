//! The rows of the evaluations' CSV files: serde structs written and read with the `csv` crate
//! by column name, so each file's columns are the fields of one struct. Numbers are written
//! with a fixed number of decimals (the value the file holds is exactly that decimal).

use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::Path;
use sylva_env::error::{Error, Result};
use sylva_env::io::write_atomic;

/// The columns of `T`'s file, in order: the field names of its serde form.
pub fn columns<T: Serialize + Default>() -> Vec<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(T::default()).expect("a default row serializes");
    let bytes = w.into_inner().expect("in memory");
    let text = String::from_utf8(bytes).expect("utf-8");
    text.lines().next().unwrap_or_default().split(',').map(str::to_string).collect()
}

/// Write `rows` to `path` (atomically: a temporary file renamed), header first; an empty
/// list still gets the header.
pub fn write<T: Serialize + Default>(path: &Path, rows: &[T]) -> Result<()> {
    write_atomic(path, |f| {
        let mut w = csv::Writer::from_writer(f);
        let res = if rows.is_empty() {
            w.write_record(columns::<T>())
        } else {
            rows.iter().try_for_each(|r| w.serialize(r))
        };
        res.and_then(|_| w.flush().map_err(csv::Error::from)).map_err(std::io::Error::other)
    })
}

/// The rows of the CSV file `path`, its columns found by name (others are ignored); errors name
/// the file, the line and the column, on one line.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let file = std::fs::File::open(path).map_err(|e| Error::user_io(path, e))?;
    let mut r = csv::Reader::from_reader(std::io::BufReader::new(file));
    let headers = r.headers().map_err(|e| bad(path, &e, None))?.clone();
    let mut rows = Vec::new();
    for row in r.deserialize::<T>() {
        rows.push(row.map_err(|e| bad(path, &e, Some(&headers)))?);
    }
    Ok(rows)
}

/// The first `n` columns of `rows` as a markdown table, each value as the CSV file holds it.
pub fn markdown_table<T: Serialize + Default>(rows: &[T], n: usize) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let ok = if rows.is_empty() {
        w.write_record(columns::<T>())
    } else {
        rows.iter().try_for_each(|r| w.serialize(r))
    };
    ok.expect("rows serialize");
    let bytes = w.into_inner().expect("in memory");
    let mut r = csv::ReaderBuilder::new().has_headers(false).from_reader(&bytes[..]);
    let mut s = String::new();
    for (i, rec) in r.records().enumerate() {
        let rec = rec.expect("what was written reads back");
        let cells: Vec<&str> = rec.iter().take(n).collect();
        s += &format!("| {} |\n", cells.join(" | "));
        if i == 0 {
            s += &format!("|{}\n", "---|".repeat(cells.len()));
        }
    }
    s
}

/// One line naming the file, the line and the column of a CSV error.
fn bad(path: &Path, e: &csv::Error, headers: Option<&csv::StringRecord>) -> Error {
    let at = |pos: Option<&csv::Position>| pos.map_or(String::new(), |p| format!(": line {}", p.line()));
    let msg = match e.kind() {
        csv::ErrorKind::Deserialize { pos, err } => {
            let column = err
                .field()
                .and_then(|f| headers.and_then(|h| h.get(f as usize)))
                .map_or(String::new(), |c| format!(": column `{c}`"));
            let what = match err.kind() {
                csv::DeserializeErrorKind::Message(m) if m.starts_with("missing field") => {
                    format!("{m} (not a file of this kind?)")
                }
                k => k.to_string(),
            };
            format!("{}{column}: {what}", at(pos.as_ref()))
        }
        csv::ErrorKind::UnequalLengths { pos, expected_len, len } => {
            format!("{}: {len} fields where the header has {expected_len}", at(pos.as_ref()))
        }
        csv::ErrorKind::Utf8 { pos, .. } => format!("{}: not UTF-8 text", at(pos.as_ref())),
        csv::ErrorKind::Io(io) => format!(": {io}"),
        _ => format!(": {e}"),
    };
    Error::input(format!("{}{msg}", path.display()))
}

/// The value `v` rounded to `decimals` places as a file holds it (`format!`'s rounding of the
/// exact binary value, so the number read back is that decimal).
pub fn round_to(v: f64, decimals: usize) -> f64 {
    if v.is_finite() { format!("{v:.decimals$}").parse().expect("a formatted number parses") } else { v }
}

macro_rules! decimals {
    ($name:ident, $opt:ident, $n:expr) => {
        #[doc = concat!("Serialize a number with ", stringify!($n), " decimals.")]
        pub fn $name<S: Serializer>(v: &f64, s: S) -> std::result::Result<S::Ok, S::Error> {
            s.serialize_f64(round_to(*v, $n))
        }
        #[doc = concat!("Serialize an optional number with ", stringify!($n), " decimals (empty: none).")]
        pub fn $opt<S: Serializer>(v: &Option<f64>, s: S) -> std::result::Result<S::Ok, S::Error> {
            match v {
                Some(v) => s.serialize_some(&round_to(*v, $n)),
                None => s.serialize_none(),
            }
        }
    };
}

decimals!(d2, d2_opt, 2);
decimals!(d3, d3_opt, 3);
decimals!(d4, d4_opt, 4);
decimals!(d6, d6_opt, 6);

/// NaN: the value of a column that a file written before the column existed lacks.
pub fn nan() -> f64 {
    f64::NAN
}

/// Serialize a flag as `1`/`0`.
pub fn flag01<S: Serializer>(v: &bool, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_u8(*v as u8)
}

/// Read a flag written as `true`/`false` or `1`/`0`.
pub fn any_flag<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<bool, D::Error> {
    match String::deserialize(d)?.as_str() {
        "true" | "1" => Ok(true),
        "false" | "0" => Ok(false),
        v => Err(serde::de::Error::custom(format!("`{v}` is not a flag (true, false, 1, 0)"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, PartialEq, Serialize, Deserialize)]
    struct Row {
        name: String,
        #[serde(serialize_with = "d6")]
        x: f64,
        #[serde(serialize_with = "d2_opt")]
        y: Option<f64>,
        #[serde(serialize_with = "flag01", deserialize_with = "any_flag")]
        ok: bool,
    }

    #[test]
    fn rows_round_trip_by_column_name_with_their_decimals() {
        let dir = std::env::temp_dir().join(format!("sylva-records-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("rows.csv");
        let rows = [
            Row { name: "a".into(), x: 0.1234567, y: Some(2.0 / 3.0), ok: true },
            Row { name: "b".into(), x: 2.0, y: None, ok: false },
        ];
        write(&p, &rows).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "name,x,y,ok\na,0.123457,0.67,1\nb,2.0,,0\n");
        let back: Vec<Row> = read(&p).unwrap();
        assert_eq!(back[0], Row { name: "a".into(), x: 0.123457, y: Some(0.67), ok: true });
        assert_eq!(columns::<Row>(), ["name", "x", "y", "ok"]);
        // Columns in another order, an extra one, `true` for a flag.
        std::fs::write(&p, "ok,extra,y,x,name\ntrue,9,,1.5,c\n").unwrap();
        let back: Vec<Row> = read(&p).unwrap();
        assert_eq!(back, [Row { name: "c".into(), x: 1.5, y: None, ok: true }]);
        // Errors: the file, line and column.
        std::fs::write(&p, "name,x,y,ok\na,0.5,,1\nb,zz,,1\n").unwrap();
        let e = read::<Row>(&p).unwrap_err().to_string();
        assert!(e.ends_with("rows.csv: line 3: column `x`: invalid float literal"), "{e}");
        std::fs::write(&p, "name,x,y\na,0.5,\n").unwrap();
        let e = read::<Row>(&p).unwrap_err().to_string();
        assert!(e.contains("missing field `ok`"), "{e}");
        std::fs::write(&p, "name,x,y,ok\na,0.5,,maybe\n").unwrap();
        let e = read::<Row>(&p).unwrap_err().to_string();
        assert!(e.contains("line 2: `maybe` is not a flag"), "{e}");
        std::fs::write(&p, "name,x,y,ok\na,0.5\n").unwrap();
        let e = read::<Row>(&p).unwrap_err().to_string();
        assert!(e.contains("line 2: 2 fields where the header has 4"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
