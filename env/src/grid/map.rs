//! Log-odds occupancy map with the OctoMap sensor model (SPEC §3, thesis §3.1.1).

use super::{Grid, GridSpec, marks_fit, sequential, traverse, traverse_skipping, with_marks};
use crate::error::{Result, check_range};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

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
    /// Probability of a hit, OctoMap's P(hit) = 0.7 (SPEC §3).
    pub p_hit: f32,
    /// Probability of a miss, OctoMap's P(miss) = 0.4 (SPEC §3).
    pub p_miss: f32,
    /// Lower clamping bound of a voxel's probability, 0.12 (SPEC §3).
    pub clamp_min: f32,
    /// Upper clamping bound of a voxel's probability, 0.97 (SPEC §3).
    pub clamp_max: f32,
    /// Points lower than this above the ground are ground returns (SPEC §2).
    pub ground_filter_z: f32,
    /// The ground projection's obstacle band, metres above ground (SPEC §3).
    pub band_min: f32,
    /// Robot height: the top of the obstacle band, metres above ground (SPEC §3: 0.8 m).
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

/// Log-odds are stored in fixed point: `LOGODDS_SCALE` steps per unit (resolution 1.2e-4,
/// range ±4, enough for the clamping bounds of any probability in [0.018, 0.982]).
pub const LOGODDS_SCALE: f32 = 8192.0;

/// The sensor model in fixed-point log-odds.
#[derive(Clone, Copy, Debug)]
pub struct SensorModel {
    /// Log-odds added by a hit (`LOGODDS_SCALE` steps per unit).
    pub hit: i32,
    /// Log-odds added by a miss (negative).
    pub miss: i32,
    /// Lower clamping bound: logit(`clamp_min`).
    pub min: i32,
    /// Upper clamping bound: logit(`clamp_max`).
    pub max: i32,
}

impl SensorModel {
    /// Quantize the config's probabilities to fixed-point log-odds (rounded, saturated to i16).
    pub fn from_config(c: &MapConfig) -> Self {
        let q = |p: f32| (logit(p) * LOGODDS_SCALE).round().clamp(i16::MIN as f32, i16::MAX as f32) as i32;
        SensorModel { hit: q(c.p_hit), miss: q(c.p_miss), min: q(c.clamp_min), max: q(c.clamp_max) }
    }
}

/// Log-odds of probability `p`: ln(p / (1 − p)) (SPEC §3).
pub fn logit(p: f32) -> f32 {
    (p / (1.0 - p)).ln()
}

/// Probability of log-odds `l`: 1 / (1 + e^(−l)), the inverse of `logit`.
pub fn sigmoid(l: f32) -> f32 {
    1.0 / (1.0 + (-l).exp())
}

/// One returned point of a scan in the map frame; `ground` marks a ground return (SPEC §2:
/// misses all the way, end voxel included, never a hit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanPoint<const D: usize> {
    /// Position in the map frame, metres.
    pub p: [f32; D],
    /// A ground return or clearing ray: misses only, never a hit (SPEC §2).
    pub ground: bool,
}

/// Dense log-odds grid. Each voxel is updated at most once per scan, a hit winning over a miss
/// (OctoMap's discretized insert).
///
/// A voxel is one 32-bit word: the scan stamp (high 16 bits: 0 = never observed, else a scan
/// that updated it; equal to the current scan's stamp iff this scan already did) and the
/// fixed-point log-odds (low 16 bits), so deduplication and the update are one memory access.
/// Within a scan the first ray to reach a voxel applies that scan's update; the update does
/// not depend on which ray it is, so the map is the same for any thread count. (OctoMap uses
/// float log-odds in an octree; a dense fixed-point grid trades memory, 4 bytes per voxel, for
/// speed.)
pub struct OccupancyMap<const D: usize> {
    /// Geometry of the map grid (voxel side `res`, SPEC §3).
    pub spec: GridSpec<D>,
    /// The sensor model `integrate` applies.
    pub model: SensorModel,
    /// Voxels in bricks of BRICK^D (C order of bricks, C order inside a brick): a ray's next
    /// voxel is then usually in the same cache line or page, where the plain C order would put
    /// each x step 144 KB away (a TLB miss per voxel on the 0.1 m grid).
    cells: Vec<AtomicU32>,
    bricks: [usize; D],
    epoch: u32,
    /// Scans integrated (never wraps in practice, unlike the 16-bit stamps).
    scans: u32,
    /// Rays the 2D walk left out as crossing settled bricks only (`Unsettled`), ever.
    rays_culled: u64,
    rays_per_task: usize,
    /// Scratch list of this scan's hit voxels (slot, cuboid of the `above` tracker or 0).
    hits: Vec<(u32, u32)>,
    /// Scratch list of the drain: (group, its eight marks) of the marked, unsettled groups.
    live: Vec<(u32, u64)>,
    /// Optional per-cuboid count of voxels above a threshold, kept up to date by `integrate`.
    above: Option<Above<D>>,
    /// One bit per slot, a byte per group of `GROUP` slots: the voxel is known and at the
    /// clamping minimum, so a miss changes nothing there. The sequential drain skips a group
    /// whose voxels all are without reading it (free space already mapped: most of what a 2D
    /// scan crosses), the sequential walk jumps over a brick whose voxels all are, and a 3D
    /// walk does not mark such a voxel (86 % of the voxels a quality-3d scan crosses are).
    /// Set by the drain (and, from the start, for the padding slots outside the grid), cleared
    /// by a hit (the only update that raises a voxel); constant during a walk; a bit left unset
    /// is only a skip missed.
    settled: Vec<u8>,
    /// One bit per brick: all its `settled` bits are set. What a walk asks at every brick it
    /// enters, kept apart because it is 64 times smaller (23 KB for a quality-3d map, 1.4 MB of
    /// `settled`): the test stays in the cache where the brick's `settled` word mostly missed
    /// it (11 % of self-play's samples on that one load).
    full: Vec<u64>,
}

