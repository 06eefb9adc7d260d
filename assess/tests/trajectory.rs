//! Pose files (SPEC §12.1): the three formats read into the same trajectory, interpolation at
//! scan times, and one-line errors naming file and line.

use glamx::{DQuat, DVec3};
use std::f64::consts::FRAC_PI_2;
use sylva_assess::trajectory::{Pose, PoseFormat, Trajectory};

fn close(a: &Pose, b: &Pose) -> bool {
    (a.t - b.t).length() < 1e-9 && a.q.dot(b.q).abs() > 1.0 - 1e-12
}

/// Two poses 1 s apart: from the origin to (2, 0, 0) while turning 90° left.
const TUM: &str =
    "# t x y z qx qy qz qw\n10.0 0 0 0 0 0 0 1\n11.0 2 0 0 0 0 0.7071067811865476 0.7071067811865476\n";

#[test]
fn the_three_formats_give_the_same_poses() {
    let tum = Trajectory::parse(TUM, PoseFormat::Tum, "p.tum").unwrap();
    let csv = "seq,timestamp,qw,x,y,z,qx,qy,qz\n0,10.0,1,0,0,0,0,0,0\n1,11.0,0.7071067811865476,2,0,0,0,0,0.7071067811865476\n";
    let csv = Trajectory::parse(csv, PoseFormat::Csv, "p.csv").unwrap();
    let kitti = "1 0 0 0 0 1 0 0 0 0 1 0\n0 -1 0 2 1 0 0 0 0 0 1 0\n";
    let kitti = Trajectory::parse(kitti, PoseFormat::Kitti, "p.txt").unwrap();
    assert_eq!(tum.times, Some(vec![10.0, 11.0]));
    assert_eq!(csv.times, tum.times);
    assert_eq!(kitti.times, None);
    for k in 0..2 {
        assert!(close(&tum.poses[k], &csv.poses[k]) && close(&tum.poses[k], &kitti.poses[k]), "pose {k}");
    }
    // The rotation turns x into y.
    let p = kitti.poses[1].apply(DVec3::X);
    assert!((p - DVec3::new(2.0, 1.0, 0.0)).length() < 1e-12);
    assert_eq!(PoseFormat::detect("a.txt".as_ref(), TUM).unwrap(), PoseFormat::Tum);
    assert_eq!(PoseFormat::detect("a.txt".as_ref(), "1 0 0 0 0 1 0 0 0 0 1 0").unwrap(), PoseFormat::Kitti);
    assert_eq!(PoseFormat::detect("a.CSV".as_ref(), "").unwrap(), PoseFormat::Csv);
}

#[test]
fn poses_are_interpolated_at_scan_times() {
    let tr = Trajectory::parse(TUM, PoseFormat::Tum, "p.tum").unwrap();
    // Halfway: (1, 0, 0), turned 45°.
    let mid = tr.at(10.5, 1.0).unwrap();
    let want = Pose { t: DVec3::new(1.0, 0.0, 0.0), q: DQuat::from_rotation_z(FRAC_PI_2 / 2.0) };
    assert!(close(&mid, &want), "{mid:?}");
    let q = tr.at(10.25, 1.0).unwrap();
    assert!(close(&q, &Pose { t: DVec3::new(0.5, 0.0, 0.0), q: DQuat::from_rotation_z(FRAC_PI_2 / 4.0) }));
    // 0.5 s from both poses: farther than the 0.1 s gap.
    assert_eq!(tr.at(10.5, 0.1), None);
    assert!(tr.at(10.95, 0.1).is_some());
    // Outside the trajectory: the end pose within the gap, nothing beyond it.
    assert_eq!(tr.at(11.05, 0.1), Some(tr.poses[1]));
    assert_eq!(tr.at(9.95, 0.1), Some(tr.poses[0]));
    assert_eq!(tr.at(11.2, 0.1), None);
    assert_eq!(tr.at(11.0, 0.0), Some(tr.poses[1]));
    // A trajectory without times (KITTI) has no pose at a time.
    let kitti = Trajectory::parse("1 0 0 0 0 1 0 0 0 0 1 0\n", PoseFormat::Kitti, "k").unwrap();
    assert_eq!(kitti.at(0.0, 1.0), None);
}

