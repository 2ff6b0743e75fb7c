//! Termination statuses of the NMPC step: each non-converged path is forced (iteration cap 1,
//! time limit 1 us, for both backends) and its status asserted; the default run converges
//! everywhere; the per-iteration history (Fig 11) is recorded by both backends.

use rsma_platoon::settings::{IpoptOptions, OpenOptions};
use rsma_platoon::status::{Limit, OptimalityMeasure};
use rsma_platoon::{simulate, Backend, Scenario, Settings, SolveStatus};

fn reproducible() -> Settings {
    Settings::builder().reproducible().build().unwrap()
}

#[test]
fn open_default_run_converges_everywhere_and_records_its_outer_iterations() {
    let s = Scenario::s1(4).unwrap().with_steps(20);
    let r = simulate(&s, &reproducible(), None).unwrap();
    let c = r.status_counts;
    assert_eq!(c.steps, 20);
    assert!(c.converged_everywhere(), "{}", c.describe());
    assert_eq!(c.fallback_applied, 0);
    for st in &r.steps {
        // One history entry per ALM outer iteration, at least one per solve; the last one is
        // the returned point, so it equals the step's objective.
        assert!(!st.objective_per_iteration.is_empty());
        assert_eq!(
            st.objective_per_iteration.len(),
            st.infeasibility_per_iteration.len()
        );
        let last = *st.objective_per_iteration.last().unwrap();
        assert!(
            (last - st.objective).abs() <= 1e-9 * st.objective.abs().max(1.0),
            "step {}: last history entry {last} vs objective {}",
            st.step,
            st.objective
        );
        if st.status == SolveStatus::Optimal {
            // Optimal means the ALM's delta test passed: the final F1 violation is small.
            assert!(*st.infeasibility_per_iteration.last().unwrap() <= 1e-2);
        }
    }
}

#[test]
fn open_iteration_cap_one_is_reported_as_iteration_limit() {
    let s = Scenario::s1(4).unwrap().with_steps(10);
    let mut set = reproducible();
    set.open = OpenOptions {
        max_outer_iterations: 1,
        max_inner_iterations: 1,
        max_duration_s: None,
        ..OpenOptions::default()
    };
    let r = simulate(&s, &set, None).unwrap();
    for st in &r.steps {
        assert_eq!(st.status.limit(), Some(Limit::Iterations), "{}", st.status);
        let res = st.status.residuals().unwrap();
        assert_eq!(
            res.optimality_measure,
            OptimalityMeasure::PanocFixedPointResidual
        );
        // Acceptable only within the stated tolerances; otherwise iteration_limit.
        match &st.status {
            SolveStatus::Acceptable { residuals, .. } => {
                assert!(residuals.optimality <= set.open.acceptable_tol);
                assert!(residuals.infeasibility <= set.open.acceptable_constraint_tol);
            }
            SolveStatus::IterationLimit {
                residuals,
                feasible,
            } => {
                assert!(
                    residuals.optimality > set.open.acceptable_tol
                        || residuals.infeasibility > set.open.acceptable_constraint_tol
                );
                assert_eq!(
                    *feasible,
                    residuals.infeasibility <= set.open.acceptable_constraint_tol
                );
                // An infeasible unconverged plan is never applied.
                assert_eq!(st.fallback.is_some(), !feasible);
            }
            other => panic!("step {}: {other}", st.step),
        }
    }
    let c = r.status_counts;
    assert!(c.iteration_limit > 0, "{}", c.describe());
    assert_eq!(c.stopped_by_iteration_limit, 10);
    assert_eq!(c.optimal, 0);
    assert!(!c.converged_everywhere());
    assert_eq!(
        c.fallback_applied + c.unconverged_plan_applied + c.acceptable,
        10
    );
}

#[test]
fn open_time_limit_of_one_microsecond_is_reported_as_time_limit() {
    // No solve of this NLP finishes in 1 us on any machine, so the outcome does not depend on
    // the machine's load.
    let s = Scenario::s1(4).unwrap().with_steps(5);
    let mut set = reproducible();
    set.open.max_duration_s = Some(1e-6);
    let r = simulate(&s, &set, None).unwrap();
    for st in &r.steps {
        assert_eq!(st.status.limit(), Some(Limit::Time), "{}", st.status);
        assert!(!st.status.is_converged() || st.status.residuals().is_some());
    }
    assert_eq!(r.status_counts.stopped_by_time_limit, 5);
    assert_eq!(r.status_counts.optimal, 0);
}

