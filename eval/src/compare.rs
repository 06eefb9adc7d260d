//! Interval estimates and paired comparisons of policies over the same episodes (SPEC §11):
//! the mean of a measure with a percentile-bootstrap interval, the mean paired difference of two
//! policies with its interval, and the probability of improvement P(X > Y) of Agarwal et al.
//! (NeurIPS 2021, rliable) with its interval. A policy is called better than another only where
//! the interval of their difference excludes 0 ("tied" otherwise).

use crate::records::{d6, d6_opt};
use crate::stats::quantile;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// The percentile bootstrap (SPEC §11): `resamples` resamples of the n values with replacement,
/// each drawn by a ChaCha8 stream seeded with `seed` (so the same values give the same
/// interval, and every interval over n values draws the same resamples), the interval the
/// (1 − level)/2 and (1 + level)/2 quantiles of the resampled means (linear interpolation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bootstrap {
    /// Resamples (10,000).
    pub resamples: usize,
    /// Coverage of the interval (0.95).
    pub level: f64,
    /// Seed of the resampling (`seeds::BOOTSTRAP`).
    pub seed: u64,
}

impl Default for Bootstrap {
    fn default() -> Self {
        Bootstrap { resamples: 10_000, level: 0.95, seed: sylva_env::seeds::BOOTSTRAP }
    }
}

/// A mean and its interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// The sample mean.
    pub mean: f64,
    /// The interval's lower end.
    pub lo: f64,
    /// The interval's upper end.
    pub hi: f64,
}

impl Estimate {
    /// Whether the interval lies wholly above 0.
    pub fn above_zero(&self) -> bool {
        self.lo > 0.0
    }

    /// Whether the interval lies wholly below 0.
    pub fn below_zero(&self) -> bool {
        self.hi < 0.0
    }
}

impl Bootstrap {
    /// The mean of `v` and its interval; `None` for no values.
    pub fn mean(&self, v: &[f64]) -> Option<Estimate> {
        if v.is_empty() {
            return None;
        }
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let means: Vec<f64> = (0..self.resamples)
            .map(|_| (0..n).map(|_| v[rng.random_range(0..n)]).sum::<f64>() / n as f64)
            .collect();
        let tail = (1.0 - self.level) / 2.0;
        Some(Estimate { mean, lo: quantile(&means, tail), hi: quantile(&means, 1.0 - tail) })
    }

    /// `x` against `y`, paired: element i of both is the same episode, in a measure where
    /// larger is better (`higher_is_better`) or smaller is (the probability of improvement is
    /// then P(X < Y)). `None` for no pairs.
    pub fn paired(&self, x: &[f64], y: &[f64], higher_is_better: bool) -> Option<Paired> {
        assert_eq!(x.len(), y.len(), "paired samples");
        let diff: Vec<f64> = x.iter().zip(y).map(|(a, b)| a - b).collect();
        let wins: Vec<f64> = x
            .iter()
            .zip(y)
            .map(|(&a, &b)| if higher_is_better { improvement(a, b) } else { improvement(b, a) })
            .collect();
        Some(Paired { pairs: x.len(), diff: self.mean(&diff)?, p_improve: self.mean(&wins)? })
    }
}

/// rliable's S(x, y): 1 if x > y, ½ if x = y, 0 otherwise.
fn improvement(x: f64, y: f64) -> f64 {
    if x > y {
        1.0
    } else if x == y {
        0.5
    } else {
        0.0
    }
}

/// One policy against another over the episodes both played.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paired {
    /// Episodes in the comparison.
    pub pairs: usize,
    /// The mean of x − y per episode and its interval.
    pub diff: Estimate,
    /// The share of episodes where x is better than y (ties counting ½): P(X > Y), or
    /// P(X < Y) where smaller is better; and its interval.
    pub p_improve: Estimate,
}

/// What a paired difference says: a policy is better or worse only where the interval of the
/// difference excludes 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The interval lies on the better side of 0.
    Better,
    /// The interval lies on the worse side of 0.
    Worse,
    /// The interval contains 0.
    Tied,
}

impl Verdict {
    /// The verdict of a difference `diff` for a measure where larger is better
    /// (`higher_is_better`) or smaller is.
    pub fn of(diff: &Estimate, higher_is_better: bool) -> Verdict {
        match (diff.above_zero(), diff.below_zero(), higher_is_better) {
            (true, _, true) | (_, true, false) => Verdict::Better,
            (true, _, false) | (_, true, true) => Verdict::Worse,
            _ => Verdict::Tied,
        }
    }

