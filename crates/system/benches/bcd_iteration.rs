//! One BCD iteration of the coupled system (issue 5): the platoon block with the downlink's
//! communication weights (a closed-loop NMPC run of T = 100 steps) followed by the downlink block
//! on the new trajectory (the multi-slot FEEL latency problem), for K = 4 and K = 8 followers
//! (5 and 9 vehicles with the LV), plus each block alone.
//!
//! `cargo bench -p rsma-system --bench bcd_iteration`

use criterion::{criterion_group, criterion_main, Criterion};
use rsma_system::bcd::{DownlinkBlock, PlatoonBlock};
use rsma_system::run::{platoon_setup, DownlinkStage, PlatoonStage};
use rsma_system::{Config, SchemeName};

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("bcd_iteration");
    group
        .sample_size(10)
        .measurement_time(std::time::Duration::from_secs(20))
        .warm_up_time(std::time::Duration::from_secs(1));
    // K = followers (the paper's K); the platoon has K + 1 vehicles with the LV
    for followers in [4usize, 8] {
        let mut config = Config::default();
        config.scenario.vehicles = followers + 1;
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
        group.bench_function(format!("rsma_K{followers}"), |b| {
            b.iter(|| {
                let (_, pv) = platoon
                    .solve(Some(&dv.comm_weights))
                    .expect("platoon block");
                downlink.solve(&pv.trajectory).expect("downlink block")
            })
        });
        // the two blocks on their own
        group.bench_function(format!("rsma_K{followers}_platoon_block"), |b| {
            b.iter(|| {
                platoon
                    .solve(Some(&dv.comm_weights))
                    .expect("platoon block")
            })
        });
        group.bench_function(format!("rsma_K{followers}_downlink_block"), |b| {
            b.iter(|| downlink.solve(&pv.trajectory).expect("downlink block"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
