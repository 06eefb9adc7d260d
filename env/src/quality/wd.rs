//! WD_occ (thesis eq 4.11, SPEC §5): entropic Wasserstein distance between the occupancy
//! histograms of two cuboids by Sinkhorn–Knopp, with the Gibbs kernel applied as one 1-D pass
//! per axis. On a grid, M_ij = Σ_axes (x_i − x_j)² and K = exp(−M/α) factor over the axes, so
//! K·v costs O(N·n·D) instead of O(N²); the iterations are POT's `sinkhorn_knopp`.

/// Sinkhorn settings (SPEC §5 defaults: α = 1, tol 1e-9 checked every 10 iterations, ≤ 1000).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SinkhornConfig {
    pub alpha: f64,
    pub tol: f64,
    pub max_iter: usize,
    pub check_every: usize,
    /// Added to every histogram bin before normalizing (keeps the marginals positive).
    pub eps: f64,
}

impl Default for SinkhornConfig {
    fn default() -> Self {
        SinkhornConfig { alpha: 1.0, tol: 1e-9, max_iter: 1000, check_every: 10, eps: 1e-6 }
    }
}

/// The occupancy histogram of a cuboid: max(2V − 1, 0) + eps, normalized to sum 1.
pub fn occ_histogram(v: &[f32], eps: f64) -> Vec<f64> {
    let mut h: Vec<f64> = v.iter().map(|&p| (2.0 * p as f64 - 1.0).max(0.0) + eps).collect();
    let s: f64 = h.iter().sum();
    h.iter_mut().for_each(|x| *x /= s);
    h
}

/// A separable kernel: one n×n matrix per axis, applied along that axis.
struct Separable<'a> {
    shape: &'a [usize],
    mats: Vec<Vec<f64>>,
}

impl Separable<'_> {
    /// out = (⊗_axes mats) · x (`tmp` is scratch of the same length). Each pass multiplies
    /// along the current first axis as a small GEMM, Z[i, r] = Σ_j K[i, j] · X[j, r] with r
    /// the contiguous rest, and stores Z transposed, which rotates the axis order by one; after
    /// D passes the layout is back to C order. Every pass thus reads long contiguous rows.
    fn apply(&self, x: &[f64], out: &mut [f64], tmp: &mut [f64]) {
        // Passes alternate between the two buffers; start so that the last lands in `out`.
        let d = self.mats.len();
        let (mut a, mut b): (&mut [f64], &mut [f64]) = if d % 2 == 1 { (out, tmp) } else { (tmp, out) };
        gemm_rows_t(&self.mats[0], self.shape[0], x, a);
        for axis in 1..d {
            gemm_rows_t(&self.mats[axis], self.shape[axis], a, b);
            std::mem::swap(&mut a, &mut b);
        }
    }
}

/// Accumulator width of `gemm_rows_t`, in f64 lanes.
const LANES: usize = 16;

/// Y = (K · X)ᵀ with X viewed as `len` rows of `x.len() / len` contiguous values, i.e.
/// y[r·len + i] = Σ_j K[i, j] · x[j·rest + r]: WD_occ's whole cost. Accumulates `LANES`
/// outputs in registers across the kernel row; also compiled for AVX2+FMA and picked at run
/// time (the baseline x86-64 target has neither).
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn gemm_rows_t(m: &[f64], len: usize, x: &[f64], y: &mut [f64]) {
    let rest = x.len() / len;
    for i in 0..len {
        let row = &m[i * len..(i + 1) * len];
        let mut r = 0;
        while r + LANES <= rest {
            let mut acc = [0.0f64; LANES];
            for (j, &k) in row.iter().enumerate() {
                let xj = &x[j * rest + r..j * rest + r + LANES];
                for l in 0..LANES {
                    acc[l] += k * xj[l];
                }
            }
            for (l, v) in acc.iter().enumerate() {
                y[(r + l) * len + i] = *v;
            }
            r += LANES;
        }
        for r in r..rest {
            y[r * len + i] = row.iter().enumerate().map(|(j, &k)| k * x[j * rest + r]).sum();
        }
    }
}

fn gibbs(len: usize, alpha: f64, times_cost: bool) -> Vec<f64> {
    let mut m = vec![0.0; len * len];
    for i in 0..len {
        for j in 0..len {
            let d2 = (i as f64 - j as f64).powi(2);
            m[i * len + j] = (-d2 / alpha).exp() * if times_cost { d2 } else { 1.0 };
        }
    }
    m
}

