//! The robot: Clearpath Husky footprint, `teleport` and `husky` control, localization noise
//! (SPEC §2, thesis Tables 3.1–3.2).

pub mod husky;
pub mod planner;

pub use husky::{HuskyState, PurePursuit};

use crate::error::{Result, check_range};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// A planar robot pose on the ground (z is the base height, 0 on flat ground).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pose {
    /// Position along x in the map frame, metres.
    pub x: f32,
    /// Position along y in the map frame, metres.
    pub y: f32,
    /// Base height, metres (0 on flat ground).
    pub z: f32,
    /// Heading about +z from the x axis, radians.
    pub yaw: f32,
}

impl Pose {
    /// A pose on the ground (z = 0).
    pub fn new(x: f32, y: f32, yaw: f32) -> Self {
        Pose { x, y, z: 0.0, yaw }
    }
}

/// Control modes (SPEC §2).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The pose jumps to each goal; a straight segment is sampled every `teleport_step`.
    Teleport,
    /// Unicycle kinematics at `control_hz`, following the path with pure pursuit.
    Husky,
}

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "teleport" => Ok(Mode::Teleport),
            "husky" => Ok(Mode::Husky),
            _ => Err(format!("unknown mode `{s}` (allowed: teleport, husky)")),
        }
    }
}

/// Robot constants (SPEC §2).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Length × width of the Husky, metres (SPEC §2: 0.99 × 0.67); collisions use `radius`.
    pub footprint: [f32; 2],
    /// Collision radius, metres: obstacles are inflated by it for planning (SPEC §2: 0.5 m).
    pub radius: f32,
    /// Speed limit |v|, m/s (SPEC §2: 1.0).
    pub max_speed: f32,
    /// Yaw-rate limit |ω|, rad/s (SPEC §2: 2.0).
    pub max_yaw_rate: f32,
    /// Acceleration limit |a|, m/s² (SPEC §2: 1.0).
    pub max_accel: f32,
    /// Rate at which `husky` kinematics are integrated, Hz (SPEC §2: 50).
    pub control_hz: f32,
    /// Simulated seconds between scans in `husky` mode.
    pub scan_period: f32,
    /// Sampling step of a straight segment in `teleport` mode, metres.
    pub teleport_step: f32,
    /// Pure-pursuit lookahead, metres.
    pub lookahead: f32,
    /// Localization noise (σ_pos m, σ_ori rad) per level, Table 3.2.
    pub localization: Vec<[f32; 2]>,
    /// A misaligned map frame, degrees (thesis §3.2.2: the GPS → Total Station transform,
    /// estimated from six points, left the localization "better in some areas of the map than
    /// in some others"): the poses scans are placed with are rotated by this angle about an
    /// axis through the world's centre on the ground, drawn from the run seed, so that the
    /// error is 0 at the centre and grows with the distance from it (0.1° puts a pose 30 m away
    /// up to 5 cm off). 0: none.
    pub frame_error_deg: f32,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            footprint: [0.99, 0.67],
            radius: 0.5,
            max_speed: 1.0,
            max_yaw_rate: 2.0,
            max_accel: 1.0,
            control_hz: 50.0,
            scan_period: 0.1,
            teleport_step: 0.5,
            lookahead: 1.0,
            localization: vec![[0.0, 0.0], [0.005, 0.005], [0.05, 0.01]],
            frame_error_deg: 0.0,
        }
    }
}

impl crate::config::Validate for RobotConfig {
    fn validate(&self, f: &str) -> Result<()> {
        check_range(f, "robot.radius", self.radius, 0.05, 5.0)?;
        check_range(f, "robot.max_speed", self.max_speed, 0.01, 20.0)?;
        check_range(f, "robot.max_yaw_rate", self.max_yaw_rate, 0.01, 20.0)?;
        check_range(f, "robot.max_accel", self.max_accel, 0.01, 50.0)?;
        check_range(f, "robot.control_hz", self.control_hz, 1.0, 1000.0)?;
        check_range(f, "robot.scan_period", self.scan_period, 1.0 / self.control_hz, 10.0)?;
        check_range(f, "robot.teleport_step", self.teleport_step, 0.01, 10.0)?;
        check_range(f, "robot.lookahead", self.lookahead, 0.05, 10.0)?;
        check_range(f, "robot.frame_error_deg", self.frame_error_deg, 0.0, 10.0)?;
        if self.localization.is_empty() {
            return Err(crate::Error::input(format!("{f}: `robot.localization` needs at least one level")));
        }
        Ok(())
    }
}

