//! The FEEL latency problem at K = 16 followers, M = 16 antennas, T = 100 slots of 50 ms
//! (issue 10's real-time target: under 5 s on 2 cores, every warm slot under 50 ms).
//! `cargo run --release -p rsma-downlink --example latency_k16` (SCHEME=rsma|mulp|noma)
use std::time::Instant;

use rsma_downlink::channel::{channels_from_positions, ChannelModel, Pose};
use rsma_downlink::latency::{solve_latency_with, LatencyOptions};
use rsma_downlink::{Scheme, SlotProblem, SolverSettings};

fn main() {
    let k = 16;
    let scheme: Scheme = std::env::var("SCHEME")
        .unwrap_or_else(|_| "rsma".into())
        .parse()
        .expect("rsma, mulp or noma");
    let t_slots: usize = std::env::var("T")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100);
    let slots: Vec<SlotProblem> = (0..t_slots)
        .map(|t| {
            let shift = 0.7 * t as f64 * 0.05;
            let fvs: Vec<(f64, f64)> = (0..k)
                .map(|i| (-10.0 * (1 + i / 3) as f64 - shift, [0.0, 3.7, -3.7][i % 3]))
                .collect();
            let h = channels_from_positions(
                Pose::origin(),
                &fvs,
                16,
                ChannelModel::Rician {
                    mu: 2.0,
                    k_factor: 5.0,
                },
                7,
            )
            .expect("valid positions");
            let mut p = SlotProblem::new(scheme, 5e6, -174.0, 25.0, h, vec![2e6; k]);
            p.csit_error = vec![0.02; k];
            p
        })
        .collect();
    let s = SolverSettings::default();
    let t = Instant::now();
    let sol = solve_latency_with(
        &slots,
        1e30,
        0.05,
        &s,
        &LatencyOptions {
            threads: 2,
            ..Default::default()
        },
    )
    .expect("valid slots");
    let el = t.elapsed().as_secs_f64();
    let per: Vec<f64> = sol
        .slots
        .iter()
        .filter_map(|x| x.solution.as_ref())
        .map(|x| x.solve_seconds)
        .collect();
    let iters: usize = sol
        .slots
        .iter()
        .filter_map(|x| x.solution.as_ref())
        .map(|x| x.total_iterations)
        .sum();
    let mut sorted = per.clone();
    sorted.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    println!(
        "K=16 M=16 T={t_slots} {}: all slots solved in {el:.2} s ({iters} SCA iterations); \
         per-slot solve: first (cold) {:.3} s, median {:.3} s, max of warm {:.3} s; statuses {:?}",
        scheme.name(),
        per[0],
        sorted[sorted.len() / 2],
        per[1..].iter().cloned().fold(0.0, f64::max),
        sol.status_counts()
    );
}
