//! The SCA without (A) and with (B) its extrapolation step on the 48 study cases: C0, SCA
//! iterations and time per slot (docs/design/downlink.md).
//! `cargo run --release -p rsma-downlink --example extrapolation`
use rsma_downlink::SolverSettings;

#[path = "common/cases.rs"]
mod cases;

fn main() {
    let (mut lr, mut n, mut worst, mut best, mut it_a, mut it_b) = (0.0, 0, 0.0f64, 0.0f64, 0, 0);
    println!("| case | scheme | R^th | A C0 | B C0 | rel | A it | B it | A ms | B ms | speed-up |");
    for (m, scheme, rth, p) in cases::study_cases() {
        let mut out = Vec::new();
        for on in [false, true] {
            let s = SolverSettings::builder().extrapolation(on).build();
            out.push(cases::timed(&p, &s, 3));
        }
        let (a, b) = (out[0], out[1]);
        let rel = if a.0 && b.0 { (b.1 - a.1) / a.1 } else { 0.0 };
        assert_eq!(a.0, b.0, "feasibility differs on {m} {}", scheme.name());
        worst = worst.min(rel);
        best = best.max(rel);
        lr += (a.3 / b.3).ln();
        n += 1;
        it_a += a.2;
        it_b += b.2;
        println!(
            "| {m} | {} | {rth:.0e} | {:.4} | {:.4} | {rel:+.1e} | {} | {} | {:.1} | {:.1} | {:.2} |",
            scheme.name(),
            a.1 / 1e6,
            b.1 / 1e6,
            a.2,
            b.2,
            a.3,
            b.3,
            a.3 / b.3
        );
    }
    println!(
        "geometric-mean speed-up {:.2}x; SCA iterations {it_a} -> {it_b}; C0 of B relative to A in [{worst:+.2e}, {best:+.2e}]",
        (lr / n as f64).exp()
    );
}
