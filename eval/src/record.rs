//! Episode recordings (`sylva eval --task … --record N`): the env's render frames (the robot's
//! map with its trajectory beside the predicted-quality heatmap, `Env::render`) as an animated
//! GIF, with the policy, step, reward, return, discovered ratio and Q written above each frame.

use crate::task::StepRec;
use image::RgbImage;
use plotters::prelude::*;
use std::path::Path;
use sylva_env::error::{Error, Result};
use sylva_env::io::write_atomic;

/// Frames kept per episode at most: every k-th step is drawn, k = ⌈max_steps / MAX_FRAMES⌉,
/// and the last step always (a 300-step episode: 75 frames, about 2–3 MB).
pub const MAX_FRAMES: usize = 75;
/// Height of the text band above each frame, pixels.
const BAND: usize = 40;
/// Frame time, hundredths of a second (the last frame is held 2 s).
const DELAY: u16 = 12;

/// An episode's GIF, encoded frame by frame as the episode runs.
pub struct Recorder {
    title: String,
    every: usize,
    max_steps: usize,
    size: Option<(usize, usize)>,
    ret: f64,
    encoder: Option<gif::Encoder<Vec<u8>>>,
    scene: Option<crate::scene::Scene>,
    /// Steps whose state to record (`--record-states`), and those recorded.
    pub(crate) state_steps: Vec<usize>,
    pub(crate) states: Vec<(crate::states::Captured, Vec<usize>)>,
}

impl Recorder {
    /// A recording titled `title` (the policy and episode) of an episode of at most
    /// `max_steps` steps.
    pub fn new(title: String, max_steps: usize) -> Recorder {
        Recorder {
            title,
            every: max_steps.div_ceil(MAX_FRAMES).max(1),
            max_steps,
            size: None,
            ret: 0.0,
            encoder: None,
            scene: None,
            state_steps: Vec::new(),
            states: Vec::new(),
        }
    }

    /// Also record the state of the episode at each step of `steps` (`--record-states`).
    pub fn with_states(mut self, steps: &[usize]) -> Recorder {
        self.state_steps = steps.to_vec();
        self
    }

    /// Count step `rec`, and when it is one of the kept steps or `last`, add its frame: the
    /// env's render, which `render` draws only then.
    pub fn frame(&mut self, rec: &StepRec, last: bool, render: impl FnOnce() -> RgbImage) -> Result<()> {
        self.ret += rec.reward;
        if !(rec.step.is_multiple_of(self.every) || last) {
            return Ok(());
        }
        let img = render();
        // Half size (2 × 2 means): a 60 m world's frame is 604 × 300 pixels.
        let (w, h) = ((img.width() as usize / 2).max(1), (img.height() as usize / 2).max(1));
        let (fw, fh) = (w, h + BAND);
        if *self.size.get_or_insert((fw, fh)) != (fw, fh) {
            return Err(Error::input("recording: the frame size changed within an episode"));
        }
        let mut buf = vec![255u8; fw * fh * 3];
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let s: u32 = [(0, 0), (1, 0), (0, 1), (1, 1)]
                        .iter()
                        .map(|(dx, dy)| {
                            let (sx, sy) = (
                                (2 * x + dx).min(img.width() as usize - 1),
                                (2 * y + dy).min(img.height() as usize - 1),
                            );
                            img.get_pixel(sx as u32, sy as u32)[c] as u32
                        })
                        .sum();
                    buf[((y + BAND) * fw + x) * 3 + c] = ((s + 2) / 4) as u8;
                }
            }
        }
        let stats = format!(
            "step {}/{}   reward {:+.3}   return {:.2}   discovered {:.1} %   Q {:.3}",
            rec.step,
            self.max_steps,
            rec.reward,
            self.ret,
            100.0 * rec.discovered,
            rec.q
        );
        crate::plot::init_font();
        {
            let root = BitMapBackend::with_buffer(&mut buf, (fw as u32, fh as u32)).into_drawing_area();
            let font = ("sans-serif", 14).into_font().color(&BLACK);
            let draw = |e: DrawingAreaErrorKind<_>| {
                Error::io("drawing a recording".to_string(), std::io::Error::other(e.to_string()))
            };
            root.draw_text(&self.title, &font, (6, 3)).map_err(draw)?;
            root.draw_text(&stats, &font, (6, 21)).map_err(draw)?;
            root.present().map_err(draw)?;
        }
        let enc = match &mut self.encoder {
            Some(e) => e,
            None => {
                let mut e = gif::Encoder::new(Vec::new(), fw as u16, fh as u16, &[]).map_err(gif_err)?;
                e.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
                self.encoder.insert(e)
            }
        };
        let (palette, indices) = quantize(&buf);
        let mut f = gif::Frame::from_palette_pixels(fw as u16, fh as u16, indices, palette, None);
        f.delay = if last { 200 } else { DELAY };
        enc.write_frame(&f).map_err(gif_err)
    }

    /// The episode's final map, for the 3D viewer: the recording's title, the map, its ground
    /// truth `gt` (the evaluator's, 0/1 on the map's grid), the cuboid quality measured and
    /// predicted by `pred`, and the episode's figures.
    pub fn end<const D: usize>(
        &mut self,
        ep: &sylva_env::rl::Episode<D>,
        gt: &sylva_env::grid::Grid<f32, D>,
        pred: &sylva_env::predictor::Predictor,
    ) {
        let sim = ep.sim();
        let (measured, predicted) = crate::scene::fields(sim, gt, pred);
        let last = ep.step();
        let facts = [("steps", last as f64), ("return", self.ret), ("discovered", ep.view().discovered())];
        let facts = facts.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
        self.scene =
            Some(crate::scene::Scene::new(self.title.clone(), sim, gt, (&measured, &predicted), facts));
    }

    /// Write the GIF to `stem.gif`, the final map (`end`) to `stem.scene.json` and each
    /// recorded state to the folder `stem-stepT`, atomically; nothing for what was not added.
    pub fn save(self, stem: &Path) -> Result<()> {
        let with =
            |ext: &str| stem.with_file_name(format!("{}.{ext}", stem.file_name().unwrap().to_string_lossy()));
        if let Some(enc) = self.encoder {
            let bytes = enc.into_inner().map_err(gif_err)?;
            write_atomic(&with("gif"), |w| std::io::Write::write_all(w, &bytes))?;
        }
        if let Some(scene) = self.scene {
            scene.save(&with("scene.json"))?;
        }
        for (state, shape) in &self.states {
            let name = format!("{}-step{}", stem.file_name().unwrap().to_string_lossy(), state.step());
            state.save(&stem.with_file_name(name), shape)?;
        }
        Ok(())
    }
}

