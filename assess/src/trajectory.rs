//! The robot's trajectory (SPEC §12.1): poses read from TUM, KITTI or CSV files and interpolated
//! at scan times (linear in position, slerp in rotation).
//!
//! Every reader names the file and line of what it rejects: a value that is not a finite
//! number, a quaternion whose length is off 1 by more than 10⁻³, a rotation matrix that is not
//! one, times that do not increase.

use glamx::{DMat3, DQuat, DVec3};
use std::path::Path;
use sylva_core::error::{Error, Result};

/// How far a quaternion's length may be from 1 before the file is refused (it is normalised
/// otherwise); also the tolerance on a KITTI rotation's RᵀR − I and det R − 1.
pub const UNIT_TOLERANCE: f64 = 1e-3;

/// A rigid transform from a body frame to the map frame: p_map = q · p_body + t.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Translation, metres.
    pub t: DVec3,
    /// Rotation, unit quaternion.
    pub q: DQuat,
}

impl Pose {
    /// The identity.
    pub const IDENTITY: Pose = Pose { t: DVec3::ZERO, q: DQuat::IDENTITY };

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose { t: self.q * other.t + self.t, q: (self.q * other.q).normalize() }
    }

    /// The image of `p` (body frame) in the map frame.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.q * p + self.t
    }

    /// A pose from `x,y,z,qx,qy,qz,qw` (the `--extrinsic` flag); `what` names it in errors.
    pub fn parse_xyzq(text: &str, what: &str) -> Result<Pose> {
        let v: Vec<&str> = text.split(',').map(str::trim).collect();
        if v.len() != 7 {
            return Err(Error::input(format!(
                "{what} `{text}`: expected 7 comma-separated numbers x,y,z,qx,qy,qz,qw"
            )));
        }
        let mut x = [0.0; 7];
        for (k, s) in v.iter().enumerate() {
            x[k] = finite(s)
                .ok_or_else(|| Error::input(format!("{what} `{text}`: `{s}` is not a finite number")))?;
        }
        let q = unit_quaternion(x[3], x[4], x[5], x[6]).map_err(|m| Error::input(format!("{what}: {m}")))?;
        Ok(Pose { t: DVec3::new(x[0], x[1], x[2]), q })
    }
}

fn finite(s: &str) -> Option<f64> {
    s.parse::<f64>().ok().filter(|v| v.is_finite())
}

fn unit_quaternion(x: f64, y: f64, z: f64, w: f64) -> std::result::Result<DQuat, String> {
    let q = DQuat::from_xyzw(x, y, z, w);
    let len = q.length();
    if (len - 1.0).abs() > UNIT_TOLERANCE {
        return Err(format!(
            "quaternion ({x}, {y}, {z}, {w}) has length {len:.6}; a rotation needs length 1 (± {UNIT_TOLERANCE})"
        ));
    }
    Ok(q / len)
}

/// A pose file's layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseFormat {
    /// `t x y z qx qy qz qw` per line, whitespace-separated (TUM RGB-D); `#` starts a comment.
    Tum,
    /// 12 numbers per line, the 3 × 4 matrix [R | t] row by row (KITTI odometry); no times.
    Kitti,
    /// Comma-separated with a header naming at least `timestamp,x,y,z,qx,qy,qz,qw` (as
    /// Wild-Places ships its poses); other columns are ignored.
    Csv,
}

impl PoseFormat {
    /// `tum`, `kitti` or `csv`.
    pub fn from_name(name: &str) -> Result<PoseFormat> {
        match name {
            "tum" => Ok(PoseFormat::Tum),
            "kitti" => Ok(PoseFormat::Kitti),
            "csv" => Ok(PoseFormat::Csv),
            _ => Err(Error::input(format!("--pose-format `{name}`: expected tum, kitti or csv"))),
        }
    }

    /// The format of `text` when none is given: `.csv` files are CSV; otherwise the number of
    /// fields of the first data line decides (8: TUM, 12: KITTI).
    pub fn detect(path: &Path, text: &str) -> Result<PoseFormat> {
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv")) {
            return Ok(PoseFormat::Csv);
        }
        let first = text.lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#'));
        match first.map(|l| l.split_whitespace().count()) {
            Some(8) => Ok(PoseFormat::Tum),
            Some(12) => Ok(PoseFormat::Kitti),
            Some(n) => Err(Error::input(format!(
                "{}: cannot tell the pose format from a first line of {n} fields (TUM has 8, KITTI 12); name it with --pose-format tum|kitti|csv",
                path.display()
            ))),
            None => Err(Error::input(format!("{}: no poses in the file", path.display()))),
        }
    }
}

