//! Procedural natural worlds (SPEC §1, thesis §3.2.1): a Poisson cluster point process places
//! assets (rect, cross, helicoid, tree) on a walled ground plane; the scene lives in parry3d
//! for ray casting; the ground truth is the assets' surface shell voxelized at any resolution.

pub mod mesh;
mod scene;
pub mod tree;

pub use mesh::{HelicoidParams, Mesh, Placement};
pub use scene::Scene;
pub use tree::TreeParams;

use crate::error::{Error, Result, check_range};
use crate::grid::{Grid, GridSpec};
use parry3d::bounding_volume::Aabb;
use parry3d::math::Vec3;
use parry3d::query::details::intersection_test_aabb_triangle;
use parry3d::shape::Triangle;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Asset types (SPEC §1).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum AssetKind {
    /// A box, 2 m × 2 m footprint and 2 m high before scaling (SPEC §1).
    Rect,
    /// Two perpendicular 2 m × 0.4 m × 2 m boxes around one vertical axis (SPEC §1).
    Cross,
    /// A helical ramp around a cone, shaped by `HelicoidParams` (SPEC §1).
    Helicoid,
    /// A bare tree grown by space colonization, shaped by `TreeParams` (SPEC §1).
    Tree,
    /// A bush: the tree's growth with the world's `bush` parameters (low, wide, twiggy);
    /// the `site` layout mixes bushes with trees.
    Bush,
}

impl AssetKind {
    /// The preset name of the kind (`rect`, `cross`, `helicoid`, `tree`).
    pub fn name(&self) -> &'static str {
        match self {
            AssetKind::Rect => "rect",
            AssetKind::Cross => "cross",
            AssetKind::Helicoid => "helicoid",
            AssetKind::Tree => "tree",
            AssetKind::Bush => "bush",
        }
    }
}

/// How assets are laid out.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// Poisson cluster point process.
    Cluster,
    /// One asset at the origin, unrotated and unscaled (FRONT / LAT experiments).
    Single,
    /// A site like the thesis's REAL experiment (§3.2.2): an open car park (`site.car_park`,
    /// centred) surrounded by a park of trees and bushes placed by the cluster process, with
    /// `site.inside` of them standing in the car park.
    Site,
}

/// The `site` layout's shape.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SiteParams {
    /// Side lengths of the car park along x and y, metres (thesis: about 5,400 m²).
    pub car_park: [f32; 2],
    /// Assets standing inside the car park (of `n_assets`), kept `island_margin` from its edge.
    pub inside: usize,
    /// Distance of an inside asset from the car park's edge, metres.
    pub island_margin: f32,
    /// Share of the assets that are bushes; the others are trees.
    pub bush_share: f32,
}

impl Default for SiteParams {
    fn default() -> Self {
        SiteParams { car_park: [90.0, 60.0], inside: 8, island_margin: 4.0, bush_share: 0.4 }
    }
}

