//! Run one closed loop and print the summary: `cargo run --release -p rsma-platoon --example
//! closed_loop -- s1 4 [ipopt|open] [dry|rain] [horizon]`.
use rsma_platoon::{simulate, Scenario, Settings};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let name = a.get(1).map_or("s1", |s| s.as_str());
    let k: usize = a.get(2).map_or(Ok(4), |s| s.parse())?;
    let backend = a.get(3).map_or("ipopt", |s| s.as_str()).parse()?;
    let weather = a.get(4).map_or("dry", |s| s.as_str()).parse()?;
    let horizon: usize = a.get(5).map_or(Ok(20), |s| s.parse())?;
    let scenario = Scenario::by_name(name, k)?.with_weather(weather);
    let mut settings = Settings::builder()
        .backend(backend)
        .horizon(horizon)
        .build()?;
    if let Ok(v) = std::env::var("OPEN_TOL") {
        settings.open.tol = v.parse()?;
    }
    if let Ok(v) = std::env::var("OPEN_CTOL") {
        settings.open.constraint_tol = v.parse()?;
    }
    if let Ok(v) = std::env::var("IPOPT_TOL") {
        settings.ipopt.tol = v.parse()?;
    }
    if let Ok(v) = std::env::var("IPOPT_MU") {
        settings.ipopt.mu_init = v.parse()?;
    }
    if let Ok(v) = std::env::var("OPEN_PEN") {
        settings.open.initial_penalty = v.parse()?;
    }
    if let Ok(v) = std::env::var("OPEN_INNER") {
        settings.open.max_inner_iterations = v.parse()?;
    }
    if let Ok(v) = std::env::var("OPEN_OUTER") {
        settings.open.max_outer_iterations = v.parse()?;
    }
    if let Ok(v) = std::env::var("OPEN_CAP") {
        settings.open.max_duration_s = Some(v.parse()?);
    }
    if let Ok(v) = std::env::var("OPEN_MEM") {
        settings.open.lbfgs_memory = v.parse()?;
    }
    if let Ok(v) = std::env::var("PRUNE") {
        settings.prune = v == "1";
    }
    let r = simulate(&scenario, &settings, None)?;
    let e = &r.evaluation;
    println!(
        "{name} K={k} {}: solve ms median {:.2} p95 {:.2} max {:.2}; failed {}; J {:.3}; min dist {:.3} at {:?}; obst {:?}; task {:?}; bounds {:.2e}",
        r.backend, e.solve_ms.median, e.solve_ms.p95, e.solve_ms.max, r.failed_steps, e.closed_loop_cost,
        e.min_vehicle_distance_m, e.min_vehicle_distance_at, e.min_obstacle_distance_m, e.task, e.bounds.max()
    );
    println!(
        "cpu ms median {:.2} p95 {:.2} max {:.2}",
        e.solve_cpu_ms.median, e.solve_cpu_ms.p95, e.solve_cpu_ms.max
    );
    let iters: Vec<(usize, String)> = r
        .steps
        .iter()
        .map(|s| (s.iterations, format!("{:.1}", s.solve_cpu_ms)))
        .collect();
    println!("iterations/cpu ms: {:?}", iters);
    println!(
        "objective steps 0,30,60,90: {:?}",
        [0usize, 30, 60, 90].map(|j| r.steps.get(j).map(|s| s.objective))
    );
    println!(
        "terms: {:?}",
        r.steps
            .iter()
            .map(|s| s.num_separation_terms)
            .collect::<Vec<_>>()
    );
    for s in r.steps.iter().filter(|s| s.fallback.is_some()).take(5) {
        println!("step {} failed: {}", s.step, s.status);
    }
    println!("{:?}", e.motion);
    Ok(())
}
