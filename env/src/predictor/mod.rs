//! The map-quality predictor as a product (SPEC §8, thesis §5.3): a versioned file holding,
//! per set (U_occ, U_empty), a lookup table over binned viewpoint statistics distilled from the
//! random forest of `sylva study viewpoints`, and the predicted-quality heatmap it drives.
//! A forest of 200 unlimited-depth trees costs tens of µs per cuboid; the table costs a few
//! binary searches, which the RL environment can afford every step.

use crate::error::{Error, Result};
use crate::grid::{GridSpec, OccupancyMap};
use crate::stats::{CellStats, ViewpointStats};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::OnceLock;

/// The `format` tag of a predictor file.
pub const FORMAT: &str = "sylva-predictor";
/// The predictor file version this code reads and writes.
pub const VERSION: u32 = 1;
/// The inputs, in order (SPEC §8).
pub const FEATURES: [&str; 4] = ["n_obs", "r_min", "n_omega", "sigma_theta"];

/// A lookup table over binned features: `edges[f]` are the bin edges of feature f (ascending,
/// bins = edges − 1, values outside fall in the end bins), `values` in C order over the bins.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Table {
    /// The min–max normalization fitted on the training split (the forest's input scaling,
    /// per feature); the table's edges are in raw units.
    pub norm_min: Vec<f64>,
    /// Per-feature maximum of the normalization (see `norm_min`).
    pub norm_max: Vec<f64>,
    /// Bin edges per feature, in `FEATURES` order, raw units.
    pub edges: Vec<Vec<f64>>,
    /// Predicted distance per bin cell (AHD in metres for U_occ, L1 for U_empty), C order.
    pub values: Vec<f32>,
    /// R² of the table against the forest, and of the table against the truth, on the test split.
    pub r2_vs_forest: f64,
    /// R² of the table against the true quality targets of the test split.
    pub r2_test: f64,
}

impl Table {
    fn bin(edges: &[f64], v: f64) -> usize {
        let bins = edges.len() - 1;
        // First edge greater than v, minus one, clamped to the bins: the number of inner
        // edges ≤ v, as the edges ascend (`check`). Counted without branches (a dozen edges:
        // cheaper than a binary search's unpredictable ones, and the same bin).
        edges[1..bins].iter().map(|&e| (e <= v) as usize).sum()
    }

    /// The cell (C-order index over the bins) of a feature vector.
    #[inline]
    pub fn cell(&self, x: &[f64]) -> usize {
        let mut lin = 0;
        for (f, e) in self.edges.iter().enumerate() {
            lin = lin * (e.len() - 1) + Self::bin(e, x[f]);
        }
        lin
    }

    /// The table's prediction for a feature vector.
    #[inline]
    pub fn predict(&self, x: &[f64]) -> f32 {
        self.values[self.cell(x)]
    }

    fn check(&self, file: &str, set: &str) -> Result<()> {
        let bad = |m: String| Error::input(format!("{file}: `{set}`: {m}"));
        if self.edges.len() != FEATURES.len()
            || self.norm_min.len() != FEATURES.len()
            || self.norm_max.len() != FEATURES.len()
        {
            return Err(bad(format!(
                "edges / normalization for {} features, expected {}",
                self.edges.len(),
                FEATURES.len()
            )));
        }
        let mut cells = 1usize;
        for (f, e) in self.edges.iter().enumerate() {
            if e.len() < 2 || e.windows(2).any(|w| w[0] >= w[1]) || e.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("edges of `{}` must be ≥ 2 finite ascending values", FEATURES[f])));
            }
            cells *= e.len() - 1;
        }
        if self.values.len() != cells || self.values.iter().any(|v| !v.is_finite()) {
            return Err(bad(format!("{} values, expected {cells} finite ones", self.values.len())));
        }
        Ok(())
    }
}

/// Where a predictor came from.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// The program that wrote the file (`sylva <version> study viewpoints`).
    pub created_by: String,
    /// The study config the forests were fitted with (its path or preset label).
    pub study_config: String,
    /// Exploration experiments whose cuboids gave the samples.
    pub experiments: usize,
    /// Observed U_occ cuboids of the study (before `max_samples` subsampling).
    pub samples_occ: usize,
    /// Observed U_empty cuboids of the study (before `max_samples` subsampling).
    pub samples_empty: usize,
    /// Test-split R² of the U_occ random forest the table was distilled from (SPEC §8).
    pub forest_r2_test_occ: f64,
    /// Test-split R² of the U_empty random forest the table was distilled from (SPEC §8).
    pub forest_r2_test_empty: f64,
}

