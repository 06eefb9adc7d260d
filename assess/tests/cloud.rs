//! Scan files (SPEC §12.3): the same points through every format and encoding, organized
//! clouds' no-return entries, and one-line errors for damaged files.

use pcd_rs::{DataKind, DynRecord, DynWriter, Field, Schema, ValueKind, WriterInit};
use std::path::{Path, PathBuf};
use sylva_assess::cloud::{Cloud, ScanFormat};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-cloud-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Four returns, a NaN entry and a no-return (origin) entry, 2 rows × 3 columns.
const ENTRIES: [[f32; 3]; 6] = [
    [1.0, 2.0, 0.5],
    [-3.25, 0.0, 1.0],
    [f32::NAN, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [10.0, -7.5, 2.25],
    [0.125, 4.0, -0.5],
];
const RETURNS: [[f32; 3]; 4] = [[1.0, 2.0, 0.5], [-3.25, 0.0, 1.0], [10.0, -7.5, 2.25], [0.125, 4.0, -0.5]];

fn unorganized(c: &Cloud) {
    assert_eq!(c.points, RETURNS);
    assert_eq!((c.non_finite, c.at_origin, c.organized.is_none()), (1, 1, true));
}

fn write_pcd(path: &Path, kind: DataKind, organized: bool) {
    let schema = Schema::from_iter([
        ("x", ValueKind::F32, 1),
        ("y", ValueKind::F32, 1),
        ("z", ValueKind::F32, 1),
        ("intensity", ValueKind::U16, 1),
    ]);
    let (width, height) = if organized { (3, 2) } else { (6, 1) };
    let mut w: DynWriter<_> = WriterInit {
        width,
        height,
        viewpoint: Default::default(),
        data_kind: kind,
        schema: Some(schema),
        version: None,
    }
    .create(path)
    .unwrap();
    for (i, p) in ENTRIES.iter().enumerate() {
        w.push(&DynRecord(vec![
            Field::F32(vec![p[0]]),
            Field::F32(vec![p[1]]),
            Field::F32(vec![p[2]]),
            Field::U16(vec![i as u16]),
        ]))
        .unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn pcd_in_three_encodings() {
    let d = dir("pcd");
    for (kind, name) in [(DataKind::Ascii, "a"), (DataKind::Binary, "b"), (DataKind::BinaryCompressed, "c")] {
        let p = d.join(format!("{name}.pcd"));
        write_pcd(&p, kind, false);
        unorganized(&Cloud::read(&p, None).unwrap());
        let p = d.join(format!("{name}-organized.pcd"));
        write_pcd(&p, kind, true);
        let c = Cloud::read(&p, None).unwrap();
        assert_eq!(c.points, RETURNS);
        let o = c.organized.unwrap();
        assert_eq!((o.width, o.height, o.no_return), (3, 2, vec![2, 3]));
    }
}

fn ply(format: &str, extra_before: bool) -> Vec<u8> {
    let mut h = format!("ply\nformat {format} 1.0\ncomment written by the test\n");
    if extra_before {
        h += "element camera 1\nproperty float view_x\nproperty list uchar int tags\n";
    }
    h += "element vertex 6\nproperty double x\nproperty double y\nproperty float z\nproperty uchar intensity\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
    let mut b = h.into_bytes();
    let big = format.contains("big");
    let f32b = |v: f32| if big { v.to_be_bytes() } else { v.to_le_bytes() };
    let f64b = |v: f64| if big { v.to_be_bytes() } else { v.to_le_bytes() };
    let i32b = |v: i32| if big { v.to_be_bytes() } else { v.to_le_bytes() };
    if format == "ascii" {
        if extra_before {
            b.extend(b"0.5 2 7 8\n");
        }
        for (i, p) in ENTRIES.iter().enumerate() {
            b.extend(format!("{} {} {} {i}\n", p[0], p[1], p[2]).bytes());
        }
        b.extend(b"3 0 1 4\n");
        return b;
    }
    if extra_before {
        b.extend(f32b(0.5));
        b.push(2);
        b.extend(i32b(7));
        b.extend(i32b(8));
    }
    for (i, p) in ENTRIES.iter().enumerate() {
        b.extend(f64b(p[0] as f64));
        b.extend(f64b(p[1] as f64));
        b.extend(f32b(p[2]));
        b.push(i as u8);
    }
    b.push(3);
    for v in [0, 1, 4] {
        b.extend(i32b(v));
    }
    b
}

#[test]
fn ply_in_three_encodings() {
    let d = dir("ply");
    for format in ["ascii", "binary_little_endian", "binary_big_endian"] {
        for extra in [false, true] {
            let p = d.join(format!("{format}-{extra}.ply"));
            std::fs::write(&p, ply(format, extra)).unwrap();
            unorganized(&Cloud::read(&p, None).unwrap());
        }
    }
}

#[test]
fn npy_points_and_organized() {
    let d = dir("npy");
    let p = d.join("a.npy");
    let flat: Vec<f32> = ENTRIES.iter().flat_map(|p| [p[0], p[1], p[2], 7.0]).collect();
    sylva_env::io::write_npy(&p, &[6, 4], &flat).unwrap();
    unorganized(&Cloud::read(&p, None).unwrap());
    let p = d.join("b.npy");
    let flat: Vec<f64> = ENTRIES.iter().flat_map(|p| p.map(f64::from)).collect();
    sylva_env::io::write_npy(&p, &[2, 3, 3], &flat).unwrap();
    let c = Cloud::read(&p, None).unwrap();
    assert_eq!(c.points, RETURNS);
    assert_eq!(c.organized.unwrap().no_return, vec![2, 3]);
    let p = d.join("c.npy");
    sylva_env::io::write_npy(&p, &[3, 6], &flat).unwrap();
    let e = Cloud::read(&p, None).unwrap_err().to_string();
    assert!(e.contains("shape [3, 6]: expected (N, 3), (N, 4)"), "{e}");
}

fn write_las(path: &Path, minor: u8, compressed: bool) {
    let mut b = las::Builder::from((1, minor));
    b.point_format = las::point::Format::new(1).unwrap();
    b.point_format.is_compressed = compressed;
    let mut w = las::Writer::from_path(path, b.into_header().unwrap()).unwrap();
    for (i, p) in ENTRIES.iter().enumerate() {
        let q = las::Point {
            x: p[0] as f64,
            y: p[1] as f64,
            z: p[2] as f64,
            gps_time: Some(1000.0 + i as f64),
            ..Default::default()
        };
        // LAS stores scaled integers: a NaN is not representable, so that entry is written as the origin.
        let q = if p[0].is_nan() { las::Point { x: 0.0, y: 0.0, z: 0.0, ..q } } else { q };
        w.write_point(q).unwrap();
    }
    w.close().unwrap();
}

#[test]
fn las_and_laz_with_their_stamps() {
    let d = dir("las");
    for (minor, ext) in [(2, "las"), (4, "las"), (2, "laz"), (4, "laz")] {
        let p = d.join(format!("v{minor}.{ext}"));
        write_las(&p, minor, ext == "laz");
        let c = Cloud::read(&p, None).unwrap();
        let close = c.points.iter().zip(RETURNS).all(|(a, b)| (0..3).all(|k| (a[k] - b[k]).abs() < 1e-3));
        assert!(close && c.points.len() == 4, "{:?}", c.points);
        assert_eq!((c.non_finite, c.at_origin, c.stamp), (0, 2, Some(1000.0)));
    }
}

#[test]
fn damaged_files_get_one_line_errors() {
    let d = dir("bad");
    let check = |name: &str, bytes: &[u8], want: &str| {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        let e = Cloud::read(&p, None).unwrap_err().to_string();
        assert!(e.contains(want), "{name}: {e:?} lacks {want:?}");
        assert!(!e.contains('\n') && e.contains(name), "{e:?}");
    };
    let good = ply("binary_little_endian", false);
    check("short.ply", &good[..good.len() - 20], "6 vertices declared, more than");
    let text = ply("ascii", false);
    check("trunc.ply", &text[..text.len() - 30], "truncated data");
    let s = String::from_utf8_lossy(&text).replacen("1 2 0.5 0", "1 2 x 0", 1);
    check("nan.ply", s.as_bytes(), "`x` at byte");
    let s = String::from_utf8_lossy(&good).replace("vertex 6", "vertex 600000");
    check("count.ply", s.as_bytes(), "600000 vertices declared");
    check(
        "prop.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n1\n",
        "expected `property TYPE NAME`",
    );
    check(
        "noxyz.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
        "no scalar `y` property",
    );
    check("magic.ply", b"PLY?", "not a PLY file");
    check("fmt.ply", b"ply\nformat binary 1.0\nend_header\n", "format `binary`");
    let pcd = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3\n4 5 6\n";
    check("ok-but-sizes.pcd", pcd.replace("SIZE 4 4 4", "SIZE 4 4").as_bytes(), "not a readable PCD header");
    check("count.pcd", pcd.replace("COUNT 1 1 1", "COUNT 1 1").as_bytes(), "not a readable PCD header");
    check("points.pcd", pcd.replace("POINTS 2", "POINTS 3").as_bytes(), "WIDTH 2 × HEIGHT 1 is not POINTS 3");
    check(
        "short.pcd",
        pcd.replace("4 5 6\n", "").as_bytes(),
        "unreadable data (record has 3 fields, but the line has 0 tokens)",
    );
    let bin = pcd
        .replace("WIDTH 2", "WIDTH 2000")
        .replace("POINTS 2", "POINTS 2000")
        .replace("DATA ascii\n1 2 3\n4 5 6\n", "DATA binary\n");
    check("bin.pcd", bin.as_bytes(), "2000 points of 12 bytes declared");
    let mut las = Vec::new();
    write_las(&d.join("src.las"), 2, false);
    las.extend(std::fs::read(d.join("src.las")).unwrap());
    las[25] = 5; // version minor
    check("v15.las", &las, "1.5");
    check("unknown.xyz", b"1 2 3", "unknown scan format");
    assert_eq!(
        ScanFormat::from_name("e57").unwrap_err().to_string(),
        "--scan-format `e57`: expected pcd, ply, las or npy"
    );
}