/// A frame's 256-colour palette (NeuQuant, deterministic) and its pixels' indices. A frame
/// holds few distinct colours, so each is looked up in the palette once.
fn quantize(rgb: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let rgba: Vec<u8> = rgb.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect();
    let nq = color_quant::NeuQuant::new(30, 256, &rgba);
    let mut seen: std::collections::HashMap<[u8; 3], u8> = Default::default();
    let indices = rgb
        .chunks_exact(3)
        .map(|p| {
            *seen.entry([p[0], p[1], p[2]]).or_insert_with(|| nq.index_of(&[p[0], p[1], p[2], 255]) as u8)
        })
        .collect();
    (nq.color_map_rgb(), indices)
}

fn gif_err(e: gif::EncodingError) -> Error {
    Error::io("encoding a recording".to_string(), std::io::Error::other(e))
}

/// File stems for the recordings of `names` (distinct policy names): `muzero:DIR` becomes
/// `muzero-<DIR's last component>`, any other character than letters, digits, `-`, `_`, `+`
/// and `.` becomes `_`, and a stem that two policies would share gets the policy's index.
pub fn file_stems(names: &[String]) -> Vec<String> {
    let stem = |name: &str| -> String {
        let short = match name.split_once(':') {
            Some((kind, path)) => {
                let last = Path::new(path)
                    .file_name()
                    .map_or(path.to_string(), |n| n.to_string_lossy().into_owned());
                format!("{kind}-{last}")
            }
            None => name.to_string(),
        };
        short.chars().map(|c| if c.is_ascii_alphanumeric() || "-_+.".contains(c) { c } else { '_' }).collect()
    };
    let stems: Vec<String> = names.iter().map(|n| stem(n)).collect();
    stems
        .iter()
        .enumerate()
        .map(
            |(i, s)| {
                if stems.iter().filter(|t| *t == s).count() > 1 { format!("{s}-{i}") } else { s.clone() }
            },
        )
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stems_are_short_safe_and_distinct() {
        let names: Vec<String> = [
            "closest-frontier",
            "muzero:/a/b/quality-2d",
            "muzero+recovery:policies/quality-2d",
            "muzero:c/quality-2d",
            "x y",
        ]
        .map(String::from)
        .to_vec();
        assert_eq!(
            file_stems(&names),
            [
                "closest-frontier",
                "muzero-quality-2d-1",
                "muzero+recovery-quality-2d",
                "muzero-quality-2d-3",
                "x_y"
            ]
        );
    }
}
