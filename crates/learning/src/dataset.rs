//! MNIST-format data sets: the train / validation / test split and the followers' shards.
//!
//! The paper (case study) splits the 60,000 MNIST training images at random into 50,000 training
//! and 10,000 validation images, tests on the 10,000 t10k images, and distributes the training
//! part evenly over the FVs. [`load_dir`] does the same; see [`SplitRule`] for smaller data.
//! [`shard`] splits the training part over K followers: IID (the paper) or label-skewed by a
//! Dirichlet(alpha) draw per class (beyond the paper), both seeded.

use std::path::Path;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Dirichlet, Distribution};

use crate::idx::{self, IdxError};

/// Number of classes of MNIST-format data (digits / Fashion-MNIST categories).
pub const NUM_CLASSES: usize = 10;

/// Images and labels held in memory (one byte per pixel, row-major).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dataset {
    pub rows: usize,
    pub cols: usize,
    pub pixels: Vec<u8>,
    pub labels: Vec<u8>,
}

impl Dataset {
    pub fn len(&self) -> usize {
        self.labels.len()
    }
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
    pub fn image_size(&self) -> usize {
        self.rows * self.cols
    }
    pub fn image(&self, i: usize) -> &[u8] {
        let n = self.image_size();
        &self.pixels[i * n..(i + 1) * n]
    }
    /// The examples at `indices`, in that order.
    pub fn subset(&self, indices: &[usize]) -> Dataset {
        let mut pixels = Vec::with_capacity(indices.len() * self.image_size());
        for &i in indices {
            pixels.extend_from_slice(self.image(i));
        }
        Dataset {
            rows: self.rows,
            cols: self.cols,
            pixels,
            labels: indices.iter().map(|&i| self.labels[i]).collect(),
        }
    }
    fn from_idx(images: idx::IdxImages, labels: Vec<u8>) -> Dataset {
        Dataset {
            rows: images.rows,
            cols: images.cols,
            pixels: images.pixels,
            labels,
        }
    }
}

/// How the IDX training file is divided into training and validation parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SplitRule {
    /// The paper: a seeded random permutation; the validation part is 1/6 of the file
    /// (10,000 of 60,000), the rest is training.
    Random,
    /// Train on the first `n` images of the file (file order) and validate on its last
    /// sixth, which never overlaps them: e.g. the first 8,000 MNIST images for training and
    /// images 50,000..60,000 for validation. `n` is capped at 5/6 of the file.
    FirstN(usize),
}

/// Training, validation and test sets.
#[derive(Debug, Clone)]
pub struct Splits {
    pub train: Dataset,
    pub val: Dataset,
    pub test: Dataset,
}

pub const TRAIN_IMAGES: &str = "train-images-idx3-ubyte";
pub const TRAIN_LABELS: &str = "train-labels-idx1-ubyte";
pub const TEST_IMAGES: &str = "t10k-images-idx3-ubyte";
pub const TEST_LABELS: &str = "t10k-labels-idx1-ubyte";

/// Error of loading a data directory.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error(transparent)]
    Idx(#[from] IdxError),
    #[error("{what}")]
    Invalid { what: String },
}

/// Size of the validation part for a training file of `n` images (1/6, as 10k of 60k).
pub fn validation_size(n: usize) -> usize {
    n / 6
}

/// Load DIR's four standard IDX files and split the training file by `rule` (seeded).
pub fn load_dir(dir: &Path, rule: SplitRule, seed: u64) -> Result<Splits, DataError> {
    let (tr_im, tr_lb) = idx::read_pair(
        &idx::locate(dir, TRAIN_IMAGES)?,
        &idx::locate(dir, TRAIN_LABELS)?,
        NUM_CLASSES,
    )?;
    let (te_im, te_lb) = idx::read_pair(
        &idx::locate(dir, TEST_IMAGES)?,
        &idx::locate(dir, TEST_LABELS)?,
        NUM_CLASSES,
    )?;
    if (tr_im.rows, tr_im.cols) != (te_im.rows, te_im.cols) {
        return Err(DataError::Invalid {
            what: format!(
                "{}: training images are {}x{} but test images are {}x{}",
                dir.display(),
                tr_im.rows,
                tr_im.cols,
                te_im.rows,
                te_im.cols
            ),
        });
    }
    let all = Dataset::from_idx(tr_im, tr_lb);
    let test = Dataset::from_idx(te_im, te_lb);
    let (train, val) = split_train_val(&all, rule, seed)?;
    Ok(Splits { train, val, test })
}

