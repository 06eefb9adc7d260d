//! Triangle meshes of the assets (SPEC §1): box, cross, helicoid, and the transform that places
//! them. Meshes are open at the bottom: a face lying on the ground is never seen and would put
//! the ground layer into the ground truth.

/// An indexed triangle mesh.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Vertex positions, metres.
    pub vertices: Vec<[f32; 3]>,
    /// Triangles as indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    fn vertex(&mut self, p: [f32; 3]) -> u32 {
        self.vertices.push(p);
        (self.vertices.len() - 1) as u32
    }

    fn quad(&mut self, a: u32, b: u32, c: u32, d: u32) {
        self.triangles.push([a, b, c]);
        self.triangles.push([a, c, d]);
    }

    /// Append `other` transformed by scale (sxy, sxy, sz), then yaw, then translation.
    pub fn append_transformed(&mut self, other: &Mesh, t: &Placement) {
        let base = self.vertices.len() as u32;
        let (s, c) = t.yaw.sin_cos();
        for v in &other.vertices {
            let (x, y, z) = (v[0] * t.scale_xy, v[1] * t.scale_xy, v[2] * t.scale_z);
            self.vertices.push([t.x + c * x - s * y, t.y + s * x + c * y, z]);
        }
        self.triangles.extend(other.triangles.iter().map(|tr| tr.map(|i| i + base)));
    }

    /// Axis-aligned bounding box of the vertices as (min, max) corners; (+∞, −∞) for an empty mesh.
    pub fn aabb(&self) -> ([f32; 3], [f32; 3]) {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for v in &self.vertices {
            for a in 0..3 {
                lo[a] = lo[a].min(v[a]);
                hi[a] = hi[a].max(v[a]);
            }
        }
        (lo, hi)
    }
}

/// Where an asset stands: ground position, yaw, and scale factors.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Placement {
    /// Ground position of the asset's centre along x, metres.
    pub x: f32,
    /// Ground position of the asset's centre along y, metres.
    pub y: f32,
    /// Rotation about +z, radians (SPEC §1: uniform in [0, 2π)).
    pub yaw: f32,
    /// Horizontal scale factor (SPEC §1: uniform in [0.7, 1.3]).
    pub scale_xy: f32,
    /// Vertical scale factor (SPEC §1: uniform in [0.7, 1.3]).
    pub scale_z: f32,
}

/// A vertical prism over a polygon that is star-shaped from its centre (0, 0): caps are fans.
/// Only the top cap is built (open bottom).
pub fn extrude(outline: &[[f32; 2]], height: f32) -> Mesh {
    let mut m = Mesh::default();
    let n = outline.len() as u32;
    for p in outline {
        m.vertex([p[0], p[1], 0.0]);
    }
    for p in outline {
        m.vertex([p[0], p[1], height]);
    }
    let top = m.vertex([0.0, 0.0, height]);
    for i in 0..n {
        let j = (i + 1) % n;
        m.quad(i, j, n + j, n + i);
        m.triangles.push([top, n + i, n + j]);
    }
    m
}

/// `rect`: a box with footprint `sx × sy`, height `sz`, resting on the ground.
pub fn rect(sx: f32, sy: f32, sz: f32) -> Mesh {
    let (hx, hy) = (sx / 2.0, sy / 2.0);
    extrude(&[[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]], sz)
}

/// `cross`: the union of two perpendicular boxes `length × width × height` sharing a vertical
/// axis, meshed as one plus-shaped prism (no faces inside the solid).
pub fn cross(length: f32, width: f32, height: f32) -> Mesh {
    let (l, w) = (length / 2.0, width / 2.0);
    let outline = [
        [l, -w],
        [l, w],
        [w, w],
        [w, l],
        [-w, l],
        [-w, w],
        [-l, w],
        [-l, -w],
        [-w, -w],
        [-w, -l],
        [w, -l],
        [w, -w],
    ];
    extrude(&outline, height)
}

