//! `render()`: the map's ground projection (unknown grey, free white, occupied black, the 1 m
//! lethal cells tinted) beside the predicted-quality heatmap, both with the trajectory (blue)
//! and the robot (red).

use super::ExploreEnv;
use crate::grid::Cell;
use image::{Rgb, RgbImage};

/// One image pixel per map cell in both panels (2D: 1,208 × 600 for a 60 m world).
pub fn render<const D: usize>(env: &ExploreEnv<D>) -> RgbImage {
    let Some(e) = &env.ep else {
        return RgbImage::from_pixel(64, 64, Rgb([128, 128, 128]));
    };
    let fine = &e.view.fine;
    let [fx, fy] = fine.spec.shape;
    let k = (e.view.spec.res / fine.spec.res).round() as usize;
    // x to the right, y up; the two panels side by side with an 8-pixel gap.
    let mut img = RgbImage::new(2 * fx as u32 + 8, fy as u32);
    let put = |img: &mut RgbImage, panel: u32, a: usize, b: usize, c: Rgb<u8>| {
        let (x, y) = (panel * (fx as u32 + 8) + a as u32, (fy - 1 - b) as u32);
        img.put_pixel(x, y, c);
    };
    // One colour per 1 m cell, not per pixel.
    let heat: Vec<Rgb<u8>> = e.heat.values().iter().map(|&v| heat_color(v)).collect();
    for a in 0..fx {
        for b in 0..fy {
            let coarse = e.view.spec.linear([a / k, b / k]);
            let mut c = match fine.data[a * fy + b] {
                Cell::Unknown => Rgb([150, 150, 150]),
                Cell::Free => Rgb([255, 255, 255]),
                Cell::Occupied => Rgb([0, 0, 0]),
            };
            if e.view.cells[coarse] == Cell::Occupied && c != Rgb([0, 0, 0]) {
                c = Rgb([c[0], c[1] / 2 + 60, c[2] / 2 + 60]);
            }
            put(&mut img, 0, a, b, c);
            put(&mut img, 1, a, b, heat[coarse]);
        }
    }
    let centre = |cell: [usize; 2]| [cell[0] * k + k / 2, cell[1] * k + k / 2];
    for w in e.trail.windows(2) {
        let (p, q) = (centre(w[0]), centre(w[1]));
        for s in 0..=k {
            let a = p[0] as f32 + (q[0] as f32 - p[0] as f32) * s as f32 / k as f32;
            let b = p[1] as f32 + (q[1] as f32 - p[1] as f32) * s as f32 / k as f32;
            // Three pixels wide, so that the path stays visible in a half-size recording.
            for (da, db) in [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)] {
                let (a, b) = (a as i64 + da, b as i64 + db);
                if a >= 0 && b >= 0 && (a as usize) < fx && (b as usize) < fy {
                    for panel in 0..2 {
                        put(&mut img, panel, a as usize, b as usize, Rgb([40, 90, 230]));
                    }
                }
            }
        }
    }
    let r = centre(e.cell);
    let rad = (k / 3).max(1) as i64;
    for da in -rad..=rad {
        for db in -rad..=rad {
            let (a, b) = (r[0] as i64 + da, r[1] as i64 + db);
            if a >= 0 && b >= 0 && (a as usize) < fx && (b as usize) < fy {
                for panel in 0..2 {
                    put(&mut img, panel, a as usize, b as usize, Rgb([230, 30, 30]));
                }
            }
        }
    }
    img
}

/// A dark-blue → yellow ramp for predicted quality in [0, 1].
fn heat_color(v: f32) -> Rgb<u8> {
    let t = v.clamp(0.0, 1.0);
    let lerp = |a: f32, b: f32| (a + (b - a) * t).round() as u8;
    Rgb([lerp(20.0, 250.0), lerp(20.0, 230.0), lerp(80.0, 40.0)])
}
