//! candle 0.11 on the FedAvg CNN (conv 5x5 32 same + pool, conv 5x5 64 same + pool,
//! dense 512, dense 10), batch 64: forward, cross-entropy, backward, SGD step. Prints
//! ms/step, img/s and % of peak FP32 with the same FLOP count as the burn bench.

use std::time::Instant;

use candle_core::{DType, Device, Tensor, D};
use candle_nn::{conv2d, linear, loss, ops, Conv2dConfig, Module, Optimizer, VarBuilder, VarMap, SGD};

struct Cnn {
    c1: candle_nn::Conv2d,
    c2: candle_nn::Conv2d,
    f1: candle_nn::Linear,
    f2: candle_nn::Linear,
}

impl Cnn {
    fn new(vb: VarBuilder) -> candle_core::Result<Self> {
        let same = Conv2dConfig { padding: 2, ..Default::default() };
        Ok(Cnn {
            c1: conv2d(1, 32, 5, same, vb.pp("c1"))?,
            c2: conv2d(32, 64, 5, same, vb.pp("c2"))?,
            f1: linear(64 * 7 * 7, 512, vb.pp("f1"))?,
            f2: linear(512, 10, vb.pp("f2"))?,
        })
    }
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let x = self.c1.forward(x)?.relu()?.max_pool2d(2)?;
        let x = self.c2.forward(&x)?.relu()?.max_pool2d(2)?;
        let x = x.flatten_from(1)?;
        self.f2.forward(&self.f1.forward(&x)?.relu()?)
    }
}

fn main() -> candle_core::Result<()> {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let model = Cnn::new(vb)?;
    let mut opt = SGD::new(varmap.all_vars(), 0.01)?;
    let b = 64usize;
    let x = Tensor::rand(0f32, 1f32, (b, 1, 28, 28), &dev)?;
    let y = Tensor::from_vec((0..b as u32).map(|i| i % 10).collect::<Vec<u32>>(), b, &dev)?;
    let mut step = || -> candle_core::Result<()> {
        let logits = model.forward(&x)?;
        let l = loss::nll(&ops::log_softmax(&logits, D::Minus1)?, &y)?;
        opt.backward_step(&l)
    };
    for _ in 0..3 {
        step()?;
    }
    let n = 20;
    let t0 = Instant::now();
    for _ in 0..n {
        step()?;
    }
    let s = t0.elapsed().as_secs_f64() / n as f64;
    let flops = 72.4e6; // CnnConfig::default().train_flops(), see crates/learning/src/model.rs
    let ips = b as f64 / s;
    let peak: f64 = std::env::var("RSMA_PEAK_GFLOPS").ok().and_then(|v| v.parse().ok()).unwrap_or(332.8);
    println!(
        "candle 0.11 cpu, batch {b}: {:.1} ms/step, {:.0} img/s, {:.1} GFLOP/s = {:.1}% of peak {peak:.1} GFLOP/s",
        s * 1e3,
        ips,
        ips * flops / 1e9,
        100.0 * ips * flops / 1e9 / peak
    );
    Ok(())
}