/// The predictor file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Predictor {
    /// File type tag; `parse` requires `FORMAT`.
    pub format: String,
    /// File version; `parse` requires `VERSION`.
    pub version: u32,
    /// 2 or 3: the dimension of the statistics it was trained on.
    pub dims: usize,
    /// Input names in order; `parse` requires `FEATURES`.
    pub features: Vec<String>,
    /// Voxels per cuboid side and voxel size (the quality's units).
    pub cuboid: usize,
    /// Voxel size, metres.
    pub res: f32,
    /// AHD (metres) predicted in U_occ, L1 in U_empty.
    pub occ: Table,
    /// The U_empty model: predicted L1 per cuboid.
    pub empty: Table,
    /// Where the tables came from.
    pub provenance: Provenance,
    /// What scoring derives from the tables, worked out at the first scoring: not part of the
    /// file (construct with `Default::default()`; the tables must not change after scoring).
    #[serde(skip)]
    pub prepared: Prepared,
}

/// The bin lookups and every table cell's quality (see `Predictor::prepared`). The
/// normalization of a cell's quality, 1 − v / (√D · RES) or 1 − v / N, is an f64 division:
/// done once per cell of a table here rather than once per scored cuboid (~1,250 a step in
/// the RL env; the division was a quarter of the scorer's time).
#[derive(Clone, Debug, Default)]
pub struct Prepared(OnceLock<Derived>);

/// Derived data: two predictors with the same fields are equal whatever they have prepared.
impl PartialEq for Prepared {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

#[derive(Clone, Debug)]
struct Derived {
    occ: Option<Bins>,
    empty: Option<Bins>,
    q_occ: Vec<f32>,
    q_empty: Vec<f32>,
}

impl Predictor {
    /// Load and check a predictor file: bad files are one-line input errors.
    pub fn load(path: &Path) -> Result<Predictor> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::user_io(path, e))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The shipped predictor for `dims` (predictors/default-{2,3}d.json, built into the binary
    /// so that policies using it work from any directory).
    pub fn builtin(dims: usize) -> Predictor {
        let text = if dims == 2 {
            include_str!("../../../predictors/default-2d.json")
        } else {
            include_str!("../../../predictors/default-3d.json")
        };
        Self::parse(text, "built-in predictor").expect("the shipped predictors are valid")
    }

    /// `default-2d` / `default-3d` (built in) or a predictor file.
    pub fn load_named(name: &str) -> Result<Predictor> {
        match name {
            "default-2d" => Ok(Self::builtin(2)),
            "default-3d" => Ok(Self::builtin(3)),
            path => Self::load(Path::new(path)),
        }
    }

    /// Parse and check predictor JSON; `shown` names it in errors.
    pub fn parse(text: &str, shown: &str) -> Result<Predictor> {
        let p: Predictor = serde_json::from_str(text)
            .map_err(|e| Error::input(format!("{shown}: not a sylva predictor file ({e})")))?;
        if p.format != FORMAT {
            return Err(Error::input(format!("{shown}: format `{}`, expected `{FORMAT}`", p.format)));
        }
        if p.version != VERSION {
            return Err(Error::input(format!(
                "{shown}: predictor version {}, this sylva reads version {VERSION}",
                p.version
            )));
        }
        if p.features != FEATURES {
            return Err(Error::input(format!("{shown}: features {:?}, expected {:?}", p.features, FEATURES)));
        }
        if !(2..=3).contains(&p.dims) || p.cuboid == 0 || p.res <= 0.0 || !p.res.is_finite() {
            return Err(Error::input(format!(
                "{shown}: dims {} / cuboid {} / res {} out of range",
                p.dims, p.cuboid, p.res
            )));
        }
        p.occ.check(shown, "occ")?;
        p.empty.check(shown, "empty")?;
        Ok(p)
    }

    /// Write the predictor as JSON to `path`; errors when the file cannot be written.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::io::write_json(path, &serde_json::to_value(self).expect("serializable"))
    }

    /// Voxels per cuboid.
    pub fn voxels(&self) -> usize {
        self.cuboid.pow(self.dims as u32)
    }

    /// Worst AHD (√D · RES).
    pub fn worst_ahd(&self) -> f64 {
        (self.dims as f64).sqrt() * self.cuboid as f64 * crate::grid::decimal_f64(self.res)
    }

    /// Predicted quality in [0, 1] (1 = best) of a cuboid with statistics `s`, by the U_occ or
    /// U_empty model: 1 − AHD/(√D·RES), or 1 − L1/N.
    pub fn quality(&self, s: &CellStats, occupied: bool, max_range: f32) -> f32 {
        self.scorer(max_range).quality(s, occupied)
    }