/// A world preset (configs/worlds/*.toml). Defaults are SPEC §1's.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    /// Type of every asset of the world (SPEC §1).
    pub asset: AssetKind,
    /// How the assets are placed (default `cluster`).
    #[serde(default = "d_layout")]
    pub layout: Layout,
    /// Assets to place with the `cluster` layout (default 25; SPEC §1: `sparse` 25, `dense` 50).
    #[serde(default = "d_n_assets")]
    pub n_assets: usize,
    /// Seed of the placement: the thesis's "spatial distribution" (1, 2, 3); `--seed` overrides.
    #[serde(default = "d_distribution")]
    pub distribution: u64,
    /// Side of the square ground plane, metres (window [-size/2, size/2]²).
    #[serde(default = "d_size")]
    pub size: f32,
    /// Height of the four boundary walls, metres (SPEC §1: at least 6 m; default 6).
    #[serde(default = "d_wall_height")]
    pub wall_height: f32,
    /// Walls stand this far inside the window, so that their returns land in the border voxels.
    #[serde(default = "d_wall_inset")]
    pub wall_inset: f32,
    /// Radius of the disc children are drawn in around their parent, metres (SPEC §1: 8 m).
    #[serde(default = "d_cluster_radius")]
    pub cluster_radius: f32,
    /// Parents per 50 assets (rounded, at least 1).
    #[serde(default = "d_parents")]
    pub parents_per_50: f32,
    /// Minimum distance between asset centres, metres (SPEC §1: 2.5 m).
    #[serde(default = "d_min_spacing")]
    pub min_spacing: f32,
    /// Asset centres keep at least `edge_margin` from the walls.
    #[serde(default = "d_edge_margin")]
    pub edge_margin: f32,
    /// The robot's start position, and the clearance kept from any asset centre.
    #[serde(default)]
    pub start: [f32; 2],
    /// The robot's start heading, radians.
    #[serde(default)]
    pub start_yaw: f32,
    /// Minimum distance from `start` to any asset centre, metres (SPEC §1: 3 m).
    #[serde(default = "d_start_clearance")]
    pub start_clearance: f32,
    /// Range [min, max] of each asset's horizontal scale factor (SPEC §1: [0.7, 1.3]).
    #[serde(default = "d_scale")]
    pub scale_xy: [f32; 2],
    /// Range [min, max] of each asset's vertical scale factor (SPEC §1: [0.7, 1.3]).
    #[serde(default = "d_scale")]
    pub scale_z: [f32; 2],
    /// Growth parameters of `tree` assets.
    #[serde(default)]
    pub tree: TreeParams,
    /// Growth parameters of `bush` assets.
    #[serde(default = "TreeParams::bush")]
    pub bush: TreeParams,
    /// The `site` layout's car park and mix.
    #[serde(default)]
    pub site: SiteParams,
    /// Shape of `helicoid` assets.
    #[serde(default)]
    pub helicoid: HelicoidParams,
}

fn d_layout() -> Layout {
    Layout::Cluster
}
fn d_n_assets() -> usize {
    25
}
fn d_distribution() -> u64 {
    1
}
fn d_size() -> f32 {
    60.0
}
fn d_wall_height() -> f32 {
    6.0
}
fn d_wall_inset() -> f32 {
    0.05
}
fn d_cluster_radius() -> f32 {
    8.0
}
fn d_parents() -> f32 {
    3.0
}
fn d_min_spacing() -> f32 {
    2.5
}
fn d_edge_margin() -> f32 {
    2.0
}
fn d_start_clearance() -> f32 {
    3.0
}
fn d_scale() -> [f32; 2] {
    [0.7, 1.3]
}

impl crate::config::Validate for WorldConfig {
    fn validate(&self, f: &str) -> Result<()> {
        check_range(f, "n_assets", self.n_assets, 1, 1000)?;
        check_range(f, "size", self.size, 10.0, 1000.0)?;
        check_range(f, "wall_height", self.wall_height, 6.0, 100.0)?;
        check_range(f, "wall_inset", self.wall_inset, 0.0, 1.0)?;
        check_range(f, "cluster_radius", self.cluster_radius, 0.1, self.size)?;
        check_range(f, "parents_per_50", self.parents_per_50, 0.01, 50.0)?;
        check_range(f, "min_spacing", self.min_spacing, 0.0, self.size / 2.0)?;
        check_range(f, "edge_margin", self.edge_margin, 0.0, self.size / 4.0)?;
        check_range(f, "start_clearance", self.start_clearance, 0.0, self.size / 2.0)?;
        let half = self.size / 2.0 - 1.0;
        check_range(f, "start[0]", self.start[0], -half, half)?;
        check_range(f, "start[1]", self.start[1], -half, half)?;
        for (k, r) in [("scale_xy", self.scale_xy), ("scale_z", self.scale_z)] {
            check_range(f, &format!("{k}[0]"), r[0], 0.05, 20.0)?;
            check_range(f, &format!("{k}[1]"), r[1], r[0], 20.0)?;
        }
        for (name, t) in [("tree", &self.tree), ("bush", &self.bush)] {
            check_range(f, &format!("{name}.models"), t.models, 1, 1000)?;
            check_range(f, &format!("{name}.height[0]"), t.height[0], 0.5, 50.0)?;
            check_range(f, &format!("{name}.height[1]"), t.height[1], t.height[0], 50.0)?;
            check_range(f, &format!("{name}.attractors"), t.attractors, 1, 100_000)?;
            for (k, r) in [("trunk_share", t.trunk_share), ("crown_share", t.crown_share)] {
                check_range(f, &format!("{name}.{k}[0]"), r[0], 0.0, 1.0)?;
                check_range(f, &format!("{name}.{k}[1]"), r[1], r[0], 1.0)?;
            }
            check_range(f, &format!("{name}.step"), t.step, 0.01, 5.0)?;
            check_range(f, &format!("{name}.influence"), t.influence, t.step, 50.0)?;
            check_range(f, &format!("{name}.kill"), t.kill, 0.0, t.influence)?;
            check_range(f, &format!("{name}.tropism"), t.tropism, -10.0, 10.0)?;
            check_range(f, &format!("{name}.tip_radius"), t.tip_radius, 0.001, 1.0)?;
            check_range(f, &format!("{name}.pipe_exponent"), t.pipe_exponent, 1.0, 4.0)?;
            check_range(f, &format!("{name}.max_iterations"), t.max_iterations, 1, 100_000)?;
        }
        if self.layout == Layout::Site {
            let site = &self.site;
            check_range(f, "site.car_park[0]", site.car_park[0], 1.0, self.size)?;
            check_range(f, "site.car_park[1]", site.car_park[1], 1.0, self.size)?;
            check_range(f, "site.inside", site.inside, 0, self.n_assets)?;
            let m = site.car_park[0].min(site.car_park[1]) / 2.0;
            check_range(f, "site.island_margin", site.island_margin, 0.0, m)?;
            check_range(f, "site.bush_share", site.bush_share, 0.0, 1.0)?;
        }
        check_range(f, "start_yaw", self.start_yaw, -std::f32::consts::TAU, std::f32::consts::TAU)?;
        let h = &self.helicoid;
        check_range(f, "helicoid.turns", h.turns, 0.1, 50.0)?;
        check_range(f, "helicoid.outer_radius", h.outer_radius, h.cone_radius, 20.0)?;
        check_range(f, "helicoid.height", h.height, 0.1, 50.0)?;
        check_range(f, "helicoid.cone_radius", h.cone_radius, 0.01, 20.0)?;
        check_range(f, "helicoid.thickness", h.thickness, 0.001, h.height)?;
        check_range(f, "helicoid.samples_per_turn", h.samples_per_turn, 3, 1024)?;
        Ok(())
    }
}

