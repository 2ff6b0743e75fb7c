//! The CNN of the case study, in burn (flex CPU backend, autodiff).
//!
//! The paper says only "a CNN" trained on MNIST; we use the FedAvg paper's MNIST CNN (McMahan
//! et al. 2017): two 5x5 convolutions with 32 and 64 channels ("same" padding, ReLU), each
//! followed by 2x2 max-pooling, a 512-unit dense layer with ReLU and a 10-way softmax output:
//! 1,663,370 parameters for 28x28 inputs, so the global model the LV multicasts is
//! B0 = 1,663,370 x 32 bits = 53,227,840 bits (eq 19c).
//!
//! Parameters and gradients are exchanged as [`ParamVec`]s: one flat tensor per parameter in the
//! module's visiting order. That is what the FVs upload and the LV averages (eq 2), and it keeps
//! the update of eq 3 an explicit `w - eta * g` rather than an optimiser's hidden state.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::loss::CrossEntropyLossConfig;
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig2d, Relu};
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::dataset::Dataset;

/// Shape of the CNN.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CnnConfig {
    pub side: usize,
    pub channels1: usize,
    pub channels2: usize,
    pub hidden: usize,
    pub classes: usize,
    pub kernel: usize,
}

impl Default for CnnConfig {
    /// The FedAvg MNIST CNN for 28x28 images.
    fn default() -> Self {
        CnnConfig {
            side: 28,
            channels1: 32,
            channels2: 64,
            hidden: 512,
            classes: 10,
            kernel: 5,
        }
    }
}

impl CnnConfig {
    /// Side of the feature map entering the dense layer (two 2x2 pools, floor).
    pub fn flat_side(&self) -> usize {
        self.side / 2 / 2
    }
    /// Input features of the dense layer.
    pub fn flat_features(&self) -> usize {
        self.channels2 * self.flat_side() * self.flat_side()
    }
    /// Number of trainable parameters (weights and biases), computed from the shape.
    pub fn param_count(&self) -> usize {
        let k2 = self.kernel * self.kernel;
        let conv1 = self.channels1 * k2 + self.channels1;
        let conv2 = self.channels2 * self.channels1 * k2 + self.channels2;
        let fc1 = self.flat_features() * self.hidden + self.hidden;
        let fc2 = self.hidden * self.classes + self.classes;
        conv1 + conv2 + fc1 + fc2
    }
    /// B0 of eq 19c: the model's size in bits as the LV multicasts it (FP32 parameters).
    pub fn model_bits(&self) -> u64 {
        self.param_count() as u64 * 32
    }
    /// Floating-point operations of one forward pass on one image (multiply-add = 2 FLOPs;
    /// convolutions and dense layers only: activations and pooling are a few percent).
    pub fn forward_flops(&self) -> f64 {
        let k2 = (self.kernel * self.kernel) as f64;
        let s1 = (self.side * self.side) as f64;
        let s2 = ((self.side / 2) * (self.side / 2)) as f64;
        let c1 = 2.0 * s1 * self.channels1 as f64 * k2;
        let c2 = 2.0 * s2 * self.channels2 as f64 * self.channels1 as f64 * k2;
        let f1 = 2.0 * self.flat_features() as f64 * self.hidden as f64;
        let f2 = 2.0 * self.hidden as f64 * self.classes as f64;
        c1 + c2 + f1 + f2
    }
    /// FLOPs of one training step per image: forward, plus backward = two products per layer
    /// (input gradient and weight gradient), except the first layer's input gradient.
    pub fn train_flops(&self) -> f64 {
        let k2 = (self.kernel * self.kernel) as f64;
        let c1 = 2.0 * (self.side * self.side) as f64 * self.channels1 as f64 * k2;
        3.0 * self.forward_flops() - c1
    }

    /// Build the network on `device`, initialised from `seed` (see [`init_params`]).
    pub fn init(&self, device: &Device, seed: u64) -> Cnn {
        let pad = PaddingConfig2d::Same;
        let cnn = Cnn {
            conv1: Conv2dConfig::new([1, self.channels1], [self.kernel, self.kernel])
                .with_padding(pad.clone())
                .init(device),
            conv2: Conv2dConfig::new([self.channels1, self.channels2], [self.kernel, self.kernel])
                .with_padding(pad)
                .init(device),
            pool: MaxPool2dConfig::new([2, 2]).init(),
            fc1: LinearConfig::new(self.flat_features(), self.hidden).init(device),
            fc2: LinearConfig::new(self.hidden, self.classes).init(device),
            relu: Relu::new(),
        };
        let init = init_params(&cnn, seed);
        cnn.load_params(&init, device)
    }
}

/// The FedAvg CNN.
#[derive(Module, Debug)]
pub struct Cnn {
    conv1: Conv2d,
    conv2: Conv2d,
    pool: MaxPool2d,
    fc1: Linear,
    fc2: Linear,
    relu: Relu,
}

