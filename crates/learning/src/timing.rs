//! Wall-clock time of a FEEL round, and the mapping of one learning curve onto several schemes.
//!
//! A round's time is `T_n = T_down(n) + T_comp(n) + T_up`: the downlink latency of the global
//! model (B0 bits multicast by the LV, the quantity the downlink engine minimises, eqs 19c/22),
//! the FVs' local computation (they compute in parallel, so the slowest FV counts), and the
//! uplink of the K local gradients or models.
//!
//! The downlink delivers the model losslessly whatever the scheme, so with the same seed the
//! learning curve against rounds is identical for RSMA, MU-LP and NOMA; only the time axis
//! differs. [`scheme_curves`] therefore takes one run's per-round metrics and each scheme's
//! per-round times and returns accuracy and loss against accumulated time per scheme: Fig 4
//! without training three times.

use crate::metrics::MetricsRow;

/// Downlink latency of the global model, per round.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum DownlinkLatency {
    /// The same latency every round (seconds).
    Constant(f64),
    /// Round n (1-based) takes `per_round[n-1]`; rounds beyond the list repeat its last entry.
    PerRound(Vec<f64>),
}

impl DownlinkLatency {
    pub fn at(&self, round: usize) -> f64 {
        match self {
            DownlinkLatency::Constant(s) => *s,
            DownlinkLatency::PerRound(v) => {
                let i = round.saturating_sub(1).min(v.len().saturating_sub(1));
                v.get(i).copied().unwrap_or(0.0)
            }
        }
    }
}

/// Local computation time of a round.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ComputeTime {
    /// Fixed seconds per round.
    Constant(f64),
    /// The slowest FV's local computation as measured on this machine (from the metrics).
    Measured,
}

/// Timing model of one transmission scheme.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RoundTiming {
    pub scheme: String,
    pub downlink: DownlinkLatency,
    pub compute: ComputeTime,
    /// Uplink time of the K local updates per round (seconds).
    pub uplink_s: f64,
}

impl RoundTiming {
    /// `T_n` of round `round` (1-based), given the measured local compute of that round.
    pub fn round_time(&self, round: usize, measured_compute_s: f64) -> f64 {
        let comp = match self.compute {
            ComputeTime::Constant(s) => s,
            ComputeTime::Measured => measured_compute_s,
        };
        self.downlink.at(round) + comp + self.uplink_s
    }
    /// Check the timing is usable; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let bad = |x: f64| !(x.is_finite() && x >= 0.0);
        let down_bad = match &self.downlink {
            DownlinkLatency::Constant(s) => bad(*s),
            DownlinkLatency::PerRound(v) => v.is_empty() || v.iter().any(|&s| bad(s)),
        };
        if down_bad {
            return Err(format!("scheme `{}`: downlink latencies must be finite, non-negative seconds (and a per-round list non-empty)", self.scheme));
        }
        if let ComputeTime::Constant(s) = self.compute {
            if bad(s) {
                return Err(format!(
                    "scheme `{}`: compute time must be non-negative seconds, got {s}",
                    self.scheme
                ));
            }
        }
        if bad(self.uplink_s) {
            return Err(format!(
                "scheme `{}`: uplink time must be non-negative seconds, got {}",
                self.scheme, self.uplink_s
            ));
        }
        Ok(())
    }
}

/// One point of a scheme's learning curve against time.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TimedPoint {
    pub scheme: String,
    pub round: usize,
    /// Accumulated time `sum_{m <= n} T_m` at the end of round n (seconds).
    pub time_s: f64,
    pub train_loss: f64,
    pub val_loss: Option<f64>,
    pub val_acc: Option<f64>,
    pub test_loss: Option<f64>,
    pub test_acc: Option<f64>,
}

/// Map one run's metrics (one row per round, in order) onto each scheme's time axis.
pub fn scheme_curves(rows: &[MetricsRow], schemes: &[RoundTiming]) -> Vec<TimedPoint> {
    let mut out = Vec::with_capacity(rows.len() * schemes.len());
    for s in schemes {
        let mut t = 0.0;
        for r in rows {
            t += s.round_time(r.round, r.compute_s);
            out.push(TimedPoint {
                scheme: s.scheme.clone(),
                round: r.round,
                time_s: t,
                train_loss: r.train_loss,
                val_loss: r.val_loss,
                val_acc: r.val_acc,
                test_loss: r.test_loss,
                test_acc: r.test_acc,
            });
        }
    }
    out
}