/// Poses in file order, with their times where the format has them.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Seconds, strictly increasing; `None` for KITTI (poses by order).
    pub times: Option<Vec<f64>>,
    /// Body → map.
    pub poses: Vec<Pose>,
}

impl Trajectory {
    /// Read a pose file (`format` detected when `None`).
    pub fn read(path: &Path, format: Option<PoseFormat>) -> Result<Trajectory> {
        let bytes = std::fs::read(path).map_err(|e| Error::user_io(path, e))?;
        let text = String::from_utf8(bytes).map_err(|_| {
            Error::input(format!("{}: not a text file (expected TUM, KITTI or CSV poses)", path.display()))
        })?;
        let format = match format {
            Some(f) => f,
            None => PoseFormat::detect(path, &text)?,
        };
        Trajectory::parse(&text, format, &path.display().to_string())
    }

    /// Parse the text of a pose file; `source` names it in errors.
    pub fn parse(text: &str, format: PoseFormat, source: &str) -> Result<Trajectory> {
        let mut times = Vec::new();
        let mut poses = Vec::new();
        let mut columns: Option<[usize; 8]> = None;
        for (n, line) in text.lines().enumerate() {
            let at = |m: String| Error::input(format!("{source}:{}: {m}", n + 1));
            let line = line.trim();
            if line.is_empty() || (format != PoseFormat::Csv && line.starts_with('#')) {
                continue;
            }
            let fields: Vec<&str> = match format {
                PoseFormat::Csv => line.split(',').map(str::trim).collect(),
                _ => line.split_whitespace().collect(),
            };
            let values = |idx: &[usize]| -> Result<Vec<f64>> {
                idx.iter()
                    .map(|&k| {
                        let s = fields.get(k).copied().unwrap_or("");
                        finite(s).ok_or_else(|| at(format!("`{s}` is not a finite number")))
                    })
                    .collect()
            };
            let (t, pose) = match format {
                PoseFormat::Tum => {
                    if fields.len() != 8 {
                        return Err(at(format!(
                            "{} fields; a TUM line has 8: t x y z qx qy qz qw",
                            fields.len()
                        )));
                    }
                    let v = values(&[0, 1, 2, 3, 4, 5, 6, 7])?;
                    let q = unit_quaternion(v[4], v[5], v[6], v[7]).map_err(at)?;
                    (Some(v[0]), Pose { t: DVec3::new(v[1], v[2], v[3]), q })
                }
                PoseFormat::Kitti => {
                    if fields.len() != 12 {
                        return Err(at(format!(
                            "{} fields; a KITTI line has 12 (the 3 × 4 matrix [R | t] by rows)",
                            fields.len()
                        )));
                    }
                    let v = values(&(0..12).collect::<Vec<_>>())?;
                    let r = DMat3::from_cols(
                        DVec3::new(v[0], v[4], v[8]),
                        DVec3::new(v[1], v[5], v[9]),
                        DVec3::new(v[2], v[6], v[10]),
                    );
                    let off = (r.transpose() * r - DMat3::IDENTITY)
                        .to_cols_array()
                        .iter()
                        .fold(0.0f64, |m, x| m.max(x.abs()));
                    if off > UNIT_TOLERANCE || (r.determinant() - 1.0).abs() > UNIT_TOLERANCE {
                        return Err(at(format!(
                            "the 3 × 3 part is not a rotation (|RᵀR − I| = {off:.2e}, det = {:.6}; allowed ± {UNIT_TOLERANCE})",
                            r.determinant()
                        )));
                    }
                    (None, Pose { t: DVec3::new(v[3], v[7], v[11]), q: DQuat::from_mat3(&r).normalize() })
                }
                PoseFormat::Csv => {
                    let Some(cols) = columns else {
                        columns = Some(csv_columns(&fields).map_err(at)?);
                        continue;
                    };
                    let v = values(&cols)?;
                    let q = unit_quaternion(v[4], v[5], v[6], v[7]).map_err(at)?;
                    (Some(v[0]), Pose { t: DVec3::new(v[1], v[2], v[3]), q })
                }
            };
            if let Some(t) = t {
                if let Some(&prev) = times.last()
                    && t <= prev
                {
                    return Err(at(format!(
                        "time {t} is not after the previous pose's {prev} (times must increase)"
                    )));
                }
                times.push(t);
            }
            poses.push(pose);
        }
        if poses.is_empty() {
            return Err(Error::input(format!("{source}: no poses in the file")));
        }
        let times = (format != PoseFormat::Kitti).then_some(times);
        Ok(Trajectory { times, poses })
    }