    /// `quality` for one sensor range, with the table's derived data at hand (for scoring
    /// many cuboids; the first scorer of a predictor works that data out).
    pub fn scorer(&self, max_range: f32) -> Scorer<'_> {
        let prep = self.prepared.0.get_or_init(|| {
            let q = |t: &Table, norm: f64| -> Vec<f32> {
                t.values.iter().map(|&v| (1.0 - v as f64 / norm).clamp(0.0, 1.0) as f32).collect()
            };
            Derived {
                occ: Bins::new(&self.occ),
                empty: Bins::new(&self.empty),
                q_occ: q(&self.occ, self.worst_ahd()),
                q_empty: q(&self.empty, self.voxels() as f64),
            }
        });
        Scorer { pred: self, prep, max_range }
    }
}

/// [`Predictor::quality`] for one sensor range, reading the predictor's prepared qualities and
/// bin lookups.
pub struct Scorer<'a> {
    pred: &'a Predictor,
    prep: &'a Derived,
    max_range: f32,
}

impl Scorer<'_> {
    /// See [`Predictor::quality`].
    #[inline]
    pub fn quality(&self, s: &CellStats, occupied: bool) -> f32 {
        if s.n_obs == 0 {
            return 0.0;
        }
        let r_min = if s.r_min.is_finite() { s.r_min } else { self.max_range };
        let p = self.prep;
        let (table, bins, q) = if occupied {
            (&self.pred.occ, &p.occ, &p.q_occ)
        } else {
            (&self.pred.empty, &p.empty, &p.q_empty)
        };
        let cell = match bins {
            Some(b) => b.cell(table, s.n_obs, r_min, s.n_omega, s.sigma_theta),
            None => table.cell(&[s.n_obs as f64, r_min as f64, s.n_omega as f64, s.sigma_theta as f64]),
        };
        q[cell]
    }
}

/// [`Table::cell`] for the statistics' own types, always the same cell, without comparing
/// every feature with every edge in f64 (that was ~240 instructions a cuboid, and the heatmap
/// scores ~1,250 cuboids a step): the integer features (n_obs, n_Ω) look their bin up by
/// value, the f32 ones (r_min, σ_θ) compare with their inner edges rounded up to f32 (for an
/// f32 v, v ≥ e exactly when v ≥ the least f32 ≥ e), several at a time.
#[derive(Clone, Debug)]
struct Bins {
    n_obs: Vec<u8>,
    n_omega: Vec<u8>,
    r_min: [f32; Bins::FLOAT_EDGES],
    sigma: [f32; Bins::FLOAT_EDGES],
    /// Bins per feature.
    bins: [usize; 4],
}

impl Bins {
    /// Inner edges a float feature may have (NaN-padded: v ≥ NaN never holds).
    const FLOAT_EDGES: usize = 16;
    /// The longest by-value lookup (larger integers compare with the edges).
    const MAX_LOOKUP: usize = 4096;

    /// `None` for tables too fine for the lookups (`Table::cell` then serves).
    fn new(t: &Table) -> Option<Bins> {
        let inner = |f: usize| &t.edges[f][1..t.edges[f].len() - 1];
        let bins: [usize; 4] = std::array::from_fn(|f| t.edges[f].len() - 1);
        if bins.iter().any(|&b| b > u8::MAX as usize)
            || [1, 3].iter().any(|&f| inner(f).len() > Self::FLOAT_EDGES)
        {
            return None;
        }
        let lookup = |f: usize| -> Vec<u8> {
            let top = inner(f).last().map_or(0.0, |&e| e.max(0.0).ceil());
            let len = if top < Self::MAX_LOOKUP as f64 { top as usize + 1 } else { Self::MAX_LOOKUP };
            // `Table::bin` of each value, in one sweep (the edges ascend: the bin of v is the
            // number of inner edges ≤ v).
            let (edges, mut k) = (inner(f), 0);
            (0..len)
                .map(|v| {
                    while k < edges.len() && edges[k] <= v as f64 {
                        k += 1;
                    }
                    k as u8
                })
                .collect()
        };
        let up = |f: usize| -> [f32; Self::FLOAT_EDGES] {
            let mut out = [f32::NAN; Self::FLOAT_EDGES];
            for (o, &e) in out.iter_mut().zip(inner(f)) {
                let r = e as f32;
                // Rounded to nearest: the least f32 ≥ e is r or the next one up (also where
                // e is beyond f32's range: ±∞ and ∓MAX order every f32 as e does).
                *o = if (r as f64) < e { r.next_up() } else { r };
            }
            out
        };
        Some(Bins { n_obs: lookup(0), n_omega: lookup(2), r_min: up(1), sigma: up(3), bins })
    }

