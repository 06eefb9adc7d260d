//! Training curves: `runs/NAME/curves.png` from `metrics.csv` (losses, episode measures and
//! speed against learner steps), drawn after `sylva train`.

use crate::plot::{self, Band};
use std::path::{Path, PathBuf};
use sylva_env::error::{Error, Result};

const PANELS: [&str; 8] = [
    "loss/total",
    "loss/value",
    "loss/policy",
    "loss/reward",
    "episode/return",
    "episode/coverage",
    "episode/q",
    "speed/env_steps_per_s",
];

/// Draw `curves.png` beside `metrics` (written under a temporary name, then renamed).
pub fn curves(metrics: &Path) -> Result<PathBuf> {
    let text = std::fs::read_to_string(metrics).map_err(|e| Error::user_io(metrics, e))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let rows: Vec<Vec<f64>> =
        lines.map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap_or(f64::NAN)).collect()).collect();
    let panels: Vec<(String, String, Vec<Band>)> = PANELS
        .iter()
        .map(|&name| {
            let c = header.iter().position(|h| *h == name);
            let (x, y): (Vec<f64>, Vec<f64>) =
                rows.iter().filter_map(|r| Some((r[0], *r.get(c?)?))).filter(|(_, v)| v.is_finite()).unzip();
            let band =
                Band { label: name.into(), x, mid: y.clone(), lo: y.clone(), hi: y, color: plot::PALETTE[0] };
            (name.to_string(), "learner step".to_string(), vec![band])
        })
        .collect();
    let dir = metrics.parent().unwrap_or(Path::new("."));
    let (tmp, dest) = (dir.join("curves.tmp.png"), dir.join("curves.png"));
    plot::band_grid_sized(&tmp, "training", 2, 4, (300, 220), &panels)?;
    std::fs::rename(&tmp, &dest).map_err(|e| Error::io(dest.display().to_string(), e))?;
    Ok(dest)
}