#[test]
fn extrinsics_compose_and_parse() {
    let e = Pose::parse_xyzq("0.1,0,0.5,0,0,0.7071067811865476,0.7071067811865476", "--extrinsic").unwrap();
    let body = Pose { t: DVec3::new(1.0, 2.0, 0.0), q: DQuat::IDENTITY };
    let sensor = body.compose(&e);
    assert!((sensor.apply(DVec3::X) - DVec3::new(1.1, 3.0, 0.5)).length() < 1e-12);
    assert!(Pose::parse_xyzq("1,2,3", "--extrinsic").unwrap_err().to_string().contains("expected 7"));
    assert!(Pose::parse_xyzq("0,0,0,0,0,0,2", "--extrinsic").unwrap_err().to_string().contains("length 2"));
}

#[test]
fn bad_files_get_one_line_errors_naming_file_and_line() {
    let err = |text: &str, f: PoseFormat| Trajectory::parse(text, f, "poses.txt").unwrap_err().to_string();
    let cases = [
        (
            err("0 0 0 0 0 0 0 1\n1 nan 0 0 0 0 0 1\n", PoseFormat::Tum),
            "poses.txt:2: `nan` is not a finite number",
        ),
        (
            err("0 0 0 0 0 0 0 1.01\n", PoseFormat::Tum),
            "poses.txt:1: quaternion (0, 0, 0, 1.01) has length 1.010000",
        ),
        (
            err("1 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", PoseFormat::Tum),
            "poses.txt:2: time 0.5 is not after the previous pose's 1",
        ),
        (err("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", PoseFormat::Tum), "poses.txt:2: time 1 is not after"),
        (err("0 0 0 0 0 0 1\n", PoseFormat::Tum), "poses.txt:1: 7 fields; a TUM line has 8"),
        (
            err("2 0 0 0 0 1 0 0 0 0 1 0\n", PoseFormat::Kitti),
            "poses.txt:1: the 3 × 3 part is not a rotation",
        ),
        (err("timestamp,x,y,z,qx,qy,qw\n", PoseFormat::Csv), "poses.txt:1: the header has no `qz` column"),
        (
            err("timestamp,x,y,z,qx,qy,qz,qw\n0,0,0\n", PoseFormat::Csv),
            "poses.txt:2: `` is not a finite number",
        ),
        (err("# nothing\n", PoseFormat::Tum), "poses.txt: no poses in the file"),
    ];
    for (got, want) in cases {
        assert!(got.starts_with(want), "{got:?} does not start with {want:?}");
        assert!(!got.contains('\n'));
    }
    let e = PoseFormat::detect("p.txt".as_ref(), "1 2 3\n").unwrap_err().to_string();
    assert!(e.contains("first line of 3 fields"), "{e}");
    assert!(PoseFormat::from_name("g2o").unwrap_err().to_string().contains("tum, kitti or csv"));
}

#[test]
fn times_in_file_names() {
    use sylva_assess::pipeline::time_of_name;
    let t = |n: &str| time_of_name(n.as_ref());
    assert_eq!(t("1629212345.123456.pcd"), Some(1629212345.123456));
    assert!((t("1629212345123456789.pcd").unwrap() - 1_629_212_345.123_456_8).abs() < 1e-6);
    assert_eq!(t("1629212345.las"), Some(1629212345.0));
    assert_eq!(t("12.5.npy"), Some(12.5));
    // Indices and other names are not times.
    for n in ["000012.pcd", "scan_00003.pcd", "a1.ply", ".5.pcd", "1e9.pcd", "-3.0.pcd"] {
        assert_eq!(t(n), None, "{n}");
    }
}

#[test]
fn turn_rate_is_the_heading_change_over_a_fifth_of_a_second() {
    // Yaw 0 at t = 0, 90° at t = 1, 260° (= −100°) at t = 2: 90°/s, then 170°/s through the
    // ±180° wrap.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let (s50, c50) = 50f64.to_radians().sin_cos();
    let text = format!("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 {s} {s}\n2 2 0 0 0 0 -{s50} {c50}\n");
    let t = Trajectory::parse(&text, PoseFormat::Tum, "t.tum").unwrap();
    for (at, want) in [(0.5, 90.0), (0.0, 90.0), (1.5, 170.0), (2.0, 170.0)] {
        let r = t.turn_rate(at).unwrap();
        assert!((r - want).abs() < 1e-6, "at {at}: {r}");
    }
    // Around t = 1 the window spans both segments: (0.1 · 90 + 0.1 · 170) / 0.2 = 130°/s.
    assert!((t.turn_rate(1.0).unwrap() - 130.0).abs() < 1e-6);
    let kitti = Trajectory::parse("1 0 0 0 0 1 0 0 0 0 1 0\n", PoseFormat::Kitti, "k").unwrap();
    assert_eq!(kitti.turn_rate(0.0), None);
}
