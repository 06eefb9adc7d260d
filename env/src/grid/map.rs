//! Log-odds occupancy map with the OctoMap sensor model (SPEC §3, thesis §3.1.1).

use super::{traverse, Grid, GridSpec};
use crate::error::{check_range, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU16, AtomicU32, Ordering::Relaxed};

/// Map and sensor-model constants (SPEC §3; defaults are OctoMap's).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MapConfig {
    /// Voxel size in metres.
    pub res: f32,
    /// Voxels per cuboid side (SPEC §4: RES = cuboid · res).
    pub cuboid: usize,
    /// Height of the mapped volume above the ground, metres.
    pub height: f32,
    pub p_hit: f32,
    pub p_miss: f32,
    pub clamp_min: f32,
    pub clamp_max: f32,
    /// Points lower than this above the ground are ground returns (SPEC §2).
    pub ground_filter_z: f32,
    /// The ground projection's obstacle band, metres above ground (SPEC §3).
    pub band_min: f32,
    pub robot_height: f32,
    /// Display / visibility / predictor occupancy threshold (p > 0.8).
    pub display_threshold: f32,
    /// Rays per parallel task when integrating (a tuning knob; results do not depend on it).
    pub rays_per_task: usize,
}

impl Default for MapConfig {
    fn default() -> Self {
        MapConfig {
            res: 0.1,
            cuboid: 10,
            height: 6.0,
            p_hit: 0.7,
            p_miss: 0.4,
            clamp_min: 0.12,
            clamp_max: 0.97,
            ground_filter_z: 0.15,
            band_min: 0.1,
            robot_height: 0.8,
            display_threshold: 0.8,
            rays_per_task: 512,
        }
    }
}

impl crate::config::Validate for MapConfig {
    fn validate(&self, f: &str) -> Result<()> {
        check_range(f, "map.res", self.res, 0.01, 2.0)?;
        check_range(f, "map.cuboid", self.cuboid, 1, 100)?;
        check_range(f, "map.height", self.height, self.res, 50.0)?;
        check_range(f, "map.p_hit", self.p_hit, 0.5001, 0.9999)?;
        check_range(f, "map.p_miss", self.p_miss, 0.0001, 0.4999)?;
        check_range(f, "map.clamp_min", self.clamp_min, 0.0001, self.p_miss)?;
        check_range(f, "map.clamp_max", self.clamp_max, self.p_hit, 0.9999)?;
        check_range(f, "map.ground_filter_z", self.ground_filter_z, 0.0, 1.0)?;
        check_range(f, "map.band_min", self.band_min, 0.0, self.robot_height)?;
        check_range(f, "map.robot_height", self.robot_height, self.band_min, self.height)?;
        check_range(f, "map.display_threshold", self.display_threshold, 0.5, 0.999)?;
        check_range(f, "map.rays_per_task", self.rays_per_task, 1, 1 << 20)?;
        Ok(())
    }
}

impl MapConfig {
    /// Cuboid side in metres (RES).
    pub fn cuboid_size(&self) -> f32 {
        self.cuboid as f32 * self.res
    }
}

/// The sensor model in log-odds.
#[derive(Clone, Copy, Debug)]
pub struct SensorModel {
    pub l_hit: f32,
    pub l_miss: f32,
    pub l_min: f32,
    pub l_max: f32,
}

impl SensorModel {
    pub fn from_config(c: &MapConfig) -> Self {
        SensorModel {
            l_hit: logit(c.p_hit),
            l_miss: logit(c.p_miss),
            l_min: logit(c.clamp_min),
            l_max: logit(c.clamp_max),
        }
    }
}

pub fn logit(p: f32) -> f32 {
    (p / (1.0 - p)).ln()
}

pub fn sigmoid(l: f32) -> f32 {
    1.0 / (1.0 + (-l).exp())
}

/// One returned point of a scan in the map frame; `ground` marks a ground return (SPEC §2:
/// misses all the way, end voxel included, never a hit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanPoint<const D: usize> {
    pub p: [f32; D],
    pub ground: bool,
}

