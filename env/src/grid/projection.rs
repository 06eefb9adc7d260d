//! Ground-plane projection of a map, inflated costmap, frontiers, discovered ratio (SPEC §3).

use super::{Cell2, Grid, GridSpec, MapConfig, OccupancyMap, ground_spec};

/// Ternary state of a ground cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Cell {
    /// Not observed (in 2D also a pixel observed back to p = 0.5).
    Unknown = 0,
    /// Observed and not occupied.
    Free = 1,
    /// The column holds an occupied voxel (p > 0.5) in the obstacle band; in 2D, the pixel is
    /// occupied (SPEC §3).
    Occupied = 2,
}

/// A 2D grid of ternary cells: the planning view of a map.
pub type TernaryGrid = Grid<Cell, 2>;

/// The 8-neighbourhood offsets.
pub const NEIGHBOURS8: [(i64, i64); 8] =
    [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)];

impl TernaryGrid {
    /// Ground projection of a 3D map: occupied if a voxel in [band_min, robot_height) is
    /// occupied (p > 0.5), free if any voxel of the column below robot height was observed,
    /// unknown otherwise.
    pub fn from_map3(map: &OccupancyMap<3>, cfg: &MapConfig) -> Self {
        let spec = ground_spec(&map.spec);
        let band = ground_band(map, cfg);
        Grid::from_fn(spec, |c| {
            let [i, j] = spec.unlinear(c);
            ground_cell(map, i, j, band)
        })
    }

    /// A 2D map is its own projection.
    pub fn from_map2(map: &OccupancyMap<2>) -> Self {
        Grid::from_fn(map.spec, |c| {
            let [i, j] = map.spec.unlinear(c);
            ground_cell(map, i, j, [0, 0])
        })
    }

    /// Cells within `radius` metres (centre to centre) of an occupied cell: the robot's centre
    /// may not enter them.
    pub fn inflate(&self, radius: f32) -> Grid<bool, 2> {
        let spec = self.spec;
        let mut out = Grid::filled(spec, false);
        let r = (radius / spec.res).floor() as i64;
        let r2 = (radius / spec.res) * (radius / spec.res);
        let offsets: Vec<(i64, i64)> = (-r..=r)
            .flat_map(|di| (-r..=r).map(move |dj| (di, dj)))
            .filter(|&(di, dj)| ((di * di + dj * dj) as f32) <= r2 + 1e-4)
            .collect();
        let [nx, ny] = spec.shape.map(|v| v as i64);
        for i in 0..nx {
            for j in 0..ny {
                if self.data[spec.linear([i as usize, j as usize])] != Cell::Occupied {
                    continue;
                }
                for &(di, dj) in &offsets {
                    let (a, b) = (i + di, j + dj);
                    if a >= 0 && b >= 0 && a < nx && b < ny {
                        out.data[spec.linear([a as usize, b as usize])] = true;
                    }
                }
            }
        }
        out
    }

    /// Frontier cells: known free with at least one unknown 8-neighbour (cells outside the grid
    /// are not unknown: nothing lies beyond the world's walls).
    pub fn frontiers(&self) -> Vec<Cell2> {
        let spec = self.spec;
        let [nx, ny] = spec.shape.map(|v| v as i64);
        let mut out = Vec::new();
        for i in 0..nx {
            for j in 0..ny {
                if self.data[spec.linear([i as usize, j as usize])] != Cell::Free {
                    continue;
                }
                let unknown_near = NEIGHBOURS8.iter().any(|&(di, dj)| {
                    let (a, b) = (i + di, j + dj);
                    a >= 0
                        && b >= 0
                        && a < nx
                        && b < ny
                        && self.data[spec.linear([a as usize, b as usize])] == Cell::Unknown
                });
                if unknown_near {
                    out.push([i as usize, j as usize]);
                }
            }
        }
        out
    }

    /// Share of the cells whose centres lie in the box `roi` ([xmin, ymin], [xmax, ymax]) that
    /// are known (free or occupied): the discovered ratio.
    pub fn discovered_ratio(&self, roi: ([f32; 2], [f32; 2])) -> f64 {
        let (mut known, mut total) = (0usize, 0usize);
        for (i, c) in self.data.iter().enumerate() {
            let p = self.spec.centre(self.spec.unlinear(i));
            if p[0] >= roi.0[0] && p[0] < roi.1[0] && p[1] >= roi.0[1] && p[1] < roi.1[1] {
                total += 1;
                known += (*c != Cell::Unknown) as usize;
            }
        }
        if total == 0 { 0.0 } else { known as f64 / total as f64 }
    }
}

/// The layers [band_min, robot_height) of a 3D map's obstacle band and the top of its known
/// test, `[k_band, k_top)` (SPEC §3); unused in 2D.
pub fn ground_band<const D: usize>(map: &OccupancyMap<D>, cfg: &MapConfig) -> [usize; 2] {
    if D < 3 {
        return [0, 0];
    }
    [layer_at(&map.spec, cfg.band_min), layer_at(&map.spec, cfg.robot_height)]
}

/// The first layer of a 3D grid whose voxels lie at or above height `z` (the layer boundary
/// nearest to z, within [0, the grid's layers]): the layers below it are `0..layer_at(z)`.
pub fn layer_at<const D: usize>(spec: &GridSpec<D>, z: f32) -> usize {
    (((z - spec.origin[2]) / spec.res).round().max(0.0) as usize).min(spec.shape[2])
}

/// The ground projection's state of cell (i, j) of a map (SPEC §3): in 3D, occupied if a voxel
/// of the column in layers `band` is occupied (log-odds > 0), free if any voxel below the top
/// of the band is known; in 2D the pixel's own state (a known pixel at log-odds 0 is unknown).
/// The one rule of `TernaryGrid::from_map3`/`from_map2` and of the RL env's incremental view.
#[inline]
pub fn ground_cell<const D: usize>(map: &OccupancyMap<D>, i: usize, j: usize, band: [usize; 2]) -> Cell {
    if D == 2 {
        let c: [usize; D] = std::array::from_fn(|a| [i, j][a]);
        return match map.observed_at(c) {
            Some(l) if l > 0 => Cell::Occupied,
            Some(l) if l < 0 => Cell::Free,
            _ => Cell::Unknown,
        };
    }
    let mut known = false;
    for k in 0..band[1] {
        let c: [usize; D] = std::array::from_fn(|a| [i, j, k][a]);
        if let Some(l) = map.observed_at(c) {
            known = true;
            if k >= band[0] && l > 0 {
                return Cell::Occupied;
            }
        }
    }
    if known { Cell::Free } else { Cell::Unknown }
}

/// Cell of a point in a 2D spec, if inside.
pub fn cell_at(spec: &GridSpec<2>, p: [f32; 2]) -> Option<Cell2> {
    let c = spec.cell_of(p);
    spec.contains_cell(c).then(|| c.map(|v| v as usize))
}
