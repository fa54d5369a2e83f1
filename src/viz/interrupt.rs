//! Ctrl-C (SIGINT) and SIGTERM as a flag, so that `flowtwin run` stops reading input and finishes the
//! recording (the `.rrd` footer is written by [`super::Recorder::finish`] or its `Drop`) instead of dying
//! mid-file. A second signal while the first is being handled exits at once (status 130).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set once SIGINT or SIGTERM arrived.
#[derive(Debug, Clone, Default)]
pub struct Interrupt(Arc<AtomicBool>);

impl Interrupt {
    /// A flag that nothing sets (tests, non-Unix).
    pub fn never() -> Interrupt {
        Interrupt::default()
    }

    /// Installs the handlers (process-wide; calling it again adds a second flag).
    #[cfg(unix)]
    pub fn install() -> std::io::Result<Interrupt> {
        const SIGINT: i32 = 2;
        const SIGTERM: i32 = 15;
        let flag = Interrupt::default();
        for sig in [SIGINT, SIGTERM] {
            let f = flag.0.clone();
            // SAFETY: the first signal only swaps an atomic (async-signal-safe). A second one exits the
            // process from the handler, which is not strictly async-signal-safe (exit handlers run), but
            // the user has asked twice and the recording is abandoned anyway.
            unsafe {
                signal_hook_registry::register(sig, move || {
                    if f.swap(true, Ordering::SeqCst) {
                        std::process::exit(130);
                    }
                })?;
            }
        }
        Ok(flag)
    }

    #[cfg(not(unix))]
    pub fn install() -> std::io::Result<Interrupt> {
        Ok(Interrupt::default())
    }

    /// The flag itself, for code that polls an `AtomicBool` (the pipeline's workers).
    pub fn flag(&self) -> &AtomicBool {
        &self.0
    }

    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// Sets the flag by hand (what the signal does).
    pub fn set(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
}
