//! Controlled degradation of a ground-truth cuboid (SPEC §6, thesis §4.2.2): one voxel per
//! iteration, voxels visited in one random permutation.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// The six degradation models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// p = 1
    Occ,
    /// p = 0
    Free,
    /// p = 0.5
    Unknown,
    /// p ~ U(0, 1)
    Random,
    /// swap p with a random one of its 26 (8 in 2D) neighbours
    Shift,
    /// p = 1 − p
    Flip,
}

impl Model {
    /// Every model, in SPEC §6's order.
    pub const ALL: [Model; 6] =
        [Model::Occ, Model::Free, Model::Unknown, Model::Random, Model::Shift, Model::Flip];

    /// The model's lowercase name, as configs and reports write it.
    pub fn name(&self) -> &'static str {
        match self {
            Model::Occ => "occ",
            Model::Free => "free",
            Model::Unknown => "unknown",
            Model::Random => "random",
            Model::Shift => "shift",
            Model::Flip => "flip",
        }
    }
}

/// A degradation in progress: the cuboid, its shape, the visiting order and the step count.
pub struct Degradation {
    /// The degraded cuboid so far, C order.
    pub values: Vec<f32>,
    shape: Vec<usize>,
    order: Vec<usize>,
    /// Voxels degraded so far (the degradation level n of SPEC §6).
    pub step: usize,
    model: Model,
}

impl Degradation {
    /// Start from `gt` (C order, `shape`) with a permutation drawn from `rng`.
    pub fn new<R: Rng + ?Sized>(gt: &[f32], shape: &[usize], model: Model, rng: &mut R) -> Self {
        let mut order: Vec<usize> = (0..gt.len()).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        Degradation { values: gt.to_vec(), shape: shape.to_vec(), order, step: 0, model }
    }

    /// Iterations available (one per voxel).
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// Whether there is no iteration (the cuboid has no voxel).
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// Degrade the next voxel of the permutation; false once every voxel has been visited.
    pub fn next<R: Rng + ?Sized>(&mut self, rng: &mut R) -> bool {
        let Some(&i) = self.order.get(self.step) else { return false };
        self.step += 1;
        let v = &mut self.values;
        match self.model {
            Model::Occ => v[i] = 1.0,
            Model::Free => v[i] = 0.0,
            Model::Unknown => v[i] = 0.5,
            Model::Random => v[i] = rng.random::<f32>(),
            Model::Flip => v[i] = 1.0 - v[i],
            Model::Shift => {
                let nb = neighbours(i, &self.shape);
                if !nb.is_empty() {
                    let j = nb[rng.random_range(0..nb.len())];
                    v.swap(i, j);
                }
            }
        }
        true
    }
}

/// In-grid neighbours (26 in 3D, 8 in 2D) of linear index `i`.
fn neighbours(i: usize, shape: &[usize]) -> Vec<usize> {
    let d = shape.len();
    let mut c = vec![0i64; d];
    let mut r = i;
    for a in (0..d).rev() {
        c[a] = (r % shape[a]) as i64;
        r /= shape[a];
    }
    let mut out = Vec::with_capacity(26);
    for code in 0..3usize.pow(d as u32) {
        let mut k = code;
        let mut lin = 0i64;
        let mut zero = true;
        let mut inside = true;
        for a in 0..d {
            let off = (k % 3) as i64 - 1;
            k /= 3;
            zero &= off == 0;
            let x = c[a] + off;
            inside &= x >= 0 && x < shape[a] as i64;
            lin = lin * shape[a] as i64 + x;
        }
        if !zero && inside {
            out.push(lin as usize);
        }
    }
    out
}
