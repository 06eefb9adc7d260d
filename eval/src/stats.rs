//! Small descriptive statistics used by the studies; the rank statistics are
//! `sylva_core::stats`'s (the map assessment uses them too).

pub use sylva_env::core_stats::{pearson, ranks, spearman};

/// The q-quantile (0..=1) of `v` by linear interpolation between order statistics (NumPy's
/// default); NaN for an empty slice.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s: Vec<f64> = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let pos = q.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    s[lo] + (s[hi] - s[lo]) * (pos - lo as f64)
}

/// One-sided Mann–Whitney U test, H₁: `a` is stochastically smaller than `b`, with the normal
/// approximation, tie correction and continuity correction — the p of
/// `scipy.stats.mannwhitneyu(a, b, alternative="less", method="asymptotic")`. Returns (U₁, p),
/// U₁ being the statistic of `a` as SciPy reports it.
pub fn mann_whitney_less(a: &[f64], b: &[f64]) -> (f64, f64) {
    let (n1, n2) = (a.len() as f64, b.len() as f64);
    if a.is_empty() || b.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let all: Vec<f64> = a.iter().chain(b).copied().collect();
    let (r, ties) = ranks(&all);
    let r1: f64 = r[..a.len()].iter().sum();
    let u1 = r1 - n1 * (n1 + 1.0) / 2.0;
    // "less": SciPy evaluates U₂ = n1·n2 − U₁ in the upper tail.
    let u2 = n1 * n2 - u1;
    let n = n1 + n2;
    let tie_term: f64 = ties.iter().map(|&t| (t * t * t - t) as f64).sum();
    let s = (n1 * n2 / 12.0 * ((n + 1.0) - tie_term / (n * (n - 1.0)))).sqrt();
    let z = (u2 - n1 * n2 / 2.0 - 0.5) / s;
    (u1, normal_sf(z))
}

/// Upper tail of the standard normal distribution.
pub fn normal_sf(z: f64) -> f64 {
    0.5 * libm::erfc(z / std::f64::consts::SQRT_2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy() {
        let v = [3.0, 1.0, 4.0, 1.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.1), 1.0); // np.quantile([1,1,3,4,5], 0.1) = 1.0
        assert!((quantile(&v, 0.9) - 4.6).abs() < 1e-12);
        assert!((pearson(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.5]) - 0.9979487157886733).abs() < 1e-12); // np.corrcoef
        assert!((pearson(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-10 * b.abs().max(1e-300)
    }

    #[test]
    fn mann_whitney_matches_scipy_with_ties() {
        // Values from scipy.stats.mannwhitneyu(a, b, alternative="less", method="asymptotic").
        let (a, b) = ([1.0, 2.0, 2.0, 3.0, 5.0, 7.0], [2.0, 3.0, 4.0, 4.0, 6.0, 8.0, 9.0]);
        let (u, p) = mann_whitney_less(&a, &b);
        assert_eq!(u, 11.5);
        assert!(close(p, 0.09741133940997859), "{p}");
        let (u, p) = mann_whitney_less(&b, &a);
        assert_eq!(u, 30.5);
        assert!(close(p, 0.9251360090522744), "{p}");
        let (u, p) = mann_whitney_less(&[0.5, 0.5, 0.5, 1.0], &[0.5, 2.0, 2.0, 3.0, 0.1]);
        assert_eq!(u, 6.5);
        assert!(close(p, 0.220343008244339), "{p}");
        // Ranks by hand: [1, 2, 2, 3] → 1, 2.5, 2.5, 4; one tie group of 2.
        assert_eq!(ranks(&[1.0, 2.0, 2.0, 3.0]), (vec![1.0, 2.5, 2.5, 4.0], vec![1, 2, 1]));
    }

    #[test]
    fn mann_whitney_matches_scipy_on_a_larger_sample() {
        let a = [
            0.1, -0.1, 0.6, 0.1, -0.5, 0.4, 1.3, 0.9, -0.7, -1.3, -0.6, 0.0, -2.3, -0.2, -1.2, -0.7, -0.5,
            -0.3, 0.4, 1.0, -0.1, 1.4, -0.7, 0.4, 0.9, 0.1, -0.7, -0.9, -0.5, 0.2, -1.0, -0.2, -0.2, 0.5,
            0.2, 0.4, -0.7, -0.1, 0.8, 1.5,
        ];
        let b = [
            -0.5, 2.3, 2.1, 1.6, 1.1, 0.5, 2.3, 2.8, 2.6, 2.1, 1.2, -0.4, 0.8, 1.5, -0.5, 1.2, 1.2, 1.5,
            -0.4, 0.1, 0.4, -0.4, 2.5, 0.3, 1.1, 0.5, 2.4, 2.1, 1.4, -1.4, 0.9, 1.5, 1.8, 0.2, 2.6, -0.5,
            0.1, 1.7, 0.8, 2.8, 1.0, 0.2, 0.4, -0.3, -0.5, 1.4, 1.4, 2.1, 0.0, 2.5, 0.5, 2.4, 0.4, 0.1, 1.0,
        ];
        let (u, p) = mann_whitney_less(&a, &b);
        assert_eq!(u, 466.0);
        assert!(close(p, 8.790111173876325e-07), "{p}");
    }
}
