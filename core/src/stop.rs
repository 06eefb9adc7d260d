//! Stopping on request: what a signal (Ctrl-C, or the SIGTERM a cluster sends before
//! preemption) asks of a running command. The binary's signal thread calls `request`; a command
//! that can stop cleanly (`sylva train`: finish the learner step, write a checkpoint) declares
//! itself `graceful` and polls `requested`; any other command is ended by the signal thread
//! after `out::remove_staging` has removed its half-written outputs.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
static GRACEFUL: AtomicBool = AtomicBool::new(false);

/// The process-wide stop flag (set by `request`), for the loops that poll one.
pub fn flag() -> &'static AtomicBool {
    &STOP
}

/// Ask the running command to stop.
pub fn request() {
    STOP.store(true, Ordering::SeqCst);
}

/// Whether a stop has been asked for.
pub fn requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Declare that the running command polls `requested` and stops by itself (or no longer does).
pub fn set_graceful(on: bool) {
    GRACEFUL.store(on, Ordering::SeqCst);
}

/// Whether the running command stops by itself on request.
pub fn is_graceful() -> bool {
    GRACEFUL.load(Ordering::SeqCst)
}
