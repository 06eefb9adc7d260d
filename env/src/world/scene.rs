//! The ray-casting scene: all assets in one parry3d `TriMesh` (its BVH does the culling), plus
//! the ground plane and the four walls, which are the inside of an axis-aligned box and are
//! intersected in closed form. A planar lidar's horizontal rays are cast against the triangles
//! that reach its height only (`Scene::slice`), and only for beams pointing at an asset
//! (`Scene::fan`).

use super::Mesh;
use crate::grid::fan::Fan;
use parry3d::math::Vec3;
use parry3d::query::{PointQuery, Ray, RayCast};
use parry3d::shape::TriMesh;
use std::sync::OnceLock;

/// Height margin of a slice or band: triangles within it of the heights are kept too, so that
/// no hit or contact the full mesh reports (parry's tests have tolerances) can be missing.
const SLICE_MARGIN: f32 = 1e-3;

/// The scene's meshes are built when first needed: a 2D task casts horizontal rays at one
/// height and tests the robot's body in a band of heights, so its episodes never need the BVH
/// of the whole mesh (most of a tree's triangles are above the band), whose build was ~3 % of
/// a 2D step (about half of what resets cost).
pub struct Scene {
    /// The world's asset mesh (the scene owns it; `World::mesh` lends it).
    mesh: Mesh,
    /// Triangle ranges of the assets (one per asset; the slice keeps a box per asset).
    parts: Vec<std::ops::Range<usize>>,
    /// All assets in one mesh (`None`: no triangle).
    full: OnceLock<Option<TriMesh>>,
    /// The triangles that reach z (± `SLICE_MARGIN`), for the first height a horizontal ray
    /// was cast at. A horizontal ray can only hit those, and the closest hit among them is the
    /// closest in the whole mesh, so a cast against the slice returns exactly what the full
    /// mesh would, with a smaller BVH to descend (a 2D lidar casts 360 rays per scan at one
    /// height).
    slice: OnceLock<Slice>,
    /// The triangles within the heights [lo, hi] (bits) of the first `clear_of` (its test
    /// heights ± the radius): only those can lie within the radius of a tested point.
    band: OnceLock<(u32, u32, Option<TriMesh>)>,
    /// Walls at x, y = ±half; the ground at z = 0.
    half: f32,
    wall_height: f32,
}

/// The triangles of the asset mesh that reach one height (see `Scene::slice`).
struct Slice {
    /// The height's bits.
    z: u32,
    /// `None`: no triangle there.
    mesh: Option<TriMesh>,
    /// Per asset with triangles in the slice, the xy bounding box of those triangles.
    boxes: Vec<([f32; 2], [f32; 2])>,
}

impl Scene {
    /// A scene whose assets are all of `mesh` (one part).
    pub fn new(mesh: &Mesh, half: f32, wall_height: f32) -> Self {
        Self::with_parts(mesh.clone(), std::iter::once(0..mesh.triangles.len()).collect(), half, wall_height)
    }

    /// A scene whose assets are the triangle ranges `parts` of `mesh` (a world's assets).
    pub fn with_parts(mesh: Mesh, parts: Vec<std::ops::Range<usize>>, half: f32, wall_height: f32) -> Self {
        Scene {
            mesh,
            parts,
            full: OnceLock::new(),
            slice: OnceLock::new(),
            band: OnceLock::new(),
            half,
            wall_height,
        }
    }

    /// The asset mesh.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// A mesh of some of the triangles (`None` if none).
    fn mesh_of(&self, tris: Vec<[u32; 3]>) -> Option<TriMesh> {
        let v = || self.mesh.vertices.iter().map(|p| Vec3::from(*p)).collect();
        (!tris.is_empty()).then(|| TriMesh::new(v(), tris).expect("asset mesh is valid"))
    }

    fn full(&self) -> Option<&TriMesh> {
        self.full.get_or_init(|| self.mesh_of(self.mesh.triangles.clone())).as_ref()
    }

    /// Whether triangle `t` reaches into the heights [lo, hi] (± `SLICE_MARGIN`).
    fn spans(&self, t: &[u32; 3], lo: f32, hi: f32) -> bool {
        let zs = t.map(|i| self.mesh.vertices[i as usize][2]);
        zs.iter().any(|&w| w <= hi + SLICE_MARGIN) && zs.iter().any(|&w| w >= lo - SLICE_MARGIN)
    }

    /// The slice, built at `z` on the first call.
    fn slice(&self, z: f32) -> &Slice {
        self.slice.get_or_init(|| {
            let mut tris = Vec::new();
            let mut boxes = Vec::new();
            for part in &self.parts {
                let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
                let before = tris.len();
                for t in self.mesh.triangles[part.clone()].iter().filter(|t| self.spans(t, z, z)) {
                    tris.push(*t);
                    for &i in t {
                        let v = self.mesh.vertices[i as usize];
                        lo = [lo[0].min(v[0]), lo[1].min(v[1])];
                        hi = [hi[0].max(v[0]), hi[1].max(v[1])];
                    }
                }
                if tris.len() > before {
                    boxes.push((lo, hi));
                }
            }
            Slice { z: z.to_bits(), mesh: self.mesh_of(tris), boxes }
        })
    }

