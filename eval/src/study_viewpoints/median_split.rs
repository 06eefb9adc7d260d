//! The median-split tests of SPEC §8 (Table 5.3).

use super::*;

/// One row of `tests.csv`.
pub struct Test {
    /// The experiment's place in the plan (as `Row::experiment`).
    pub experiment: usize,
    /// The set tested: U_occ (quality AHD) or U_empty (quality L1).
    pub occ: bool,
    /// The statistic split at its median (a name of `STATISTICS`).
    pub statistic: &'static str,
    /// Observed cuboids in group A, the statistic's better side of the median.
    pub n_a: usize,
    /// Observed cuboids in group B, the other side.
    pub n_b: usize,
    /// Mann–Whitney U of group A as SciPy reports it (NaN when a group is empty).
    pub u: f64,
    /// One-sided asymptotic p of H₁, A's quality smaller (NaN when a group is empty).
    pub p: f64,
}

/// The median-split tests of SPEC §8 over the observed cuboids of one experiment and set:
/// group A = the "better" side of the median (s ≥ s* for n_obs, n_Ω, σ_θ; s < s* for r_min),
/// H₁: A's quality (AHD or L1, lower is better) is stochastically smaller.
pub fn tests(rows: &[&Row], experiment: usize, occ: bool) -> Vec<Test> {
    let set: Vec<&&Row> = rows.iter().filter(|r| r.observed && r.occ == occ).collect();
    STATISTICS
        .iter()
        .enumerate()
        .map(|(si, (name, larger_better))| {
            let vals: Vec<f64> = set.iter().map(|r| r.stats[si]).collect();
            let med = quantile(&vals, 0.5);
            let in_a = |v: f64| if *larger_better { v >= med } else { v < med };
            let a: Vec<f64> = set.iter().filter(|r| in_a(r.stats[si])).map(|r| r.quality).collect();
            let b: Vec<f64> = set.iter().filter(|r| !in_a(r.stats[si])).map(|r| r.quality).collect();
            let (u, p) = mann_whitney_less(&a, &b);
            Test { experiment, occ, statistic: name, n_a: a.len(), n_b: b.len(), u, p }
        })
        .collect()
}
