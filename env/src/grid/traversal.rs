//! The one exact grid traversal (Amanatides & Woo 1987), used by the map, the viewpoint
//! statistics and visibility tests, in 2D and 3D.

use super::GridSpec;

/// Visit, in order, every cell of `spec` that the segment `o → e` passes through.
///
/// The segment is clipped to the grid first, so either end may lie outside. `visit(linear,
/// cell, is_end)` is called once per cell; `is_end` is true only for the cell holding `e` when
/// `e` is inside the grid. Returning `false` from `visit` stops the walk.
///
/// The walk takes exactly Σ|Δcell| unit steps (one axis at a time), so it always terminates in
/// the end cell even when rounding picks the wrong axis at a near-tie; every visited cell shares
/// a face with the previous one. The order of the steps is the merge, by segment parameter t
/// (lowest axis first on ties), of each axis's boundary crossings, and t at an axis's n-th
/// boundary is the same whether summed step by step or jumped at once (`Walk::t_max`): so
/// `traverse_skipping` can jump over whole blocks and land exactly where this walk would be.
#[inline]
pub fn traverse<const D: usize>(
    spec: &GridSpec<D>,
    o: [f32; D],
    e: [f32; D],
    mut visit: impl FnMut(usize, [usize; D], bool) -> bool,
) {
    let Some(mut w) = Walk::new(spec, o, e) else { return };
    if !visit(w.lin, w.cur, w.total == 0 && w.end_inside) {
        return;
    }
    while w.total > 0 {
        w.advance(1);
        if !visit(w.lin, w.cur, w.total == 0 && w.end_inside) {
            return;
        }
    }
}

