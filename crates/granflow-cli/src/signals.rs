//! SIGINT and SIGTERM: a flag that running cases poll between chunks of
//! steps, so that an interrupted run stops at a step boundary, flushes and
//! closes its HDF5 file, writes `summary.json` with `"status": "interrupted"`
//! and exits with status 130, instead of dying with half-written files.

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Install the handler (once per process; later calls do nothing). The
/// Python binding does not call this: there, Ctrl-C is Python's.
pub fn install() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // Failure to install (e.g. another handler owns the signal) leaves
        // the default behaviour, which is still safe for the files
        // (`*.partial` names are never mistaken for results).
        let _ = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst));
    });
}

/// True once SIGINT or SIGTERM has arrived.
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::Relaxed)
}
