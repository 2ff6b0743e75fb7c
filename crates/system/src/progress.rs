//! One progress line per finished unit of a long job (a reproduction's cases, a sweep's
//! points), with the elapsed time and an ETA, for logs where no progress bar is drawn (SLURM,
//! nohup, CI).

use std::sync::Mutex;
use std::time::Instant;

/// Counts finished units of a job of `total` and words the line for each.
#[derive(Debug)]
pub struct UnitClock {
    total: usize,
    start: Instant,
    /// (finished, of them computed here rather than reused from the store)
    counts: Mutex<(usize, usize)>,
}

impl UnitClock {
    pub fn new(total: usize) -> UnitClock {
        UnitClock {
            total,
            start: Instant::now(),
            counts: Mutex::new((0, 0)),
        }
    }

    /// Records that unit `name` finished (`reused`: taken from the store, so it says nothing
    /// about the time the others take) and returns its progress line.
    pub fn finished(&self, name: &str, reused: bool) -> String {
        let (done, computed) = {
            let mut c = self.counts.lock().unwrap_or_else(|e| e.into_inner());
            c.0 += 1;
            if !reused {
                c.1 += 1;
            }
            *c
        };
        unit_line(
            name,
            reused,
            done,
            self.total,
            computed,
            self.start.elapsed().as_secs_f64(),
        )
    }
}

/// Seconds left when `computed` units took `elapsed_s` and `remaining` are left; `None`
/// before any unit was computed (reused units take no time and predict nothing).
pub fn eta_s(elapsed_s: f64, computed: usize, remaining: usize) -> Option<f64> {
    (computed > 0).then(|| elapsed_s / computed as f64 * remaining as f64)
}

/// `unit 3/8 fig8_s1_rain done; elapsed 42 s, ETA 70 s`.
pub fn unit_line(
    name: &str,
    reused: bool,
    done: usize,
    total: usize,
    computed: usize,
    elapsed_s: f64,
) -> String {
    let remaining = total.saturating_sub(done);
    let eta = if remaining == 0 {
        "ETA 0 s".to_string()
    } else {
        eta_s(elapsed_s, computed, remaining)
            .map_or("ETA unknown".to_string(), |t| format!("ETA {t:.0} s"))
    };
    format!(
        "unit {done}/{total} {name} {}; elapsed {elapsed_s:.0} s, {eta}",
        if reused {
            "reused (done earlier)"
        } else {
            "done"
        }
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eta_extrapolates_from_computed_units_only() {
        // 2 units computed in 60 s, 3 left: 90 s.
        assert_eq!(eta_s(60.0, 2, 3), Some(90.0));
        assert_eq!(eta_s(0.1, 0, 3), None, "reused units predict nothing");
        assert_eq!(
            unit_line("fig7_s2", false, 2, 5, 2, 60.0),
            "unit 2/5 fig7_s2 done; elapsed 60 s, ETA 90 s"
        );
        assert_eq!(
            unit_line("fig3_s1", true, 1, 5, 0, 0.2),
            "unit 1/5 fig3_s1 reused (done earlier); elapsed 0 s, ETA unknown"
        );
        assert!(unit_line("report", false, 5, 5, 4, 9.0).ends_with("ETA 0 s"));
    }

    #[test]
    fn the_clock_counts_units() {
        let clock = UnitClock::new(3);
        assert!(clock.finished("a", true).starts_with("unit 1/3 a reused"));
        let line = clock.finished("b", false);
        assert!(line.starts_with("unit 2/3 b done; elapsed"), "{line}");
        assert!(line.contains("ETA") && !line.contains("unknown"), "{line}");
    }
}
