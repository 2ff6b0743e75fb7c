//! One NMPC step (the solve of eq 31 from the shifted previous plan) for K = 4 and K = 8, at a
//! representative step of S1 (j = 40: lane changes under way), for both backends.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use rsma_platoon::closed_loop::make_solver;
use rsma_platoon::closed_loop::simulate_with;
use rsma_platoon::nmpc::problem::StepData;
use rsma_platoon::nmpc::solve_step;
use rsma_platoon::{Backend, Bicycle, Scenario, Settings};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("nmpc_step");
    g.sample_size(20);
    for k in [4usize, 8] {
        for backend in [Backend::Open, Backend::Ipopt] {
            let s = Scenario::s1(k).unwrap();
            let settings = Settings::builder()
                .backend(backend)
                .reproducible()
                .build()
                .unwrap();
            // Run the closed loop to j = 40 to get a realistic state, previous input and plan.
            let j0 = 40;
            let mut solver = make_solver(&settings);
            let prefix =
                simulate_with(&s.clone().with_steps(j0), &settings, None, solver.as_mut()).unwrap();
            let z0: Vec<_> = prefix.trajectory.states.iter().map(|v| v[j0]).collect();
            let u_prev: Vec<_> = prefix.trajectory.inputs.iter().map(|v| v[j0 - 1]).collect();
            let model = Bicycle::new(s.vehicle, s.dt, settings.yaw_model);
            let regions = s.forbidden_regions();
            let n = settings.horizon;
            let warm = {
                let d = StepData {
                    scenario: &s,
                    settings: &settings,
                    model: &model,
                    j0: j0 - 1,
                    z0: &prefix
                        .trajectory
                        .states
                        .iter()
                        .map(|v| v[j0 - 1])
                        .collect::<Vec<_>>(),
                    u_prev: &prefix
                        .trajectory
                        .inputs
                        .iter()
                        .map(|v| if j0 >= 2 { v[j0 - 2] } else { [0.0, 0.0] })
                        .collect::<Vec<_>>(),
                    comm_weights: None,
                    regions: &regions,
                };
                let r = solve_step(solver.as_mut(), &d, &vec![vec![[0.0, 0.0]; n]; k]);
                r.plans
                    .iter()
                    .map(|p| (0..n).map(|i| p[(i + 1).min(n - 1)]).collect::<Vec<_>>())
                    .collect::<Vec<_>>()
            };
            let d = StepData {
                scenario: &s,
                settings: &settings,
                model: &model,
                j0,
                z0: &z0,
                u_prev: &u_prev,
                comm_weights: None,
                regions: &regions,
            };
            g.bench_with_input(
                BenchmarkId::new(format!("{backend:?}").to_lowercase(), k),
                &k,
                |b, _| b.iter(|| solve_step(solver.as_mut(), &d, &warm)),
            );
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