/// One placed asset.
#[derive(Clone, Debug, Serialize)]
pub struct Asset {
    /// Type of the asset.
    pub kind: AssetKind,
    /// Tree model index (0 for other kinds).
    pub model: usize,
    /// Position, yaw and scale factors of the asset.
    pub placement: Placement,
    /// Triangle range of this asset in the world mesh.
    pub triangles: std::ops::Range<usize>,
}

/// A built world: its assets, their merged mesh, and the ray-casting scene.
pub struct World {
    /// The preset the world was built from.
    pub config: WorldConfig,
    /// Placement seed used: `--seed`, else the config's `distribution`.
    pub seed: u64,
    /// The placed assets, in placement order (the index is the asset id of `--route front:ID`).
    pub assets: Vec<Asset>,
    /// Ray casting; it owns the merged mesh (`mesh`).
    pub scene: Scene,
}

impl World {
    /// The assets' merged mesh.
    pub fn mesh(&self) -> &Mesh {
        self.scene.mesh()
    }

    /// Build the world of `config`, placement drawn with `seed` (default: its distribution).
    pub fn build(config: &WorldConfig, seed: Option<u64>) -> Result<World> {
        let seed = seed.unwrap_or(config.distribution);
        let placements: Vec<(Placement, AssetKind, usize)> = match config.layout {
            Layout::Single => {
                vec![(Placement { x: 0.0, y: 0.0, yaw: 0.0, scale_xy: 1.0, scale_z: 1.0 }, config.asset, 0)]
            }
            Layout::Cluster => place(config, seed)?.into_iter().map(|(p, m)| (p, config.asset, m)).collect(),
            Layout::Site => place_site(config, seed)?,
        };
        // Models are grown once each, in parallel; a model's shape depends on its kind and index.
        let mut used: Vec<(AssetKind, usize)> = placements.iter().map(|p| (p.1, p.2)).collect();
        used.sort_unstable_by_key(|&(k, m)| (k as u8, m));
        used.dedup();
        let base = |kind: AssetKind, model: usize| match kind {
            AssetKind::Rect => mesh::rect(2.0, 2.0, 2.0),
            AssetKind::Cross => mesh::cross(2.0, 0.4, 2.0),
            AssetKind::Helicoid => mesh::helicoid(&config.helicoid),
            AssetKind::Tree => tree::tree(model as u64, &config.tree),
            // Bush models draw from their own seeds, so that bush k is not tree k's skeleton.
            AssetKind::Bush => tree::tree(crate::seeds::BUSH_MODELS + model as u64, &config.bush),
        };
        let models: Vec<((AssetKind, usize), Mesh)> =
            used.par_iter().map(|&(k, m)| ((k, m), base(k, m))).collect();
        let mut world_mesh = Mesh::default();
        let mut assets = Vec::with_capacity(placements.len());
        for (placement, kind, model) in placements {
            let start = world_mesh.triangles.len();
            let m = &models.iter().find(|(k, _)| *k == (kind, model)).unwrap().1;
            world_mesh.append_transformed(m, &placement);
            assets.push(Asset { kind, model, placement, triangles: start..world_mesh.triangles.len() });
        }
        let parts = assets.iter().map(|a| a.triangles.clone()).collect();
        let scene =
            Scene::with_parts(world_mesh, parts, config.size / 2.0 - config.wall_inset, config.wall_height);
        Ok(World { config: config.clone(), seed, assets, scene })
    }