    #[inline]
    fn int_bin(lookup: &[u8], edges: &[f64], v: u32) -> usize {
        match lookup.get(v as usize) {
            Some(&b) => b as usize,
            None => Table::bin(edges, v as f64),
        }
    }

    #[inline]
    fn float_bin(edges: &[f32; Self::FLOAT_EDGES], v: f32) -> usize {
        // Fixed length, no early exit: the compiler makes vector compares of it.
        edges.iter().map(|&e| (v >= e) as usize).sum()
    }

    /// `t.cell` of (n_obs, r_min, n_Ω, σ_θ), for the table `t` these bins were made from.
    #[inline]
    fn cell(&self, t: &Table, n_obs: u32, r_min: f32, n_omega: u32, sigma: f32) -> usize {
        let b = [
            Self::int_bin(&self.n_obs, &t.edges[0], n_obs),
            Self::float_bin(&self.r_min, r_min),
            Self::int_bin(&self.n_omega, &t.edges[2], n_omega),
            Self::float_bin(&self.sigma, sigma),
        ];
        ((b[0] * self.bins[1] + b[1]) * self.bins[2] + b[2]) * self.bins[3] + b[3]
    }
}

/// The predicted-quality heatmap of the ground layer (SPEC §8): one value per ground cuboid,
/// recomputed only for cuboids whose statistics changed since the last update. `new_layer`
/// gives the same map of a higher cuboid layer of a 3D statistics grid.
#[derive(Clone)]
pub struct Heatmap {
    /// The heatmap's grid: one cell per cuboid of its layer (the statistics grid's ground).
    pub spec: GridSpec<2>,
    /// The cuboid layer (0 = the ground layer).
    layer: usize,
    values: Vec<f32>,
    seen: Vec<u32>,
    /// Σ values, summed in index order at each update that changed a value (the env reads it
    /// three times a step; summing 3,600 cuboids is a chain of dependent f64 additions).
    total: f64,
}

impl Heatmap {
    /// The heatmap of a statistics grid's ground layer (2D: the grid itself).
    pub fn new<const D: usize>(stats_spec: &GridSpec<D>) -> Heatmap {
        Self::new_layer(stats_spec, 0)
    }

    /// The heatmap of cuboid layer `layer` (0 = the ground; < the grid's layers; 0 in 2D).
    pub fn new_layer<const D: usize>(stats_spec: &GridSpec<D>, layer: usize) -> Heatmap {
        assert!(
            layer == 0 || (D == 3 && layer < stats_spec.shape[D - 1]),
            "layer {layer} is outside the grid"
        );
        let spec = stats_spec.ground();
        Heatmap { values: vec![0.0; spec.len()], seen: vec![0; spec.len()], total: 0.0, spec, layer }
    }

    /// Bring the heatmap up to date with `stats` and `map` (the map's voxels, aligned with the
    /// statistics grid, decide U_occ: a voxel with p > `threshold` in the cuboid; O(1) when the
    /// map tracks that threshold, `OccupancyMap::track_above`). Returns the number of cuboids
    /// recomputed.
    pub fn update<const D: usize>(
        &mut self,
        pred: &Predictor,
        stats: &ViewpointStats<D>,
        map: &OccupancyMap<D>,
        threshold: f32,
        max_range: f32,
    ) -> usize {
        let mut changed = 0;
        let n = (stats.spec.res / map.spec.res).round() as usize;
        let t = OccupancyMap::<D>::quantize(threshold);
        let scorer = pred.scorer(max_range);
        let [nx, ny] = self.spec.shape;
        // Nested, not `unlinear` per cell: that divides, for every cell, every step.
        for (c, (i, j)) in (0..nx).flat_map(|i| (0..ny).map(move |j| (i, j))).enumerate() {
            let cub: [usize; D] = std::array::from_fn(|a| [i, j, self.layer][a]);
            let si = stats.spec.linear(cub);
            let stamp = stats.last_update(si);
            if stamp == self.seen[c] {
                continue;
            }
            self.seen[c] = stamp;
            changed += 1;
            let occupied = match map.above_in(cub, n, threshold) {
                Some(count) => count > 0,
                None => map.any_exceeds_in(cub.map(|v| v * n), cub.map(|v| (v + 1) * n), t),
            };
            self.values[c] = scorer.quality(&stats.get(si), occupied);
        }
        if changed > 0 {
            self.total = self.values.iter().map(|&v| v as f64).sum();
        }
        changed
    }

    /// The predicted quality per ground cuboid, in C order over `spec`.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// Sum of the heatmap (the `quality` reward's potential), in index order.
    pub fn total(&self) -> f64 {
        self.total
    }
}
