//! The K = 4, M = 4 study cases of the settings studies (`rate_cone`, `extrapolation`,
//! `start_quality`): 4 channel models x 2 geometries x 3 schemes x 2 demands, eps = 0.02.
#![allow(dead_code)] // each study uses part of this module

use std::time::Instant;

use rsma_downlink::channel::{channels_from_positions, ChannelModel, Pose};
use rsma_downlink::{solve_slot, Scheme, SlotProblem, SolverSettings};

/// Follower positions of study geometry `seed`: one per lane, 10 m apart, pulled back by
/// 1.5 m per seed.
pub fn study_positions(seed: u64) -> Vec<(f64, f64)> {
    (0..4)
        .map(|i| {
            (
                -10.0 - 10.0 * i as f64 - 1.5 * seed as f64,
                [0.0, 3.7, -3.7, 0.0][i],
            )
        })
        .collect()
}

/// (feasible, C0 bit/s, total SCA iterations, mean ms per solve) over `reps` solves.
pub fn timed(p: &SlotProblem, s: &SolverSettings, reps: usize) -> (bool, f64, usize, f64) {
    let t = Instant::now();
    let mut sol = None;
    for _ in 0..reps.max(1) {
        sol = Some(solve_slot(p, s).expect("solve"));
    }
    let ms = 1e3 * t.elapsed().as_secs_f64() / reps.max(1) as f64;
    let sol = sol.expect("reps >= 1");
    (sol.feasible, sol.multicast_bps, sol.total_iterations, ms)
}

/// (channel model name, scheme, R^th, problem)
pub fn study_cases() -> Vec<(&'static str, Scheme, f64, SlotProblem)> {
    let mut out = Vec::new();
    for seed in 0..8u64 {
        let fvs = study_positions(seed);
        let (mname, model) = match seed % 4 {
            0 => (
                "rician",
                ChannelModel::Rician {
                    mu: 2.0,
                    k_factor: 3.0,
                },
            ),
            1 => ("ula", ChannelModel::UlaLos { mu: 2.0 }),
            2 => ("rayleigh", ChannelModel::Rayleigh { mu: 2.0 }),
            _ => ("paper", ChannelModel::Paper { mu: 2.0 }),
        };
        let h =
            channels_from_positions(Pose::origin(), &fvs, 4, model, seed).expect("valid positions");
        for scheme in [Scheme::Rsma, Scheme::Mulp, Scheme::Noma] {
            for rth in [1e6, 1e7] {
                let mut p = SlotProblem::new(scheme, 5e6, -174.0, 25.0, h.clone(), vec![rth; 4]);
                p.csit_error = vec![0.02; 4];
                out.push((mname, scheme, rth, p));
            }
        }
    }
    out
}

/// Read a numeric environment variable, or the default.
pub fn env_or(k: &str, d: f64) -> f64 {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}
