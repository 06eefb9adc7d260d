//! PNG figures with plotters' bitmap backend. The font (DejaVu Sans, permissively licensed) is
//! compiled in, so plotting needs no system fontconfig.

use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;
use sylva_env::error::{Error, Result};

static FONT: Once = Once::new();

/// Register the embedded font once per process.
pub fn init_font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .ok()
            .expect("embedded font is valid");
    });
}

/// Turns a plotting error into an I/O error that names the figure `what` (for `map_err`).
pub fn err<E: std::fmt::Display>(what: &Path) -> impl FnOnce(E) -> Error + '_ {
    move |e| Error::io(format!("plotting {}", what.display()), std::io::Error::other(e.to_string()))
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The legend box every figure uses (top right).
fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, path: &Path) -> Result<()> {
    legend_at(chart, path, SeriesLabelPosition::UpperRight)
}

/// The legend box at `pos`.
fn legend_at<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, path: &Path, pos: SeriesLabelPosition) -> Result<()> {
    chart
        .configure_series_labels()
        .position(pos)
        .label_font(("sans-serif", 10))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err(path))
}

/// A line with a shaded band: x, median, low and high quantiles.
pub struct Band {
    /// Legend entry; empty: the band has none.
    pub label: String,
    /// x of each point.
    pub x: Vec<f64>,
    /// The line's y at each x (a median or a mean, as the figure states).
    pub mid: Vec<f64>,
    /// Lower edge of the shaded band at each x.
    pub lo: Vec<f64>,
    /// Upper edge of the shaded band at each x.
    pub hi: Vec<f64>,
    /// Line colour; the band is filled in it at 20 % opacity.
    pub color: RGBColor,
}

/// Series colours, taken in order and cycled: matplotlib's ten tab10 colours (blue, red, green, purple
/// first), black, then five light tab20 tones.
pub const PALETTE: [RGBColor; 16] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(0, 0, 0),
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
    RGBColor(255, 152, 150),
    RGBColor(197, 176, 213),
];

fn range_of<'a>(it: impl Iterator<Item = &'a f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in it.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// An axis label: integers without a decimal point, other values with at most three decimals
/// and no trailing zeros (plotters' default prints `1000.0`, `0.30000000000000004`).
pub fn tick(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 * v.abs().max(1.0) {
        return format!("{:.0}", v.round() + 0.0);
    }
    let digits = if v.abs() >= 100.0 { 1 } else { 3 };
    let s = format!("{v:.digits$}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// A grid of panels (rows × cols), each with bands; titles per panel.
pub fn band_grid(
    path: &Path,
    title: &str,
    rows: usize,
    cols: usize,
    panels: &[(String, String, Vec<Band>)],
) -> Result<()> {
    band_grid_sized(path, title, rows, cols, (260, 190), panels)
}

/// `band_grid` with panels of `panel` pixels (width, height).
pub fn band_grid_sized(
    path: &Path,
    title: &str,
    rows: usize,
    cols: usize,
    panel: (u32, u32),
    panels: &[(String, String, Vec<Band>)],
) -> Result<()> {
    init_font();
    let root =
        BitMapBackend::new(path, (cols as u32 * panel.0, rows as u32 * panel.1 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(err(path))?;
    for (area, (name, xlabel, bands)) in root.split_evenly((rows, cols)).iter().zip(panels) {
        let (x0, x1) = range_of(bands.iter().flat_map(|b| b.x.iter()));
        let (y0, y1) = range_of(bands.iter().flat_map(|b| b.lo.iter().chain(&b.hi).chain(&b.mid)));
        let mut chart = ChartBuilder::on(area)
            .caption(name, ("sans-serif", 14))
            .margin(6)
            .x_label_area_size(34)
            .y_label_area_size(44)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err(path))?;
        // About one label per 80 px across and per 45 px up.
        chart
            .configure_mesh()
            .x_labels((panel.0 as usize / 80).max(4))
            .y_labels((panel.1 as usize / 45).max(4))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .x_desc(xlabel.as_str())
            .label_style(("sans-serif", 10))
            .light_line_style(WHITE)
            .draw()
            .map_err(err(path))?;
        for b in bands {
            let poly: Vec<(f64, f64)> =
                b.x.iter()
                    .zip(&b.hi)
                    .map(|(x, y)| (*x, *y))
                    .chain(b.x.iter().zip(&b.lo).rev().map(|(x, y)| (*x, *y)))
                    .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(poly, b.color.mix(0.2).filled())))
                .map_err(err(path))?;
            let s = chart
                .draw_series(LineSeries::new(
                    b.x.iter().zip(&b.mid).map(|(x, y)| (*x, *y)),
                    b.color.stroke_width(2),
                ))
                .map_err(err(path))?;
            if !b.label.is_empty() {
                let c = b.color;
                s.label(b.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], c.stroke_width(2)));
            }
        }
        if bands.iter().any(|b| !b.label.is_empty()) {
            // The curves sylva draws rise and level off: the lower right is free.
            legend_at(&mut chart, path, SeriesLabelPosition::LowerRight)?;
        }
    }
    root.present().map_err(err(path))?;
    Ok(())
}

