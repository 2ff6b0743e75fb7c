//! One FedSGD training step of the FedAvg CNN, batch 64: forward, backward, eq-3 update.
//!
//! Reports images/s (criterion throughput) and, after criterion's runs, the fraction of this
//! machine's peak FP32 rate that the CNN's FLOPs reach. Peak defaults to 332.8 GFLOP/s (2 cores
//! x 2 FMA ports x 8 f32 lanes x 2 FLOPs x 2.6 GHz, see docs/design/learning.md); override with
//! RSMA_PEAK_GFLOPS. Threads: burn flex uses rayon's global pool (RAYON_NUM_THREADS).
//!
//! `cargo bench -p rsma-learning --bench train_step`

use std::time::Instant;

use burn::tensor::Device;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rsma_learning::model::{batch_tensors, CnnConfig};
use rsma_learning::Dataset;

const BATCH: usize = 64;

fn synthetic(n: usize) -> Dataset {
    // Deterministic pseudo-images: timing does not depend on pixel values.
    let mut s: u32 = 12345;
    let pixels = (0..n * 784)
        .map(|_| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 24) as u8
        })
        .collect();
    Dataset {
        rows: 28,
        cols: 28,
        pixels,
        labels: (0..n).map(|i| (i % 10) as u8).collect(),
    }
}

fn peak_gflops() -> f64 {
    std::env::var("RSMA_PEAK_GFLOPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(332.8)
}

fn bench(c: &mut Criterion) {
    let cfg = CnnConfig::default();
    let device = Device::flex().autodiff();
    let data = synthetic(BATCH);
    let idx: Vec<usize> = (0..BATCH).collect();
    let mut model = Some(cfg.init(&device, 1));
    let mut step = || {
        let (x, y) = batch_tensors(&data, &idx, &device);
        let m = model.take().unwrap();
        let (_loss, g) = m.loss_and_grad(x, y);
        model = Some(m.sgd_step(&g, 0.01, &device));
    };
    let mut group = c.benchmark_group("cnn_train_step");
    group.throughput(Throughput::Elements(BATCH as u64));
    group.sample_size(20);
    group.bench_function("burn_flex_batch64", |b| b.iter(&mut step));
    group.finish();

    // The figure the issue asks for: img/s and % of peak FP32, from a direct timing of 30 steps.
    for _ in 0..3 {
        step();
    }
    let n = 30;
    let t0 = Instant::now();
    for _ in 0..n {
        step();
    }
    let s = t0.elapsed().as_secs_f64() / n as f64;
    let ips = BATCH as f64 / s;
    let gflops = ips * cfg.train_flops() / 1e9;
    println!(
        "burn flex, batch {BATCH}, {} rayon threads: {:.1} ms/step, {:.0} img/s, {:.1} GFLOP/s = {:.1}% of peak {:.1} GFLOP/s ({:.1} MFLOP per training image)",
        rayon_threads(),
        s * 1e3,
        ips,
        gflops,
        100.0 * gflops / peak_gflops(),
        peak_gflops(),
        cfg.train_flops() / 1e6
    );
}

fn rayon_threads() -> String {
    std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into())
}

criterion_group!(benches, bench);
criterion_main!(benches);
