//! Exponential-cone (eqs 24a/26b as printed) against second-order-cone (log-form minorant)
//! subproblems on the same cases: C0, SCA iterations and time per slot (docs/design/downlink.md).
//! `cargo run --release -p rsma-downlink --example rate_cone`
use rsma_downlink::{RateCone, SolverSettings};

#[path = "common/cases.rs"]
mod cases;

fn main() {
    let mut rows = Vec::new();
    for (mname, scheme, rth, p) in cases::study_cases() {
        let mut out = Vec::new();
        for cone in [RateCone::Exponential, RateCone::SecondOrder] {
            let s = SolverSettings::builder()
                .rate_cone(cone)
                .conic_refinement_max_iter(cases::env_or("REFINE", 3.0) as u32)
                .conic_tolerance(cases::env_or("CTOL", 1e-6))
                .build();
            out.push(cases::timed(&p, &s, 5));
        }
        rows.push((mname, scheme, rth, out));
    }
    println!("| case | scheme | R^th | exp C0 Mbit/s | soc C0 | rel diff | exp it | soc it | exp ms | soc ms | speed-up |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let (mut lr, mut n, mut worst) = (0.0, 0, 0.0f64);
    for (m, sc, rth, o) in &rows {
        let (e, q) = (o[0], o[1]);
        let rel = if e.0 && q.0 { (q.1 - e.1) / e.1 } else { 0.0 };
        if e.0 && q.0 {
            worst = worst.min(rel);
        }
        lr += (e.3 / q.3).ln();
        n += 1;
        println!(
            "| {m} | {} | {:.0e} | {} | {} | {:+.1e} | {} | {} | {:.1} | {:.1} | {:.2} |",
            sc.name(),
            rth,
            if e.0 {
                format!("{:.4}", e.1 / 1e6)
            } else {
                "infeasible".into()
            },
            if q.0 {
                format!("{:.4}", q.1 / 1e6)
            } else {
                "infeasible".into()
            },
            rel,
            e.2,
            q.2,
            e.3,
            q.3,
            e.3 / q.3
        );
    }
    println!(
        "geometric-mean speed-up {:.2}x; worst C0 of soc relative to exp {:+.2e}",
        (lr / n as f64).exp(),
        worst
    );
}
