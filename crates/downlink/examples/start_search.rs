//! Which generated cases gain from more starts? One 32-start solve per case (polish off); the
//! best C0 of the first N starts is the running maximum over the start log (exact for MU-LP and
//! NOMA, whose start lists are prefixes; RS's MU-LP-started runs depend on N).
//! `FAMILY_SIZES=... cargo run --release -p rsma-downlink --example start_search`
use rayon::prelude::*;
use rsma_downlink::SolverSettings;

#[path = "common/families.rs"]
mod families;

fn main() {
    let sizes: Vec<usize> = std::env::var("FAMILY_SIZES")
        .unwrap_or_else(|_| "10,10,10,12,60".into())
        .split(',')
        .map(|x| x.trim().parse().expect("integers"))
        .collect();
    let n: usize = std::env::var("N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(32);
    let mut cases = families::all(sizes[0], sizes[1], sizes[2], sizes[3], sizes[4]);
    if let Some(n) = std::env::var("SMALL").ok().and_then(|v| v.parse().ok()) {
        cases.extend(families::small_mix(n));
    }
    if let Ok(km) = std::env::var("IID_KM") {
        // "n,k,m": extra i.i.d. Rayleigh NOMA cases
        let v: Vec<usize> = km.split(',').map(|x| x.parse().expect("n,k,m")).collect();
        cases.extend(families::rayleigh_iid(v[0], v[1], v[2]));
    }
    let rows: Vec<String> = cases
        .par_iter()
        .filter_map(|c| {
            let s = SolverSettings::builder().starts(n).threads(1).build();
            let sol = rsma_downlink::solve_slot(&c.problem, &s).ok()?;
            let c0: Vec<f64> = sol
                .start_log
                .iter()
                .map(|l| l.multicast_bps.unwrap_or(f64::NEG_INFINITY))
                .collect();
            let best_of = |k: usize| c0.iter().take(k).cloned().fold(f64::NEG_INFINITY, f64::max);
            let b = best_of(c0.len());
            if !b.is_finite() {
                return None;
            }
            let argmax = c0.iter().position(|&x| x == b).unwrap_or(0);
            Some(format!(
                "{} gain32/1 {:.3e} gain32/2 {:.3e} gain32/8 {:.3e} winner {} ({})",
                c.label,
                (b - best_of(1)) / b,
                (b - best_of(2)) / b,
                (b - best_of(8)) / b,
                argmax,
                sol.start_log[argmax].start
            ))
        })
        .collect();
    for r in rows {
        println!("{r}");
    }
}