    /// `better`, `worse` or `tied`.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Better => "better",
            Verdict::Worse => "worse",
            Verdict::Tied => "tied",
        }
    }
}

/// What a comparison is against.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Against {
    /// The baseline with the best mean of the measure.
    #[default]
    BestBaseline,
    /// The policy the user named (`--reference`).
    Reference,
    /// The one-step form of a next-best-trajectory policy: `nbt-<stat>` against `nbv-<stat>`.
    OneStep,
}

/// One line of `comparisons.csv`: a policy against another in one measure, over the episodes
/// (task evaluations) or runs (NBV-XP) both played.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ComparisonRow {
    /// The policy compared.
    pub policy: String,
    /// What the rows are grouped by: the task (`sylva eval task`) or the world type (NBV-XP).
    pub group: String,
    /// The measure (a column of summary.csv).
    pub measure: String,
    /// The policy it is compared with.
    pub reference: String,
    /// Why that one: `best-baseline`, `reference` (`--reference`) or `one-step` (an
    /// `nbt-<stat>` against its `nbv-<stat>`).
    pub against: Against,
    /// Episodes (runs) both played.
    pub pairs: usize,
    /// Mean of policy − reference per episode.
    #[serde(serialize_with = "d6")]
    pub diff: f64,
    /// The interval of `diff`: its lower end.
    #[serde(serialize_with = "d6")]
    pub diff_lo: f64,
    /// The interval of `diff`: its upper end.
    #[serde(serialize_with = "d6")]
    pub diff_hi: f64,
    /// The probability of improvement: the share of episodes where the policy's value is the
    /// better one (the larger; the smaller for `stalled_share`), ties counting ½.
    #[serde(serialize_with = "d6")]
    pub p_improve: f64,
    /// The interval of `p_improve`: its lower end.
    #[serde(serialize_with = "d6")]
    pub p_improve_lo: f64,
    /// The interval of `p_improve`: its upper end.
    #[serde(serialize_with = "d6")]
    pub p_improve_hi: f64,
    /// `better`, `worse` or `tied`: whether the interval of `diff` excludes 0, on which side
    /// (for a measure where smaller is better, such as `stalled_share`, below 0 is better).
    pub verdict: &'static str,
}

impl ComparisonRow {
    /// The row of `paired` (policy against `reference`), for a measure where larger is better
    /// or not (`higher_is_better`).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        policy: &str,
        group: &str,
        measure: &str,
        reference: &str,
        against: Against,
        higher_is_better: bool,
        paired: &Paired,
    ) -> ComparisonRow {
        ComparisonRow {
            policy: policy.to_string(),
            group: group.to_string(),
            measure: measure.to_string(),
            reference: reference.to_string(),
            against,
            pairs: paired.pairs,
            diff: paired.diff.mean,
            diff_lo: paired.diff.lo,
            diff_hi: paired.diff.hi,
            p_improve: paired.p_improve.mean,
            p_improve_lo: paired.p_improve.lo,
            p_improve_hi: paired.p_improve.hi,
            verdict: Verdict::of(&paired.diff, higher_is_better).name(),
        }
    }

    /// The difference as the reports write it: `+0.0123 [−0.0050, +0.0301], tied`.
    pub fn text(&self) -> String {
        format!("{:+.4} [{:+.4}, {:+.4}], {}", self.diff, self.diff_lo, self.diff_hi, self.verdict)
    }
}

