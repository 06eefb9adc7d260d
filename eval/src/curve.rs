//! Curves of a value against the discovered ratio (thesis Fig 6.2): resampled on a common grid,
//! and the area under them (`q_auc`, SPEC §9), for any row type.

/// The discovered-ratio grid the curves are resampled on, [0, stop].
pub fn x_grid(stop: f64) -> Vec<f64> {
    let n = 140;
    (0..=n).map(|k| stop * k as f64 / n as f64).collect()
}

/// The value `q` of a run at discovered ratio x (`disc` of each row): linear between rows, flat
/// before the first and after the last (a run that stops early keeps its final value).
pub fn value_at_by<T>(rows: &[T], x: f64, disc: impl Fn(&T) -> f64, q: impl Fn(&T) -> f64) -> f64 {
    let first = rows.first().expect("a run has its first scan");
    if x <= disc(first) {
        return q(first);
    }
    for w in rows.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if x <= disc(b) && disc(b) > disc(a) {
            return q(a) + (q(b) - q(a)) * (x - disc(a)) / (disc(b) - disc(a));
        }
    }
    q(rows.last().unwrap())
}

/// The area under `q` against `disc` on [0, stop], divided by `stop` (trapezoids on the
/// resampled curve): `q_auc` (SPEC §9) for Q.
pub fn auc_by<T>(
    rows: &[T],
    stop: f64,
    disc: impl Fn(&T) -> f64 + Copy,
    q: impl Fn(&T) -> f64 + Copy,
) -> f64 {
    let xs = x_grid(stop);
    let ys: Vec<f64> = xs.iter().map(|&x| value_at_by(rows, x, disc, q)).collect();
    let area: f64 = xs.windows(2).zip(ys.windows(2)).map(|(x, y)| (x[1] - x[0]) * (y[0] + y[1]) / 2.0).sum();
    area / stop
}