/// A named series of (x, y) points.
pub type Series = (String, Vec<(f64, f64)>);
/// A named group of samples.
pub type Sample = (String, Vec<f64>);

/// Precision–recall: one panel per metric, one polyline (with point markers) per series.
pub fn pr_grid(path: &Path, title: &str, cols: usize, panels: &[(String, Vec<Series>)]) -> Result<()> {
    init_font();
    let rows = panels.len().div_ceil(cols);
    let root = BitMapBackend::new(path, (cols as u32 * 300, rows as u32 * 260 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(err(path))?;
    for (area, (name, series)) in root.split_evenly((rows, cols)).iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(name, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(44)
            .build_cartesian_2d(0.0..1.02, 0.0..1.02)
            .map_err(err(path))?;
        chart
            .configure_mesh()
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .x_desc("recall")
            .y_desc("precision")
            .label_style(("sans-serif", 10))
            .light_line_style(RGBColor(238, 238, 238))
            .draw()
            .map_err(err(path))?;
        for (k, (label, pts)) in series.iter().enumerate() {
            let c = PALETTE[k % PALETTE.len()];
            let pts: Vec<(f64, f64)> =
                pts.iter().copied().filter(|(r, p)| r.is_finite() && p.is_finite()).collect();
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .map_err(err(path))?
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], c.stroke_width(2)));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled()))).map_err(err(path))?;
        }
        // Curves run along the top and the right: the legend goes bottom left.
        legend_at(&mut chart, path, SeriesLabelPosition::LowerLeft)?;
    }
    root.present().map_err(err(path))?;
    Ok(())
}

/// Overlaid histograms: one panel per metric, one translucent histogram per group.
pub fn histogram_grid(
    path: &Path,
    title: &str,
    cols: usize,
    panels: &[(String, Vec<Sample>)],
    bins: usize,
) -> Result<()> {
    init_font();
    let rows = panels.len().div_ceil(cols);
    let root = BitMapBackend::new(path, (cols as u32 * 300, rows as u32 * 220 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(err(path))?;
    for (area, (name, groups)) in root.split_evenly((rows, cols)).iter().zip(panels) {
        let (x0, x1) = range_of(groups.iter().flat_map(|g| g.1.iter()));
        let w = (x1 - x0) / bins as f64;
        let counts: Vec<Vec<usize>> = groups
            .iter()
            .map(|(_, v)| {
                let mut c = vec![0usize; bins];
                for &x in v.iter().filter(|x| x.is_finite()) {
                    c[(((x - x0) / w) as usize).min(bins - 1)] += 1;
                }
                c
            })
            .collect();
        let ymax = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
        let mut chart = ChartBuilder::on(area)
            .caption(name, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(24)
            .y_label_area_size(40)
            .build_cartesian_2d(x0..x1, 0.0..ymax)
            .map_err(err(path))?;
        chart
            .configure_mesh()
            .x_labels(4)
            .y_labels(4)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .label_style(("sans-serif", 10))
            .light_line_style(RGBColor(238, 238, 238))
            .draw()
            .map_err(err(path))?;
        for (k, ((label, _), c)) in groups.iter().zip(&counts).enumerate() {
            let col = PALETTE[k % PALETTE.len()];
            chart
                .draw_series(c.iter().enumerate().map(|(b, &n)| {
                    let xa = x0 + b as f64 * w;
                    Rectangle::new([(xa, 0.0), (xa + w, n as f64)], col.mix(0.45).filled())
                }))
                .map_err(err(path))?
                .label(label.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 4), (x + 12, y + 4)], col.mix(0.45).filled()));
        }
        legend(&mut chart, path)?;
    }
    root.present().map_err(err(path))?;
    Ok(())
}

