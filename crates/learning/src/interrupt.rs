//! Stop requests from the terminal (Ctrl-C, SIGTERM) for long runs.
//!
//! The handler only sets a flag; [`crate::run::run`] checks it after each round and
//! checkpoints before returning, so an interrupted run loses no completed round.

/// Call `f` on SIGINT / SIGTERM. Only one handler per process; a second call is an error.
pub fn on_interrupt(f: impl Fn() + Send + 'static) -> Result<(), String> {
    ctrlc::set_handler(f).map_err(|e| format!("cannot install the Ctrl-C handler: {e}"))
}
