//! What the polish costs and gains on the 48 K = 4, M = 4 study cases (docs/design/downlink.md,
//! "Polish"): SCA iterations, time and C0 with `polish` off and on, default starts.
//! `cargo run --release -p rsma-downlink --example polish`
use rsma_downlink::{solve_slot, SolverSettings};

#[path = "common/cases.rs"]
mod cases;

fn main() {
    let reps = cases::env_or("REPS", 5.0) as usize;
    let (mut it_off, mut it_on, mut t_off, mut t_on) = (0, 0, 0.0, 0.0);
    let (mut max_gain, mut not_conv_off, mut not_conv_on, mut n) = (0.0f64, 0, 0, 0);
    for (mname, scheme, rth, p) in cases::study_cases() {
        let off = SolverSettings::builder().polish(false).build();
        let on = SolverSettings::builder()
            .polish_conic_tolerance(cases::env_or("POLISH_CONIC", 1e-9))
            .polish_tolerance(cases::env_or("POLISH_TOL", 1e-7))
            .build();
        let (f0, c0, i0, ms0) = cases::timed(&p, &off, reps);
        let (f1, c1, i1, ms1) = cases::timed(&p, &on, reps);
        let s0 = solve_slot(&p, &off).unwrap();
        let s1 = solve_slot(&p, &on).unwrap();
        assert_eq!(f0, f1, "{mname} {scheme:?} {rth}: feasibility differs");
        if !f0 {
            continue;
        }
        n += 1;
        it_off += i0;
        it_on += i1;
        t_off += ms0;
        t_on += ms1;
        let gain = (c1 - c0) / c0;
        max_gain = max_gain.max(gain);
        not_conv_off += usize::from(!s0.status.is_converged());
        not_conv_on += usize::from(!s1.status.is_converged());
        if gain < -1e-12 || !s1.status.is_converged() {
            println!(
                "{mname} {scheme:?} {rth}: gain {gain:.2e} status {}",
                s1.status
            );
        }
    }
    println!(
        "{n} feasible cases: SCA iterations {it_off} -> {it_on}, time {t_off:.1} -> {t_on:.1} ms \
         (sum of means, {reps} reps), ratio {:.2}; largest C0 gain {:.2e} relative; \
         not converged {not_conv_off} -> {not_conv_on}",
        t_on / t_off,
        max_gain
    );
}