/// Slots per group of the sequential drain (and per `settled` byte).
const GROUP: usize = 8;

/// Per-cuboid counts of voxels with log-odds above a fixed threshold (the predictor's occ/empty
/// choice needs "does the cuboid hold a voxel with p > 0.8" for every changed cuboid, every
/// step; scanning its 1000 voxels costs more than the prediction itself).
struct Above<const D: usize> {
    side: usize,
    threshold_q: i32,
    spec: GridSpec<D>,
    counts: Vec<AtomicU32>,
    /// Per cuboid, the scan (`OccupancyMap::scans`) that last observed one of its voxels for
    /// the first time or took one across p = 0.5 (occupied for the projection, SPEC §3),
    /// either way, or to exactly 0.5: all a ground projection of the cuboid depends on.
    changed: Vec<AtomicU32>,
    /// ⌈2³²/side⌉: `(v·magic) >> 32` = v / side exactly for v < 2¹⁶ and side ≤ 2¹⁶ (the
    /// hot miss path must not divide).
    magic: u64,
    /// With `log_changes`: the (x, y) columns (x << 16 | y) of the voxels of those events since
    /// the last `take_changes`, and whether one went unlisted.
    log: Option<Vec<u32>>,
    lost: bool,
}

impl<const D: usize> Above<D> {
    #[inline]
    fn index(&self, c: [usize; D]) -> usize {
        self.spec.linear(c.map(|v| ((v as u64 * self.magic) >> 32) as usize))
    }
}

/// log2 of the brick side, per dimension: 4³ bricks in 3D, 8×8 in 2D (64 voxels either way).
/// In 3D, 51 % of the voxels a walk visited in 8³ bricks lay in 4³ blocks settled whole, which
/// 4³ bricks let it skip (`sylva bench selfplay` quality-3d: map phase −15 %, 2 alternated
/// pairs). The per-visit walk (3D) is bound by cache misses on the map: in plain C order a ray stepping across rows touches a
/// new line per pixel, and adjacent rays far from the robot share none; 4×4 bricks (one
/// 64-byte line) halved the lines a 2D ray touched (`bench env` quality-2d: 1.16×, median of 7
/// alternated runs, when the 2D walk still updated the map per visit). The 2D walk now marks bytes and
/// skips settled bricks whole (`traverse_skipping`), so the brick is also the block it skips:
/// 16×16 measured ~5 % faster than 8×8 while rays crossed the settled space near the robot
/// brick by brick; since they start past it (`Unsettled::head`), 8×8 is ~1.4 % faster (it
/// skips more of the bricks that are not settled; 4 + 4 alternated pairs).
const fn brick_bits(d: usize) -> usize {
    if d == 3 { 2 } else { 3 }
}

// A brick is 64 slots in 2D and 3D: its `settled` bits are one word (`refresh_full`).
const _: () = assert!(1 << (brick_bits(2) * 2) == 64 && 1 << (brick_bits(3) * 3) == 64);

/// How many listed groups ahead the drain asks for map lines.
const PREFETCH_AHEAD: usize = 8;

/// Ask for the cache line holding `v` (a hint; nothing off x86-64).
#[inline(always)]
fn prefetch<T>(v: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch has no architectural effect; SSE is baseline on x86-64.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(v as *const T as *const i8)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}

#[inline]
fn pack(stamp: u32, l: i32) -> u32 {
    (stamp << 16) | (l as i16 as u16 as u32)
}

#[inline]
fn unpack_l(w: u32) -> i32 {
    w as u16 as i16 as i32
}

impl<const D: usize> Clone for OccupancyMap<D> {
    /// The same map (every voxel, stamp, count and settled bit), its scratch lists empty: what
    /// the evaluation's oracles scan on to learn a move's true gain.
    fn clone(&self) -> Self {
        OccupancyMap {
            spec: self.spec,
            model: self.model,
            cells: super::copy_atomics(&self.cells),
            bricks: self.bricks,
            epoch: self.epoch,
            scans: self.scans,
            rays_culled: self.rays_culled,
            rays_per_task: self.rays_per_task,
            hits: Vec::new(),
            live: Vec::new(),
            above: self.above.clone(),
            settled: self.settled.clone(),
            full: self.full.clone(),
        }
    }

    fn clone_from(&mut self, src: &Self) {
        self.spec = src.spec;
        self.model = src.model;
        super::copy_atomics_into(&mut self.cells, &src.cells);
        self.bricks = src.bricks;
        self.epoch = src.epoch;
        self.scans = src.scans;
        self.rays_culled = src.rays_culled;
        self.rays_per_task = src.rays_per_task;
        self.above.clone_from(&src.above);
        self.settled.clone_from(&src.settled);
        self.full.clone_from(&src.full);
    }
}

impl<const D: usize> Clone for Above<D> {
    fn clone(&self) -> Self {
        Above {
            side: self.side,
            threshold_q: self.threshold_q,
            spec: self.spec,
            counts: super::copy_atomics(&self.counts),
            changed: super::copy_atomics(&self.changed),
            magic: self.magic,
            log: self.log.clone(),
            lost: self.lost,
        }
    }

