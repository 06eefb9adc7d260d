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
/// a face with the previous one.
#[inline]
pub fn traverse<const D: usize>(
    spec: &GridSpec<D>,
    o: [f32; D],
    e: [f32; D],
    mut visit: impl FnMut(usize, [usize; D], bool) -> bool,
) {
    let mut d = [0.0f32; D];
    for a in 0..D {
        d[a] = e[a] - o[a];
    }
    // Clip to the grid box (slab method), in the segment's own parameter t ∈ [0, 1].
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    let hi = spec.max_corner();
    for a in 0..D {
        if d[a] == 0.0 {
            if o[a] < spec.origin[a] || o[a] >= hi[a] {
                return;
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
        return;
    }
    let end_cell = spec.cell_of(e);
    let end_inside = spec.contains_cell(end_cell);
    let clamp = |c: [i64; D]| {
        let mut r = [0usize; D];
        for a in 0..D {
            r[a] = c[a].clamp(0, spec.shape[a] as i64 - 1) as usize;
        }
        r
    };
    let start = if t0 == 0.0 { spec.cell_of(o) } else { spec.cell_of(lerp(o, d, t0)) };
    if t0 == 0.0 && !spec.contains_cell(start) {
        // `o` on the max face exactly: outside by the half-open convention.
        if (0..D).any(|a| start[a] >= spec.shape[a] as i64 && d[a] >= 0.0) {
            return;
        }
    }
    let start = clamp(start);
    let end = if end_inside { end_cell.map(|v| v as usize) } else { clamp(spec.cell_of(lerp(o, d, t1))) };

    let strides = spec.strides();
    let mut cur = start;
    let mut lin = spec.linear(cur);
    let mut remaining = [0usize; D];
    let mut step = [0i64; D];
    // Boundary parameters in f64: summed over hundreds of steps, f32 drifts by tens of µm
    // and picks the wrong neighbour where a ray passes within that distance of an edge.
    let mut t_max = [f64::INFINITY; D];
    let mut t_delta = [f64::INFINITY; D];
    let mut total = 0usize;
    for a in 0..D {
        let diff = end[a] as i64 - start[a] as i64;
        remaining[a] = diff.unsigned_abs() as usize;
        total += remaining[a];
        if diff != 0 {
            step[a] = diff.signum();
            if d[a] != 0.0 {
                let next = if step[a] > 0 { start[a] + 1 } else { start[a] };
                let boundary = spec.origin[a] as f64 + next as f64 * spec.res as f64;
                t_max[a] = (boundary - o[a] as f64) / d[a] as f64;
                t_delta[a] = spec.res as f64 / (d[a] as f64).abs();
            } else {
                t_max[a] = 0.0; // rounding only: step this axis first
                t_delta[a] = 0.0;
            }
        }
    }
    // An axis with no steps left never wins the minimum again.
    for a in 0..D {
        if remaining[a] == 0 {
            t_max[a] = f64::INFINITY;
        }
    }
    if !visit(lin, cur, total == 0 && end_inside) {
        return;
    }
    let signed_stride: [i64; D] = std::array::from_fn(|a| step[a] * strides[a] as i64);
    while total > 0 {
        // The axis whose next boundary comes first (lowest axis on ties). Written with selects
        // rather than branches: which axis steps next is data-dependent, and a mispredicted
        // branch per voxel would cost more than the whole step.
        let mut best = 0usize;
        let mut best_t = t_max[0];
        for b in 1..D {
            let less = t_max[b] < best_t;
            best_t = if less { t_max[b] } else { best_t };
            best = if less { b } else { best };
        }
        for a in 0..D {
            let sel = a == best;
            cur[a] = (cur[a] as i64 + if sel { step[a] } else { 0 }) as usize;
            lin = (lin as i64 + if sel { signed_stride[a] } else { 0 }) as usize;
            remaining[a] -= sel as usize;
            let next = if remaining[a] == 0 { f64::INFINITY } else { t_max[a] + t_delta[a] };
            t_max[a] = if sel { next } else { t_max[a] };
        }
        total -= 1;
        if !visit(lin, cur, total == 0 && end_inside) {
            return;
        }
    }
}

#[inline]
fn lerp<const D: usize>(o: [f32; D], d: [f32; D], t: f32) -> [f32; D] {
    let mut p = o;
    for a in 0..D {
        p[a] += d[a] * t;
    }
    p
}