    /// Half side of the window.
    pub fn half(&self) -> f32 {
        self.config.size / 2.0
    }

    /// The 3D map / ground-truth grid of this world at `res`: the window, from the ground up to
    /// `height`, origin aligned to multiples of `align` (the cuboid size).
    pub fn grid3(&self, res: f32, height: f32, align: f32) -> GridSpec<3> {
        let h = self.half();
        GridSpec::covering([-h, -h, 0.0], [h, h, height], res, align)
    }

    /// Ground truth (SPEC §1): 1 where an asset's surface passes through the voxel (parry3d's
    /// triangle–box test). Voxels are closed boxes whose bounds are computed identically on
    /// both sides of a boundary, so no surface can fall between two voxels; a face lying
    /// exactly on a boundary (only axis-aligned assets, e.g. the `-single` worlds) marks both.
    pub fn ground_truth(&self, spec: &GridSpec<3>) -> Grid<u8, 3> {
        let tris = &self.mesh().triangles;
        let verts = &self.mesh().vertices;
        let marked: Vec<Vec<u32>> = tris
            .par_chunks(1024)
            .map(|chunk| {
                let mut out = Vec::new();
                for t in chunk {
                    let [a, b, c] = t.map(|i| verts[i as usize]);
                    let tri = Triangle::new(Vec3::from(a), Vec3::from(b), Vec3::from(c));
                    shell_candidates(spec, [a, b, c], |cell| {
                        let mn: [f32; 3] =
                            std::array::from_fn(|k| spec.origin[k] + cell[k] as f32 * spec.res);
                        let mx: [f32; 3] =
                            std::array::from_fn(|k| spec.origin[k] + (cell[k] + 1) as f32 * spec.res);
                        if intersection_test_aabb_triangle(&Aabb::new(Vec3::from(mn), Vec3::from(mx)), &tri) {
                            out.push(spec.linear(cell) as u32);
                        }
                    });
                }
                out
            })
            .collect();
        let mut gt = Grid::filled(*spec, 0u8);
        for v in marked {
            for i in v {
                gt.data[i as usize] = 1;
            }
        }
        gt
    }

    /// 2D ground truth: the world sliced at height `z` (the lidar's), i.e. the voxel layer of
    /// the 3D shell at `res` that contains `z`.
    pub fn ground_truth_2d(&self, spec: &GridSpec<2>, z: f32) -> Grid<u8, 2> {
        let k = (z / spec.res).floor();
        let s3 = GridSpec::new(
            [spec.origin[0], spec.origin[1], k * spec.res],
            spec.res,
            [spec.shape[0], spec.shape[1], 1],
        );
        let g = self.ground_truth(&s3);
        Grid { spec: *spec, data: g.data }
    }
}