/// Parameters of the `helicoid` asset (SPEC §1).
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HelicoidParams {
    /// Turns of the ramp (SPEC §1: ≥ 2; default 2.5).
    pub turns: f32,
    /// Outer radius of the ramp, metres (SPEC §1: 1 m).
    pub outer_radius: f32,
    /// Vertical thickness of the ramp, metres (SPEC §1: 0.1 m).
    pub thickness: f32,
    /// Total height: the cone's apex and the ramp's top, metres (SPEC §1: 2.5 m).
    pub height: f32,
    /// Base radius of the central cone, metres (SPEC §1: 0.3 m).
    pub cone_radius: f32,
    /// Mesh samples per turn of the ramp.
    pub samples_per_turn: usize,
}

impl Default for HelicoidParams {
    fn default() -> Self {
        HelicoidParams {
            turns: 2.5,
            outer_radius: 1.0,
            thickness: 0.1,
            height: 2.5,
            cone_radius: 0.3,
            samples_per_turn: 32,
        }
    }
}

/// `helicoid`: a helical ramp wound around a cone; occludes in xy and in z.
pub fn helicoid(p: &HelicoidParams) -> Mesh {
    let mut m = Mesh::default();
    // The cone, open at its base.
    let seg = 16u32;
    let apex = m.vertex([0.0, 0.0, p.height]);
    let ring: Vec<u32> = (0..seg)
        .map(|i| {
            let a = i as f32 * std::f32::consts::TAU / seg as f32;
            m.vertex([p.cone_radius * a.cos(), p.cone_radius * a.sin(), 0.0])
        })
        .collect();
    for i in 0..seg as usize {
        m.triangles.push([ring[i], ring[(i + 1) % seg as usize], apex]);
    }
    // The ramp: a rectangle (radial × vertical) swept along the helix.
    let n = (p.turns * p.samples_per_turn as f32).ceil() as usize;
    let rise = p.height - p.thickness;
    let mut rings = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let s = k as f32 / n as f32;
        let phi = s * p.turns * std::f32::consts::TAU;
        let zb = s * rise;
        let r_in = (p.cone_radius * (1.0 - zb / p.height)).max(0.01);
        let (sn, cs) = phi.sin_cos();
        let at = |r: f32, z: f32| [r * cs, r * sn, z];
        rings.push([
            m.vertex(at(r_in, zb)),
            m.vertex(at(p.outer_radius, zb)),
            m.vertex(at(p.outer_radius, zb + p.thickness)),
            m.vertex(at(r_in, zb + p.thickness)),
        ]);
    }
    for k in 0..n {
        let (a, b) = (rings[k], rings[k + 1]);
        for f in 0..4 {
            let g = (f + 1) % 4;
            m.quad(a[f], a[g], b[g], b[f]);
        }
    }
    let (first, last) = (rings[0], rings[n]);
    m.quad(first[0], first[3], first[2], first[1]);
    m.quad(last[0], last[1], last[2], last[3]);
    m
}

/// A tapered tube (frustum side) from `a` (radius `ra`) to `b` (radius `rb`), `sides` facets.
pub fn tube(m: &mut Mesh, a: [f32; 3], b: [f32; 3], ra: f32, rb: f32, sides: usize) {
    let axis = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let len = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    if len <= 1e-6 {
        return;
    }
    let w = axis.map(|v| v / len);
    // Any unit vector orthogonal to w, then the third by cross product.
    let h = if w[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let u = normalize(cross3(w, h));
    let v = cross3(w, u);
    let base = m.vertices.len() as u32;
    for (c, r) in [(a, ra), (b, rb)] {
        for i in 0..sides {
            let t = i as f32 * std::f32::consts::TAU / sides as f32;
            let (s, cs) = t.sin_cos();
            m.vertices.push(std::array::from_fn(|k| c[k] + r * (cs * u[k] + s * v[k])));
        }
    }
    let s = sides as u32;
    for i in 0..s {
        let j = (i + 1) % s;
        m.quad(base + i, base + j, base + s + j, base + s + i);
    }
}

/// Cross product a × b.
pub fn cross3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// `a` scaled to unit length (returned unchanged if it is zero).
pub fn normalize(a: [f32; 3]) -> [f32; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if n > 0.0 { a.map(|v| v / n) } else { a }
}
