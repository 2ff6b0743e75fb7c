//! Federated training driven round by round: FedSGD (eqs 1-3) and FedAvg.
//!
//! FedSGD, round n (the paper's FEEL system):
//! 1. the LV broadcasts `w^n` (the multicast message of the downlink);
//! 2. FV k draws a mini-batch of B images from its shard D_k and computes the gradient
//!    `g_k^n = grad F_k(w^n)` of the mean loss on it (eq 1, estimated on the batch);
//! 3. the LV averages `g^n = (1/K) sum_k g_k^n` (eq 2) and steps `w^{n+1} = w^n - eta g^n` (eq 3).
//!
//! FedAvg (McMahan et al. 2017, an option beyond the paper): FV k starts from `w^n`, runs E
//! epochs of mini-batch SGD with step eta over its shard, and the LV averages the local models
//! weighted by shard size, `w^{n+1} = sum_k (|D_k| / |D|) w_k`.
//!
//! Mini-batches are a pure function of (seed, follower, local step): follower k walks through
//! its shard in epochs, each epoch a fresh seeded permutation. So the whole run is a function
//! of the seed and the round number, and resuming from round n's checkpoint reproduces the
//! uninterrupted run exactly.

use std::time::Instant;

use burn::tensor::Device;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::dataset::{self, DataError, Dataset, Partition};
use crate::model::{batch_tensors, Cnn, CnnConfig, Evaluation, ParamVec};

/// Aggregation scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Algorithm {
    /// One mini-batch gradient per FV, averaged, one step per round (eqs 1-3).
    FedSgd,
    /// `local_epochs` epochs of local SGD per FV, models averaged by shard size.
    FedAvg { local_epochs: usize },
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Algorithm::FedSgd => write!(f, "fedsgd"),
            Algorithm::FedAvg { local_epochs } => write!(f, "fedavg(E={local_epochs})"),
        }
    }
}

/// Settings of a federated run (defaults: the paper's platoon of 3 FVs, FedSGD).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FedConfig {
    /// K, the number of follower vehicles holding data.
    pub vehicles: usize,
    pub algorithm: Algorithm,
    /// B, each FV's mini-batch size.
    pub batch_size: usize,
    /// eta of eq 3 (and the local step of FedAvg).
    pub learning_rate: f64,
    pub partition: PartitionSpec,
    pub seed: u64,
    pub model: CnnConfig,
}

/// Serializable form of [`Partition`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum PartitionSpec {
    Iid,
    Dirichlet(f64),
}

impl From<Partition> for PartitionSpec {
    fn from(p: Partition) -> Self {
        match p {
            Partition::Iid => PartitionSpec::Iid,
            Partition::Dirichlet { alpha } => PartitionSpec::Dirichlet(alpha),
        }
    }
}
impl From<PartitionSpec> for Partition {
    fn from(p: PartitionSpec) -> Self {
        match p {
            PartitionSpec::Iid => Partition::Iid,
            PartitionSpec::Dirichlet(alpha) => Partition::Dirichlet { alpha },
        }
    }
}

impl Default for FedConfig {
    fn default() -> Self {
        FedConfig {
            vehicles: 3,
            algorithm: Algorithm::FedSgd,
            batch_size: 64,
            learning_rate: 0.05,
            partition: PartitionSpec::Iid,
            seed: 0,
            model: CnnConfig::default(),
        }
    }
}

impl FedConfig {
    /// Check the settings; the message names the option and the fix.
    pub fn validate(&self) -> Result<(), String> {
        if self.vehicles == 0 {
            return Err("--vehicles must be at least 1".into());
        }
        if self.batch_size == 0 {
            return Err("--batch must be at least 1".into());
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(format!(
                "--lr must be a positive number, got {}",
                self.learning_rate
            ));
        }
        if let Algorithm::FedAvg { local_epochs: 0 } = self.algorithm {
            return Err("--local-epochs must be at least 1".into());
        }
        Ok(())
    }
}

/// What one round did.
#[derive(Debug, Clone, PartialEq)]
pub struct RoundReport {
    /// 1-based index of the completed round.
    pub round: usize,
    /// Mean over FVs of their mean mini-batch training loss in this round (at `w^n` for FedSGD;
    /// averaged over the local steps for FedAvg).
    pub train_loss: f64,
    /// Wall-clock seconds of each FV's local computation (measured here, sequentially).
    pub local_compute_s: Vec<f64>,
}