/// A labelled square heatmap in [-1, 1] (blue negative, red positive) with values printed.
pub fn matrix(path: &Path, title: &str, labels: &[&str], m: &[Vec<f64>]) -> Result<()> {
    init_font();
    let n = labels.len();
    let cell = 70u32;
    let root = BitMapBackend::new(path, (n as u32 * cell + 110, n as u32 * cell + 90)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(err(path))?;
    let area = root.margin(10, 10, 10, 10);
    for (i, row) in m.iter().enumerate().take(n) {
        let y = (i as u32 * cell) as i32 + 20;
        area.draw(&Text::new(labels[i].to_string(), (0, y + cell as i32 / 2 - 6), ("sans-serif", 13)))
            .map_err(err(path))?;
        area.draw(&Text::new(
            labels[i].to_string(),
            (80 + (i as u32 * cell) as i32 + 12, 0),
            ("sans-serif", 13),
        ))
        .map_err(err(path))?;
        for (j, &v) in row.iter().enumerate().take(n) {
            let t = if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 };
            let c = if t >= 0.0 {
                RGBColor(255, (255.0 * (1.0 - t)) as u8, (255.0 * (1.0 - t)) as u8)
            } else {
                RGBColor((255.0 * (1.0 + t)) as u8, (255.0 * (1.0 + t)) as u8, 255)
            };
            let x = 80 + (j as u32 * cell) as i32;
            area.draw(&Rectangle::new([(x, y), (x + cell as i32 - 2, y + cell as i32 - 2)], c.filled()))
                .map_err(err(path))?;
            let txt = if v.is_finite() { format!("{v:.2}") } else { "n/a".into() };
            area.draw(&Text::new(txt, (x + 18, y + cell as i32 / 2 - 6), ("sans-serif", 13)))
                .map_err(err(path))?;
        }
    }
    root.present().map_err(err(path))?;
    Ok(())
}

/// Grouped horizontal-label bar chart: one panel per group, one bar per label.
pub fn bars(path: &Path, title: &str, groups: &[(String, Vec<(String, f64)>)]) -> Result<()> {
    init_font();
    let cols = groups.len().max(1);
    let root = BitMapBackend::new(path, (cols as u32 * 340, 300)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(err(path))?;
    for (area, (name, vals)) in root.split_evenly((1, cols)).iter().zip(groups) {
        let ymax = vals.iter().map(|v| v.1).fold(0.0f64, f64::max).max(1e-9) * 1.15;
        let ymin = vals.iter().map(|v| v.1).fold(0.0f64, f64::min);
        let n = vals.len();
        let mut chart = ChartBuilder::on(area)
            .caption(name, ("sans-serif", 15))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(44)
            .build_cartesian_2d(-0.5..n as f64 - 0.5, ymin..ymax)
            .map_err(err(path))?;
        let labels: Vec<String> = vals.iter().map(|v| v.0.clone()).collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| {
                let k = x.round();
                if (x - k).abs() < 1e-6 && k >= 0.0 {
                    labels.get(k as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .label_style(("sans-serif", 11))
            .draw()
            .map_err(err(path))?;
        chart
            .draw_series(vals.iter().enumerate().map(|(k, (_, v))| {
                Rectangle::new(
                    [(k as f64 - 0.35, 0.0), (k as f64 + 0.35, *v)],
                    PALETTE[k % PALETTE.len()].filled(),
                )
            }))
            .map_err(err(path))?;
    }
    root.present().map_err(err(path))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_short() {
        let t = |v: f64| tick(&v);
        assert_eq!(
            [t(1000.0), t(0.5), t(0.30000000000000004), t(-0.0), t(12.3456), t(250.26), t(1e-12), t(-2.5)],
            ["1000", "0.5", "0.3", "0", "12.346", "250.3", "0", "-2.5"]
        );
    }
}
