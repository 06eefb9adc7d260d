//! Directions from a point in the plane, binned by angle, with the nearest of a set of boxes in
//! each: "can a ray from here in direction d reach any of them within length L?" answered
//! without tracing it. Conservative by construction (boxes are widened by `MARGIN`, their
//! angular ranges by `SLACK`), so a "no" is exact and lets a caller skip work the ray could not
//! need: the 2D map walk leaves out rays crossing settled free space only, the lidar leaves out
//! the asset mesh for beams that point at no asset.

/// Angular bins around an origin, each with the squared distance to the nearest box added that
/// covers it (∞: none).
pub struct Fan {
    near2: Vec<f32>,
    /// A box touches the origin: every direction reaches one.
    all: bool,
}

impl Fan {
    const BINS: usize = 1024;
    /// Widening of every box, metres: far above the rounding of anything tested against it
    /// (~1e-6 m at 30 m in f32).
    const MARGIN: f32 = 1e-3;
    /// Widening of every box's range of pseudo-angles (their f32 rounding is ~1e-7).
    const SLACK: f32 = 1e-4;

    /// An empty fan: no box added, every bin at +∞.
    pub fn new() -> Self {
        Fan { near2: vec![f32::INFINITY; Self::BINS], all: false }
    }

    #[inline]
    fn bin(p: f32) -> usize {
        ((p * (Self::BINS / 4) as f32) as i64).clamp(0, Self::BINS as i64 - 1) as usize
    }

    /// Add the box [x0, x1] × [y0, y1] (relative to the origin) unless it lies farther than
    /// √`reach2`.
    pub fn add_box(&mut self, lo: [f32; 2], hi: [f32; 2], reach2: f32) {
        let (x0, y0) = (lo[0] - Self::MARGIN, lo[1] - Self::MARGIN);
        let (x1, y1) = (hi[0] + Self::MARGIN, hi[1] + Self::MARGIN);
        // Distances to the box per axis (0 inside its range). Plain compares, not
        // `f32::max` (its NaN rule costs extra instructions): no NaN here.
        let gap = |a0: f32, a1: f32| {
            if a0 > 0.0 {
                a0
            } else if a1 < 0.0 {
                -a1
            } else {
                0.0
            }
        };
        let (dx, dy) = (gap(x0, x1), gap(y0, y1));
        if dx == 0.0 && dy == 0.0 {
            self.all = true;
            return;
        }
        let d2 = dx * dx + dy * dy;
        if d2 > reach2 || self.all {
            return;
        }
        let near2 = &mut self.near2;
        let mut mark = |a: f32, b: f32| {
            for v in &mut near2[Self::bin(a - Self::SLACK)..=Self::bin(b + Self::SLACK)] {
                // Not `f32::min` (its NaN rule keeps the loop scalar): no NaN here.
                *v = if d2 < *v { d2 } else { *v };
            }
        };
        if x1 > 0.0 && y0 <= 0.0 && y1 >= 0.0 {
            // Across the +x axis (x0 > 0 here), where the pseudo-angle wraps from 4 to 0.
            mark(0.0, pseudo_angle(x0, y1));
            mark(pseudo_angle(x0, y0), 4.0);
        } else {
            // A convex set off the wrap: its angles span those of its corners.
            let pa = [[x0, y0], [x1, y0], [x0, y1], [x1, y1]].map(|[x, y]| pseudo_angle(x, y));
            let (a, b) = pa
                .iter()
                .fold((4.0f32, 0.0f32), |(a, b), &p| (if p < a { p } else { a }, if p > b { p } else { b }));
            mark(a, b);
            // Slack across the wrap: a box just above or below the +x axis.
            if a - Self::SLACK < 0.0 || b + Self::SLACK >= 4.0 {
                mark(0.0, 0.0);
                mark(4.0, 4.0);
            }
        }
    }

    /// Whether a ray from the origin along (x, y) (not normalized) with squared length `len2`
    /// reaches no box (false for a zero direction).
    #[inline]
    pub fn clear(&self, x: f32, y: f32, len2: f32) -> bool {
        len2 < self.near2(x, y)
    }

    /// The squared distance along the ray from the origin in direction (x, y) (not normalized)
    /// within which it reaches no box: ∞ if it reaches none, 0 for a zero direction.
    #[inline]
    pub fn near2(&self, x: f32, y: f32) -> f32 {
        if self.all || (x == 0.0 && y == 0.0) {
            return 0.0;
        }
        self.near2[Self::bin(pseudo_angle(x, y))]
    }
}

impl Default for Fan {
    fn default() -> Self {
        Self::new()
    }
}

/// A monotone stand-in for the angle of (x, y) ≠ 0 in [0, 2π) without trigonometry: the
/// "diamond angle" in [0, 4), 0 along +x, 1 along +y, 2 along −x, 3 along −y.
#[inline]
pub fn pseudo_angle(x: f32, y: f32) -> f32 {
    if y >= 0.0 {
        if x >= 0.0 { y / (x + y) } else { 1.0 - x / (y - x) }
    } else if x < 0.0 {
        2.0 - y / (-x - y)
    } else {
        3.0 + x / (x - y)
    }
}