/// `traverse`, but blocks of 2^`block_bits` cells a side (aligned to the grid) for which
/// `skip(block)` holds (`block`: C-order index in the grid of blocks) are crossed without
/// visiting their cells, one block boundary per step. Every other cell is visited exactly as
/// `traverse` visits it (same cells, same order), `visit(linear, block, cell, is_end)` also
/// given its block; `is_end` is reported only if the end cell lies in a visited block. For
/// updates that would change nothing in the skipped blocks (the map's settled free space): a
/// 2D scan crosses mostly those.
///
/// `head` ∈ [0, 1] is a segment parameter (o + t·(e − o)) before which, the caller knows, the
/// walk crosses skipped blocks only: the walk starts from there, past every cell boundary
/// below it at once (counted per axis, as `Walk::t_max` allows), and visits the same cells
/// as from `o`. With `head` = 0 it starts at `o`.
#[inline]
pub fn traverse_skipping<const D: usize>(
    spec: &GridSpec<D>,
    o: [f32; D],
    e: [f32; D],
    block_bits: u32,
    head: f64,
    skip: impl Fn(usize) -> bool,
    mut visit: impl FnMut(usize, usize, [usize; D], bool) -> bool,
) {
    let Some(mut w) = Walk::new(spec, o, e) else { return };
    if head > 0.0 {
        // t < head in units: t < x, x ≥ 0, is t ≤ ⌊x⌋ unless x is an integer (saturating:
        // past every boundary). Not `ceil`: a library call on baseline x86-64.
        let x = head * w.per_t;
        let limit = x as i64;
        for a in 0..D {
            let n = w.boundaries_before(a, limit, (limit as f64) < x);
            if n > 0 {
                w.step_axis(a, n);
            }
        }
    }
    let side = 1usize << block_bits;
    let mut stride = [0i64; D];
    let mut n = 1;
    for a in (0..D).rev() {
        stride[a] = n as i64;
        n *= spec.shape[a].div_ceil(side);
    }
    let block_of = |c: [usize; D]| (0..D).map(|a| (c[a] >> block_bits) * stride[a] as usize).sum::<usize>();
    loop {
        let mut block = block_of(w.cur);
        if skip(block) {
            // Walk the blocks (the same merge of boundary crossings, on every 2^block_bits-th
            // boundary) until one is not skipped. Per axis: the unit steps from the current
            // cell to its next block boundary, and t there (`NEVER` past the walk's end).
            let mut steps = [0usize; D];
            let mut t = [NEVER; D];
            for a in 0..D {
                let within = w.cur[a] & (side - 1);
                steps[a] = if w.step[a] > 0 { side - within } else { within + 1 };
                if w.step[a] != 0 && steps[a] <= w.remaining[a] {
                    t[a] = w.t_max[a] + (steps[a] - 1) as i64 * w.t_delta[a];
                }
            }
            let (exit, exit_t) = loop {
                let (mut x, mut tx) = (0, t[0]);
                for a in 1..D {
                    (x, tx) = if t[a] < tx { (a, t[a]) } else { (x, tx) };
                }
                if tx == NEVER {
                    return; // the walk ends in a skipped block
                }
                // `Walk`'s arrays are indexed by constants only (the loops unroll), so that
                // they stay in registers for the per-cell steps below; one index by a
                // variable anywhere in the function put them on the stack (~10 % of the walk
                // on loads after stores).
                for a in 0..D {
                    if a == x {
                        block = (block as i64 + w.step[a] * stride[a]) as usize;
                    }
                }
                if !skip(block) {
                    break (x, tx);
                }
                for a in 0..D {
                    if a == x {
                        steps[a] += side;
                        t[a] = if steps[a] <= w.remaining[a] {
                            t[a] + side as i64 * w.t_delta[a]
                        } else {
                            NEVER
                        };
                    }
                }
            };
            // Into the block: the exit axis's steps, then the other axes' boundaries that come
            // before it (counted from an estimate, settled by exact comparisons).
            for a in 0..D {
                if a == exit {
                    w.step_axis(a, steps[a]);
                }
            }
            for a in 0..D {
                let n = if a == exit { 0 } else { w.boundaries_before(a, exit_t, a < exit) };
                if n > 0 {
                    w.step_axis(a, n);
                }
            }
        }
        if !visit(w.lin, block, w.cur, w.total == 0 && w.end_inside) {
            return;
        }
        loop {
            if w.total == 0 {
                return;
            }
            if w.advance(side) {
                break; // a new block: skip it or visit its first cell
            }
            if !visit(w.lin, block, w.cur, w.total == 0 && w.end_inside) {
                return;
            }
        }
    }
}

/// The state of one walk: the current cell, the steps left per axis and the next boundary of
/// each axis with its segment parameter.
struct Walk<const D: usize> {
    cur: [usize; D],
    lin: usize,
    step: [i64; D],
    signed_stride: [i64; D],
    remaining: [usize; D],
    total: usize,
    end_inside: bool,
    /// t at each axis's next boundary (`NEVER` once the axis has no steps left) and between two
    /// of its boundaries, as integers in units of `quantum_inv`: exact, so t after n steps is the
    /// same summed one step at a time or jumped at once, and a step's compare and add are
    /// integer ones, a shorter chain from one step to the next than f64 ones (`bench env`
    /// quality-2d ~1.06×, 4 alternated pairs).
    t_max: [i64; D],
    t_delta: [i64; D],
    /// 1 / the unit of `t_max` (a power of two).
    per_t: f64,
}

/// `t_max` of an axis without steps left: after every boundary.
const NEVER: i64 = i64::MAX;