/// A measure's interval as the summary's columns hold it: `<m>_lo`, `<m>_hi` (empty without
/// values).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Bounds {
    /// The lower end.
    #[serde(serialize_with = "d6_opt")]
    pub lo: Option<f64>,
    /// The upper end.
    #[serde(serialize_with = "d6_opt")]
    pub hi: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_values_give_the_hand_computed_interval() {
        // Resampled means of [0, 1] are 0, ½ and 1 with probabilities ¼, ½, ¼: the 2.5 % and
        // 97.5 % quantiles of 10,000 of them are 0 and 1.
        let b = Bootstrap::default();
        let e = b.mean(&[0.0, 1.0]).unwrap();
        assert_eq!((e.mean, e.lo, e.hi), (0.5, 0.0, 1.0));
        // A constant sample: a point.
        let e = b.mean(&[0.25; 7]).unwrap();
        assert_eq!((e.mean, e.lo, e.hi), (0.25, 0.25, 0.25));
        assert_eq!(b.mean(&[]), None);
    }

    #[test]
    fn four_values_match_the_exact_bootstrap_distribution() {
        // Resampling [0, 0, 0, 1] with replacement: the resample's sum is Binomial(4, ¼), so its
        // mean is 0, ¼, ½, ¾, 1 with probabilities 0.316, 0.422, 0.211, 0.047, 0.004. The
        // 2.5 % quantile is 0, and since P(mean ≤ ½) = 0.949 < 0.975 ≤ P(mean ≤ ¾) = 0.996 the
        // 97.5 % quantile is ¾; 10,000 draws (about 9,490 ± 22 at most ½) land there.
        let e = Bootstrap::default().mean(&[0.0, 0.0, 0.0, 1.0]).unwrap();
        assert_eq!((e.mean, e.lo, e.hi), (0.25, 0.0, 0.75));
        // [0, 1, 2]: the extremes have probability 1/27 = 3.7 % each, more than 2.5 %.
        let e = Bootstrap::default().mean(&[0.0, 1.0, 2.0]).unwrap();
        assert_eq!((e.mean, e.lo, e.hi), (1.0, 0.0, 2.0));
    }

    #[test]
    fn the_same_values_give_the_same_interval_and_another_seed_another() {
        let v: Vec<f64> = (0..40).map(|i| ((i * 37) % 11) as f64 / 10.0).collect();
        let b = Bootstrap::default();
        assert_eq!(b.mean(&v), b.mean(&v));
        let other = Bootstrap { seed: 7, ..b }.mean(&v).unwrap();
        let e = b.mean(&v).unwrap();
        assert_eq!(other.mean, e.mean);
        assert!(other.lo != e.lo || other.hi != e.hi);
        // The interval holds the mean and, for 40 values spread over [0, 1], is narrower than
        // the range: about 2 × 1.96 × sd / √40 ≈ 0.2.
        assert!(e.lo < e.mean && e.mean < e.hi && e.hi - e.lo < 0.3, "{e:?}");
    }

    #[test]
    fn paired_differences_and_the_probability_of_improvement() {
        let b = Bootstrap::default();
        // x beats y by 0.1 in every episode but one tie: the difference is above 0, P(X > Y)
        // = (4 + ½) / 5.
        let y = [0.2, 0.5, 0.3, 0.7, 0.4];
        let x = [0.3, 0.6, 0.4, 0.8, 0.4];
        let p = b.paired(&x, &y, true).unwrap();
        assert_eq!(p.pairs, 5);
        assert!((p.diff.mean - 0.08).abs() < 1e-12);
        assert!(p.diff.lo > 0.0 && p.diff.hi <= 0.1 + 1e-12, "{p:?}");
        assert!((p.p_improve.mean - 0.9).abs() < 1e-12);
        assert_eq!(Verdict::of(&p.diff, true), Verdict::Better);
        assert_eq!(Verdict::of(&p.diff, false), Verdict::Worse);
        // Where smaller is better, the improvement is P(X < Y): (0 + ½) / 5.
        let lower = b.paired(&x, &y, false).unwrap();
        assert_eq!(lower.diff, p.diff);
        assert!((lower.p_improve.mean - 0.1).abs() < 1e-12);
        // Against itself: exactly 0, tied.
        let s = b.paired(&x, &x, true).unwrap();
        assert_eq!((s.diff.mean, s.diff.lo, s.diff.hi), (0.0, 0.0, 0.0));
        assert_eq!(s.p_improve.mean, 0.5);
        assert_eq!(Verdict::of(&s.diff, true), Verdict::Tied);
        // Wins and losses that cancel: tied.
        let t = b.paired(&[1.0, 0.0, 1.0, 0.0], &[0.0, 1.0, 0.0, 1.0], true).unwrap();
        assert_eq!(t.diff.mean, 0.0);
        assert!(t.diff.lo < 0.0 && t.diff.hi > 0.0);
        assert_eq!(Verdict::of(&t.diff, true), Verdict::Tied);
        let row = ComparisonRow::new("a", "g", "q_auc", "b", Against::BestBaseline, true, &p);
        assert!(
            row.text().starts_with("+0.0800 [+0.0") && row.text().ends_with(", better"),
            "{}",
            row.text()
        );
    }
}
