//! A stop request (`RunProgress::stop_requested`, set by Ctrl-C in the Python package) ends a
//! coupled run before the next block solve, with `SystemError::Stopped`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use rsma_system::run::{run_coupled, RunProgress, SystemError};
use rsma_system::Config;

/// Records the progress lines and requests a stop once a line contains `trigger`.
struct StopOn {
    trigger: &'static str,
    lines: Mutex<Vec<String>>,
    stop: AtomicBool,
}

impl StopOn {
    fn new(trigger: &'static str) -> StopOn {
        StopOn {
            trigger,
            lines: Mutex::new(Vec::new()),
            stop: AtomicBool::new(false),
        }
    }
    fn lines(&self) -> Vec<String> {
        self.lines.lock().expect("not poisoned").clone()
    }
}

impl RunProgress for StopOn {
    fn message(&self, text: &str) {
        self.lines
            .lock()
            .expect("not poisoned")
            .push(text.to_string());
        if text.contains(self.trigger) {
            self.stop.store(true, Ordering::SeqCst);
        }
    }
    fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

/// One scheme (so the order of the progress lines is deterministic), coupling on: without a
/// stop the BCD always proposes an iteration 1.
fn config() -> Config {
    Config::from_toml_str(
        r#"
[scenario]
vehicles = 3
steps = 20
[downlink]
schemes = ["mulp"]
[bcd]
max_iterations = 3
coupling = true
[feel]
enabled = false
"#,
    )
    .expect("valid config")
}

#[test]
fn a_stop_after_the_first_bcd_iterate_starts_no_further_solve() {
    let config = config();
    let bits = rsma_system::model_bits(&config);
    let stopped = StopOn::new("BCD iteration 0");
    let r = run_coupled(&config, bits, &stopped);
    assert!(
        matches!(r, Err(SystemError::Stopped)),
        "expected Stopped, got {:?}",
        r.map(|_| "a finished run")
    );
    let lines = stopped.lines();
    assert!(
        lines.iter().any(|l| l.contains("BCD iteration 0")),
        "{lines:?}"
    );
    assert!(
        !lines.iter().any(|l| l.contains("BCD iteration 1")),
        "{lines:?}"
    );

    // The same run without a stop goes on to iteration 1: the stop is what ended it.
    let free = StopOn::new("no such line");
    let run = run_coupled(&config, bits, &free).expect("coupled run");
    assert!(
        free.lines().iter().any(|l| l.contains("BCD iteration 1")),
        "{:?}",
        free.lines()
    );
    assert!(run.schemes[0].log.len() >= 2);
}

#[test]
fn a_stop_during_the_stand_alone_run_starts_no_bcd() {
    let config = config();
    let bits = rsma_system::model_bits(&config);
    let stopped = StopOn::new("stand-alone");
    let r = run_coupled(&config, bits, &stopped);
    assert!(matches!(r, Err(SystemError::Stopped)));
    assert_eq!(stopped.lines().len(), 1, "{:?}", stopped.lines());
}