/// Federated training state: the global model, the shards, the round counter.
pub struct FedTrainer {
    config: FedConfig,
    device: Device,
    model: Option<Cnn>,
    train: Dataset,
    shards: Vec<Vec<usize>>,
    round: usize,
}

/// Salt of the per-follower batch permutations.
const SALT_BATCH: u64 = 0xba7c_0000_0000_0004;

/// Images of follower `vehicle`'s local step `step`: positions `step*B .. step*B+B` of the
/// endless sequence of seeded per-epoch permutations of its shard.
pub fn batch_indices(
    shard: &[usize],
    seed: u64,
    vehicle: usize,
    step: usize,
    batch: usize,
) -> Vec<usize> {
    let n = shard.len();
    let mut out = Vec::with_capacity(batch);
    let mut cached: Option<(usize, Vec<usize>)> = None;
    for pos in step * batch..step * batch + batch {
        let (epoch, i) = (pos / n, pos % n);
        if cached.as_ref().map(|c| c.0) != Some(epoch) {
            let mut perm = shard.to_vec();
            let s = seed ^ SALT_BATCH ^ ((vehicle as u64) << 40) ^ (epoch as u64);
            perm.shuffle(&mut ChaCha8Rng::seed_from_u64(s));
            cached = Some((epoch, perm));
        }
        out.push(cached.as_ref().expect("set above").1[i]);
    }
    out
}

impl FedTrainer {
    /// A fresh run: shards the training set over `config.vehicles` FVs and initialises the model
    /// from the seed.
    pub fn new(config: FedConfig, train: Dataset) -> Result<FedTrainer, DataError> {
        config
            .validate()
            .map_err(|what| DataError::Invalid { what })?;
        if (train.rows, train.cols) != (config.model.side, config.model.side) {
            return Err(DataError::Invalid {
                what: format!(
                    "images are {}x{} but the CNN expects {}x{}",
                    train.rows, train.cols, config.model.side, config.model.side
                ),
            });
        }
        let shards = dataset::shard(
            &train.labels,
            config.vehicles,
            config.partition.into(),
            config.seed,
        )?;
        let device = Device::flex().autodiff();
        let model = config.model.init(&device, config.seed);
        Ok(FedTrainer {
            config,
            device,
            model: Some(model),
            train,
            shards,
            round: 0,
        })
    }

    pub fn config(&self) -> &FedConfig {
        &self.config
    }
    /// Number of completed rounds.
    pub fn round(&self) -> usize {
        self.round
    }
    pub fn shards(&self) -> &[Vec<usize>] {
        &self.shards
    }
    pub fn model(&self) -> &Cnn {
        self.model.as_ref().expect("model present between calls")
    }
    pub fn device(&self) -> &Device {
        &self.device
    }
    /// B0: bits of the global model multicast each round.
    pub fn model_bits(&self) -> u64 {
        self.config.model.model_bits()
    }
    /// Rounds that make one pass over the training data (FedSGD: |D_k| / B for the largest
    /// shard; FedAvg: 1 / E).
    pub fn rounds_per_epoch(&self) -> f64 {
        match self.config.algorithm {
            Algorithm::FedSgd => {
                let n = self.shards.iter().map(Vec::len).max().unwrap_or(1);
                n as f64 / self.config.batch_size as f64
            }
            Algorithm::FedAvg { local_epochs } => 1.0 / local_epochs as f64,
        }
    }

    /// Global parameters on the host (for checkpoints).
    pub fn params_host(&self) -> Vec<f32> {
        self.model().params().to_host()
    }

    /// Restore the global model and the round counter (from a checkpoint).
    pub fn restore(&mut self, round: usize, params: &[f32]) -> Result<(), DataError> {
        let layout = self.model().params();
        if layout.len() != params.len() {
            return Err(DataError::Invalid {
                what: format!(
                    "checkpoint holds {} parameters but the CNN has {}",
                    params.len(),
                    layout.len()
                ),
            });
        }
        let plain = self.device.clone().without_autodiff();
        let mut off = 0;
        let parts = layout
            .0
            .iter()
            .map(|t| {
                let n = t.dims()[0];
                let v = params[off..off + n].to_vec();
                off += n;
                burn::tensor::Tensor::<1>::from_data(burn::tensor::TensorData::new(v, [n]), &plain)
            })
            .collect();
        let model = self.model.take().expect("model present");
        self.model = Some(model.load_params(&ParamVec(parts), &self.device));
        self.round = round;
        Ok(())
    }

