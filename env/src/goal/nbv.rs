//! The viewpoint-statistics Next-Best-View policies (SPEC §9, thesis §6.2.2–6.2.3): visibility
//! of the cuboids of G from a candidate, the predicted state Ĝ, the surprisal gains (eq 6.1),
//! E\[I\] (eq 6.2) and E\[U\] = E\[I\] − α·cost (eq 6.3–6.4).

use super::{Aggregate, Decision, NbvConfig, Policy, PolicyKind, RminGain, View};
use crate::grid::{GridSpec, OccupancyMap, traverse};
use crate::predictor::Predictor;
use crate::stats::{CellStats, SECTORS, ViewpointStats, sector};
use rayon::prelude::*;
use serde::Serialize;

/// Which gain a policy uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum Stat {
    /// The observation count n_obs (eq 5.1).
    NObs,
    /// The closest observation distance r_min (eq 5.2).
    RMin,
    /// The number of azimuth sectors seen, n_Ω (eq 5.3).
    NOmega,
    /// The spread of the viewing directions σ_θ (eq 5.4–5.5).
    Sigma,
    /// The increase of predicted quality (all four statistics through the predictor).
    Quality,
}

/// A statistics NBV policy (stateless: the same view gives the same goal).
pub struct Nbv {
    /// The statistic whose gain E\[I\] averages.
    pub stat: Stat,
}

impl<const D: usize> Policy<D> for Nbv {
    fn kind(&self) -> PolicyKind {
        PolicyKind::Nbv(self.stat)
    }

    fn choose(&mut self, view: &View<'_, D>) -> Option<Decision> {
        let scored = score_candidates(view, self.stat);
        // argmax E[U]; ties by cell index, so the choice is deterministic.
        let best = scored.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))?;
        Some(view.costmap.decision(best.0, best.1, scored.len()))
    }
}

/// The candidates of a view (SPEC §9): reachable costmap cells within `search_range` of the
/// robot whose 8 neighbours are free, other than the robot's own cell. When none lies within
/// range (the robot stands at the edge of what it knows), every reachable such cell is one,
/// so that a run does not end while known free space remains.
pub fn candidates<const D: usize>(view: &View<'_, D>) -> Vec<usize> {
    let cm = view.costmap;
    let r2 = view.cfg.search_range * view.cfg.search_range;
    let near = view.reachable(|i| {
        let c = cm.spec.centre(cm.spec.unlinear(i));
        let (dx, dy) = (c[0] - view.robot[0], c[1] - view.robot[1]);
        dx * dx + dy * dy <= r2 && cm.is_candidate(i)
    });
    if near.is_empty() { view.reachable(|i| cm.is_candidate(i)) } else { near }
}

/// (candidate, E\[U\]) for every candidate, in candidate order; candidates are scored in
/// parallel (each is independent, so the result does not depend on the thread count).
pub fn score_candidates<const D: usize>(view: &View<'_, D>, stat: Stat) -> Vec<(usize, f64)> {
    let cands = candidates(view);
    let blockers = blocker_cells(view.map, &view.stats.spec, view.cfg.occupied_threshold);
    // The sector of the robot seen from each cuboid is the same for every candidate.
    let robot_sectors =
        if matches!(stat, Stat::NOmega | Stat::Quality) { robot_sectors(view) } else { Vec::new() };
    cands
        .par_iter()
        .map(|&i| {
            let c = view.costmap.spec.centre(view.costmap.spec.unlinear(i));
            let cost = view.dist[i] as f64 * view.costmap.spec.res as f64 / view.cfg.search_range as f64;
            (
                i,
                expected_gain_with(view, stat, [c[0], c[1]], &blockers, &robot_sectors)
                    - view.cfg.alpha * cost,
            )
        })
        .collect()
}

/// The sensor origin at ground position `p`: the lidar height in 3D.
pub(crate) fn origin<const D: usize>(p: [f32; 2], z: f32) -> [f32; D] {
    std::array::from_fn(|a| if a < 2 { p[a] } else { z })
}

