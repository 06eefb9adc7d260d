//! The region of interest (SPEC §1): the world's interior, every 1 m cuboid but the outer ring
//! along the walls. The quality measures (Q, `qroi`), the discovered ratio and the studies all
//! take it from here.

use crate::grid::GridSpec;

/// The region of interest of one cuboid grid (the viewpoint-statistics grid): cuboid columns
/// `1..nx-1` × `1..ny-1`, every layer of a 3D grid (SPEC §1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Roi {
    /// Cuboid columns of the grid along x and y (the ring included).
    counts: [usize; 2],
    /// The region's ground box in metres, `[lo, hi)`.
    lo: [f32; 2],
    hi: [f32; 2],
}

impl Roi {
    /// The region of a cuboid grid (1 m cells; only the first two axes matter).
    pub fn new<const D: usize>(cuboids: &GridSpec<D>) -> Roi {
        let g = cuboids.ground();
        Roi {
            counts: g.shape,
            lo: [0, 1].map(|a| g.origin[a] + g.res),
            hi: [0, 1].map(|a| g.origin[a] + g.res * (g.shape[a] as f32 - 1.0)),
        }
    }

    /// The region of a grid of `counts` cuboids when only indices matter (origin and size are
    /// taken as 0 and 1 m).
    pub fn of_counts<const D: usize>(counts: [usize; D]) -> Roi {
        Roi::new(&GridSpec::new([0.0; D], 1.0, counts))
    }

    /// Whether cuboid `c` (an index of the cuboid grid) lies in the region.
    pub fn contains<const D: usize>(&self, c: &[usize; D]) -> bool {
        c[0] >= 1 && c[1] >= 1 && c[0] + 1 < self.counts[0] && c[1] + 1 < self.counts[1]
    }

    /// The region as a cuboid filter (what `QTracker` and `quality::evaluate` take).
    pub fn filter<const D: usize>(self) -> impl Fn(&[usize; D]) -> bool {
        move |c| self.contains(c)
    }

    /// Cuboid columns in the region (ground cells of 1 m).
    pub fn columns(&self) -> usize {
        self.counts[0].saturating_sub(2) * self.counts[1].saturating_sub(2)
    }

    /// The region's ground box in metres, `([xmin, ymin], [xmax, ymax])`, half-open.
    pub fn ground_box(&self) -> ([f32; 2], [f32; 2]) {
        (self.lo, self.hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_is_excluded() {
        let r = Roi::new(&GridSpec::new([-10.0, -10.0, 0.0], 1.0, [20, 20, 3]));
        assert_eq!(r.ground_box(), ([-9.0, -9.0], [9.0, 9.0]));
        assert_eq!(r.columns(), 18 * 18);
        assert!(r.contains(&[1, 1, 2]) && r.contains(&[18, 18, 0]));
        assert!(!r.contains(&[0, 5, 1]) && !r.contains(&[19, 5, 1]) && !r.contains(&[5, 19, 0]));
        let brute = (0..20).flat_map(|i| (0..20).map(move |j| [i, j])).filter(|c| r.contains(c)).count();
        assert_eq!(brute, r.columns());
        assert_eq!(Roi::of_counts([2, 7]).columns(), 0);
    }
}
