//! The lidar: presets as data, beam geometry, ray casting against the scene, range noise
//! (SPEC §2, thesis Table 3.1).

pub mod noise;
pub mod tls;

pub use noise::RangeNoise;

use crate::error::{Result, check_range};
use crate::grid::ScanPoint;
use crate::robot::Pose;
use crate::world::Scene;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A lidar preset (configs/lidars/*.toml).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LidarConfig {
    /// Preset name (e.g. `os1-16`).
    pub name: String,
    /// Vertical channels; 1 with `planar = true` for a 2D lidar.
    pub channels: usize,
    /// Vertical field of view, degrees (channels evenly spaced from min to max inclusive).
    #[serde(default)]
    pub fov_min_deg: f32,
    /// Top of the vertical field of view, degrees (`os1-16`: +22.5°, SPEC §2).
    #[serde(default)]
    pub fov_max_deg: f32,
    /// Beams per revolution over 360°.
    pub azimuth_samples: usize,
    /// Rotation rate, Hz (SPEC §2: 10); only validated: scans in `husky` mode follow `robot.scan_period`.
    pub rate_hz: f32,
    /// Minimum range, metres: a surface closer than this returns nothing (SPEC §2: 0.3 m).
    pub min_range: f32,
    /// Maximum range, metres: a beam with nothing closer returns nothing (SPEC §2: 20 m).
    pub max_range: f32,
    /// Mount height of the optical centre above the ground (SPEC: 0.42 m).
    pub height: f32,
    /// A single horizontal plane (for 2D worlds).
    #[serde(default)]
    pub planar: bool,
    /// Range-noise mixture applied to every returned point (SPEC §2, Table 3.1).
    #[serde(default)]
    pub range_noise: RangeNoise,
    /// A beam with no return within `max_range` clears the map up to `max_range` (misses all
    /// the way, end voxel included, and the statistics updated like any ray), as 2D laser
    /// mappers treat max-range readings (gmapping's `maxUrange`, costmap_2d's clearing). Off by
    /// default: SPEC §2 says such a ray updates nothing, which in 3D the ground returns make up
    /// for but in a 2D world leaves open space unknown forever (README, "Choices").
    #[serde(default)]
    pub max_range_clears: bool,
}

impl crate::config::Validate for LidarConfig {
    fn validate(&self, f: &str) -> Result<()> {
        // A terrestrial scanner preset has thousands of rows (tls-ts60: 2701).
        check_range(f, "channels", self.channels, 1, 8192)?;
        check_range(f, "azimuth_samples", self.azimuth_samples, 1, 1 << 16)?;
        check_range(f, "fov_min_deg", self.fov_min_deg, -90.0, 90.0)?;
        check_range(f, "fov_max_deg", self.fov_max_deg, self.fov_min_deg, 90.0)?;
        check_range(f, "rate_hz", self.rate_hz, 0.1, 1000.0)?;
        check_range(f, "min_range", self.min_range, 0.0, 10.0)?;
        check_range(f, "max_range", self.max_range, self.min_range + 0.01, 1000.0)?;
        check_range(f, "height", self.height, 0.0, 10.0)?;
        if self.planar && self.channels != 1 {
            return Err(crate::Error::input(format!(
                "{f}: `channels` = {} but a planar lidar has exactly 1 channel",
                self.channels
            )));
        }
        self.range_noise.validate(f)
    }
}

/// A lidar ready to scan: the preset plus its unit beam directions in the sensor frame.
#[derive(Clone, Debug)]
pub struct Lidar {
    /// The preset the lidar was built from.
    pub config: LidarConfig,
    dirs: Vec<[f32; 3]>,
}

/// Rays per noise stream: fixed, so the noise does not depend on the thread count.
const RAYS_PER_STREAM: usize = 256;

/// One scan in the map frame: the (estimated) sensor origin and the returned points.
#[derive(Clone, Debug)]
pub struct Scan<const D: usize> {
    /// Sensor origin in the map frame, placed with the estimated pose, metres.
    pub origin: [f32; D],
    /// The returned points, ground returns and clearing rays flagged `ground`.
    pub points: Vec<ScanPoint<D>>,
}

impl Lidar {
    /// A lidar for `config`: `channels` elevations evenly spaced over the vertical field of view
    /// (0 for a planar lidar), each with `azimuth_samples` azimuths from 0 over 360°.
    pub fn new(config: LidarConfig) -> Self {
        let mut dirs = Vec::with_capacity(config.channels * config.azimuth_samples);
        for c in 0..config.channels {
            let el = if config.channels == 1 || config.planar {
                if config.planar { 0.0 } else { config.fov_min_deg.to_radians() }
            } else {
                let t = c as f32 / (config.channels - 1) as f32;
                (config.fov_min_deg + t * (config.fov_max_deg - config.fov_min_deg)).to_radians()
            };
            for a in 0..config.azimuth_samples {
                let az = a as f32 * std::f32::consts::TAU / config.azimuth_samples as f32;
                dirs.push([el.cos() * az.cos(), el.cos() * az.sin(), el.sin()]);
            }
        }
        Lidar { config, dirs }
    }

    /// The unit beam directions in the sensor frame, channel by channel, azimuths from 0.
    pub fn dirs(&self) -> &[[f32; 3]] {
        &self.dirs
    }

    /// Beams per scan (channels × azimuth samples).
    pub fn beams(&self) -> usize {
        self.dirs.len()
    }

    /// Cast every beam from the true pose and return noisy ranges in beam order: +∞ where
    /// nothing lies within the max range, NaN where the surface is closer than the min range.
    /// `seed` fixes the noise of this scan.
    pub fn ranges(&self, scene: &Scene, truth: &Pose, seed: u64) -> Vec<f32> {
        let cfg = &self.config;
        let origin = [truth.x, truth.y, truth.z + cfg.height];
        let (s, c) = truth.yaw.sin_cos();
        // A planar lidar's beams skip the asset mesh where they point at no asset.
        let fan = if cfg.planar { scene.fan(origin, cfg.max_range) } else { None };
        let cast_chunk = |(chunk, dirs): (usize, &[[f32; 3]])| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(chunk as u64);
            dirs.iter()
                .map(|d| {
                    let w = [c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]];
                    match scene.cast_with(fan.as_ref(), origin, w, cfg.max_range) {
                        Some(r0) if r0 > cfg.min_range => cfg.range_noise.apply(r0, cfg.min_range, &mut rng),
                        Some(_) => f32::NAN,
                        None => f32::INFINITY,
                    }
                })
                .collect::<Vec<f32>>()
        };
        // Small scans (2D lidars) are cast on the calling thread: a parallel split costs more
        // than it saves; parallelism then comes from running several simulations at once.
        if self.dirs.len() <= 4 * RAYS_PER_STREAM {
            self.dirs.chunks(RAYS_PER_STREAM).enumerate().flat_map(cast_chunk).collect()
        } else {
            self.dirs.par_chunks(RAYS_PER_STREAM).enumerate().flat_map_iter(cast_chunk).collect()
        }
    }

    /// Points (map frame, placed with the estimated pose) of a 3D scan. A clearing ray
    /// (`max_range_clears`) is a point at the max range flagged like a ground return: misses
    /// only.
    pub fn scan3(&self, scene: &Scene, truth: &Pose, est: &Pose, seed: u64, ground_z: f32) -> Scan<3> {
        self.place(&self.ranges(scene, truth, seed), est, ground_z)
    }

    /// The points of a 3D scan from its beams' `ranges` (as [`Lidar::ranges`] returns them),
    /// placed with the estimated pose `est`.
    pub fn place(&self, ranges: &[f32], est: &Pose, ground_z: f32) -> Scan<3> {
        let origin = [est.x, est.y, est.z + self.config.height];
        let (s, c) = est.yaw.sin_cos();
        let clears = self.config.max_range_clears;
        let points = self
            .dirs
            .iter()
            .zip(ranges)
            .filter(|(_, r)| r.is_finite() || (clears && **r == f32::INFINITY))
            .map(|(d, &r)| {
                let clearing = r == f32::INFINITY;
                let r = if clearing { self.config.max_range } else { r };
                let p = [
                    origin[0] + r * (c * d[0] - s * d[1]),
                    origin[1] + r * (s * d[0] + c * d[1]),
                    origin[2] + r * d[2],
                ];
                ScanPoint { p, ground: clearing || p[2] < ground_z }
            })
            .collect();
        Scan { origin, points }
    }
}