    fn clone_from(&mut self, src: &Self) {
        (self.side, self.threshold_q, self.spec, self.magic, self.lost) =
            (src.side, src.threshold_q, src.spec, src.magic, src.lost);
        super::copy_atomics_into(&mut self.counts, &src.counts);
        super::copy_atomics_into(&mut self.changed, &src.changed);
        self.log.clone_from(&src.log);
    }
}

impl<const D: usize> OccupancyMap<D> {
    /// An empty map over `spec` (every voxel unknown, p = 0.5) with `config`'s sensor model;
    /// panics if the grid needs 2³² storage slots or more.
    pub fn new(spec: GridSpec<D>, config: &MapConfig) -> Self {
        let bricks = spec.shape.map(|n| n.div_ceil(1 << brick_bits(D)));
        let slots = bricks.iter().product::<usize>() << (brick_bits(D) * D);
        assert!(slots < u32::MAX as usize, "grid too large for u32 indices");
        let mut map = OccupancyMap {
            model: SensorModel::from_config(config),
            cells: std::iter::repeat_with(|| AtomicU32::new(0)).take(slots).collect(),
            bricks,
            epoch: 0,
            scans: 0,
            rays_culled: 0,
            rays_per_task: config.rays_per_task,
            hits: Vec::new(),
            live: Vec::new(),
            above: None,
            settled: vec![0; slots / GROUP],
            full: vec![0; (slots >> (brick_bits(D) * D)).div_ceil(64)],
            spec,
        };
        map.settle_padding();
        map
    }

    /// The map whose `probabilities` are `probs` (C order over `spec`, as `map.npy` holds
    /// them): for reading a saved map back (`sylva plan`). A voxel at exactly 0.5 is unknown, any
    /// other known with the fixed-point log-odds nearest logit(p), so that a map written by
    /// sylva reads back voxel for voxel (the round trip of `sigmoid` and `quantize` is exact at
    /// `LOGODDS_SCALE`). It counts as one integrated scan.
    pub fn from_probabilities(spec: GridSpec<D>, config: &MapConfig, probs: &[f32]) -> Self {
        assert_eq!(probs.len(), spec.len(), "one probability per voxel");
        let mut map = Self::new(spec, config);
        map.epoch = 1;
        map.scans = 1;
        let n_last = spec.shape[D - 1];
        for (row, chunk) in probs.chunks(n_last).enumerate() {
            let mut c = spec.unlinear(row * n_last);
            for (k, &p) in chunk.iter().enumerate() {
                if p == 0.5 {
                    continue;
                }
                c[D - 1] = k;
                let q = Self::quantize(p.clamp(1e-6, 1.0 - 1e-6)).clamp(i16::MIN as i32, i16::MAX as i32);
                let s = map.slot(c);
                map.cells[s].store(pack(1, q), Relaxed);
            }
        }
        map
    }

    /// Mark the slots of the last bricks along each axis that lie outside the grid as settled:
    /// no walk reaches them, so without the bits the bricks holding them (in 3D, the top layer
    /// of a 30-voxel-high map) could never be crossed whole.
    fn settle_padding(&mut self) {
        let side = 1 << brick_bits(D);
        for b in 0..self.bricks.iter().product::<usize>() {
            let corner = self.brick_corner(b);
            if (0..D).all(|a| corner[a] + side <= self.spec.shape[a]) {
                continue;
            }
            let first = b << (brick_bits(D) * D);
            for i in first..first + (1 << (brick_bits(D) * D)) {
                let c = Self::unslot_in(corner, i);
                if (0..D).any(|a| c[a] >= self.spec.shape[a]) {
                    self.settled[i / GROUP] |= 1 << (i % GROUP);
                }
            }
            self.refresh_full(b);
        }
    }

    /// Set brick `b`'s bit of `full` if all its voxels are settled (it never clears it: only a
    /// hit unsettles a voxel, and the hit clears the bit).
    #[inline]
    fn refresh_full(&mut self, b: usize) {
        let all = u64::from_ne_bytes(self.settled[b * 8..b * 8 + 8].try_into().expect("8 bytes")) == u64::MAX;
        self.full[b / 64] |= (all as u64) << (b % 64);
    }

    /// Storage slot of an in-grid cell.
    #[inline]
    fn slot(&self, c: [usize; D]) -> usize {
        let mut b = 0;
        for a in 0..D {
            b = b * self.bricks[a] + (c[a] >> brick_bits(D));
        }
        Self::slot_in(b, c)
    }

    /// Storage slot of cell `c` of brick `b` (C-order brick index).
    #[inline]
    fn slot_in(b: usize, c: [usize; D]) -> usize {
        let mut l = 0;
        for a in 0..D {
            l = (l << brick_bits(D)) | (c[a] & ((1 << brick_bits(D)) - 1));
        }
        (b << (brick_bits(D) * D)) | l
    }

    /// Whether every voxel of brick `b` (C-order brick index) is settled: a walk may then
    /// cross it without marking (the drain would skip its marks anyway).
    #[inline]
    fn brick_settled(&self, b: usize) -> bool {
        self.full[b / 64] & (1 << (b % 64)) != 0
    }

    /// Whether slot `i`'s voxel is settled (see `settled`).
    #[inline]
    fn slot_settled(&self, i: usize) -> bool {
        self.settled[i / GROUP] & (1 << (i % GROUP)) != 0
    }

    /// The first cell of brick `b` (C-order brick index; off the hot path: it divides).
    fn brick_corner(&self, mut b: usize) -> [usize; D] {
        let mut c = [0; D];
        for a in (0..D).rev() {
            c[a] = (b % self.bricks[a]) << brick_bits(D);
            b /= self.bricks[a];
        }
        c
    }

