mod common;

use std::sync::atomic::{AtomicBool, Ordering};

use burn::tensor::Device;
use rsma_learning::dataset::{shard, Partition, Splits};
use rsma_learning::fed::{batch_indices, Algorithm, FedConfig, FedTrainer, PartitionSpec};
use rsma_learning::model::{batch_tensors, ParamVec};
use rsma_learning::run::{run, RunOptions};
use rsma_learning::CnnConfig;

/// A small CNN of the same architecture, so tests train in seconds.
fn small() -> CnnConfig {
    CnnConfig {
        side: 12,
        channels1: 4,
        channels2: 8,
        hidden: 16,
        classes: 10,
        kernel: 3,
    }
}

fn config(k: usize, algorithm: Algorithm) -> FedConfig {
    FedConfig {
        vehicles: k,
        algorithm,
        batch_size: 8,
        learning_rate: 0.1,
        partition: PartitionSpec::Iid,
        seed: 7,
        model: small(),
    }
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn b0_is_parameter_count_times_32_bits() {
    let cfg = CnnConfig::default();
    let device = Device::flex();
    let cnn = cfg.init(&device, 0);
    use burn::module::Module;
    // The analytic count agrees with burn's count of the built network.
    assert_eq!(cnn.num_params(), cfg.param_count());
    assert_eq!(cnn.params().len(), cfg.param_count());
    assert_eq!(cfg.model_bits(), 32 * cnn.num_params() as u64);
    assert_eq!(rsma_learning::default_model_bits(), cfg.model_bits());
    let s = small();
    assert_eq!(s.init(&device, 0).num_params(), s.param_count());
}

#[test]
fn initialisation_is_seeded() {
    let device = Device::flex().autodiff();
    let a = small().init(&device, 3).params().to_host();
    let b = small().init(&device, 3).params().to_host();
    let c = small().init(&device, 4).params().to_host();
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn eq2_average_of_equal_shards_equals_gradient_on_union() {
    let data = common::synthetic(32, 12, 11);
    let device = Device::flex().autodiff();
    let model = small().init(&device, 1);
    let k = 4;
    let per: Vec<ParamVec> = (0..k)
        .map(|j| {
            let idx: Vec<usize> = (j * 8..(j + 1) * 8).collect();
            let (x, y) = batch_tensors(&data, &idx, &device);
            model.loss_and_grad(x, y).1
        })
        .collect();
    let avg = ParamVec::mean(&per).to_host();
    let all: Vec<usize> = (0..32).collect();
    let (x, y) = batch_tensors(&data, &all, &device);
    let union = model.loss_and_grad(x, y).1.to_host();
    let scale = union.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(scale > 1e-3, "a non-trivial gradient");
    let d = max_abs_diff(&avg, &union);
    assert!(
        d <= 1e-5 * scale.max(1.0),
        "eq 2 mean vs union: {d} (scale {scale})"
    );
    // And unequal shards would not give it: the mean of a 4-shard and a 28-shard differs.
    let g4 = {
        let (x, y) = batch_tensors(&data, &all[..4], &device);
        model.loss_and_grad(x, y).1
    };
    let g28 = {
        let (x, y) = batch_tensors(&data, &all[4..], &device);
        model.loss_and_grad(x, y).1
    };
    assert!(max_abs_diff(&ParamVec::mean(&[g4, g28]).to_host(), &union) > 10.0 * d.max(1e-7));
}

#[test]
fn fedsgd_with_one_vehicle_is_plain_sgd() {
    let data = common::synthetic(40, 12, 12);
    let cfg = config(1, Algorithm::FedSgd);
    let mut fed = FedTrainer::new(cfg.clone(), data.clone()).unwrap();
    let shard0 = fed.shards()[0].clone();
    assert_eq!(shard0.len(), 40);
    for _ in 0..7 {
        fed.step_round();
    }
    // Plain mini-batch SGD over the same batch sequence, written out directly.
    let device = Device::flex().autodiff();
    let mut model = cfg.model.init(&device, cfg.seed);
    for step in 0..7 {
        let idx = batch_indices(&shard0, cfg.seed, 0, step, cfg.batch_size);
        let (x, y) = batch_tensors(&data, &idx, &device);
        let (_, g) = model.loss_and_grad(x, y);
        model = model.sgd_step(&g, cfg.learning_rate, &device);
    }
    assert_eq!(fed.params_host(), model.params().to_host());
}

#[test]
fn fedsgd_round_steps_along_the_mean_of_local_gradients() {
    // One round of FedSGD with K = 3 equals w - eta * mean_k g_k computed by hand.
    let data = common::synthetic(48, 12, 13);
    let cfg = config(3, Algorithm::FedSgd);
    let mut fed = FedTrainer::new(cfg.clone(), data).unwrap();
    let w0 = fed.params_host();
    let grads: Vec<Vec<f32>> = (0..3)
        .map(|k| fed.local_gradient(k, 0).1.to_host())
        .collect();
    fed.step_round();
    let w1 = fed.params_host();
    let expect: Vec<f32> = (0..w0.len())
        .map(|i| {
            w0[i] - (cfg.learning_rate as f32) * (grads[0][i] + grads[1][i] + grads[2][i]) / 3.0
        })
        .collect();
    assert!(max_abs_diff(&w1, &expect) < 1e-6);
    assert_ne!(w0, w1);
}

#[test]
fn batches_walk_the_shard_in_epochs() {
    let shard_: Vec<usize> = (100..130).collect();
    let mut seen: Vec<usize> = (0..3)
        .flat_map(|s| batch_indices(&shard_, 1, 2, s, 10))
        .collect();
    seen.sort();
    assert_eq!(seen, shard_, "one epoch = every image once");
    assert_eq!(
        batch_indices(&shard_, 1, 2, 4, 10),
        batch_indices(&shard_, 1, 2, 4, 10)
    );
    assert_ne!(
        batch_indices(&shard_, 1, 2, 3, 10),
        batch_indices(&shard_, 1, 2, 0, 10),
        "new epoch, new order"
    );
}

#[test]
fn shards_partition_the_data() {
    let data = common::synthetic(500, 4, 14);
    for p in [
        Partition::Iid,
        Partition::Dirichlet { alpha: 0.3 },
        Partition::Dirichlet { alpha: 100.0 },
    ] {
        let s = shard(&data.labels, 5, p, 3).unwrap();
        assert_eq!(s.len(), 5);
        assert!(s.iter().all(|x| !x.is_empty()));
        let mut all: Vec<usize> = s.concat();
        all.sort();
        assert_eq!(all, (0..500).collect::<Vec<_>>(), "{p}");
        assert_eq!(s, shard(&data.labels, 5, p, 3).unwrap(), "seeded");
    }
    let iid = shard(&data.labels, 5, Partition::Iid, 3).unwrap();
    assert!(iid.iter().all(|x| x.len() == 100));
    // Label skew: the mean per-shard label entropy falls as alpha falls.
    let entropy = |s: &Vec<Vec<usize>>| -> f64 {
        s.iter()
            .map(|sh| {
                let mut c = [0f64; 10];
                sh.iter().for_each(|&i| c[data.labels[i] as usize] += 1.0);
                let n = sh.len() as f64;
                c.iter()
                    .filter(|&&x| x > 0.0)
                    .map(|&x| -(x / n) * (x / n).ln())
                    .sum::<f64>()
            })
            .sum::<f64>()
            / s.len() as f64
    };
    let skewed = shard(&data.labels, 5, Partition::Dirichlet { alpha: 0.1 }, 3).unwrap();
    assert!(
        entropy(&skewed) < entropy(&iid) - 0.3,
        "{} vs {}",
        entropy(&skewed),
        entropy(&iid)
    );
    assert!(shard(&data.labels, 0, Partition::Iid, 0).is_err());
    assert!(shard(&data.labels[..3], 5, Partition::Iid, 0).is_err());
}

fn splits() -> Splits {
    Splits {
        train: common::synthetic(240, 12, 21),
        val: common::synthetic(60, 12, 22),
        test: common::synthetic(60, 12, 23),
    }
}

#[test]
fn training_lowers_the_validation_loss() {
    let s = splits();
    for alg in [Algorithm::FedSgd, Algorithm::FedAvg { local_epochs: 1 }] {
        let mut fed = FedTrainer::new(config(3, alg), s.train.clone()).unwrap();
        let before = fed.evaluate(&s.val);
        let rounds = if alg == Algorithm::FedSgd { 60 } else { 15 };
        for _ in 0..rounds {
            fed.step_round();
        }
        let after = fed.evaluate(&s.val);
        assert!(
            after.loss < 0.7 * before.loss,
            "{alg}: {} -> {}",
            before.loss,
            after.loss
        );
        assert!(
            after.accuracy > before.accuracy + 0.2,
            "{alg}: {} -> {}",
            before.accuracy,
            after.accuracy
        );
        assert_eq!(after.predictions.len(), s.val.len());
    }
}

#[test]
fn resume_after_interruption_gives_the_uninterrupted_model() {
    let s = splits();
    for alg in [Algorithm::FedSgd, Algorithm::FedAvg { local_epochs: 1 }] {
        let cfg = FedConfig {
            partition: PartitionSpec::Dirichlet(0.5),
            ..config(3, alg)
        };
        let a = tempfile::tempdir().unwrap();
        let b = tempfile::tempdir().unwrap();
        let mut opts = RunOptions::new(a.path(), 6);
        opts.eval_every = 2;
        opts.checkpoint_every = 4;
        let never = AtomicBool::new(false);
        let full = run(cfg.clone(), &s, &opts, &never, |_| {}).unwrap();
        assert!(!full.interrupted && full.resumed_from.is_none());
        assert_eq!(full.rows.len(), 6);

        // Interrupted after round 3 (between checkpoints): the stop request checkpoints it.
        opts.out_dir = b.path().to_path_buf();
        let stop = AtomicBool::new(false);
        let part = run(cfg.clone(), &s, &opts, &stop, |p| {
            if p.round == 3 {
                stop.store(true, Ordering::SeqCst);
            }
        })
        .unwrap();
        assert!(part.interrupted);
        assert_eq!(part.rows.len(), 3);
        let rest = run(cfg.clone(), &s, &opts, &never, |_| {}).unwrap();
        assert_eq!(rest.resumed_from, Some(3), "no completed round lost");
        assert_eq!(rest.params, full.params, "{alg}: same final model");
        let strip = |r: &[rsma_learning::metrics::MetricsRow]| -> Vec<(usize, f64, Option<f64>, Option<f64>)> {
            r.iter().map(|x| (x.round, x.train_loss, x.val_acc, x.test_loss)).collect()
        };
        assert_eq!(strip(&rest.rows), strip(&full.rows));
        let csv = rsma_learning::metrics::read_csv(&b.path().join("metrics.csv")).unwrap();
        assert_eq!(strip(&csv), strip(&full.rows));

        // A checkpoint of other settings is refused, not silently mixed.
        let other = FedConfig { seed: 8, ..cfg };
        let err = run(other, &s, &opts, &never, |_| {})
            .unwrap_err()
            .to_string();
        assert!(err.contains("--fresh"), "{err}");
    }
}

/// Rounds and evaluation run their followers and batches in parallel: the parameters and the
/// metrics must not depend on the thread count (1 vs 3 threads, FedSGD and FedAvg).
#[test]
fn rounds_and_evaluation_are_bit_identical_on_any_thread_count() {
    let data = common::synthetic(96, 12, 31);
    let test = common::synthetic(70, 12, 32);
    let on = |threads: usize, algorithm: Algorithm| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool");
        pool.install(|| {
            let mut fed = FedTrainer::new(config(3, algorithm), data.clone()).unwrap();
            for _ in 0..3 {
                fed.step_round();
            }
            // batches of 500 would be one chunk: evaluate in chunks of 16 so that they split
            let e = fed.model().evaluate(&test, 16, fed.device());
            (fed.params_host(), e.loss, e.accuracy, e.predictions)
        })
    };
    for algorithm in [Algorithm::FedSgd, Algorithm::FedAvg { local_epochs: 1 }] {
        let one = on(1, algorithm);
        let three = on(3, algorithm);
        assert_eq!(one.0, three.0, "{algorithm:?}: parameters after 3 rounds");
        assert_eq!(one.1.to_bits(), three.1.to_bits(), "{algorithm:?}: loss");
        assert_eq!(one.2, three.2, "{algorithm:?}: accuracy");
        assert_eq!(one.3, three.3, "{algorithm:?}: predictions");
        assert_eq!(one.3.len(), 70);
    }
}