impl<const D: usize> Walk<D> {
    #[inline(always)]
    fn new(spec: &GridSpec<D>, o: [f32; D], e: [f32; D]) -> Option<Self> {
        let mut d = [0.0f32; D];
        for a in 0..D {
            d[a] = e[a] - o[a];
        }
        // Unconditional, so that the compiler may hoist it out of a caller's loop over one
        // origin's rays (two divisions a walk; ~1 % end to end in 5 of 5 alternated pairs).
        let o_cell = spec.cell_of(o);
        let end_cell = spec.cell_of(e);
        let end_inside = spec.contains_cell(end_cell);
        let hi = spec.max_corner();
        // Clip to the grid box (slab method), in the segment's own parameter t ∈ [0, 1]. With
        // `o` in the box, t0 = 0 and t1 ≥ 0, and t1 matters only for an end outside: then the
        // clip (two divisions a walk; rays of a scan mostly start and end inside) is not needed.
        let (mut t0, mut t1) = (0.0f32, 1.0f32);
        let o_inside = (0..D).all(|a| o[a] >= spec.origin[a] && o[a] < hi[a]);
        if !(o_inside && end_inside) {
            for a in 0..D {
                if d[a] == 0.0 {
                    if o[a] < spec.origin[a] || o[a] >= hi[a] {
                        return None;
                    }
                } else {
                    let inv = 1.0 / d[a];
                    let (mut ta, mut tb) = ((spec.origin[a] - o[a]) * inv, (hi[a] - o[a]) * inv);
                    if ta > tb {
                        std::mem::swap(&mut ta, &mut tb);
                    }
                    t0 = t0.max(ta);
                    t1 = t1.min(tb);
                }
            }
            if t0 > t1 {
                return None;
            }
        }
        let clamp = |c: [i64; D]| {
            let mut r = [0usize; D];
            for a in 0..D {
                r[a] = c[a].clamp(0, spec.shape[a] as i64 - 1) as usize;
            }
            r
        };
        let start = if t0 == 0.0 { o_cell } else { spec.cell_of(lerp(o, d, t0)) };
        if t0 == 0.0 && !spec.contains_cell(start) {
            // `o` on the max face exactly: outside by the half-open convention.
            if (0..D).any(|a| start[a] >= spec.shape[a] as i64 && d[a] >= 0.0) {
                return None;
            }
        }
        let start = clamp(start);
        let end = if end_inside { end_cell.map(|v| v as usize) } else { clamp(spec.cell_of(lerp(o, d, t1))) };
        let strides = spec.strides();
        let mut w = Walk {
            cur: start,
            lin: spec.linear(start),
            step: [0; D],
            signed_stride: [0; D],
            remaining: [0; D],
            total: 0,
            end_inside,
            t_max: [NEVER; D],
            t_delta: [0; D],
            per_t: 1.0,
        };
        // Per axis: t at its first boundary and between two, and the largest t it reaches.
        let (mut first, mut delta, mut bound) = ([0.0f64; D], [0.0f64; D], 0.0f64);
        for a in 0..D {
            let diff = end[a] as i64 - start[a] as i64;
            w.remaining[a] = diff.unsigned_abs() as usize;
            w.total += w.remaining[a];
            if diff != 0 {
                w.step[a] = diff.signum();
                w.signed_stride[a] = w.step[a] * strides[a] as i64;
                // In f64 and without rounding in the sums: in f32, or rounded at each of
                // hundreds of steps, t drifts by tens of µm and picks the wrong neighbour
                // where a ray passes within that distance of an edge.
                if d[a] != 0.0 {
                    let next = if w.step[a] > 0 { start[a] + 1 } else { start[a] };
                    let boundary = spec.origin[a] as f64 + next as f64 * spec.res as f64;
                    first[a] = (boundary - o[a] as f64) / d[a] as f64;
                    delta[a] = spec.res as f64 / (d[a] as f64).abs();
                    bound = bound.max(first[a].abs() + w.remaining[a] as f64 * delta[a]);
                }
            }
        }
        // One unit for all axes, so that they compare as integers: 2⁻⁵² of the largest t.
        let inv_q = quantum_inv(bound);
        w.per_t = inv_q;
        for a in 0..D {
            if w.remaining[a] != 0 {
                // Truncated, not rounded: `round` is a library call on baseline x86-64. An
                // axis stepped for rounding only (d = 0) steps first, at t = 0.
                w.t_max[a] = (first[a] * inv_q) as i64;
                w.t_delta[a] = (delta[a] * inv_q) as i64;
            }
        }
        Some(w)
    }