/// Poisson cluster process (SPEC §1): parents uniform in the window, children uniform in a disc
/// of `cluster_radius` around a random parent, rejected outside the window, closer than
/// `min_spacing` to another asset, or within `start_clearance` of the start.
fn place(c: &WorldConfig, seed: u64) -> Result<Vec<(Placement, usize)>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let lim = c.size / 2.0 - c.edge_margin;
    let n_parents = ((c.n_assets as f32 * c.parents_per_50 / 50.0).round() as usize).max(1);
    let parents: Vec<[f32; 2]> =
        (0..n_parents).map(|_| [rng.random_range(-lim..=lim), rng.random_range(-lim..=lim)]).collect();
    let mut out: Vec<(Placement, usize)> = Vec::with_capacity(c.n_assets);
    let mut attempts = 0usize;
    while out.len() < c.n_assets {
        attempts += 1;
        if attempts > 200_000 {
            return Err(Error::input(format!(
                "world: could not place {} assets with min_spacing {} m in a {} m window (placed {}); lower n_assets or min_spacing",
                c.n_assets,
                c.min_spacing,
                c.size,
                out.len()
            )));
        }
        let p = parents[rng.random_range(0..n_parents)];
        let r = c.cluster_radius * rng.random::<f32>().sqrt();
        let a = rng.random_range(0.0..std::f32::consts::TAU);
        let (x, y) = (p[0] + r * a.cos(), p[1] + r * a.sin());
        if x.abs() > lim || y.abs() > lim {
            continue;
        }
        let d2 = |q: [f32; 2]| (q[0] - x).powi(2) + (q[1] - y).powi(2);
        if d2(c.start) < c.start_clearance.powi(2) {
            continue;
        }
        if out.iter().any(|(q, _)| d2([q.x, q.y]) < c.min_spacing.powi(2)) {
            continue;
        }
        let placement = Placement {
            x,
            y,
            yaw: rng.random_range(0.0..std::f32::consts::TAU),
            scale_xy: rng.random_range(c.scale_xy[0]..=c.scale_xy[1]),
            scale_z: rng.random_range(c.scale_z[0]..=c.scale_z[1]),
        };
        let model = if c.asset == AssetKind::Tree { rng.random_range(0..c.tree.models) } else { 0 };
        out.push((placement, model));
    }
    Ok(out)
}

/// The `site` layout: the cluster process outside the car park for `n_assets − site.inside`
/// assets, then `site.inside` assets uniform in the car park shrunk by `site.island_margin`;
/// every asset a bush with probability `site.bush_share`, with the same spacing, start and
/// scaling rules as `place`.
fn place_site(c: &WorldConfig, seed: u64) -> Result<Vec<(Placement, AssetKind, usize)>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let s = &c.site;
    let lim = c.size / 2.0 - c.edge_margin;
    let half = [s.car_park[0] / 2.0, s.car_park[1] / 2.0];
    let in_park = |x: f32, y: f32, m: f32| x.abs() < half[0] - m && y.abs() < half[1] - m;
    let n_out = c.n_assets - s.inside;
    let n_parents = ((n_out as f32 * c.parents_per_50 / 50.0).round() as usize).max(1);
    // Parents in the park ring, so that clusters grow there.
    let mut parents: Vec<[f32; 2]> = Vec::with_capacity(n_parents);
    for _ in 0..100_000 {
        if parents.len() == n_parents {
            break;
        }
        let (x, y) = (rng.random_range(-lim..=lim), rng.random_range(-lim..=lim));
        if !in_park(x, y, 0.0) {
            parents.push([x, y]);
        }
    }
    if parents.len() < n_parents {
        return Err(Error::input(
            "world: `site.car_park` leaves no room for the park around it; shrink it or grow `size`",
        ));
    }
    let mut out: Vec<(Placement, AssetKind, usize)> = Vec::with_capacity(c.n_assets);
    let mut attempts = 0usize;
    while out.len() < c.n_assets {
        attempts += 1;
        if attempts > 400_000 {
            return Err(Error::input(format!(
                "world: could not place {} assets with min_spacing {} m around and {} inside a {} × {} m car park (placed {}); lower n_assets, site.inside or min_spacing",
                c.n_assets,
                c.min_spacing,
                s.inside,
                s.car_park[0],
                s.car_park[1],
                out.len()
            )));
        }
        let (x, y) = if out.len() < n_out {
            let p = parents[rng.random_range(0..n_parents)];
            let r = c.cluster_radius * rng.random::<f32>().sqrt();
            let a = rng.random_range(0.0..std::f32::consts::TAU);
            let (x, y) = (p[0] + r * a.cos(), p[1] + r * a.sin());
            if x.abs() > lim || y.abs() > lim || in_park(x, y, 0.0) {
                continue;
            }
            (x, y)
        } else {
            let m = s.island_margin;
            (rng.random_range(-(half[0] - m)..=half[0] - m), rng.random_range(-(half[1] - m)..=half[1] - m))
        };
        let d2 = |q: [f32; 2]| (q[0] - x).powi(2) + (q[1] - y).powi(2);
        if d2(c.start) < c.start_clearance.powi(2)
            || out.iter().any(|(q, _, _)| d2([q.x, q.y]) < c.min_spacing.powi(2))
        {
            continue;
        }
        let placement = Placement {
            x,
            y,
            yaw: rng.random_range(0.0..std::f32::consts::TAU),
            scale_xy: rng.random_range(c.scale_xy[0]..=c.scale_xy[1]),
            scale_z: rng.random_range(c.scale_z[0]..=c.scale_z[1]),
        };
        let (kind, models) = if rng.random::<f32>() < s.bush_share {
            (AssetKind::Bush, c.bush.models)
        } else {
            (AssetKind::Tree, c.tree.models)
        };
        out.push((placement, kind, rng.random_range(0..models)));
    }
    Ok(out)
}