/// E[I(a_T)] (eq 6.2) for a move to ground position `t`: the gains of every cuboid visible
/// from the sensor at `t`, averaged (or summed, `Aggregate::Sum`). `blockers` is
/// `blocker_cells` of the view.
pub fn expected_gain<const D: usize>(
    view: &View<'_, D>,
    stat: Stat,
    t: [f32; 2],
    blockers: &[Blocker<D>],
) -> f64 {
    expected_gain_with(view, stat, t, blockers, &[])
}

/// Ω sector of the robot seen from every cell of the statistics grid (eq 5.3).
fn robot_sectors<const D: usize>(view: &View<'_, D>) -> Vec<u8> {
    let g = &view.stats.spec;
    (0..g.len())
        .map(|i| {
            let c = g.centre(g.unlinear(i));
            sector(view.robot[0] - c[0], view.robot[1] - c[1]) as u8
        })
        .collect()
}

/// `expected_gain` with the robot's sector per cell precomputed (`robot_sectors`; empty: computed
/// per cell).
fn expected_gain_with<const D: usize>(
    view: &View<'_, D>,
    stat: Stat,
    t: [f32; 2],
    blockers: &[Blocker<D>],
    robot_sectors: &[u8],
) -> f64 {
    let o: [f32; D] = origin(t, view.sensor_z);
    let (mut total, mut n) = (0.0, 0usize);
    let tq = OccupancyMap::<D>::quantize(view.cfg.occupied_threshold);
    for_each_visible(view.map, &view.stats.spec, o, view.cfg.sensor_range, tq, blockers, |i, centre| {
        total += gain(view, stat, i, centre, o, blockers[i].is_some(), robot_sectors);
        n += 1;
    });
    match view.cfg.aggregate {
        Aggregate::Sum => total,
        Aggregate::Mean if n == 0 => 0.0,
        Aggregate::Mean => total / n as f64,
    }
}

/// Visit every cell of the statistics grid `g` visible from `o` (SPEC §9): its centre within
/// `range`, and no map voxel with quantized log-odds above `tq` (`OccupancyMap::quantize` of
/// the threshold; `blockers` = `blocker_cells` for it) on the segment from `o` to the centre
/// before the cell itself (a cuboid's own surface does not hide it).
///
/// Only cells holding such a voxel can block, and there are few, so instead of walking G
/// along every segment (≈ 20 cells each, thousands of segments per candidate) the blocking
/// cells in range are bucketed by the azimuth interval their footprint covers as seen from `o`;
/// a segment is tested (box clip, then the shared exact traversal through the map's voxels)
/// only against the cells of its azimuth's bucket that are nearer than its end. Equal to
/// `visible_by_walk` (tested).
pub fn for_each_visible<const D: usize>(
    map: &OccupancyMap<D>,
    g: &GridSpec<D>,
    o: [f32; D],
    range: f32,
    tq: i32,
    blockers: &[Blocker<D>],
    mut visit: impl FnMut(usize, [f32; D]),
) {
    let shadows = Shadows::new(o, range, blockers);
    for_each_in_range(g, o, range, |i, _, centre, d2| {
        let [dx, dy] = [centre[0] - o[0], centre[1] - o[1]];
        let open = if dx.abs() < 1e-6 && dy.abs() < 1e-6 {
            // Straight above or below the sensor: no azimuth; walk.
            clear(map, g, o, centre, tq, blockers)
        } else {
            let b = bucket(diamond(dx, dy));
            let bucket = &shadows.cells[shadows.start[b]..shadows.start[b + 1]];
            shadows.everywhere.iter().chain(bucket).all(|&bx| !shadows.hides(map, o, centre, d2, bx, i, tq))
        };
        if open {
            visit(i, centre);
        }
    });
}

/// The same visibility by walking G along every segment (the reference for the tests).
pub fn visible_by_walk<const D: usize>(
    map: &OccupancyMap<D>,
    g: &GridSpec<D>,
    o: [f32; D],
    range: f32,
    tq: i32,
    blockers: &[Blocker<D>],
) -> Vec<usize> {
    let mut out = Vec::new();
    for_each_in_range(g, o, range, |i, _, centre, _| {
        if clear(map, g, o, centre, tq, blockers) {
            out.push(i);
        }
    });
    out
}

