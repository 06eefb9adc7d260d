//! A terrestrial laser scanner survey of a simulated site (SPEC §12.5; thesis §3.2.2: a Leica
//! TS60 at 0.05° from three stations): the reference cloud `sylva assess --reference` reads.
//! The scanner is a lidar preset (configs/lidars/tls-ts60.toml): `channels` elevations over its
//! vertical field of view, `azimuth_samples` over 360°. Only asset returns are kept, the
//! surfaces `gt.npy` holds: the ground and the world's boundary walls are left out.

use super::LidarConfig;
use crate::error::{Error, Result};
use crate::world::Scene;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Station positions for an `n`-station survey of a square world of half side `half`: one at
/// the centre for `n` = 1, else evenly on the circle of radius `half / 2` (the first at +x),
/// each moved to the nearest spot (searched on a 0.25 m lattice out to 5 m) where a tripod of
/// 0.3 m radius is clear of every asset from the ground to `height` + 0.2 m.
pub fn stations(scene: &Scene, half: f32, n: usize, height: f32) -> Result<Vec<[f32; 3]>> {
    let zs = [0.1, height / 2.0, height, height + 0.2];
    (0..n)
        .map(|k| {
            let target = if n == 1 {
                [0.0, 0.0]
            } else {
                let a = k as f32 * std::f32::consts::TAU / n as f32;
                [half / 2.0 * a.cos(), half / 2.0 * a.sin()]
            };
            let mut spots: Vec<(i32, i32)> =
                (-20..=20).flat_map(|i| (-20..=20).map(move |j| (i, j))).collect();
            spots.sort_by_key(|&(i, j)| (i * i + j * j, i, j));
            spots
                .iter()
                .map(|&(i, j)| [target[0] + 0.25 * i as f32, target[1] + 0.25 * j as f32])
                .find(|&p| scene.clear_of(p, 0.3, &zs))
                .map(|p| [p[0], p[1], height])
                .ok_or_else(|| {
                    Error::input(format!(
                        "--tls {n}: no clear spot for station {} within 5 m of ({:.1}, {:.1})",
                        k + 1,
                        target[0],
                        target[1]
                    ))
                })
        })
        .collect()
}

/// The asset returns of a scan from each of `stations` (map frame, the scanner's optical
/// centre) with `tls`'s beam pattern and range noise, station by station, elevation by
/// elevation. Directions are made per row rather than stored (a 0.05° pattern has 19 M
/// beams); each row draws its noise from its own stream of `seed`, so the cloud does not depend
/// on the thread count.
pub fn survey(scene: &Scene, tls: &LidarConfig, stations: &[[f32; 3]], seed: u64) -> Vec<[f32; 3]> {
    let rows = tls.channels;
    let cols = tls.azimuth_samples;
    let mut out = Vec::new();
    for (s, o) in stations.iter().enumerate() {
        let per_row: Vec<Vec<[f32; 3]>> = (0..rows)
            .into_par_iter()
            .map(|r| {
                let t = if rows == 1 { 0.0 } else { r as f32 / (rows - 1) as f32 };
                let el = (tls.fov_min_deg + t * (tls.fov_max_deg - tls.fov_min_deg)).to_radians();
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream((s * rows + r) as u64);
                let (se, ce) = el.sin_cos();
                let mut pts = Vec::new();
                for c in 0..cols {
                    let az = c as f32 * std::f32::consts::TAU / cols as f32;
                    let d = [ce * az.cos(), ce * az.sin(), se];
                    if let Some((r0, true)) = scene.cast_surface(None, *o, d, tls.max_range)
                        && r0 > tls.min_range
                    {
                        let r = tls.range_noise.apply(r0, tls.min_range, &mut rng);
                        pts.push([o[0] + r * d[0], o[1] + r * d[1], o[2] + r * d[2]]);
                    }
                }
                pts
            })
            .collect();
        out.extend(per_row.into_iter().flatten());
    }
    out
}