    /// The cell of a storage slot in the brick whose first cell is `corner` (the inverse of
    /// `slot`, without dividing).
    #[inline]
    fn unslot_in(corner: [usize; D], i: usize) -> [usize; D] {
        let bb = brick_bits(D);
        std::array::from_fn(|a| corner[a] | ((i >> (bb * (D - 1 - a))) & ((1 << bb) - 1)))
    }

    #[inline]
    fn word(&self, c: [usize; D]) -> u32 {
        self.cells[self.slot(c)].load(Relaxed)
    }

    /// Log-odds of a cell (0 if never observed).
    #[inline]
    pub fn logodds_at(&self, c: [usize; D]) -> f32 {
        unpack_l(self.word(c)) as f32 / LOGODDS_SCALE
    }

    /// The fixed-point log-odds of a cell (`LOGODDS_SCALE` per unit), `None` if never
    /// observed: both of `is_known_at` and `logodds_at` from one read.
    #[inline]
    pub fn observed_at(&self, c: [usize; D]) -> Option<i32> {
        let w = self.word(c);
        (w >> 16 != 0).then(|| unpack_l(w))
    }

    /// Whether cell `c` was ever updated.
    #[inline]
    pub fn is_known_at(&self, c: [usize; D]) -> bool {
        self.word(c) >> 16 != 0
    }

    /// Occupancy probability of a cell; exactly 0.5 if never updated.
    #[inline]
    pub fn prob_at(&self, c: [usize; D]) -> f32 {
        let w = self.word(c);
        if w >> 16 != 0 { sigmoid(unpack_l(w) as f32 / LOGODDS_SCALE) } else { 0.5 }
    }

    /// Append `prob_at` of the `n` cells of the row along the last axis that starts at `first`.
    /// Why: most cells of a row hold the same log-odds (unknown, or settled at the clamping
    /// minimum), so the sigmoid of the previous cell is reused when its log-odds repeat.
    pub fn probs_row(&self, first: [usize; D], n: usize, out: &mut Vec<f32>) {
        let side = 1 << brick_bits(D);
        let (mut c, end) = (first, first[D - 1] + n);
        let mut last: Option<(u16, f32)> = None;
        while c[D - 1] < end {
            // The cells of a row inside one brick are consecutive slots.
            let len = (side - (c[D - 1] & (side - 1))).min(end - c[D - 1]);
            let s = self.slot(c);
            for cell in &self.cells[s..s + len] {
                let w = cell.load(Relaxed);
                let p = if w >> 16 == 0 {
                    0.5
                } else {
                    match last {
                        Some((l, p)) if l == w as u16 => p,
                        _ => {
                            let p = sigmoid(unpack_l(w) as f32 / LOGODDS_SCALE);
                            last = Some((w as u16, p));
                            p
                        }
                    }
                };
                out.push(p);
            }
            c[D - 1] += len;
        }
    }

    /// The fixed-point log-odds of probability `p` (for `exceeds_at`).
    pub fn quantize(p: f32) -> i32 {
        (logit(p) * LOGODDS_SCALE).round() as i32
    }

    /// Whether the cell was observed with log-odds above `threshold_q` (see `quantize`): the
    /// cheap form of `prob_at(c) > p`, without a sigmoid.
    #[inline]
    pub fn exceeds_at(&self, c: [usize; D], threshold_q: i32) -> bool {
        let w = self.word(c);
        w >> 16 != 0 && unpack_l(w) > threshold_q
    }

    /// Whether any observed cell of the box [lo, hi) has log-odds above `threshold_q`. Runs
    /// along the last axis are contiguous within a brick, so they are scanned as slices.
    pub fn any_exceeds_in(&self, lo: [usize; D], hi: [usize; D], threshold_q: i32) -> bool {
        let hi: [usize; D] = std::array::from_fn(|a| hi[a].min(self.spec.shape[a]));
        if (0..D).any(|a| lo[a] >= hi[a]) {
            return false;
        }
        let mut c = lo;
        loop {
            let mut k = lo[D - 1];
            while k < hi[D - 1] {
                let end = ((k | ((1 << brick_bits(D)) - 1)) + 1).min(hi[D - 1]);
                c[D - 1] = k;
                let start = self.slot(c);
                for w in &self.cells[start..start + (end - k)] {
                    let w = w.load(Relaxed);
                    if w >> 16 != 0 && unpack_l(w) > threshold_q {
                        return true;
                    }
                }
                k = end;
            }
            // Next line: odometer over the other axes.
            let mut a = D - 1;
            loop {
                if a == 0 {
                    return false;
                }
                a -= 1;
                c[a] += 1;
                if c[a] < hi[a] {
                    break;
                }
                c[a] = lo[a];
            }
        }
    }

    /// The same by C-order linear index.
    pub fn logodds(&self, i: usize) -> f32 {
        self.logodds_at(self.spec.unlinear(i))
    }

    /// Whether the cell of C-order index `i` was ever updated.
    pub fn is_known(&self, i: usize) -> bool {
        self.is_known_at(self.spec.unlinear(i))
    }

    /// Occupancy probability by C-order linear index; exactly 0.5 if never updated.
    pub fn prob(&self, i: usize) -> f32 {
        self.prob_at(self.spec.unlinear(i))
    }