/// One flat (rank-1) tensor per parameter, in the module's visiting order.
#[derive(Debug, Clone)]
pub struct ParamVec(pub Vec<Tensor<1>>);

impl ParamVec {
    /// `sum_i w_i * v_i` (all of the same layout).
    pub fn weighted_sum(parts: &[(f64, &ParamVec)]) -> ParamVec {
        let n = parts[0].1 .0.len();
        let out = (0..n)
            .map(|j| {
                let mut acc = parts[0].1 .0[j].clone().mul_scalar(parts[0].0);
                for (w, v) in &parts[1..] {
                    acc = acc + v.0[j].clone().mul_scalar(*w);
                }
                acc
            })
            .collect();
        ParamVec(out)
    }
    /// Eq 2: the plain average of K vectors.
    pub fn mean(parts: &[ParamVec]) -> ParamVec {
        let w = 1.0 / parts.len() as f64;
        let parts: Vec<(f64, &ParamVec)> = parts.iter().map(|p| (w, p)).collect();
        ParamVec::weighted_sum(&parts)
    }
    /// All entries on the host, concatenated.
    pub fn to_host(&self) -> Vec<f32> {
        let mut out = Vec::new();
        for t in &self.0 {
            let data = t.to_data();
            out.extend_from_slice(data.as_slice::<f32>().expect("f32 parameters"));
        }
        out
    }
    pub fn len(&self) -> usize {
        self.0.iter().map(|t| t.dims()[0]).sum()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl Cnn {
    /// Logits `[batch, classes]` of images `[batch, 1, side, side]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let x = self.pool.forward(self.relu.forward(self.conv1.forward(x)));
        let x = self.pool.forward(self.relu.forward(self.conv2.forward(x)));
        let [b, c, h, w] = x.dims();
        let x = x.reshape([b, c * h * w]);
        let x = self.relu.forward(self.fc1.forward(x));
        self.fc2.forward(x)
    }

    /// Current parameters, flat, detached from any graph.
    pub fn params(&self) -> ParamVec {
        struct V(Vec<Tensor<1>>);
        impl ModuleVisitor for V {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                let t = p.val().inner();
                let n = t.shape().num_elements();
                self.0.push(t.reshape([n]));
            }
        }
        let mut v = V(Vec::new());
        self.visit(&mut v);
        ParamVec(v.0)
    }

    /// Replace every parameter by the entries of `values` (same layout as [`Cnn::params`]);
    /// parameters stay trainable on an autodiff `device`.
    pub fn load_params(self, values: &ParamVec, device: &Device) -> Cnn {
        struct M<'a> {
            values: &'a [Tensor<1>],
            next: usize,
            device: &'a Device,
        }
        impl ModuleMapper for M<'_> {
            fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
                let (id, old, mapper) = p.consume();
                let shape = old.shape();
                let v = self.values[self.next].clone().reshape(shape);
                self.next += 1;
                let mut t = v.inner();
                if self.device.is_autodiff() {
                    t = Tensor::from_inner(t).require_grad();
                }
                Param::from_mapped_value(id, t, mapper)
            }
        }
        let mut m = M {
            values: &values.0,
            next: 0,
            device,
        };
        let out = self.map(&mut m);
        assert_eq!(m.next, values.0.len(), "parameter layout mismatch");
        out
    }

    /// Eq 1 on a batch: the mean cross-entropy `F(w)` and its gradient `g = grad F(w)`.
    /// Requires a model on an autodiff device.
    pub fn loss_and_grad(&self, x: Tensor<4>, y: Tensor<1, Int>) -> (f64, ParamVec) {
        let logits = self.forward(x);
        let loss = CrossEntropyLossConfig::new()
            .init(&logits.device())
            .forward(logits, y);
        let mut grads = loss.backward();
        let value: f64 = loss.inner().into_scalar::<f32>() as f64;
        struct G<'a> {
            grads: &'a mut burn::tensor::Gradients,
            out: Vec<Tensor<1>>,
        }
        impl ModuleVisitor for G<'_> {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                let t = p.val();
                let n = t.shape().num_elements();
                let g = t
                    .grad_remove(self.grads)
                    .expect("every CNN parameter receives a gradient");
                self.out.push(g.reshape([n]));
            }
        }
        let mut g = G {
            grads: &mut grads,
            out: Vec::new(),
        };
        self.visit(&mut g);
        (value, ParamVec(g.out))
    }

    /// Eq 3: `w <- w - eta * g`.
    pub fn sgd_step(self, grad: &ParamVec, lr: f64, device: &Device) -> Cnn {
        let w = self.params();
        let new = ParamVec::weighted_sum(&[(1.0, &w), (-lr, grad)]);
        self.load_params(&new, device)
    }

    /// Mean cross-entropy and accuracy on `data`, and the predicted labels (no autodiff).
    ///
    /// The batches of `batch` images are evaluated in parallel and summed in batch order, so
    /// the result is the same on any thread count.
    pub fn evaluate(&self, data: &Dataset, batch: usize, device: &Device) -> Evaluation {
        let model = self.valid();
        let plain = device.clone().without_autodiff();
        let idx: Vec<usize> = (0..data.len()).collect();
        let parts: Vec<(f64, usize, Vec<u8>)> = idx
            .par_chunks(batch.max(1))
            .map(|chunk| {
                let (x, y) = batch_tensors(data, chunk, &plain);
                let logits = model.forward(x);
                let loss = CrossEntropyLossConfig::new()
                    .init(&plain)
                    .forward(logits.clone(), y)
                    .into_scalar::<f32>() as f64;
                let pred = logits.argmax(1).into_data();
                let mut correct = 0usize;
                let mut predictions = Vec::with_capacity(chunk.len());
                for (j, &i) in chunk.iter().enumerate() {
                    let p = int_at(&pred, j);
                    predictions.push(p as u8);
                    if p == data.labels[i] as i64 {
                        correct += 1;
                    }
                }
                (loss * chunk.len() as f64, correct, predictions)
            })
            .collect();
        let mut loss_sum = 0.0;
        let mut correct = 0usize;
        let mut predictions = Vec::with_capacity(data.len());
        for (l, c, p) in parts {
            loss_sum += l;
            correct += c;
            predictions.extend(p);
        }
        Evaluation {
            loss: loss_sum / data.len().max(1) as f64,
            accuracy: correct as f64 / data.len().max(1) as f64,
            predictions,
        }
    }
}

