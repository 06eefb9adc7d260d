//! Exact squared Euclidean distance transform on a small dense grid (Felzenszwalb &
//! Huttenlocher 2012), one 1-D lower-envelope pass per axis: O(N·D) instead of the O(|A|·|B|)
//! pairwise distances. Hand-rolled: it runs on 10³-voxel cuboids millions of times, where a
//! general image library's allocation and dispatch would dominate.

/// Squared distance (in voxel units²) from every voxel to the nearest voxel with `feature`
/// true; `f64::INFINITY` everywhere if there is none. `shape` is C order.
pub fn squared_edt(feature: &[bool], shape: &[usize], out: &mut Vec<f64>) {
    let n: usize = shape.iter().product();
    debug_assert_eq!(feature.len(), n);
    out.clear();
    out.extend(feature.iter().map(|&f| if f { 0.0 } else { f64::INFINITY }));
    if !feature.iter().any(|&f| f) {
        return;
    }
    let max_len = *shape.iter().max().unwrap();
    let mut line = vec![0.0f64; max_len];
    let mut res = vec![0.0f64; max_len];
    let mut v = vec![0usize; max_len];
    let mut z = vec![0.0f64; max_len + 1];
    let d = shape.len();
    for axis in 0..d {
        let len = shape[axis];
        let stride: usize = shape[axis + 1..].iter().product();
        // Every line along `axis`: start = outer · len · stride + s.
        for start in (0..n / (len * stride)).flat_map(|o| (0..stride).map(move |s| o * len * stride + s)) {
            for k in 0..len {
                line[k] = out[start + k * stride];
            }
            envelope(&line[..len], &mut res[..len], &mut v, &mut z);
            for k in 0..len {
                out[start + k * stride] = res[k];
            }
        }
    }
}

/// 1-D squared distance transform of sampled function `f` (INFINITY = no feature).
fn envelope(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    // Lower envelope of parabolas rooted at the finite samples.
    let mut k = 0usize;
    let first = match f.iter().position(|x| x.is_finite()) {
        Some(q) => q,
        None => {
            d.copy_from_slice(f);
            return;
        }
    };
    v[0] = first;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let inter = |q: usize, p: usize| {
        ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64))
    };
    for q in first + 1..n {
        if !f[q].is_finite() {
            continue;
        }
        // z[0] = −∞ stops the loop at k = 0 at the latest.
        let mut s = inter(q, v[k]);
        while s <= z[k] {
            k -= 1;
            s = inter(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    let mut k = 0usize;
    for q in 0..n {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dq = q as f64 - p as f64;
        d[q] = dq * dq + f[p];
    }
}
