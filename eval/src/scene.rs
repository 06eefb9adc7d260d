//! Scenes for the 3D viewer (`sylva view`): a map's occupied voxels, the ground truth, the
//! trajectory and the quality of every cuboid, measured and predicted, in one JSON file that
//! `simulate` (`scene.json`) and `eval --record` (`record/<policy>-<seed>-<episode>.scene.json`)
//! write. The format is in docs/viewer.md.

use base64::Engine;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use sylva_env::error::{Error, Result};
use sylva_env::grid::{Grid, decimal_f64};
use sylva_env::predictor::Predictor;
use sylva_env::quality::QualityConfig;
use sylva_env::quality::field::CuboidField;
use sylva_env::sim::Sim;

/// What the viewer draws of one map (docs/viewer.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Shown in the page's episode list.
    pub title: String,
    /// 2 or 3; a 2D map's cells are drawn on the floor.
    pub dims: usize,
    /// The map grid: origin (metres), voxel size (metres), voxels per axis.
    pub origin: Vec<f64>,
    /// Voxel size, metres.
    pub res: f64,
    /// Voxels per axis.
    pub shape: Vec<usize>,
    /// Cuboid side, voxels.
    pub cuboid: usize,
    /// The map's voxels drawn are those with p above this (`map.display_threshold`).
    pub threshold: f64,
    /// The occupied voxels' linear indices (C order over `shape`), u32 little-endian, base64.
    pub occupied: String,
    /// The ground truth's occupied voxels, as `occupied`.
    pub ground_truth: String,
    /// Each cuboid's measured quality (C order over the cuboid grid), a byte each, 0–254 for
    /// [0, 1], 255 where not observed; base64.
    pub measured: String,
    /// Each cuboid's predicted quality, as `measured`.
    pub predicted: String,
    /// The true scan positions in order, metres.
    pub trajectory: Vec<[f64; 3]>,
    /// Figures shown under the view (discovered ratio, Q, steps, ...).
    pub facts: BTreeMap<String, f64>,
}