fn int_at(data: &TensorData, j: usize) -> i64 {
    if let Ok(s) = data.as_slice::<i64>() {
        s[j]
    } else if let Ok(s) = data.as_slice::<i32>() {
        s[j] as i64
    } else {
        data.clone()
            .convert::<i64>()
            .as_slice::<i64>()
            .expect("int")[j]
    }
}

/// Loss, accuracy and predictions of a model on a data set.
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub loss: f64,
    pub accuracy: f64,
    pub predictions: Vec<u8>,
}

/// Pixel normalisation: bytes -> [0, 1].
pub fn normalise(p: u8) -> f32 {
    p as f32 / 255.0
}

/// Images `[b, 1, rows, cols]` and labels `[b]` of the examples `indices`.
pub fn batch_tensors(
    data: &Dataset,
    indices: &[usize],
    device: &Device,
) -> (Tensor<4>, Tensor<1, Int>) {
    let mut px = Vec::with_capacity(indices.len() * data.image_size());
    let mut lb = Vec::with_capacity(indices.len());
    for &i in indices {
        px.extend(data.image(i).iter().map(|&p| normalise(p)));
        lb.push(data.labels[i] as i64);
    }
    let x = Tensor::<4>::from_data(
        TensorData::new(px, [indices.len(), 1, data.rows, data.cols]),
        device,
    );
    let y = Tensor::<1, Int>::from_data(TensorData::new(lb, [indices.len()]), device);
    (x, y)
}

/// Seeded initial parameters (PyTorch's default): every weight and bias uniform in
/// `[-1/sqrt(fan_in), 1/sqrt(fan_in)]`, fan_in = in_channels * k * k for a convolution and the
/// input width for a dense layer (burn stores dense weights as `[in, out]`). Drawn with our own
/// seeded generator, so the model is reproducible without burn's global RNG.
pub fn init_params(cnn: &Cnn, seed: u64) -> ParamVec {
    struct I {
        rng: ChaCha8Rng,
        fan_in: usize,
        out: Vec<Tensor<1>>,
        device: Option<Device>,
    }
    impl ModuleVisitor for I {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            let t = p.val();
            let dims = t.dims();
            match D {
                4 => self.fan_in = dims[1] * dims[2] * dims[3],
                2 => self.fan_in = dims[0],
                _ => {} // a bias: the fan-in of the weight visited just before it
            }
            let bound = 1.0 / (self.fan_in.max(1) as f32).sqrt();
            let n = t.shape().num_elements();
            let v: Vec<f32> = (0..n).map(|_| self.rng.gen_range(-bound..bound)).collect();
            let device = self.device.get_or_insert_with(|| t.device()).clone();
            self.out.push(Tensor::<1>::from_data(
                TensorData::new(v, [n]),
                &device.without_autodiff(),
            ));
        }
    }
    let mut i = I {
        rng: ChaCha8Rng::seed_from_u64(seed ^ 0x1417_0000_0000_0003),
        fan_in: 1,
        out: Vec::new(),
        device: None,
    };
    cnn.visit(&mut i);
    ParamVec(i.out)
}
