//! The files of a map folder (`simulate`, `assess`, an evaluation's recorded states), one
//! schema each, written here and read back here: `grid.json` (the voxel grid and its cuboid
//! side), `map.npy` (occupancy probabilities) and `stats.csv` (the viewpoint statistics of the
//! observed cuboids).

use crate::error::{Error, Result};
use crate::grid::{GridSpec, decimal_f64};
use crate::io::write_atomic;
use crate::stats::{CellStats, ViewpointStats};
use std::io::Write;
use std::path::Path;

/// Grid metadata written beside every array (`grid.json`).
pub fn grid_json<const D: usize>(spec: &GridSpec<D>, cuboid: usize) -> serde_json::Value {
    serde_json::json!({
        "origin": spec.origin.iter().map(|&v| decimal_f64(v)).collect::<Vec<f64>>(),
        "res": decimal_f64(spec.res),
        "shape": spec.shape.to_vec(),
        "cuboid": cuboid,
        "axes": if D == 3 { "x,y,z" } else { "x,y" },
        "order": "C",
    })
}

/// stats.csv: the viewpoint statistics of every observed cuboid (`i,j,k,n_obs,r_min,n_omega,
/// sigma_theta`; k = 0 in 2D; a cuboid never seen closer than the range has r_min = `max_range`).
pub fn write_stats_csv<const D: usize>(path: &Path, stats: &ViewpointStats<D>, max_range: f32) -> Result<()> {
    write_stats_rows(path, &stats_rows(stats, max_range))
}

/// stats.csv's rows of `stats`: each observed cuboid (i, j, k; k = 0 in 2D) and its
/// statistics, r_min = `max_range` where infinite.
pub fn stats_rows<const D: usize>(stats: &ViewpointStats<D>, max_range: f32) -> Vec<([usize; 3], CellStats)> {
    stats
        .observed()
        .into_iter()
        .map(|(c, s)| {
            let r_min = if s.r_min.is_finite() { s.r_min } else { max_range };
            ([c[0], c[1], if D == 3 { c[2] } else { 0 }], CellStats { r_min, ..s })
        })
        .collect()
}

/// stats.csv from its rows (cuboid i, j, k and its statistics).
pub fn write_stats_rows(path: &Path, rows: &[([usize; 3], CellStats)]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "i,j,k,n_obs,r_min,n_omega,sigma_theta")?;
        for (c, s) in rows {
            writeln!(
                w,
                "{},{},{},{},{},{},{}",
                c[0], c[1], c[2], s.n_obs, s.r_min, s.n_omega, s.sigma_theta
            )?;
        }
        Ok(())
    })
}

/// A `grid.json` of any dimension: origin, res, shape and voxels per cuboid side; errors name
/// the file and what is allowed.
pub fn read_grid_any(path: &Path) -> Result<(Vec<f32>, f32, Vec<usize>, usize)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::user_io(path, e))?;
    let bad = |m: &str| Error::input(format!("{}: {m}", path.display()));
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(&format!("not JSON ({e})")))?;
    let nums =
        |key: &str| -> Option<Vec<f64>> { v.get(key)?.as_array()?.iter().map(|x| x.as_f64()).collect() };
    let (Some(o), Some(sh), Some(res), Some(cub)) = (
        nums("origin"),
        nums("shape"),
        v.get("res").and_then(|r| r.as_f64()),
        v.get("cuboid").and_then(|c| c.as_u64()),
    ) else {
        return Err(bad("expected a grid.json with origin, res, shape and cuboid"));
    };
    let ok = (2..=3).contains(&o.len()) && sh.len() == o.len() && o.iter().all(|x| x.is_finite());
    let ok = ok && res > 0.0 && res <= 10.0 && (1..=1000).contains(&cub);
    let ok = ok && sh.iter().all(|&s| (1.0..=1e5).contains(&s) && s.fract() == 0.0);
    if !ok || sh.iter().any(|&s| !(s as u64).is_multiple_of(cub)) {
        return Err(bad(
            "origin and shape (2 or 3 values; shape 1 ..= 100000, multiples of cuboid), res (0 < res ≤ 10) or cuboid (1 ..= 1000) out of range",
        ));
    }
    Ok((
        o.iter().map(|&x| x as f32).collect(),
        res as f32,
        sh.iter().map(|&s| s as usize).collect(),
        cub as usize,
    ))
}

/// `stats.csv` over the cuboid grid `cuboids` (its shape; k = 0 in 2D): one row per observed
/// cuboid. Errors name the file and the line.
pub fn read_stats_csv<const D: usize>(
    path: &Path,
    cuboids: [usize; D],
) -> Result<Vec<([usize; D], CellStats)>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::user_io(path, e))?;
    let mut lines = text.lines();
    let header = "i,j,k,n_obs,r_min,n_omega,sigma_theta";
    if lines.next().map(str::trim) != Some(header) {
        return Err(Error::input(format!("{}: expected the header `{header}`", path.display())));
    }
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let bad = || {
            Error::input(format!(
                "{} line {}: expected `{header}` values (indices inside the {cuboids:?} cuboid grid, n_obs ≥ 1, r_min ≥ 0, n_omega 0 ..= 32, sigma_theta 0 ..= 1)",
                path.display(),
                n + 2
            ))
        };
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 7 {
            return Err(bad());
        }
        let idx: Vec<usize> = f[..3]
            .iter()
            .map(|v| v.parse::<usize>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| bad())?;
        let s = CellStats {
            n_obs: f[3].parse().map_err(|_| bad())?,
            r_min: f[4].parse().map_err(|_| bad())?,
            n_omega: f[5].parse().map_err(|_| bad())?,
            sigma_theta: f[6].parse().map_err(|_| bad())?,
        };
        let c: [usize; D] = std::array::from_fn(|a| idx[a]);
        let inside = (0..D).all(|a| c[a] < cuboids[a]) && (D == 3 || idx[2] == 0);
        let valid = s.n_obs >= 1
            && s.r_min >= 0.0
            && s.r_min.is_finite()
            && s.n_omega <= 32
            && (0.0..=1.0).contains(&s.sigma_theta);
        if !inside || !valid {
            return Err(bad());
        }
        rows.push((c, s));
    }
    Ok(rows)
}
