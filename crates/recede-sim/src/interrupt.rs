//! Ctrl-C and SIGTERM: a process-wide "stop requested" flag that long
//! loops poll (the real-time loop, the plant server, the simulator, drop
//! studies), so that an interrupted command ends cleanly: finished work is
//! written and marked partial, the plant link sends BYE.
//!
//! [`install`] sets the handler once (SIGINT, SIGTERM and SIGHUP through
//! the `ctrlc` crate): the first signal raises the flag, a second one exits
//! the process at once with status 130 (for a loop that does not poll).
//! Without [`install`] the flag is only raised by [`request`] (tests, or
//! an embedding program with its own handler).

use crate::error::{Result, SimError};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::OnceLock;

static STOP: AtomicBool = AtomicBool::new(false);
static SIGNALS: AtomicUsize = AtomicUsize::new(0);
static INSTALLED: OnceLock<std::result::Result<(), String>> = OnceLock::new();

/// The process-wide stop flag (for APIs that take a `&AtomicBool`).
pub fn flag() -> &'static AtomicBool {
    &STOP
}

/// Whether a stop was requested.
pub fn requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Raises the stop flag (as a signal would).
pub fn request() {
    STOP.store(true, Ordering::Relaxed);
}

/// Installs the SIGINT/SIGTERM handler (once per process; later calls
/// return the first call's outcome).
///
/// # Errors
/// [`SimError::Setting`] (`signal handler`) if the handler cannot be set,
/// e.g. because the program installed another one.
pub fn install() -> Result<()> {
    INSTALLED
        .get_or_init(|| {
            ctrlc::set_handler(|| {
                if SIGNALS.fetch_add(1, Ordering::SeqCst) == 0 {
                    STOP.store(true, Ordering::SeqCst);
                    eprintln!("\nstop requested: finishing (press Ctrl-C again to abort at once)");
                } else {
                    std::process::exit(130);
                }
            })
            .map_err(|e| e.to_string())
        })
        .clone()
        .map_err(|reason| SimError::Setting {
            name: "signal handler".into(),
            reason,
        })
}