/// Dense log-odds grid. Each voxel is updated at most once per scan, a hit winning over a miss
/// (OctoMap's discretized insert). The per-voxel stamp records the last scan that touched it,
/// which both deduplicates within a scan and marks "ever observed" (stamp ≠ 0).
///
/// Within a scan, the first ray to claim a voxel's stamp applies that scan's update to it. The
/// update does not depend on which ray claims it, so the result is the same for any thread
/// count; the atomics (relaxed, plain moves on x86) make the parallel claim safe.
pub struct OccupancyMap<const D: usize> {
    pub spec: GridSpec<D>,
    pub model: SensorModel,
    logodds: Vec<AtomicU32>,
    stamp: Vec<AtomicU16>,
    epoch: u16,
    rays_per_task: usize,
    /// Scratch list of this scan's hit voxels.
    hits: Vec<u32>,
}

impl<const D: usize> OccupancyMap<D> {
    pub fn new(spec: GridSpec<D>, config: &MapConfig) -> Self {
        assert!(spec.len() < u32::MAX as usize, "grid too large for u32 indices");
        OccupancyMap {
            model: SensorModel::from_config(config),
            logodds: (0..spec.len()).map(|_| AtomicU32::new(0f32.to_bits())).collect(),
            stamp: (0..spec.len()).map(|_| AtomicU16::new(0)).collect(),
            epoch: 0,
            rays_per_task: config.rays_per_task,
            hits: Vec::new(),
            spec,
        }
    }

    #[inline]
    pub fn logodds(&self, i: usize) -> f32 {
        f32::from_bits(self.logodds[i].load(Relaxed))
    }

    #[inline]
    pub fn is_known(&self, i: usize) -> bool {
        self.stamp[i].load(Relaxed) != 0
    }

    /// Occupancy probability; exactly 0.5 for a voxel never updated.
    #[inline]
    pub fn prob(&self, i: usize) -> f32 {
        if self.is_known(i) { sigmoid(self.logodds(i)) } else { 0.5 }
    }

    /// All probabilities in C order (the `map.npy` array).
    pub fn probabilities(&self) -> Vec<f32> {
        (0..self.spec.len()).into_par_iter().map(|i| self.prob(i)).collect()
    }

    pub fn to_grid(&self) -> Grid<f32, D> {
        Grid { spec: self.spec, data: self.probabilities() }
    }

    /// Number of voxels ever updated.
    pub fn known_count(&self) -> usize {
        self.stamp.par_iter().filter(|s| s.load(Relaxed) != 0).count()
    }

    /// Bytes held by the map (for the memory budget).
    pub fn heap_bytes(&self) -> usize {
        self.logodds.len() * 4 + self.stamp.len() * 2
    }

    fn next_epoch(&mut self) {
        if self.epoch == u16::MAX {
            // Wrap: keep "known" (≠ 0) but forget which scan touched what.
            self.stamp.par_iter().for_each(|s| {
                if s.load(Relaxed) != 0 {
                    s.store(1, Relaxed)
                }
            });
            self.epoch = 1;
        }
        self.epoch += 1;
    }

    /// Claim voxel `i` for this scan: true for the first caller only.
    #[inline]
    fn claim(&self, i: usize, epoch: u16) -> bool {
        let s = &self.stamp[i];
        let old = s.load(Relaxed);
        old != epoch && s.compare_exchange(old, epoch, Relaxed, Relaxed).is_ok()
    }

    #[inline]
    fn add(&self, i: usize, delta: f32) {
        let l = (self.logodds(i) + delta).clamp(self.model.l_min, self.model.l_max);
        self.logodds[i].store(l.to_bits(), Relaxed);
    }

    /// Integrate one scan taken from `origin` (OctoMap `insertPointCloud` semantics, exact
    /// traversal). Rays are walked in parallel on the current rayon pool.
    pub fn integrate(&mut self, origin: [f32; D], points: &[ScanPoint<D>]) {
        self.next_epoch();
        let epoch = self.epoch;
        let mut hits = std::mem::take(&mut self.hits);
        hits.clear();
        for pt in points.iter().filter(|p| !p.ground) {
            if let Some(i) = self.spec.index_of(pt.p) {
                if self.claim(i, epoch) {
                    hits.push(i as u32);
                }
            }
        }
        let this = &*self;
        let walk = |chunk: &[ScanPoint<D>]| {
            for pt in chunk {
                traverse(&this.spec, origin, pt.p, |i, _, is_end| {
                    if (!is_end || pt.ground) && this.claim(i, epoch) {
                        this.add(i, this.model.l_miss);
                    }
                    true
                });
            }
        };
        if points.len() > self.rays_per_task {
            points.par_chunks(self.rays_per_task).for_each(walk);
        } else {
            walk(points);
        }
        for &i in &hits {
            self.add(i as usize, self.model.l_hit);
        }
        self.hits = hits;
    }
}