/// Split a training file into (train, validation) by `rule`.
pub fn split_train_val(
    all: &Dataset,
    rule: SplitRule,
    seed: u64,
) -> Result<(Dataset, Dataset), DataError> {
    let n = all.len();
    let n_val = validation_size(n);
    if n_val == 0 {
        return Err(DataError::Invalid {
            what: format!("the training file holds {n} images: at least 6 are needed to keep 1/6 for validation"),
        });
    }
    match rule {
        SplitRule::Random => {
            let mut idx: Vec<usize> = (0..n).collect();
            idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ SALT_SPLIT));
            let (tr, va) = idx.split_at(n - n_val);
            Ok((all.subset(tr), all.subset(va)))
        }
        SplitRule::FirstN(k) => {
            if k == 0 {
                return Err(DataError::Invalid {
                    what: "--train-limit must be positive".into(),
                });
            }
            let k = k.min(n - n_val);
            let tr: Vec<usize> = (0..k).collect();
            let va: Vec<usize> = (n - n_val..n).collect();
            Ok((all.subset(&tr), all.subset(&va)))
        }
    }
}

// Fixed salts so the split's and the shards' permutations differ for the same seed.
const SALT_SPLIT: u64 = 0x5eed_5917_0000_0001;
const SALT_SHARD: u64 = 0x5eed_54a2_d000_0002;

/// How the training part is distributed over the K followers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Partition {
    /// Uniformly at random, equal sizes (within one image): the paper.
    Iid,
    /// Label skew: for every class c a draw p ~ Dirichlet(alpha, ..., alpha) over the K
    /// followers, and class c's images are dealt in proportions p. Small alpha -> each follower
    /// sees few classes; alpha -> infinity -> IID.
    Dirichlet { alpha: f64 },
}

impl std::str::FromStr for Partition {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "iid" {
            return Ok(Partition::Iid);
        }
        if let Some(a) = s.strip_prefix("dirichlet:") {
            let alpha: f64 = a
                .parse()
                .map_err(|_| format!("--split dirichlet:A needs a number A, got `{a}`"))?;
            if !(alpha.is_finite() && alpha > 0.0) {
                return Err(format!(
                    "--split dirichlet:A needs A > 0 (concentration), got {alpha}"
                ));
            }
            return Ok(Partition::Dirichlet { alpha });
        }
        Err(format!(
            "--split must be `iid` or `dirichlet:A` (e.g. dirichlet:0.5), got `{s}`"
        ))
    }
}

impl std::fmt::Display for Partition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Partition::Iid => write!(f, "iid"),
            Partition::Dirichlet { alpha } => write!(f, "dirichlet:{alpha}"),
        }
    }
}

/// Indices of `labels` for each of `k` followers. Every shard is non-empty.
pub fn shard(
    labels: &[u8],
    k: usize,
    partition: Partition,
    seed: u64,
) -> Result<Vec<Vec<usize>>, DataError> {
    let n = labels.len();
    if k == 0 {
        return Err(DataError::Invalid {
            what: "--vehicles must be at least 1".into(),
        });
    }
    if n < k {
        return Err(DataError::Invalid {
            what: format!(
                "{n} training images cannot be shared by {k} followers (need at least one each)"
            ),
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ SALT_SHARD);
    match partition {
        Partition::Iid => {
            let mut idx: Vec<usize> = (0..n).collect();
            idx.shuffle(&mut rng);
            let mut shards = vec![Vec::with_capacity(n / k + 1); k];
            for (j, i) in idx.into_iter().enumerate() {
                shards[j % k].push(i);
            }
            Ok(shards)
        }
        Partition::Dirichlet { alpha } => {
            if k == 1 {
                return Ok(vec![(0..n).collect()]);
            }
            let dir = Dirichlet::new_with_size(alpha, k).map_err(|e| DataError::Invalid {
                what: format!("dirichlet:{alpha}: {e}"),
            })?;
            let mut by_class = vec![Vec::new(); NUM_CLASSES];
            for (i, &l) in labels.iter().enumerate() {
                by_class[l as usize].push(i);
            }
            // A draw can leave a follower with nothing when alpha is small; redraw (bounded).
            for _attempt in 0..100 {
                let mut shards = vec![Vec::new(); k];
                for class in &by_class {
                    let mut class = class.clone();
                    class.shuffle(&mut rng);
                    let p = dir.sample(&mut rng);
                    let mut start = 0usize;
                    let mut acc = 0.0;
                    for (j, pj) in p.iter().enumerate() {
                        acc += pj;
                        let end = if j + 1 == k {
                            class.len()
                        } else {
                            ((acc * class.len() as f64).round() as usize).min(class.len())
                        };
                        let end = end.max(start);
                        shards[j].extend_from_slice(&class[start..end]);
                        start = end;
                    }
                }
                if shards.iter().all(|s| !s.is_empty()) {
                    for s in &mut shards {
                        s.shuffle(&mut rng);
                    }
                    return Ok(shards);
                }
            }
            Err(DataError::Invalid {
                what: format!(
                    "dirichlet:{alpha} left a follower without data in 100 draws for {k} followers and {n} images; use a larger alpha or fewer --vehicles"
                ),
            })
        }
    }
}