    /// One unit step along the axis whose next boundary comes first (lowest axis on ties);
    /// returns whether it entered a new block of `side` cells a side (aligned to the grid).
    /// Written with selects rather than branches: which axis steps next is data-dependent, and
    /// a mispredicted branch per voxel would cost more than the step; and without an index by
    /// the axis stepped (see `traverse_skipping`).
    #[inline(always)]
    fn advance(&mut self, side: usize) -> bool {
        let mut best = 0usize;
        let mut best_t = self.t_max[0];
        for b in 1..D {
            let less = self.t_max[b] < best_t;
            best_t = if less { self.t_max[b] } else { best_t };
            best = if less { b } else { best };
        }
        let mut entered = false;
        for a in 0..D {
            let sel = a == best;
            self.cur[a] = (self.cur[a] as i64 + if sel { self.step[a] } else { 0 }) as usize;
            self.lin = (self.lin as i64 + if sel { self.signed_stride[a] } else { 0 }) as usize;
            self.remaining[a] -= sel as usize;
            let next = if self.remaining[a] == 0 { NEVER } else { self.t_max[a] + self.t_delta[a] };
            self.t_max[a] = if sel { next } else { self.t_max[a] };
            let edge = if self.step[a] > 0 { 0 } else { side - 1 };
            entered |= sel & (self.cur[a] & (side - 1) == edge);
        }
        self.total -= 1;
        entered
    }

    /// How many of axis `a`'s remaining boundaries come before t = `limit` (also those at it
    /// if `at_too`): estimated from the spacing, settled by exact comparisons.
    #[inline(always)]
    fn boundaries_before(&self, a: usize, limit: i64, at_too: bool) -> usize {
        let before = |t: i64| t < limit || (at_too && t == limit);
        let (t, dt, left) = (self.t_max[a], self.t_delta[a], self.remaining[a]);
        if left == 0 || !before(t) {
            return 0;
        }
        // dt = 0: an axis stepped for rounding only, all its boundaries at t = 0.
        let mut n =
            if dt > 0 { (((limit - t) as f64 / dt as f64) as usize + 1).clamp(1, left) } else { left };
        while n < left && before(t + n as i64 * dt) {
            n += 1;
        }
        while n > 1 && !before(t + (n - 1) as i64 * dt) {
            n -= 1;
        }
        n
    }

    /// `n` unit steps along axis `a` (within its remaining steps).
    #[inline(always)]
    fn step_axis(&mut self, a: usize, n: usize) {
        self.cur[a] = (self.cur[a] as i64 + n as i64 * self.step[a]) as usize;
        self.lin = (self.lin as i64 + n as i64 * self.signed_stride[a]) as usize;
        self.remaining[a] -= n;
        self.total -= n;
        self.t_max[a] =
            if self.remaining[a] == 0 { NEVER } else { self.t_max[a] + n as i64 * self.t_delta[a] };
    }
}

/// 1/q for the power of two q for which multiples of q up to `bound` in magnitude are below
/// 2⁵³·q (exact in f64, and as integers counted in q): the walk's t values are rounded to q,
/// 2⁻⁵² of the largest t it reaches. A power of two too, so x·(1/q) is x/q exactly, without a
/// division.
#[inline]
fn quantum_inv(bound: f64) -> f64 {
    let e = ((2.0 * bound).to_bits() >> 52) as i64 - 1023; // 2·bound ∈ [2^e, 2^(e+1))
    // q = 2^k with k = e − 51 ≥ −1022 (normal, so 1/q = 2^−k is normal too while k ≤ 1023).
    let k = (e - 51).clamp(-1022, 1023);
    f64::from_bits(((1023 - k) as u64) << 52)
}

#[inline]
fn lerp<const D: usize>(o: [f32; D], d: [f32; D], t: f32) -> [f32; D] {
    let mut p = o;
    for a in 0..D {
        p[a] += d[a] * t;
    }
    p
}