/// ⟨γ, M⟩ of the Sinkhorn plan between histograms `a` (rows) and `b` (columns) over a grid of
/// `shape` (C order), cost = squared distance in voxel units. Returns (cost, iterations).
pub fn sinkhorn_separable(a: &[f64], b: &[f64], shape: &[usize], c: &SinkhornConfig) -> (f64, usize) {
    let n = a.len();
    let k = Separable { shape, mats: shape.iter().map(|&l| gibbs(l, c.alpha, false)).collect() };
    let mut u = vec![1.0 / n as f64; n];
    let mut v = vec![1.0 / n as f64; n];
    let (mut ku, mut kv, mut tmp) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut iters = 0;
    // Whether `ku` already holds K·u for the current u (the convergence check computes it,
    // and the next iteration starts with the same product).
    let mut ku_fresh = false;
    for it in 0..c.max_iter {
        iters = it + 1;
        // K is symmetric: Kᵀu = K u.
        if !ku_fresh {
            k.apply(&u, &mut ku, &mut tmp);
        }
        for j in 0..n {
            v[j] = b[j] / ku[j];
        }
        k.apply(&v, &mut kv, &mut tmp);
        for i in 0..n {
            u[i] = a[i] / kv[i];
        }
        ku_fresh = false;
        if it % c.check_every == 0 {
            k.apply(&u, &mut ku, &mut tmp);
            ku_fresh = true;
            let err: f64 = (0..n).map(|j| (v[j] * ku[j] - b[j]).powi(2)).sum::<f64>().sqrt();
            if err <= c.tol {
                break;
            }
        }
    }
    // ⟨γ, M⟩ = Σ_axes uᵀ K⁽ᵃ⁾ v, where K⁽ᵃ⁾ carries the cost on axis a: M is a sum over axes.
    let mut total = 0.0;
    for axis in 0..shape.len() {
        let mats = (0..shape.len()).map(|b| gibbs(shape[b], c.alpha, b == axis)).collect();
        Separable { shape, mats }.apply(&v, &mut kv, &mut tmp);
        total += u.iter().zip(&kv).map(|(x, y)| x * y).sum::<f64>();
    }
    (total, iters)
}

/// The same with the dense N×N kernel (the reference the separable form must equal).
pub fn sinkhorn_dense(a: &[f64], b: &[f64], shape: &[usize], c: &SinkhornConfig) -> (f64, usize) {
    let n = a.len();
    let coords: Vec<Vec<f64>> = (0..n)
        .map(|mut i| {
            let mut xs = vec![0.0; shape.len()];
            for ax in (0..shape.len()).rev() {
                xs[ax] = (i % shape[ax]) as f64;
                i /= shape[ax];
            }
            xs
        })
        .collect();
    let m: Vec<f64> = (0..n * n)
        .map(|ij| coords[ij / n].iter().zip(&coords[ij % n]).map(|(x, y)| (x - y).powi(2)).sum())
        .collect();
    let kmat: Vec<f64> = m.iter().map(|&x| (-x / c.alpha).exp()).collect();
    let mut u = vec![1.0 / n as f64; n];
    let mut v = vec![1.0 / n as f64; n];
    let mut iters = 0;
    let ktu =
        |u: &[f64]| -> Vec<f64> { (0..n).map(|j| (0..n).map(|i| kmat[i * n + j] * u[i]).sum()).collect() };
    for it in 0..c.max_iter {
        iters = it + 1;
        let t = ktu(&u);
        for j in 0..n {
            v[j] = b[j] / t[j];
        }
        for i in 0..n {
            let kv: f64 = (0..n).map(|j| kmat[i * n + j] * v[j]).sum();
            u[i] = a[i] / kv;
        }
        if it % c.check_every == 0 {
            let t = ktu(&u);
            let err: f64 = (0..n).map(|j| (v[j] * t[j] - b[j]).powi(2)).sum::<f64>().sqrt();
            if err <= c.tol {
                break;
            }
        }
    }
    let mut total = 0.0;
    for i in 0..n {
        for j in 0..n {
            total += u[i] * kmat[i * n + j] * v[j] * m[i * n + j];
        }
    }
    (total, iters)
}