#[test]
fn ipopt_limits_map_to_their_statuses() {
    let s = Scenario::s1(3).unwrap().with_steps(2);
    let base = Settings::builder()
        .backend(Backend::Ipopt)
        .horizon(8)
        .reproducible()
        .build()
        .unwrap();
    // Converged reference: IPOPT's Solve_Succeeded is `optimal`.
    let ok = simulate(&s, &base, None).unwrap();
    assert!(
        ok.status_counts.converged_everywhere(),
        "{}",
        ok.status_counts.describe()
    );
    assert!(ok
        .steps
        .iter()
        .all(|st| st.objective_per_iteration.len() > 1));
    // max_iter = 1: Maximum_Iterations_Exceeded.
    let mut capped = base.clone();
    capped.ipopt = IpoptOptions {
        max_iter: 1,
        ..base.ipopt
    };
    let r = simulate(&s, &capped, None).unwrap();
    for st in &r.steps {
        assert!(
            matches!(st.status, SolveStatus::IterationLimit { .. }),
            "{}",
            st.status
        );
        let res = st.status.residuals().unwrap();
        assert_eq!(
            res.optimality_measure,
            OptimalityMeasure::IpoptDualInfeasibility
        );
        assert!(res.optimality.is_finite() && res.infeasibility.is_finite());
    }
    assert_eq!(r.status_counts.iteration_limit, 2);
    // max_cpu_time = 1 us: Maximum_CpuTime_Exceeded.
    let mut timed = base.clone();
    timed.ipopt.max_cpu_time = 1e-6;
    let r = simulate(&s, &timed, None).unwrap();
    for st in &r.steps {
        assert!(
            matches!(st.status, SolveStatus::TimeLimit { .. }),
            "{}",
            st.status
        );
    }
    assert_eq!(r.status_counts.time_limit, 2);
    assert!(!r.status_counts.converged_everywhere());
}

#[test]
fn results_are_identical_under_one_and_two_rayon_threads() {
    // The crate has no parallel section today; this guards the closed loop (and anything a
    // backend might parallelise) against thread-count-dependent accumulation.
    let s = Scenario::s2(4).unwrap().with_steps(15);
    let set = reproducible();
    let run = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
            .install(|| simulate(&s, &set, None).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert!(a.trajectory == b.trajectory, "trajectories differ");
    for (x, y) in a.steps.iter().zip(&b.steps) {
        assert_eq!(x.status, y.status);
        assert_eq!(x.objective.to_bits(), y.objective.to_bits());
        assert_eq!(x.objective_per_iteration, y.objective_per_iteration);
    }
    assert_eq!(
        a.evaluation.closed_loop_cost.to_bits(),
        b.evaluation.closed_loop_cost.to_bits()
    );
}

#[test]
fn a_stop_flag_ends_the_simulation_before_the_next_step() {
    use rsma_platoon::closed_loop::{make_solver, simulate_stoppable};
    use rsma_platoon::error::PlatoonError;
    use std::sync::atomic::{AtomicBool, Ordering};
    let settings = reproducible();
    // 5000 steps: minutes if the flag were ignored
    let s = Scenario::s1(4).unwrap().with_steps(5000);
    let mut solver = make_solver(&settings);
    let set = AtomicBool::new(true);
    match simulate_stoppable(&s, &settings, None, solver.as_mut(), &set) {
        Err(PlatoonError::Stopped { step: 0 }) => {}
        other => panic!("expected Stopped before step 0, got {:?}", other.is_ok()),
    }
    let stop = AtomicBool::new(false);
    let r = std::thread::scope(|sc| {
        sc.spawn(|| {
            std::thread::sleep(std::time::Duration::from_millis(200));
            stop.store(true, Ordering::SeqCst);
        });
        simulate_stoppable(&s, &settings, None, solver.as_mut(), &stop)
    });
    match r {
        Err(PlatoonError::Stopped { step }) => assert!(step < 5000, "{step}"),
        other => panic!("expected Stopped, got {:?}", other.is_ok()),
    }
}
