//! The thesis's reported values (configs/reference/thesis.toml), printed beside sylva's own in
//! the study reports. They are data: a study compares against them and never computes with them.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use sylva_env::config::{self, Validate};
use sylva_env::error::{Error, Result, check_range};

/// configs/reference/thesis.toml.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Thesis {
    /// Chapter 4 (the metric study).
    pub metrics: MetricsReference,
    /// Chapter 5 (the viewpoint-statistics study).
    pub viewpoints: ViewpointsReference,
}

/// The thesis's chapter-4 values.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MetricsReference {
    /// Table 4.5: per metric, the verdict under each degradation model in `Model::ALL`'s order
    /// (`x` sensitive, `?` inconclusive, `-` not sensitive).
    pub sensitivity: BTreeMap<String, Vec<String>>,
    /// Table 4.7: per metric, time per cuboid in µs, `[mean, standard deviation]`.
    pub time_us: BTreeMap<String, [f64; 2]>,
}

/// The thesis's chapter-5 values.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ViewpointsReference {
    /// Table 5.3: per set (`occ`, `empty`) and statistic, the share of WAYPOINTS experiments
    /// where the statistic indicates the quality.
    pub indicates: BTreeMap<String, BTreeMap<String, f64>>,
    /// §5.3: R² of the U_occ predictor on its train and test splits.
    pub predictor_occ_r2: TrainTest,
}

/// A score on the train and the test split.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrainTest {
    /// On the training split.
    pub train: f64,
    /// On the held-out split.
    pub test: f64,
}

impl Validate for Thesis {
    fn validate(&self, f: &str) -> Result<()> {
        for (m, v) in &self.metrics.sensitivity {
            if v.len() != 6 || v.iter().any(|s| !["x", "?", "-"].contains(&s.as_str())) {
                return Err(Error::input(format!(
                    "{f}: `metrics.sensitivity.{m}`: six verdicts, each \"x\", \"?\" or \"-\""
                )));
            }
        }
        for (m, [mean, sd]) in &self.metrics.time_us {
            check_range(f, &format!("metrics.time_us.{m}[0]"), *mean, 0.0, 1e12)?;
            check_range(f, &format!("metrics.time_us.{m}[1]"), *sd, 0.0, 1e12)?;
        }
        for (set, stats) in &self.viewpoints.indicates {
            for (s, v) in stats {
                check_range(f, &format!("viewpoints.indicates.{set}.{s}"), *v, 0.0, 1.0)?;
            }
        }
        check_range(
            f,
            "viewpoints.predictor_occ_r2.train",
            self.viewpoints.predictor_occ_r2.train,
            -1e9,
            1.0,
        )?;
        check_range(f, "viewpoints.predictor_occ_r2.test", self.viewpoints.predictor_occ_r2.test, -1e9, 1.0)
    }
}

impl Thesis {
    /// The built-in reference (embedded from configs/reference/thesis.toml).
    pub fn load() -> Result<Thesis> {
        Ok(config::load::<Thesis>("reference", "thesis")?.0)
    }

    /// Table 4.7's entry for `metric` as the report prints it (`137 000 ± 63 000`), `-` if absent.
    pub fn time_us(&self, metric: &str) -> String {
        match self.metrics.time_us.get(metric) {
            Some([mean, sd]) => format!("{} ± {}", grouped(*mean), grouped(*sd)),
            None => "-".into(),
        }
    }
}

/// An integer with its thousands separated by spaces (`137 000`).
fn grouped(v: f64) -> String {
    let digits = format!("{:.0}", v.abs());
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    if v < 0.0 { format!("-{out}") } else { out }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_reference_loads_and_formats() {
        let t = Thesis::load().unwrap();
        assert_eq!(t.time_us("wd_occ"), "137 000 ± 63 000");
        assert_eq!(t.time_us("kap"), "5 ± 1");
        assert_eq!(t.time_us("l1"), "-");
        assert_eq!(t.metrics.sensitivity["cov"].join(" "), "- x x x x x");
        assert_eq!(t.viewpoints.indicates["occ"]["r_min"], 0.62);
        assert_eq!(grouped(1234567.0), "1 234 567");
    }
}
