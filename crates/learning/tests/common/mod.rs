//! Tiny synthetic MNIST-format data written by the tests (CI has no MNIST).
#![allow(dead_code)]

use std::path::Path;

use rsma_learning::idx::{write_images, write_labels, IdxImages};
use rsma_learning::Dataset;

/// `n` images of `side x side`: class c lights a 3x3 block at a class-specific place, plus
/// deterministic noise, so a small CNN can learn it.
pub fn synthetic(n: usize, side: usize, seed: u32) -> Dataset {
    let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        s
    };
    let mut pixels = vec![0u8; n * side * side];
    let mut labels = Vec::with_capacity(n);
    for i in 0..n {
        let c = (next() % 10) as usize;
        labels.push(c as u8);
        let img = &mut pixels[i * side * side..(i + 1) * side * side];
        for p in img.iter_mut() {
            *p = (next() % 60) as u8;
        }
        let (r0, c0) = ((c / 5) * (side / 2) + 1, (c % 5) * (side / 5));
        for r in r0..(r0 + 3).min(side) {
            for q in c0..(c0 + 3).min(side) {
                img[r * side + q] = 255;
            }
        }
    }
    Dataset {
        rows: side,
        cols: side,
        pixels,
        labels,
    }
}

/// Write `train` and `test` as the four standard IDX files in `dir` (gzip'd when `gz`).
pub fn write_dir(dir: &Path, train: &Dataset, test: &Dataset, gz: bool) {
    let ext = if gz { ".gz" } else { "" };
    for (d, im, lb) in [
        (train, "train-images-idx3-ubyte", "train-labels-idx1-ubyte"),
        (test, "t10k-images-idx3-ubyte", "t10k-labels-idx1-ubyte"),
    ] {
        let images = IdxImages {
            count: d.len(),
            rows: d.rows,
            cols: d.cols,
            pixels: d.pixels.clone(),
        };
        write_images(&dir.join(format!("{im}{ext}")), &images, gz).unwrap();
        write_labels(&dir.join(format!("{lb}{ext}")), &d.labels, gz).unwrap();
    }
}
