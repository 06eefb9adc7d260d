//! Where self-play's and the learner's time goes (`sylva bench selfplay | learner`):
//! thread-seconds per phase of an env step, of the search and of a gradient step, summed over
//! the threads that ran them. Off unless a bench turns it
//! on; off, a timed section costs one relaxed load.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::time::Instant;

/// A timed phase.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Lidar rays cast in the world (range noise included).
    Scan,
    /// The occupancy map's update with a scan.
    Map,
    /// The viewpoint statistics' update with a scan.
    Stats,
    /// The 1 m ground view and the predicted-quality heatmaps after a step.
    Heatmap,
    /// Writing the observation.
    Observation,
    /// The search's own work (tree, selection, backups), network calls included.
    Search,
    /// The network's calls inside the search (h, g and f).
    Network,
    /// A new episode up to its first scan: the world (placement, meshes, ray-casting tree),
    /// the map and statistics grids, the ground view.
    Reset,
    /// Q of an ended episode's map against the ground truth (training's `episode/q`).
    EpisodeQ,
    /// A learner step's batch: sampling, stacking, targets (reanalyse included).
    Batch,
    /// A learner step's unrolled forward pass, backward pass and Adam update.
    Gradient,
}

/// Every phase, in the order of [`take`]'s array.
pub const PHASES: [Phase; 11] = [
    Phase::Scan,
    Phase::Map,
    Phase::Stats,
    Phase::Heatmap,
    Phase::Observation,
    Phase::Search,
    Phase::Network,
    Phase::Reset,
    Phase::EpisodeQ,
    Phase::Batch,
    Phase::Gradient,
];

static ON: AtomicBool = AtomicBool::new(false);
static NANOS: [AtomicU64; PHASES.len()] = [const { AtomicU64::new(0) }; PHASES.len()];

/// Start (or stop) timing, from zero.
pub fn enable(on: bool) {
    for n in &NANOS {
        n.store(0, Relaxed);
    }
    ON.store(on, Relaxed);
}

/// Run `f`, adding its duration to `phase` when timing is on.
#[inline]
pub fn timed<R>(phase: Phase, f: impl FnOnce() -> R) -> R {
    if !ON.load(Relaxed) {
        return f();
    }
    let t = Instant::now();
    let r = f();
    NANOS[phase as usize].fetch_add(t.elapsed().as_nanos() as u64, Relaxed);
    r
}

/// The start of a section that [`stop`] adds to a phase (None when timing is off): for a
/// section that is not one closure.
#[inline]
pub fn start() -> Option<Instant> {
    ON.load(Relaxed).then(Instant::now)
}

/// Add the time since `start` (a [`start`]'s value) to `phase`.
#[inline]
pub fn stop(phase: Phase, start: Option<Instant>) {
    if let Some(t) = start {
        NANOS[phase as usize].fetch_add(t.elapsed().as_nanos() as u64, Relaxed);
    }
}

/// Thread-seconds per phase since `enable(true)`, in [`PHASES`] order, and reset to zero.
pub fn take() -> [f64; PHASES.len()] {
    std::array::from_fn(|i| NANOS[i].swap(0, Relaxed) as f64 * 1e-9)
}
