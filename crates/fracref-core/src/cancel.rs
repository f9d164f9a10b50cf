//! Cooperative cancellation of the long native loops (refinement rounds, simulator substeps,
//! assembly attempts).
//!
//! One process-global flag: a signal handler (or any thread) calls [`request`]; the loops call
//! [`check`] at the top of each iteration and return their `Cancelled` error, so the caller
//! unwinds normally and removes its temporaries. Setting the flag is a single atomic store, so
//! it may be done from a signal handler. The flag stays set until [`reset`].

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// The work was stopped because cancellation was requested (see [`request`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cancelled")]
pub struct Cancelled;

/// Ask every running and future loop to stop at its next check.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Clear a request, so that new work runs again.
pub fn reset() {
    REQUESTED.store(false, Ordering::SeqCst);
}

/// Whether cancellation has been requested (and not reset since).
pub fn is_requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// `Err(Cancelled)` once cancellation has been requested, else `Ok(())`.
pub fn check() -> Result<(), Cancelled> {
    if is_requested() {
        Err(Cancelled)
    } else {
        Ok(())
    }
}
