//! End-to-end: the coupled run on a small configuration, with the real solvers.

use rsma_system::run::{run_coupled, Quiet};
use rsma_system::{Config, SchemeName};

fn small(coupling: bool) -> Config {
    let mut c = Config::from_toml_str(
        r#"
[scenario]
vehicles = 3
steps = 40
[downlink]
schemes = ["rsma", "noma"]
[bcd]
max_iterations = 3
[feel]
enabled = false
"#,
    )
    .expect("valid config");
    c.bcd.coupling = coupling;
    c
}

#[test]
fn coupling_acts_and_the_bcd_objective_never_increases() {
    let config = small(true);
    let bits = rsma_system::model_bits(&config);
    let coupled = run_coupled(&config, bits, &Quiet).expect("coupled run");
    let uncoupled = run_coupled(&small(false), bits, &Quiet).expect("uncoupled run");
    let mut some_proposal_moved = false;
    for (c, u) in coupled.schemes.iter().zip(&uncoupled.schemes) {
        assert_eq!(c.scheme, u.scheme);
        // The objective of the accepted iterates never increases.
        let accepted: Vec<f64> = c
            .log
            .iter()
            .filter(|i| i.accepted)
            .map(|i| i.objective)
            .collect();
        assert!(accepted.windows(2).all(|w| w[1] <= w[0]), "{:?}", c.log);
        assert!(c.objective <= c.log[0].objective);
        // Motion sets the channels and the CSIT error: distances and eps vary over the run.
        let d = &c.plan.distances[0];
        assert!(
            d.iter().any(|x| (x - d[0]).abs() > 1e-3),
            "distances constant: {d:?}"
        );
        let eps = &c.plan.eps;
        assert!(eps.iter().flatten().any(|&e| e > 0.0), "eps never positive");
        assert!(eps.iter().flatten().all(|&e| (0.0..1.0).contains(&e)));
        // Turning the coupling off leaves the stand-alone point only.
        assert_eq!(u.log.len(), 1);
        assert_eq!(
            u.log[0], c.log[0],
            "both start from the same stand-alone platoon run"
        );
        if c.log.len() > 1 && c.log[1].control_cost != c.log[0].control_cost {
            some_proposal_moved = true;
        }
        // Every reported latency comes from feasible slots up to delivery.
        if let Some(n) = c.plan.latency.latency_slots {
            assert!(c.plan.latency.slots[..n].iter().all(|o| o.feasible));
        }
    }
    assert!(
        some_proposal_moved,
        "the precoders never changed the platoon's plan"
    );
    // NOMA sends the model in every stream, so it is never faster than RSMA here.
    let lat = |run: &rsma_system::run::CoupledRun, s| {
        run.schemes
            .iter()
            .find(|x| x.scheme == s)
            .and_then(|x| x.plan.latency.latency_slots)
    };
    assert!(
        lat(&coupled, SchemeName::Rsma).unwrap_or(usize::MAX)
            <= lat(&coupled, SchemeName::Noma).unwrap_or(usize::MAX)
    );
}