    /// A trajectory of stamped poses in any order: sorted by time (stable, so of poses with one
    /// stamp the first is kept); `None` where there are none.
    pub fn from_stamped(mut stamped: Vec<(f64, Pose)>) -> Option<Trajectory> {
        stamped.sort_by(|a, b| a.0.total_cmp(&b.0));
        stamped.dedup_by(|b, a| a.0 == b.0);
        if stamped.is_empty() {
            return None;
        }
        let (times, poses) = stamped.into_iter().unzip();
        Some(Trajectory { times: Some(times), poses })
    }

    /// The pose at time `t`: linear between the two poses around it in position and slerp in
    /// rotation; at the first or last pose where `t` lies outside the trajectory by at most
    /// `max_gap`; `None` where `t` is farther than `max_gap` seconds from every pose, or the
    /// trajectory has no times.
    pub fn at(&self, t: f64, max_gap: f64) -> Option<Pose> {
        let times = self.times.as_ref()?;
        let b = times.partition_point(|&x| x <= t);
        if b == 0 {
            return (times[0] - t <= max_gap).then_some(self.poses[0]);
        }
        let a = b - 1;
        if b == times.len() || times[a] == t {
            return (t - times[a] <= max_gap).then_some(self.poses[a]);
        }
        if (t - times[a]).min(times[b] - t) > max_gap {
            return None;
        }
        let u = (t - times[a]) / (times[b] - times[a]);
        let (pa, pb) = (self.poses[a], self.poses[b]);
        Some(Pose { t: pa.t.lerp(pb.t, u), q: pa.q.slerp(pb.q, u).normalize() })
    }

    /// How fast the robot turns at time `t`, degrees per second: the change of heading (yaw
    /// about the map's z axis) between the poses at `t − 0.1 s` and `t + 0.1 s`, each clamped
    /// to the trajectory's span; `None` without times or where the span is shorter than that.
    pub fn turn_rate(&self, t: f64) -> Option<f64> {
        const H: f64 = 0.1;
        let times = self.times.as_ref()?;
        let (t0, t1) = ((t - H).max(times[0]), (t + H).min(*times.last()?));
        if t1 - t0 < H {
            return None;
        }
        let (a, b) = (self.at(t0, f64::INFINITY)?, self.at(t1, f64::INFINITY)?);
        Some(heading_rate(&a, &b, t1 - t0))
    }
}

/// How fast the heading turns from pose `a` to pose `b`, `dt` seconds later, degrees per
/// second (SPEC §12.4).
pub fn heading_rate(a: &Pose, b: &Pose, dt: f64) -> f64 {
    let d = yaw(b.q) - yaw(a.q);
    let d = (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    d.abs().to_degrees() / dt
}

/// The heading of a rotation: the angle of its image of the x axis about the z axis.
fn yaw(q: DQuat) -> f64 {
    let x = q * DVec3::X;
    x.y.atan2(x.x)
}

/// Indices of timestamp, x, y, z, qx, qy, qz, qw in a CSV header (names matched without case).
fn csv_columns(header: &[&str]) -> std::result::Result<[usize; 8], String> {
    const NAMES: [&str; 8] = ["timestamp", "x", "y", "z", "qx", "qy", "qz", "qw"];
    let mut idx = [0; 8];
    for (k, name) in NAMES.iter().enumerate() {
        idx[k] = header.iter().position(|h| h.eq_ignore_ascii_case(name)).ok_or_else(|| {
            format!(
                "the header has no `{name}` column (needed: {}; found: {})",
                NAMES.join(","),
                header.join(",")
            )
        })?;
    }
    Ok(idx)
}
