//! WD_occ (thesis eq 4.11, SPEC §5): entropic Wasserstein distance between the occupancy
//! histograms of two cuboids by Sinkhorn–Knopp, with the Gibbs kernel applied as one 1-D pass
//! per axis. On a grid, M_ij = Σ_axes (x_i − x_j)² and K = exp(−M/α) factor over the axes, so
//! K·v costs O(N·n·D) instead of O(N²); the iterations are POT's `sinkhorn_knopp`.

/// Sinkhorn settings (SPEC §5 defaults: α = 1, tol 1e-9 checked every 10 iterations, ≤ 1000).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SinkhornConfig {
    /// Entropic regularization α: the Gibbs kernel is K = exp(−M/α).
    pub alpha: f64,
    /// Stop once the marginal error ‖γᵀ1 − b‖₂ is at most this.
    pub tol: f64,
    /// Most iterations run.
    pub max_iter: usize,
    /// Iterations between two tests of the marginal error.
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

/// A separable kernel: one n×n matrix per axis, applied along that axis to `L` interleaved
/// histograms (element `cell · L + lane`).
struct Separable<'a> {
    shape: &'a [usize],
    mats: Vec<Vec<f64>>,
}

impl Separable<'_> {
    /// out = (⊗_axes mats) · x for each of the `L` lanes (`tmp` is scratch of the same length).
    /// Each pass multiplies along the current first axis as a small GEMM, Z[i, r] = Σ_j K[i, j] ·
    /// X[j, r] with r the contiguous rest, and stores Z transposed, which rotates the axis order
    /// by one; after D passes the layout is back to C order. Every pass thus reads long
    /// contiguous rows.
    fn apply<const L: usize>(&self, x: &[f64], out: &mut [f64], tmp: &mut [f64]) {
        // Passes alternate between the two buffers; start so that the last lands in `out`.
        let d = self.mats.len();
        let (mut a, mut b): (&mut [f64], &mut [f64]) = if d % 2 == 1 { (out, tmp) } else { (tmp, out) };
        gemm_rows_t::<L>(&self.mats[0], self.shape[0], x, a);
        for axis in 1..d {
            gemm_rows_t::<L>(&self.mats[axis], self.shape[axis], a, b);
            std::mem::swap(&mut a, &mut b);
        }
    }
}

/// One output row of one block of `W` values: acc[q] = Σ_j row[j] · x[j·stride + off + q], a
/// j-ordered chain of fused multiply-adds per value.
#[inline(always)]
fn block<const W: usize>(row: &[f64], x: &[f64], stride: usize, off: usize) -> [f64; W] {
    let mut acc = [0.0f64; W];
    for (xrow, &k) in x.chunks_exact(stride).zip(row) {
        let xj: &[f64; W] = xrow[off..off + W].try_into().unwrap();
        for q in 0..W {
            acc[q] = k.mul_add(xj[q], acc[q]);
        }
    }
    acc
}

/// Y = (K · X)ᵀ per lane with X viewed as `len` rows of `rest` cells of `L` lanes (L = 1 or 8):
/// y[(r·len + i)·L + l] = Σ_j K[i, j] · x[(j·rest + r)·L + l] — WD_occ's whole cost. A block
/// of consecutive (r, l) values of X (all j: a few KiB) stays in L1 while each output row is
/// accumulated from it in registers: 16 values for a single histogram (four AVX2 registers),
/// 5 cells × 8 lanes for a batch (ten registers, enough independent FMA chains to cover their
/// latency; two rows sharing loads spilled and were slower). Every output is the same
/// j-ordered chain of fused multiply-adds whatever `L` is, so a histogram gets bit-identical
/// values alone or in a batch. Also compiled for AVX2+FMA and picked at run time (the baseline
/// x86-64 target has neither; there `mul_add` is exact but slow).
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn gemm_rows_t<const L: usize>(m: &[f64], len: usize, x: &[f64], y: &mut [f64]) {
    const { assert!(L == 1 || L == 8) };
    let rest = x.len() / (len * L);
    let stride = rest * L;
    let row = |i: usize| &m[i * len..(i + 1) * len];
    let mut store = |r: usize, i: usize, acc: &[f64]| {
        for (rr, a) in acc.chunks_exact(L).enumerate() {
            let o = ((r + rr) * len + i) * L;
            y[o..o + L].copy_from_slice(a);
        }
    };
    let nr = if L == 1 { 16 } else { 5 };
    let mut r = 0;
    while r + nr <= rest {
        for i in 0..len {
            if L == 1 {
                store(r, i, &block::<16>(row(i), x, stride, r * L));
            } else {
                store(r, i, &block::<40>(row(i), x, stride, r * L));
            }
        }
        r += nr;
    }
    // The last few cells, one at a time.
    for r in r..rest {
        for i in 0..len {
            store(r, i, &block::<L>(row(i), x, stride, r * L));
        }
    }
}

