//! One BCD iteration of the coupled system (issue 5): the platoon block with the downlink's
//! communication weights (a closed-loop NMPC run of T = 100 steps) followed by the downlink block
//! on the new trajectory (the multi-slot FEEL latency problem), for K = 4 and K = 8 vehicles.
//!
//! `cargo bench -p rsma-system --bench bcd_iteration`

use criterion::{criterion_group, criterion_main, Criterion};
use rsma_system::bcd::{DownlinkBlock, PlatoonBlock};
use rsma_system::run::{platoon_setup, DownlinkStage, PlatoonStage};
use rsma_system::{Config, SchemeName};

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("bcd_iteration");
    group.sample_size(10);
    for vehicles in [4usize, 8] {
        let mut config = Config::default();
        config.scenario.vehicles = vehicles;
        config.feel.enabled = false;
        let (scenario, settings) = platoon_setup(&config).expect("scenario");
        let bits = rsma_system::model_bits(&config);
        let mut platoon = PlatoonStage {
            scenario: scenario.clone(),
            settings,
            standalone: None,
        };
        let mut downlink = DownlinkStage::new(&config, SchemeName::Rsma, bits, &scenario);
        let (_, pv) = platoon.solve(None).expect("stand-alone run");
        let (_, dv) = downlink.solve(&pv.trajectory).expect("downlink");
        group.bench_function(format!("rsma_K{vehicles}"), |b| {
            b.iter(|| {
                let (_, pv) = platoon
                    .solve(Some(&dv.comm_weights))
                    .expect("platoon block");
                downlink.solve(&pv.trajectory).expect("downlink block")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