/// Call `f` with every voxel of `spec` that triangle `t` may touch, a superset of those the
/// exact triangle–box test accepts: per axis the cells its bounding box overlaps, widened by
/// `tol` (voxels are closed boxes: a face on a boundary touches both sides), and along the
/// normal's largest axis only the cells of each column that the triangle's plane crosses over
/// the column's cross-section (also widened by `tol`). The widening (10⁻³ of a voxel) is far
/// above the f32 error of the test, so no voxel it accepts is left out. Without the plane's
/// bound every cell of the bounding box, one voxel wider on each side, was tested: 27 for a
/// triangle inside one voxel (a tree's triangles are mostly that small), the whole box for a
/// large slanted one.
fn shell_candidates(spec: &GridSpec<3>, t: [[f32; 3]; 3], mut f: impl FnMut([usize; 3])) {
    let (res, tol) = (spec.res as f64, 1e-3 * spec.res as f64);
    let p = t.map(|v| v.map(|x| x as f64));
    let o = spec.origin.map(|x| x as f64);
    // Cells overlapping [lo, hi] (closed, widened), clamped to the grid; None if empty.
    let cells = |k: usize, lo: f64, hi: f64| -> Option<(usize, usize)> {
        let a = (((lo - tol - o[k]) / res).floor() as i64).max(0);
        let b = (((hi + tol - o[k]) / res).floor() as i64).min(spec.shape[k] as i64 - 1);
        (a <= b).then_some((a as usize, b as usize))
    };
    let mut r = [(0usize, 0usize); 3];
    for k in 0..3 {
        let lo = p[0][k].min(p[1][k]).min(p[2][k]);
        let hi = p[0][k].max(p[1][k]).max(p[2][k]);
        match cells(k, lo, hi) {
            Some(c) => r[k] = c,
            None => return,
        }
    }
    let e1 = [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]];
    let e2 = [p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]];
    let n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
    let d = (0..3).fold(0, |m, k| if n[k].abs() > n[m].abs() { k } else { m });
    let (u, v) = ((d + 1) % 3, (d + 2) % 3);
    let w = n[0] * p[0][0] + n[1] * p[0][1] + n[2] * p[0][2];
    // A degenerate triangle (no plane): the whole box.
    let flat = n[d].abs() > 1e-12 * (e1.iter().chain(&e2).map(|x| x * x).sum::<f64>());
    for i in r[u].0..=r[u].1 {
        for j in r[v].0..=r[v].1 {
            let (mut ks, mut ke) = r[d];
            if flat {
                // The plane's coordinate along d over the column's cross-section: extreme at
                // its corners.
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for cu in [i, i + 1] {
                    for cv in [j, j + 1] {
                        let (xu, xv) = (o[u] + cu as f64 * res, o[v] + cv as f64 * res);
                        let x = (w - n[u] * xu - n[v] * xv) / n[d];
                        lo = lo.min(x);
                        hi = hi.max(x);
                    }
                }
                match cells(d, lo, hi) {
                    Some((a, b)) => (ks, ke) = (ks.max(a), ke.min(b)),
                    None => continue,
                }
            }
            for k in ks..=ke {
                let mut c = [0; 3];
                (c[u], c[v], c[d]) = (i, j, k);
                f(c);
            }
        }
    }
}