/// out = num / den element-wise (vectorized for AVX2 like `gemm_rows_t`).
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn divide(num: &[f64], den: &[f64], out: &mut [f64]) {
    for ((o, &x), &y) in out.iter_mut().zip(num).zip(den) {
        *o = x / y;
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
    sinkhorn_many(&[(a, b)], shape, c)[0]
}

/// Lanes of the batched solver: two AVX2 vectors of f64.
const BATCH: usize = 8;

/// `sinkhorn_separable` for many pairs at once, each result bit-identical to a lone call. The
/// pairs stream through `BATCH` SIMD lanes: every kernel pass then works on whole vectors (one
/// broadcast kernel entry times 8 histograms) instead of short strided rows, and a lane whose
/// pair has converged takes the next pair, so no lane idles while others still iterate.
pub fn sinkhorn_many(pairs: &[(&[f64], &[f64])], shape: &[usize], c: &SinkhornConfig) -> Vec<(f64, usize)> {
    if pairs.len() >= BATCH { stream::<BATCH>(pairs, shape, c) } else { stream::<1>(pairs, shape, c) }
}

/// POT's `sinkhorn_knopp` iterations, `L` pairs at a time (see `sinkhorn_many`).
fn stream<const L: usize>(
    pairs: &[(&[f64], &[f64])],
    shape: &[usize],
    c: &SinkhornConfig,
) -> Vec<(f64, usize)> {
    let n: usize = shape.iter().product();
    let k = Separable { shape, mats: shape.iter().map(|&l| gibbs(l, c.alpha, false)).collect() };
    // ⟨γ, M⟩ = Σ_axes uᵀ K⁽ᵃ⁾ v, where K⁽ᵃ⁾ carries the cost on axis a: M is a sum over axes.
    let costs: Vec<Separable> = (0..shape.len())
        .map(|axis| Separable {
            shape,
            mats: (0..shape.len()).map(|b| gibbs(shape[b], c.alpha, b == axis)).collect(),
        })
        .collect();
    let start = vec![1.0 / n as f64; n];
    // K·u for the starting u: the same for every pair (K is symmetric, so Kᵀu = K u).
    let (mut ku0, mut t0) = (vec![0.0; n], vec![0.0; n]);
    k.apply::<1>(&start, &mut ku0, &mut t0);

    let mut out = vec![(f64::NAN, 0); pairs.len()];
    let [mut a, mut b, mut u, mut v, mut ku, mut kv, mut tmp] = std::array::from_fn(|_| vec![0.0; n * L]);
    let mut job: [Option<usize>; L] = [None; L];
    let mut iters = [0usize; L];
    let mut next = 0;
    // Put pair `p` (or a harmless uniform pair when none is left) into lane `l`.
    let fill = |l: usize, p: Option<usize>, a: &mut [f64], b: &mut [f64], u: &mut [f64], ku: &mut [f64]| {
        for cell in 0..n {
            let (pa, pb) = p.map_or((start[cell], start[cell]), |p| (pairs[p].0[cell], pairs[p].1[cell]));
            (a[cell * L + l], b[cell * L + l]) = (pa, pb);
            (u[cell * L + l], ku[cell * L + l]) = (start[cell], ku0[cell]);
        }
    };
    for l in 0..L {
        let p = (next < pairs.len()).then_some(next);
        next += p.is_some() as usize;
        fill(l, p, &mut a, &mut b, &mut u, &mut ku);
        job[l] = p;
    }
    let (mut lu, mut lv, mut lk, mut lt) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    while job.iter().any(Option::is_some) {
        divide(&b, &ku, &mut v);
        k.apply::<L>(&v, &mut kv, &mut tmp);
        divide(&a, &kv, &mut u);
        // K·u serves both the convergence check and the next iteration.
        k.apply::<L>(&u, &mut ku, &mut tmp);
        for l in 0..L {
            let Some(p) = job[l] else { continue };
            let it = iters[l];
            let mut done = it + 1 >= c.max_iter;
            if it % c.check_every == 0 {
                let err: f64 =
                    (0..n).map(|j| (v[j * L + l] * ku[j * L + l] - b[j * L + l]).powi(2)).sum::<f64>().sqrt();
                done |= err <= c.tol;
            }
            if !done {
                iters[l] += 1;
                continue;
            }
            for cell in 0..n {
                (lu[cell], lv[cell]) = (u[cell * L + l], v[cell * L + l]);
            }
            let mut total = 0.0;
            for cost in &costs {
                cost.apply::<1>(&lv, &mut lk, &mut lt);
                total += lu.iter().zip(&lk).map(|(x, y)| x * y).sum::<f64>();
            }
            out[p] = (total, it + 1);
            let q = (next < pairs.len()).then_some(next);
            next += q.is_some() as usize;
            fill(l, q, &mut a, &mut b, &mut u, &mut ku);
            (job[l], iters[l]) = (q, 0);
        }
    }
    out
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