fn indices(it: impl Iterator<Item = bool>) -> String {
    let bytes: Vec<u8> =
        it.enumerate().filter(|&(_, b)| b).flat_map(|(i, _)| (i as u32).to_le_bytes()).collect();
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// The cuboid quality fields of a simulation: measured against its ground truth `gt` (0/1 on
/// the map's grid), and
/// predicted by `pred` from its statistics.
pub fn fields<const D: usize>(
    sim: &Sim<D>,
    gt: &Grid<f32, D>,
    pred: &Predictor,
) -> (CuboidField<D>, CuboidField<D>) {
    let cfg = QualityConfig::default();
    let measured = CuboidField::measured(&sim.map, gt, sim.cfg.map.cuboid, &cfg);
    let predicted = CuboidField::predicted(
        &sim.stats,
        &sim.map,
        pred,
        sim.cfg.map.display_threshold,
        sim.cfg.lidar.max_range,
    );
    (measured, predicted)
}

impl Scene {
    /// The scene of a simulation's map, with its ground truth `gt` (0/1 on the map's grid) and
    /// quality fields.
    pub fn new<const D: usize>(
        title: String,
        sim: &Sim<D>,
        gt: &Grid<f32, D>,
        (measured, predicted): (&CuboidField<D>, &CuboidField<D>),
        facts: BTreeMap<String, f64>,
    ) -> Scene {
        let trajectory: Vec<[f32; 3]> =
            sim.trajectory.iter().map(|r| [r.truth.x, r.truth.y, r.truth.z]).collect();
        Scene::of_map(
            title,
            &sim.map,
            (sim.cfg.map.cuboid, sim.cfg.map.display_threshold),
            Some(gt),
            (measured, predicted),
            &trajectory,
            facts,
        )
    }

    /// The scene of any map (a simulation's, or one `sylva assess` built): its voxels above
    /// `threshold`, cuboids of `cuboid` voxels, the ground truth `gt` (0/1 on the map's grid;
    /// none: no voxel), the quality fields and the scan positions in order.
    pub fn of_map<const D: usize>(
        title: String,
        map: &sylva_env::grid::OccupancyMap<D>,
        (cuboid, threshold): (usize, f32),
        gt: Option<&Grid<f32, D>>,
        (measured, predicted): (&CuboidField<D>, &CuboidField<D>),
        trajectory: &[[f32; 3]],
        facts: BTreeMap<String, f64>,
    ) -> Scene {
        let spec = map.spec;
        let b64 = |v: Vec<u8>| base64::engine::general_purpose::STANDARD.encode(v);
        Scene {
            title,
            dims: D,
            origin: spec.origin.iter().map(|&v| decimal_f64(v)).collect(),
            res: decimal_f64(spec.res),
            shape: spec.shape.to_vec(),
            cuboid,
            threshold: decimal_f64(threshold),
            occupied: indices(map.probabilities_iter().map(|p| p > threshold)),
            ground_truth: gt.map_or_else(String::new, |g| indices(g.data.iter().map(|&v| v != 0.0))),
            measured: b64(measured.to_bytes()),
            predicted: b64(predicted.to_bytes()),
            trajectory: trajectory.iter().map(|p| p.map(decimal_f64)).collect(),
            facts,
        }
    }

    /// Write the scene to `path` (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        sylva_env::io::write_json(path, &serde_json::to_value(self).expect("a scene serializes"))
    }

    /// Read and check a scene file.
    pub fn load(path: &Path) -> Result<Scene> {
        let shown = path.display();
        let text = std::fs::read_to_string(path).map_err(|e| Error::user_io(path, e))?;
        let s: Scene = serde_json::from_str(&text)
            .map_err(|e| Error::input(format!("{shown}: not a sylva scene file ({e})")))?;
        s.check().map_err(|e| Error::input(format!("{shown}: {e}")))?;
        Ok(s)
    }

    /// Whether the fields agree with each other: the grid, the index lists within it, one
    /// quality byte per cuboid.
    fn check(&self) -> std::result::Result<(), String> {
        if !(self.dims == 2 || self.dims == 3)
            || self.shape.len() != self.dims
            || self.origin.len() != self.dims
        {
            return Err(format!(
                "dims {} with a {}-axis shape and a {}-axis origin: expected 2 or 3 of each",
                self.dims,
                self.shape.len(),
                self.origin.len()
            ));
        }
        if self.res.is_nan()
            || self.res <= 0.0
            || self.cuboid == 0
            || self.shape.iter().any(|&s| s == 0 || s % self.cuboid != 0)
        {
            return Err(format!(
                "grid res {} shape {:?} cuboid {}: expected res > 0 and every axis a positive multiple of the cuboid",
                self.res, self.shape, self.cuboid
            ));
        }
        let voxels: usize = self.shape.iter().product();
        for (key, text) in [("occupied", &self.occupied), ("ground_truth", &self.ground_truth)] {
            if let Some(v) = decode_u32(text, key)?.iter().find(|&&v| v as usize >= voxels) {
                return Err(format!("`{key}`: voxel index {v} is outside the grid of {voxels} voxels"));
            }
        }
        let cuboids: usize = self.shape.iter().map(|s| s / self.cuboid).product();
        for (key, text) in [("measured", &self.measured), ("predicted", &self.predicted)] {
            let n = decode(text, key)?.len();
            if n != cuboids {
                return Err(format!("`{key}`: {n} values for {cuboids} cuboids"));
            }
        }
        Ok(())
    }
}

fn decode(text: &str, key: &str) -> std::result::Result<Vec<u8>, String> {
    base64::engine::general_purpose::STANDARD.decode(text).map_err(|e| format!("`{key}`: not base64 ({e})"))
}

fn decode_u32(text: &str, key: &str) -> std::result::Result<Vec<u32>, String> {
    let b = decode(text, key)?;
    if b.len() % 4 != 0 {
        return Err(format!("`{key}`: {} bytes, not a whole number of u32 indices", b.len()));
    }
    Ok(b.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}
