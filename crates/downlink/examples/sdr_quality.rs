//! The SDR max-min beam against the reweighted-eigenvector heuristic (docs/design/downlink.md,
//! "SDR start"): min_k |g_k^H w|^2 of both beams, the SDR's dual upper bound, Frank-Wolfe
//! iterations and time, on the generated families' channels (normalised by the noise).
//! `cargo run --release -p rsma-downlink --example sdr_quality`
use std::time::Instant;

use rsma_downlink::sdr::max_min_sdr;
use rsma_downlink::starts::max_min_beam;
use rsma_downlink::Complex64 as C;

#[path = "common/families.rs"]
mod families;

fn min_recv(g: &[Vec<C>], w: &[C]) -> f64 {
    let n: f64 = w.iter().map(|c| c.norm_sqr()).sum::<f64>().sqrt();
    g.iter()
        .map(|gk| {
            gk.iter()
                .zip(w)
                .map(|(a, b)| a.conj() * b)
                .sum::<C>()
                .norm_sqr()
                / (n * n)
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let mut cases = families::platoon_ula(5);
    cases.extend(families::rayleigh_overloaded(5));
    cases.extend(families::lanes_mixed_eps(5));
    cases.extend(families::random_mix(20));
    println!(
        "| case | K | M | heuristic / SDR upper | SDR beam / SDR upper | FW iterations | ms |"
    );
    println!("|---|---|---|---|---|---|---|");
    let (mut n, mut gain_sum) = (0, 0.0);
    for c in cases.iter().step_by(1) {
        if c.problem.scheme == rsma_downlink::Scheme::Rsma {
            continue; // same channels as the MU-LP case
        }
        let np = c.problem.normalize().expect("valid");
        let g = &np.g;
        let t = Instant::now();
        let h = max_min_beam(g);
        let r = max_min_sdr(g, &h);
        let ms = 1e3 * t.elapsed().as_secs_f64();
        let hv = min_recv(g, &h);
        n += 1;
        gain_sum += r.beam_value / hv;
        println!(
            "| {} | {} | {} | {:.4} | {:.4} | {} | {:.2} |",
            c.label,
            g.len(),
            g[0].len(),
            hv / r.sdr_upper,
            r.beam_value / r.sdr_upper,
            r.iterations,
            ms
        );
    }
    println!(
        "mean SDR beam / heuristic value: {:.3} over {n} channel sets",
        gain_sum / n as f64
    );
}