/// Cells of `g` whose centre lies within `range` of `o`, in C order: (linear, cell, centre, d²).
fn for_each_in_range<const D: usize>(
    g: &GridSpec<D>,
    o: [f32; D],
    range: f32,
    mut f: impl FnMut(usize, [usize; D], [f32; D], f32),
) {
    let r_cells = (range / g.res).ceil() as i64 + 1;
    let oc = g.cell_of(o);
    let lo: [usize; D] = std::array::from_fn(|a| if a < 2 { (oc[a] - r_cells).max(0) as usize } else { 0 });
    let hi: [usize; D] = std::array::from_fn(|a| {
        if a < 2 { ((oc[a] + r_cells + 1).max(0) as usize).min(g.shape[a]) } else { g.shape[a] }
    });
    if (0..D).any(|a| lo[a] >= hi[a]) {
        return;
    }
    let mut c = lo;
    loop {
        let centre = g.centre(c);
        let d2: f32 = (0..D).map(|a| (centre[a] - o[a]).powi(2)).sum();
        if d2 <= range * range {
            f(g.linear(c), c, centre, d2);
        }
        let mut a = D;
        loop {
            if a == 0 {
                return;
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

/// Angular buckets of `Shadows` (over the pseudo-angle's [0, 4)).
const BUCKETS: usize = 512;

/// A monotone stand-in for atan2(dy, dx) in [0, 4) (the "diamond angle"): no trigonometry, and
/// bucketing by it keeps angular intervals intact.
fn diamond(dx: f32, dy: f32) -> f32 {
    if dy >= 0.0 {
        if dx >= 0.0 { dy / (dx + dy) } else { 1.0 - dx / (-dx + dy) }
    } else if dx < 0.0 {
        2.0 - dy / (-dx - dy)
    } else {
        3.0 + dx / (dx - dy)
    }
}

fn bucket(a: f32) -> usize {
    ((a * (BUCKETS as f32 / 4.0)) as usize).min(BUCKETS - 1)
}

/// The blocking cells in range of a sensor origin, by the azimuth buckets they cover.
struct Shadows<const D: usize> {
    /// CSR: cells of bucket b are cells[start[b]..start[b + 1]], as indices into `boxes`.
    start: Vec<usize>,
    cells: Vec<u32>,
    /// Cells whose footprint holds the origin: they may cross any azimuth.
    everywhere: Vec<u32>,
    /// (linear cell, blocking box) of each blocking cell in range.
    boxes: Vec<(usize, [f32; D], [f32; D])>,
}

impl<const D: usize> Shadows<D> {
    fn new(o: [f32; D], range: f32, blockers: &[Blocker<D>]) -> Shadows<D> {
        let mut boxes = Vec::new();
        let mut spans: Vec<(u32, usize, usize)> = Vec::new();
        let mut everywhere = Vec::new();
        for (i, &(lo, hi)) in blockers.iter().enumerate().filter_map(|(i, b)| b.as_ref().map(|b| (i, b))) {
            if min_dist2(o, lo, hi) > range * range {
                continue;
            }
            let id = boxes.len() as u32;
            boxes.push((i, lo, hi));
            if (lo[0]..=hi[0]).contains(&o[0]) && (lo[1]..=hi[1]).contains(&o[1]) {
                everywhere.push(id);
                continue;
            }
            // The corners' pseudo-angles around the first: the footprint subtends < 180°.
            let corners = [[lo[0], lo[1]], [hi[0], lo[1]], [lo[0], hi[1]], [hi[0], hi[1]]];
            let base = diamond(corners[0][0] - o[0], corners[0][1] - o[1]);
            let (mut a0, mut a1) = (0.0f32, 0.0f32);
            for k in &corners[1..] {
                let mut d = diamond(k[0] - o[0], k[1] - o[1]) - base;
                if d > 2.0 {
                    d -= 4.0;
                } else if d <= -2.0 {
                    d += 4.0;
                }
                (a0, a1) = (a0.min(d), a1.max(d));
            }
            // One bucket of margin each side against rounding at bucket edges.
            let b0 = bucket((base + a0).rem_euclid(4.0)) + BUCKETS - 1;
            let n = ((a1 - a0) * (BUCKETS as f32 / 4.0)).ceil() as usize + 3;
            spans.push((id, b0, n.min(BUCKETS)));
        }
        let mut start = vec![0usize; BUCKETS + 1];
        for &(_, b0, n) in &spans {
            for k in 0..n {
                start[(b0 + k) % BUCKETS + 1] += 1;
            }
        }
        for b in 0..BUCKETS {
            start[b + 1] += start[b];
        }
        let mut fill = start.clone();
        let mut cells = vec![0u32; start[BUCKETS]];
        for &(i, b0, n) in &spans {
            for k in 0..n {
                let b = (b0 + k) % BUCKETS;
                cells[fill[b]] = i;
                fill[b] += 1;
            }
        }
        Shadows { start, cells, everywhere, boxes }
    }

    /// Whether blocking box `b` holds a blocking voxel on the segment o → e (|o − e|² = d2),
    /// unless it is the box of cell `target`.
    #[allow(clippy::too_many_arguments)]
    fn hides(
        &self,
        map: &OccupancyMap<D>,
        o: [f32; D],
        e: [f32; D],
        d2: f32,
        b: u32,
        target: usize,
        tq: i32,
    ) -> bool {
        let (cell, lo, hi) = self.boxes[b as usize];
        if cell == target || min_dist2(o, lo, hi) > d2 {
            return false;
        }
        blocked_in_box(map, o, e, lo, hi, tq)
    }
}

/// Squared distance from `p` to the box [lo, hi].
fn min_dist2<const D: usize>(p: [f32; D], lo: [f32; D], hi: [f32; D]) -> f32 {
    (0..D).map(|a| (lo[a] - p[a]).max(p[a] - hi[a]).max(0.0).powi(2)).sum()
}

/// Whether the part of segment o → e inside the box [lo, hi] (slab clipping) crosses a map voxel
/// above `tq` (the shared exact traversal).
fn blocked_in_box<const D: usize>(
    map: &OccupancyMap<D>,
    o: [f32; D],
    e: [f32; D],
    lo: [f32; D],
    hi: [f32; D],
    tq: i32,
) -> bool {
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for a in 0..D {
        let d = e[a] - o[a];
        if d.abs() < 1e-12 {
            if o[a] < lo[a] || o[a] > hi[a] {
                return false;
            }
            continue;
        }
        let (ta, tb) = ((lo[a] - o[a]) / d, (hi[a] - o[a]) / d);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    // Only a segment through the box's interior: touching an edge or corner does not cross it
    // (the walk through G decides such ties one way or the other).
    if t1 - t0 <= 1e-6 {
        return false;
    }
    let p = |t: f32| -> [f32; D] { std::array::from_fn(|a| o[a] + t * (e[a] - o[a])) };
    let mut hit = false;
    traverse(&map.spec, p(t0), p(t1), |_, v, _| {
        hit = map.exceeds_at(v, tq);
        !hit
    });
    hit
}

/// Of one cell of the statistics grid: the tight box (metres) of its map voxels with p above
/// the threshold, `None` if it has none. Only these boxes can hide anything.
pub type Blocker<const D: usize> = Option<([f32; D], [f32; D])>;

/// `Blocker` of every cell of the statistics grid `g` (once per decision). Cells without such a
/// voxel are found from the map's per-cuboid counts when it tracks them; a blocking cell's box
/// is usually far smaller than the cell (a trunk), so most segments through the cell miss it
/// without a voxel walk.
pub fn blocker_cells<const D: usize>(
    map: &OccupancyMap<D>,
    g: &GridSpec<D>,
    threshold: f32,
) -> Vec<Blocker<D>> {
    let side = (g.res / map.spec.res).round() as usize;
    let tq = OccupancyMap::<D>::quantize(threshold);
    (0..g.len())
        .into_par_iter()
        .map(|i| {
            let c = g.unlinear(i);
            let (lo, hi) = (c.map(|v| v * side), c.map(|v| (v + 1) * side));
            let any = match map.above_in(c, side, threshold) {
                Some(n) => n > 0,
                None => map.any_exceeds_in(lo, hi, tq),
            };
            if !any {
                return None;
            }
            let hi: [usize; D] = std::array::from_fn(|a| hi[a].min(map.spec.shape[a]));
            let (mut vmin, mut vmax) = ([usize::MAX; D], [0usize; D]);
            let mut v = lo;
            loop {
                if map.exceeds_at(v, tq) {
                    for a in 0..D {
                        (vmin[a], vmax[a]) = (vmin[a].min(v[a]), vmax[a].max(v[a]));
                    }
                }
                let mut a = D;
                loop {
                    if a == 0 {
                        let r = map.spec.res;
                        let b0 = std::array::from_fn(|a| map.spec.origin[a] + vmin[a] as f32 * r);
                        let b1 = std::array::from_fn(|a| map.spec.origin[a] + (vmax[a] + 1) as f32 * r);
                        return (vmin[0] != usize::MAX).then_some((b0, b1));
                    }
                    a -= 1;
                    v[a] += 1;
                    if v[a] < hi[a] {
                        break;
                    }
                    v[a] = lo[a];
                }
            }
        })
        .collect()
}

/// Whether the segment `o → e` crosses no voxel above `tq` in the G cells before `e`'s cell.
fn clear<const D: usize>(
    map: &OccupancyMap<D>,
    g: &GridSpec<D>,
    o: [f32; D],
    e: [f32; D],
    tq: i32,
    blockers: &[Blocker<D>],
) -> bool {
    let mut open = true;
    traverse(g, o, e, |i, _, is_end| {
        let Some((lo, hi)) = blockers[i].filter(|_| !is_end) else { return true };
        open = !blocked_in_box(map, o, e, lo, hi, tq);
        open
    });
    open
}

/// Sectors on the shorter arc from sector `a` to sector `b` (both included), as bits.
pub fn arc_bits(a: u32, b: u32) -> u32 {
    let fwd = (b + SECTORS - a) % SECTORS;
    let (start, len) = if fwd <= SECTORS / 2 { (a, fwd) } else { (b, SECTORS - fwd) };
    (0..=len).fold(0u32, |m, k| m | 1 << ((start + k) % SECTORS))
}

/// Eq 6.1 for a statistic that should grow: log ŝ − log s₀ if ŝ > s₀, else 0 (both clamped).
fn surprisal_up(s_hat: f64, s0: f64, clamp: f64) -> f64 {
    if s_hat > s0 { s_hat.max(clamp).ln() - s0.max(clamp).ln() } else { 0.0 }
}

/// The predicted statistics Ĝ of cell `i` (centre `c`) after one observation from `o`, the
/// robot having moved from its current position (n_Ω also gains the sectors swept on the way).
pub fn predicted<const D: usize>(
    stats: &ViewpointStats<D>,
    i: usize,
    c: [f32; D],
    o: [f32; D],
    robot: [f32; 2],
    max_range: f32,
) -> (CellStats, CellStats) {
    predicted_from(stats, i, c, o, sector(robot[0] - c[0], robot[1] - c[1]), max_range)
}

/// `predicted` with the robot's sector seen from the cell given.
fn predicted_from<const D: usize>(
    stats: &ViewpointStats<D>,
    i: usize,
    c: [f32; D],
    o: [f32; D],
    robot_sector: u32,
    max_range: f32,
) -> (CellStats, CellStats) {
    let s0 = stats.get(i);
    let mut v = [0.0f32; D];
    for a in 0..D {
        v[a] = o[a] - c[a];
    }
    let r = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    let r0 = if s0.r_min.is_finite() { s0.r_min } else { max_range };
    let arc = arc_bits(robot_sector, sector(v[0], v[1]));
    let k = s0.n_obs + 1;
    let hat = CellStats {
        n_obs: k,
        r_min: r0.min(r),
        n_omega: (stats.omega_bits(i) | arc).count_ones(),
        sigma_theta: predicted_sigma(stats, i, c, o, k),
    };
    (CellStats { r_min: r0, ..s0 }, hat)
}

/// σ_θ of cell `i` (centre `c`) with one more viewpoint `o`, `k` observations in all (eq 5.5).
fn predicted_sigma<const D: usize>(
    stats: &ViewpointStats<D>,
    i: usize,
    c: [f32; D],
    o: [f32; D],
    k: u32,
) -> f32 {
    if k <= 1 {
        return 0.0;
    }
    let v: [f32; D] = std::array::from_fn(|a| o[a] - c[a]);
    let r = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    let sum = stats.sum_u(i);
    let len = (0..D).map(|a| (sum[a] + if r > 0.0 { v[a] / r } else { 0.0 }).powi(2)).sum::<f32>().sqrt();
    (1.0 - len / k as f32).max(0.0)
}

/// The gain g of cell `i` (centre `c`) for a scan from `o` (eq 6.1, or Δ predicted quality).
/// `occupied`: the cuboid holds a voxel above the threshold (U_occ for the predictor).
fn gain<const D: usize>(
    view: &View<'_, D>,
    stat: Stat,
    i: usize,
    c: [f32; D],
    o: [f32; D],
    occupied: bool,
    robot_sectors: &[u8],
) -> f64 {
    // Only n_Ω and the quality need the robot's sector (an atan2 unless precomputed).
    let robot_sector = || {
        robot_sectors.get(i).map_or_else(|| sector(view.robot[0] - c[0], view.robot[1] - c[1]), |&s| s as u32)
    };
    let cfg = view.cfg;
    let st = view.stats;
    let dist = || (0..D).map(|a| (o[a] - c[a]).powi(2)).sum::<f32>().sqrt();
    match stat {
        // Only what each statistic needs: n_Ω's sectors cost two atan2.
        Stat::NObs => {
            let k = st.n_obs(i) as f64;
            surprisal_up(k + 1.0, k, cfg.clamp)
        }
        Stat::NOmega => {
            let (s0, hat) = predicted_from(st, i, c, o, robot_sector(), cfg.sensor_range);
            surprisal_up(hat.n_omega as f64, s0.n_omega as f64, cfg.clamp)
        }
        Stat::Sigma => {
            let k = st.n_obs(i);
            surprisal_up(predicted_sigma(st, i, c, o, k + 1) as f64, st.get(i).sigma_theta as f64, cfg.clamp)
        }
        Stat::RMin => {
            let r0 = st.r_min(i);
            let b = if r0.is_finite() { r0 } else { cfg.sensor_range } as f64;
            rmin_gain(cfg, b, b.min(dist() as f64))
        }
        Stat::Quality => {
            if view.predictor.is_none() {
                return 0.0;
            }
            let (s0, hat) = predicted_from(st, i, c, o, robot_sector(), cfg.sensor_range);
            stat_gain(cfg, view.predictor, stat, &s0, &hat, occupied)
        }
    }
}

/// The r_min gain (eq 6.1 or the authors' linear form) of a closest distance going from `b`
/// to `a`.
fn rmin_gain(cfg: &NbvConfig, b: f64, a: f64) -> f64 {
    match cfg.r_min_gain {
        _ if a >= b => 0.0,
        RminGain::Surprisal => (a.max(cfg.clamp).ln() - b.max(cfg.clamp).ln()).abs(),
        RminGain::Linear => b - a,
    }
}

/// The gain g (eq 6.1, or Δ predicted quality) of a cuboid whose statistics go from `s0` to
/// the predicted `hat` (`predicted`: a never-seen cuboid's r_min counts as the sensor range);
/// `occupied` as in `gain`. The same formulas as the one-step gain, for any number of views.
pub fn stat_gain(
    cfg: &NbvConfig,
    predictor: Option<&Predictor>,
    stat: Stat,
    s0: &CellStats,
    hat: &CellStats,
    occupied: bool,
) -> f64 {
    match stat {
        Stat::NObs => surprisal_up(hat.n_obs as f64, s0.n_obs as f64, cfg.clamp),
        Stat::NOmega => surprisal_up(hat.n_omega as f64, s0.n_omega as f64, cfg.clamp),
        Stat::Sigma => surprisal_up(hat.sigma_theta as f64, s0.sigma_theta as f64, cfg.clamp),
        Stat::RMin => rmin_gain(cfg, s0.r_min as f64, hat.r_min as f64),
        Stat::Quality => predictor.map_or(0.0, |p| {
            (p.quality(hat, occupied, cfg.sensor_range) - p.quality(s0, occupied, cfg.sensor_range)) as f64
        }),
    }
}