    /// FV `k`'s gradient of eq 1 at the current model on its `step`-th mini-batch.
    pub fn local_gradient(&self, k: usize, step: usize) -> (f64, ParamVec) {
        self.local_gradient_of(self.model(), k, step)
    }

    /// As [`FedTrainer::local_gradient`], at the parameters of `model`.
    fn local_gradient_of(&self, model: &Cnn, k: usize, step: usize) -> (f64, ParamVec) {
        let idx = batch_indices(
            &self.shards[k],
            self.config.seed,
            k,
            step,
            self.config.batch_size,
        );
        let (x, y) = batch_tensors(&self.train, &idx, &self.device);
        model.loss_and_grad(x, y)
    }

    /// Run one communication round; returns what it did.
    pub fn step_round(&mut self) -> RoundReport {
        let n = self.round;
        let lr = self.config.learning_rate;
        let k_total = self.config.vehicles;
        let mut times = Vec::with_capacity(k_total);
        let mut losses = Vec::with_capacity(k_total);
        match self.config.algorithm {
            Algorithm::FedSgd => {
                // The followers' gradients are independent: computed in parallel, each on its
                // own copy of the global model (separate autodiff leaves), and averaged in
                // follower order, so the round is bit-identical on any thread count.
                let global = self.model().params();
                let locals: Vec<(f64, f64, ParamVec)> = (0..k_total)
                    .into_par_iter()
                    .map(|k| {
                        let t0 = Instant::now();
                        let local = self.model().clone().load_params(&global, &self.device);
                        let (loss, g) = self.local_gradient_of(&local, k, n);
                        (t0.elapsed().as_secs_f64(), loss, g)
                    })
                    .collect();
                let mut grads = Vec::with_capacity(k_total);
                for (t, loss, g) in locals {
                    times.push(t);
                    losses.push(loss);
                    grads.push(g);
                }
                let mean = ParamVec::mean(&grads); // eq 2
                let model = self.model.take().expect("model present");
                self.model = Some(model.sgd_step(&mean, lr, &self.device)); // eq 3
            }
            Algorithm::FedAvg { local_epochs } => {
                let global = self.model().params();
                let total: usize = self.shards.iter().map(Vec::len).sum();
                // local trainings in parallel, averaged in follower order (bit-identical on any
                // thread count)
                let trained: Vec<(f64, f64, f64, ParamVec)> = (0..k_total)
                    .into_par_iter()
                    .map(|k| {
                        let t0 = Instant::now();
                        let nk = self.shards[k].len();
                        let steps = local_epochs * nk.div_ceil(self.config.batch_size);
                        let mut local = self.model().clone().load_params(&global, &self.device);
                        let mut sum = 0.0;
                        for j in 0..steps {
                            let (loss, g) = self.local_gradient_of(&local, k, n * steps + j);
                            sum += loss;
                            local = local.sgd_step(&g, lr, &self.device);
                        }
                        (
                            t0.elapsed().as_secs_f64(),
                            sum / steps as f64,
                            nk as f64 / total as f64,
                            local.params(),
                        )
                    })
                    .collect();
                let mut locals = Vec::with_capacity(k_total);
                for (t, loss, w, p) in trained {
                    times.push(t);
                    losses.push(loss);
                    locals.push((w, p));
                }
                let parts: Vec<(f64, &ParamVec)> = locals.iter().map(|(w, p)| (*w, p)).collect();
                let avg = ParamVec::weighted_sum(&parts);
                let model = self.model.take().expect("model present");
                self.model = Some(model.load_params(&avg, &self.device));
            }
        }
        self.round += 1;
        RoundReport {
            round: self.round,
            train_loss: losses.iter().sum::<f64>() / losses.len() as f64,
            local_compute_s: times,
        }
    }

    /// Loss, accuracy and predictions of the global model on `data`.
    pub fn evaluate(&self, data: &Dataset) -> Evaluation {
        self.model().evaluate(data, 500, &self.device)
    }
}