    /// All probabilities in C order (the `map.npy` array).
    pub fn probabilities(&self) -> Vec<f32> {
        let n_last = self.spec.shape[D - 1];
        let mut out = vec![0.5f32; self.spec.len()];
        out.par_chunks_mut(n_last).enumerate().for_each(|(row, chunk)| {
            let mut c = self.spec.unlinear(row * n_last);
            for (k, v) in chunk.iter_mut().enumerate() {
                c[D - 1] = k;
                *v = self.prob_at(c);
            }
        });
        out
    }

    /// Probabilities in C order, computed on the fly (for streaming to a file).
    pub fn probabilities_iter(&self) -> impl Iterator<Item = f32> + '_ {
        let n_last = self.spec.shape[D - 1];
        (0..self.spec.len() / n_last).flat_map(move |row| {
            let mut c = self.spec.unlinear(row * n_last);
            (0..n_last).map(move |k| {
                c[D - 1] = k;
                self.prob_at(c)
            })
        })
    }

    /// The probabilities as a dense grid over `spec` (C order).
    pub fn to_grid(&self) -> Grid<f32, D> {
        Grid { spec: self.spec, data: self.probabilities() }
    }

    /// Number of voxels ever updated.
    pub fn known_count(&self) -> usize {
        self.cells.par_iter().filter(|c| c.load(Relaxed) >> 16 != 0).count()
    }

    /// Bytes held by the map (for the memory budget).
    pub fn heap_bytes(&self) -> usize {
        self.cells.len() * 4 + self.settled.len() + self.full.len() * 8
    }

    fn next_epoch(&mut self) {
        if self.epoch == u16::MAX as u32 {
            // Wrap: keep "known" (stamp ≠ 0) but forget which scan touched what.
            self.cells.par_iter().for_each(|c| {
                let w = c.load(Relaxed);
                if w >> 16 != 0 {
                    c.store(pack(1, unpack_l(w)), Relaxed)
                }
            });
            self.epoch = 1;
        }
        self.epoch += 1;
    }

    /// Stamp slot `i` for this scan without changing it: true for the first caller only.
    #[inline]
    fn claim(&self, i: usize, epoch: u32) -> bool {
        let c = &self.cells[i];
        let w = c.load(Relaxed);
        w >> 16 != epoch && c.compare_exchange(w, pack(epoch, unpack_l(w)), Relaxed, Relaxed).is_ok()
    }

    /// Keep, from now on, a count per cuboid of `side` voxels of the voxels with p > `p`
    /// (decided on the fixed-point log-odds, like `exceeds_at`).
    pub fn track_above(&mut self, side: usize, p: f32) {
        // `miss` looks for threshold crossings among voxels at p ≥ 0.5 only.
        assert!(p >= 0.5, "tracked thresholds are p ≥ 0.5");
        let shape = self.spec.shape.map(|n| n.div_ceil(side));
        let spec = GridSpec::new(self.spec.origin, self.spec.res * side as f32, shape);
        let t = Self::quantize(p);
        let counts: Vec<AtomicU32> = (0..spec.len())
            .map(|ci| {
                if self.scans == 0 {
                    return AtomicU32::new(0); // a new map: no voxel observed (an env's reset)
                }
                let lo = spec.unlinear(ci).map(|v| v * side);
                let hi = lo.map(|v| v + side);
                let mut n = 0;
                let mut c = lo;
                // Small odometer over the cuboid.
                loop {
                    if (0..D).all(|a| c[a] < self.spec.shape[a]) && self.exceeds_at(c, t) {
                        n += 1;
                    }
                    let mut a = D;
                    loop {
                        if a == 0 {
                            return AtomicU32::new(n);
                        }
                        a -= 1;
                        c[a] += 1;
                        if c[a] < hi[a] {
                            break;
                        }
                        c[a] = lo[a];
                    }
                }
            })
            .collect();
        let changed = (0..spec.len()).map(|_| AtomicU32::new(self.scans)).collect();
        assert!(self.spec.shape.iter().all(|&n| n < 1 << 16), "tracked maps are under 2^16 cells a side");
        let magic = (1u64 << 32).div_ceil(side as u64);
        self.above =
            Some(Above { side, threshold_q: t, spec, counts, changed, magic, log: None, lost: false });
    }

    /// With `track_above` on: from now on also list the (x, y) column of every voxel whose
    /// event `changed_in` stamps (seen for the first time, or across p = 0.5), for
    /// `take_changes`: a consumer of the ground projection then recomputes those columns
    /// instead of every column of each changed cuboid (the RL env's view: ~1,200 columns a
    /// step against ~6,500).
    pub fn log_changes(&mut self) {
        let scans = self.scans;
        let a = self.above.as_mut().expect("`log_changes` needs `track_above`");
        a.log = Some(Vec::new());
        // Events before now went unlisted.
        a.lost = scans > 0;
    }

    /// The columns `log_changes` listed since the last call, into `out` (replaced; a column
    /// may come more than once), and whether the list is complete: not when some event went
    /// unlisted (a scan walked in parallel: a 3D one), or without a log. When incomplete, the
    /// caller falls back on `changed_in`; the list is complete again from the next call.
    pub fn take_changes(&mut self, out: &mut Vec<u32>) -> bool {
        out.clear();
        let Some(a) = &mut self.above else { return false };
        let Some(log) = &mut a.log else { return false };
        std::mem::swap(log, out);
        !std::mem::take(&mut a.lost)
    }

    /// Note the column of cell `c` in the change log, if there is one.
    #[inline]
    fn log_column(&mut self, c: [usize; D]) {
        if let Some(log) = self.above.as_mut().and_then(|a| a.log.as_mut()) {
            log.push(((c[0] as u32) << 16) | c[1] as u32);
        }
    }

    /// With `track_above` on: the scan count (`scans`) when a voxel of cuboid `cuboid` (in
    /// units of the tracked side) was last seen for the first time or changed side of
    /// p = 0.5 (the projection's unknown / free / occupied state of a voxel, SPEC §3).
    pub fn changed_in(&self, cuboid: [usize; D]) -> Option<u32> {
        self.above.as_ref().map(|a| a.changed[a.spec.linear(cuboid)].load(Relaxed))
    }

    /// Scans integrated so far.
    pub fn scans(&self) -> u32 {
        self.scans
    }

    /// Rays of 2D scans that were not walked because they cross settled bricks only (where
    /// their misses would change nothing; see `Unsettled`), since the map was made.
    pub fn rays_culled(&self) -> u64 {
        self.rays_culled
    }

    /// With `track_above(side, p)` on: the number of voxels above p in the cuboid of index
    /// `cuboid` (in units of `side`), if tracking uses that side and threshold.
    pub fn above_in(&self, cuboid: [usize; D], side: usize, p: f32) -> Option<u32> {
        let a = self.above.as_ref()?;
        (a.side == side && a.threshold_q == Self::quantize(p))
            .then(|| a.counts[a.spec.linear(cuboid)].load(Relaxed))
    }

    /// Apply a miss to slot `i` unless this scan already touched it (`cell_of` gives its cell,
    /// called only on the tracked path of a voxel at p ≥ 0.5). A plain store suffices: two rays racing on
    /// the same voxel read the same word and store the same result, and a ray reading after a
    /// store sees this scan's stamp and skips. Only a miss that takes a voxel below the tracked
    /// threshold must happen once (it decrements a count), so that rare case uses a
    /// compare-and-swap.
    ///
    /// Returns the cell where the miss was one of the events `changed_in` stamps.
    #[inline(always)]
    fn miss<const TRACK: bool>(
        &self,
        i: usize,
        cell_of: impl FnOnce() -> [usize; D],
        epoch: u32,
    ) -> Option<[usize; D]> {
        let mut event = None;
        let cell = &self.cells[i];
        let w = cell.load(Relaxed);
        if w >> 16 != epoch {
            let (old, new) = (unpack_l(w), (unpack_l(w) + self.model.miss).max(self.model.min));
            // TRACK is a compile-time copy of `above.is_some()`: the untracked hot path keeps
            // no extra branch. Everything stays inline: a call in the walk's loop would make
            // the compiler keep the traversal's state in memory across it (2× slower).
            // The events below start from a voxel at p ≥ 0.5 (occupied, or never seen: its
            // log-odds are 0; the tracked threshold is ≥ 0.5): free space skips them at once.
            if TRACK
                && old >= 0
                && let Some(a) = &self.above
            {
                let c = cell_of();
                if new <= 0 {
                    // Read first: threads walking a 3D scan would otherwise fight over the
                    // line with a store per voxel seen for the first time.
                    let changed = &a.changed[a.index(c)];
                    if changed.load(Relaxed) != self.scans {
                        changed.store(self.scans, Relaxed);
                    }
                    event = Some(c);
                }
                if old > a.threshold_q && new <= a.threshold_q {
                    if cell.compare_exchange(w, pack(epoch, new), Relaxed, Relaxed).is_ok() {
                        a.counts[a.index(c)].fetch_sub(1, Relaxed);
                    }
                    return event;
                }
            }
            cell.store(pack(epoch, new), Relaxed);
        }
        event
    }

    /// The miss pass of `integrate`. A scan small enough for one task (a 2D lidar) on a map
    /// small enough for the scratch (`marks_fit`: a 2D map) marks the crossed voxels and their
    /// bricks in the thread's scratch, jumping over settled bricks, and then applies the misses
    /// in storage order (`with_marks` says why); otherwise rays are walked in parallel chunks
    /// (a 3D scan), each visit updating the voxel at once. Both apply the same miss to the
    /// same voxels.
    fn walk<const TRACK: bool>(&mut self, origin: [f32; D], points: &[ScanPoint<D>], epoch: u32) {
        if sequential(points.len(), self.rays_per_task) && marks_fit(self.cells.len()) {
            let slots = self.cells.len();
            let mut culled = 0;
            with_marks(slots + (slots >> (brick_bits(D) * D)), |scratch| {
                // The voxels' marks, then one per brick: the drain visits marked bricks only.
                let (marks, bricks) = scratch.split_at_mut(slots);
                let settled = |b: usize| self.brick_settled(b);
                let near = (D == 2).then(|| Unsettled::new(self, origin, points));
                for pt in points {
                    let head = near.as_ref().map_or(0.0, |n| n.head(origin, pt.p));
                    // Settled bricks all the way: the walk would mark nothing (a return's
                    // own cell is never marked; its hit is applied apart).
                    if head >= 1.0 {
                        culled += 1;
                        continue;
                    }
                    traverse_skipping(
                        &self.spec,
                        origin,
                        pt.p,
                        brick_bits(D) as u32,
                        head,
                        settled,
                        |_, b, c, is_end| {
                            if !is_end || pt.ground {
                                // The walk's block is the brick: `slot` without its multiply.
                                let i = Self::slot_in(b, c);
                                // In 3D most voxels crossed are settled: the bit (in the
                                // brick's line) spares the drain their map lines. In 2D the
                                // drain's group test is cheaper than a test per visit.
                                // Without a branch (which voxels are settled is data): a
                                // settled voxel's mark is 0 already, as no walk marks it.
                                let m = (D == 2 || !self.slot_settled(i)) as u8;
                                marks[i] = m;
                                bricks[b] |= m;
                            }
                            true
                        },
                    );
                }
                self.drain_misses::<TRACK>(marks, bricks, epoch);
            });
            self.rays_culled += culled;
            return;
        }
        // Parallel visits cannot list their events in the change log.
        if let Some(a) = self.above.as_mut().filter(|a| a.log.is_some()) {
            a.lost = true;
        }
        let walk = |chunk: &[ScanPoint<D>]| {
            for pt in chunk {
                traverse(&self.spec, origin, pt.p, |_, c, is_end| {
                    if !is_end || pt.ground {
                        self.miss::<TRACK>(self.slot(c), || c, epoch);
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
    }

    /// Apply a miss to every marked slot this scan has not touched (the hits), and clear the
    /// marks; only bricks marked in `bricks` are read (and cleared). Two passes: the first
    /// lists, without branches, the groups of eight slots that are marked and not settled (a
    /// settled group's misses change nothing; its voxels keep an older stamp, which is all the
    /// stamp needs); the second updates each listed group's slots at once, also without
    /// branches (the compiler vectorizes it). Which groups are marked or settled is data: with
    /// a branch on each, every misprediction also held back the next group's map load, the
    /// drain's main cost (the maps of a thread's envs do not fit its cache). A group holding a
    /// voxel at p ≥ 0.5 under tracking takes the exact path of `miss`. The group update is
    /// written out, not shared with `grid::drain_marks` through a closure: that form measured
    /// 4–6 % slower end to end (8 of 9 alternated `bench env` pairs).
    fn drain_misses<const TRACK: bool>(&mut self, marks: &mut [u8], bricks: &mut [u8], epoch: u32) {
        const G: usize = GROUP;
        let (miss, min) = (self.model.miss, self.model.min);
        let brick = 1 << (brick_bits(D) * D);
        let per = brick / G;
        debug_assert_eq!(self.cells.len() % G, 0, "bricks hold a multiple of 8 slots");
        let mut live = std::mem::take(&mut self.live);
        let mut n = 0;
        // Most bricks are not marked: runs of eight unmarked are passed in one read.
        let mut next = 0;
        while next < bricks.len() {
            if let Some(eight) = bricks.get(next..next + 8)
                && u64::from_ne_bytes(eight.try_into().expect("8 bytes")) == 0
            {
                next += 8;
                continue;
            }
            let b = next;
            next += 1;
            if std::mem::take(&mut bricks[b]) == 0 {
                continue;
            }
            if live.len() < n + per {
                live.resize(n + per, (0, 0));
            }
            let brick_marks = &mut marks[b * brick..(b + 1) * brick];
            for (k, chunk) in brick_marks.chunks_exact(G).enumerate() {
                let g = b * per + k;
                let m = u64::from_le_bytes(chunk.try_into().expect("8 bytes"));
                live[n] = (g as u32, m);
                n += (m != 0 && self.settled[g] != u8::MAX) as usize;
            }
            brick_marks.fill(0);
        }
        // The brick and first cell of the last tracked group (the corner divides).
        let mut corner = (usize::MAX, [0; D]);
        // The brick of the last group whose `settled` byte was written: its `full` bit is pending.
        let mut pending = usize::MAX;
        for j in 0..n {
            // The listed groups' map lines are mostly not in cache: ask for them ahead.
            if let Some(&(ahead, _)) = live[..n].get(j + PREFETCH_AHEAD) {
                prefetch(&self.cells[ahead as usize * G]);
            }
            let (g, m) = (live[j].0 as usize, live[j].1.to_le_bytes());
            let base = g * G;
            let group: &mut [AtomicU32] = &mut self.cells[base..base + G];
            // Lane masks (all ones = apply): marked, and not a hit of this scan.
            let mut out = [0u32; G];
            // Voxels at p ≥ 0.5 (occupied or never seen) take `miss`'s tracked path.
            let mut occupied = 0u32;
            for k in 0..G {
                let w = *group[k].get_mut();
                let fresh = (m[k] as u32).wrapping_neg() & (((w >> 16) != epoch) as u32).wrapping_neg();
                let l = unpack_l(w);
                occupied |= fresh & (l >= 0) as u32;
                let new = pack(epoch, (l + miss).max(min));
                out[k] = (new & fresh) | (w & !fresh);
            }
            if TRACK && occupied != 0 {
                let b = g / per;
                if corner.0 != b {
                    corner = (b, self.brick_corner(b));
                }
                for k in (0..G).filter(|&k| m[k] != 0) {
                    if let Some(c) =
                        self.miss::<true>(base + k, || Self::unslot_in(corner.1, base + k), epoch)
                    {
                        self.log_column(c);
                    }
                }
                continue;
            }
            // An unmarked lane keeps its bit: the padding outside the grid is settled without
            // a stamp.
            let (mut at_min, mut unmarked) = (0u8, 0u8);
            for k in 0..G {
                *group[k].get_mut() = out[k];
                at_min |= ((out[k] >> 16 != 0 && unpack_l(out[k]) == min) as u8) << k;
                unmarked |= ((m[k] == 0) as u8) << k;
            }
            self.settled[g] = at_min | (self.settled[g] & unmarked);
            // A brick's groups are listed one after another: its `full` bit once, after them.
            if g / per != pending {
                if pending != usize::MAX {
                    self.refresh_full(pending);
                }
                pending = g / per;
            }
        }
        if pending != usize::MAX {
            self.refresh_full(pending);
        }
        self.live = live;
    }

    /// Integrate one scan taken from `origin` (OctoMap `insertPointCloud` semantics, exact
    /// traversal). Large scans are walked in parallel on the current rayon pool (see `walk`).
    pub fn integrate(&mut self, origin: [f32; D], points: &[ScanPoint<D>]) {
        self.next_epoch();
        self.scans += 1;
        let epoch = self.epoch;
        let mut hits = std::mem::take(&mut self.hits);
        hits.clear();
        for pt in points.iter().filter(|p| !p.ground) {
            let c = self.spec.cell_of(pt.p);
            if self.spec.contains_cell(c) {
                let c = c.map(|v| v as usize);
                let i = self.slot(c);
                if self.claim(i, epoch) {
                    hits.push((i as u32, self.above.as_ref().map_or(0, |a| a.index(c) as u32)));
                }
            }
        }
        if self.above.is_some() {
            self.walk::<true>(origin, points, epoch);
        } else {
            self.walk::<false>(origin, points, epoch);
        }
        for &(i, cuboid) in &hits {
            self.settled[i as usize / GROUP] &= !(1 << (i as usize % GROUP));
            let b = i as usize >> (brick_bits(D) * D);
            self.full[b / 64] &= !(1 << (b % 64));
            let c = &self.cells[i as usize];
            let old = unpack_l(c.load(Relaxed));
            let l = (old + self.model.hit).min(self.model.max);
            c.store(pack(epoch, l), Relaxed);
            if let Some(a) = &self.above {
                // `claim` kept the old log-odds: 0 for a voxel never updated.
                let event = (old > 0) != (l > 0) || (old < 0) != (l < 0);
                if event {
                    a.changed[cuboid as usize].store(self.scans, Relaxed);
                }
                if old <= a.threshold_q && l > a.threshold_q {
                    a.counts[cuboid as usize].fetch_add(1, Relaxed);
                }
                if event && a.log.is_some() {
                    let i = i as usize;
                    let corner = self.brick_corner(i >> (brick_bits(D) * D));
                    self.log_column(Self::unslot_in(corner, i));
                }
            }
        }
        self.hits = hits;
    }
}

/// Where the rays of a 2D scan first come near a brick that is not settled, found without
/// walking them: a [`Fan`](super::fan::Fan) of those bricks near the scan. Up to there a ray's
/// walk crosses settled bricks only, so `traverse_skipping` may start there (`head`); a ray
/// reaching none within its length is clear and its walk would mark nothing. In the 2D tasks
/// ~40 % of the rays are clear (no return within the max range, through free space already
/// mapped), and the others begin with metres of settled free space: walking those one brick
/// at a time was most of their cost.
struct Unsettled(super::fan::Fan);

impl Unsettled {
    fn new<const D: usize>(map: &OccupancyMap<D>, origin: [f32; D], points: &[ScanPoint<D>]) -> Self {
        let mut fan = super::fan::Fan::new();
        let (mut lo, mut hi) = ([origin[0], origin[1]], [origin[0], origin[1]]);
        let mut reach2 = 0.0f32;
        for p in points {
            let (x, y) = (p.p[0] - origin[0], p.p[1] - origin[1]);
            reach2 = reach2.max(x * x + y * y);
            for a in 0..2 {
                lo[a] = lo[a].min(p.p[a]);
                hi[a] = hi[a].max(p.p[a]);
            }
        }
        let side = (1usize << brick_bits(D)) as f32 * map.spec.res;
        // The bricks overlapping the scan's bounding box (one more each way for rounding).
        let range = |a: usize| {
            let b = |v: f32| ((v - map.spec.origin[a]) / side).floor() as i64;
            (b(lo[a]) - 1).max(0) as usize..((b(hi[a]) + 2).max(0) as usize).min(map.bricks[a])
        };
        // One box per 2 × 2 bricks with any brick not settled: a quarter of the boxes (the
        // fan's cost is per box: 1.8 % fewer instructions per step, callgrind), each ray's
        // head at most a group earlier, and as many rays left out (`bench env`).
        let (rx, ry) = (range(0), range(1));
        let (rx, ry) = (rx.start & !1..rx.end, ry.start & !1..ry.end);
        for bx in rx.step_by(2) {
            for by in ry.clone().step_by(2) {
                let open = |x: usize, y: usize| {
                    x < map.bricks[0] && y < map.bricks[1] && !map.brick_settled(x * map.bricks[1] + y)
                };
                if open(bx, by) || open(bx, by + 1) || open(bx + 1, by) || open(bx + 1, by + 1) {
                    let x0 = map.spec.origin[0] + bx as f32 * side - origin[0];
                    let y0 = map.spec.origin[1] + by as f32 * side - origin[1];
                    fan.add_box([x0, y0], [x0 + 2.0 * side, y0 + 2.0 * side], reach2);
                }
            }
        }
        Unsettled(fan)
    }

    /// The segment parameter t ∈ [0, 1] of the ray `o → e` before which it crosses settled
    /// bricks only (1: all of it). The fan's boxes are widened by a millimetre; the ray stops
    /// another one short of them, both far above the walk's rounding.
    #[inline]
    fn head<const D: usize>(&self, o: [f32; D], e: [f32; D]) -> f64 {
        let (x, y) = (e[0] - o[0], e[1] - o[1]);
        let len2 = x * x + y * y;
        let near2 = self.0.near2(x, y);
        if len2 < near2 {
            return 1.0;
        }
        (((near2.sqrt() - 1e-3) / len2.sqrt()) as f64).max(0.0)
    }
}