    /// The triangles a ray from height `z` along a horizontal direction can hit: the slice at
    /// `z` if that is the slice's height, else the whole mesh.
    fn assets_at(&self, z: f32) -> Option<&TriMesh> {
        let slice = self.slice(z);
        if slice.z == z.to_bits() { slice.mesh.as_ref() } else { self.full() }
    }

    /// For horizontal rays from `o` of length up to `max`: the directions in which an asset of
    /// the slice at `o`'s height lies within `max` (`None`: no such slice, nothing to skip).
    /// For `cast_with` from the same origin: a beam pointing at no asset skips the mesh.
    pub fn fan(&self, o: [f32; 3], max: f32) -> Option<Fan> {
        let slice = self.slice(o[2]);
        if slice.z != o[2].to_bits() {
            return None;
        }
        let mut fan = Fan::new();
        for (lo, hi) in &slice.boxes {
            fan.add_box([lo[0] - o[0], lo[1] - o[1]], [hi[0] - o[0], hi[1] - o[1]], max * max);
        }
        Some(fan)
    }

    /// Distance along the unit direction `d` from `o` to the first surface, if within `max`.
    #[inline]
    pub fn cast(&self, o: [f32; 3], d: [f32; 3], max: f32) -> Option<f32> {
        self.cast_with(None, o, d, max)
    }

    /// `cast`, with `fan` = `self.fan(o, max')` for this `o` and some `max'` ≥ `max` (or
    /// `None`): the same result, the asset mesh skipped where the fan shows no asset.
    #[inline]
    pub fn cast_with(&self, fan: Option<&Fan>, o: [f32; 3], d: [f32; 3], max: f32) -> Option<f32> {
        self.cast_surface(fan, o, d, max).map(|(t, _)| t)
    }

    /// `cast_with`, also telling what the ray hit: an asset (`true`) or the ground or a
    /// wall (`false`).
    #[inline]
    pub fn cast_surface(&self, fan: Option<&Fan>, o: [f32; 3], d: [f32; 3], max: f32) -> Option<(f32, bool)> {
        let mut t = max;
        let mut hit = false;
        if d[2] < 0.0 {
            let tg = -o[2] / d[2];
            if tg < t {
                t = tg;
                hit = true;
            }
        }
        // Exit through the walls: the nearer of the x and y slabs, if below the wall top.
        let mut tw = f32::INFINITY;
        for a in 0..2 {
            if d[a] > 0.0 {
                tw = tw.min((self.half - o[a]) / d[a]);
            } else if d[a] < 0.0 {
                tw = tw.min((-self.half - o[a]) / d[a]);
            }
        }
        if tw < t && o[2] + tw * d[2] <= self.wall_height {
            t = tw;
            hit = true;
        }
        let assets = if d[2] != 0.0 {
            self.full()
        } else if fan.is_some_and(|f| f.clear(d[0], d[1], max * max)) {
            None
        } else {
            self.assets_at(o[2])
        };
        if let Some(m) = assets {
            let ray = Ray::new(Vec3::from(o), Vec3::from(d));
            if let Some(ta) = m.cast_local_ray(&ray, t, true) {
                return Some((ta, true));
            }
        }
        hit.then_some((t, false))
    }

    /// Whether a robot of `radius` standing at `p` is clear of the walls and of every asset
    /// surface, tested at the heights `zs` (the robot's body).
    pub fn clear_of(&self, p: [f32; 2], radius: f32, zs: &[f32]) -> bool {
        if p[0].abs() > self.half - radius || p[1].abs() > self.half - radius {
            return false;
        }
        let lo = zs.iter().fold(f32::INFINITY, |a, &z| a.min(z)) - radius;
        let hi = zs.iter().fold(f32::NEG_INFINITY, |a, &z| a.max(z)) + radius;
        let (blo, bhi, band) = self.band.get_or_init(|| {
            let tris = self.mesh.triangles.iter().filter(|t| self.spans(t, lo, hi)).copied().collect();
            (lo.to_bits(), hi.to_bits(), self.mesh_of(tris))
        });
        let mesh = if (*blo, *bhi) == (lo.to_bits(), hi.to_bits()) { band.as_ref() } else { self.full() };
        match mesh {
            None => true,
            Some(m) => zs.iter().all(|&z| {
                m.project_local_point_with_max_dist(Vec3::new(p[0], p[1], z), false, radius).is_none()
            }),
        }
    }
}