impl RobotConfig {
    /// The noise of a localization level, or an error naming the allowed levels.
    pub fn localization_level(&self, level: usize) -> Result<[f32; 2]> {
        self.localization.get(level).copied().ok_or_else(|| {
            crate::Error::input(format!(
                "--noise {level} is out of range (allowed 0..={})",
                self.localization.len() - 1
            ))
        })
    }
}

/// The pose used to place a scan in the map: the true pose with independent Gaussian noise on
/// x, y, z (σ_pos) and yaw (σ_ori); roll and pitch stay 0 (SPEC §2).
pub fn noisy_pose<R: Rng + ?Sized>(truth: &Pose, sigma: [f32; 2], rng: &mut R) -> Pose {
    if sigma == [0.0, 0.0] {
        return *truth;
    }
    let mut n = |s: f32| if s > 0.0 { Normal::new(0.0, s).unwrap().sample(rng) } else { 0.0 };
    Pose {
        x: truth.x + n(sigma[0]),
        y: truth.y + n(sigma[0]),
        z: truth.z + n(sigma[0]),
        yaw: truth.yaw + n(sigma[1]),
    }
}

/// The misaligned map frame of `RobotConfig::frame_error_deg`: a rotation about an axis
/// through the map origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameError {
    r: [[f32; 3]; 3],
    yaw: f32,
}

impl FrameError {
    /// A rotation by `deg` degrees about a unit axis drawn uniformly on the sphere from `seed`;
    /// `None` for 0°.
    pub fn new(deg: f32, seed: u64) -> Option<FrameError> {
        use rand::{RngExt, SeedableRng};
        if deg == 0.0 {
            return None;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let z: f32 = rng.random_range(-1.0..=1.0);
        let phi: f32 = rng.random_range(0.0..std::f32::consts::TAU);
        let s = (1.0 - z * z).sqrt();
        let [x, y] = [s * phi.cos(), s * phi.sin()];
        // Rodrigues' formula for the axis (x, y, z) and angle θ.
        let (st, ct) = deg.to_radians().sin_cos();
        let v = 1.0 - ct;
        let r = [
            [ct + x * x * v, x * y * v - z * st, x * z * v + y * st],
            [y * x * v + z * st, ct + y * y * v, y * z * v - x * st],
            [z * x * v - y * st, z * y * v + x * st, ct + z * z * v],
        ];
        Some(FrameError { r, yaw: r[1][0].atan2(r[0][0]) })
    }

    /// `p` (its sensor at `height` above the base) as the misaligned frame places it: the
    /// sensor's position rotated, the heading turned by the rotation's heading change (roll and
    /// pitch stay 0, as every pose of the simulator).
    pub fn apply(&self, p: &Pose, height: f32) -> Pose {
        let q = [p.x, p.y, p.z + height];
        let m: [f32; 3] =
            std::array::from_fn(|i| self.r[i][0] * q[0] + self.r[i][1] * q[1] + self.r[i][2] * q[2]);
        Pose { x: m[0], y: m[1], z: m[2] - height, yaw: p.yaw + self.yaw }
    }
}

/// Wrap an angle to (−π, π].
pub fn wrap_angle(a: f32) -> f32 {
    let mut a = a % std::f32::consts::TAU;
    if a > std::f32::consts::PI {
        a -= std::f32::consts::TAU;
    } else if a <= -std::f32::consts::PI {
        a += std::f32::consts::TAU;
    }
    a
}
