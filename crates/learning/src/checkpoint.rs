//! Checkpoints: the global model, the round counter, the metrics so far, in one file.
//!
//! Layout of `checkpoint.bin`: the 8 bytes `RSMAFEEL`, a little-endian `u64` header length, a
//! JSON [`CheckpointHeader`], then the parameters as little-endian `f32`. One file, written to a
//! temporary name and renamed over the old one, so a crash leaves either the previous or the new
//! checkpoint, never a mix of the two.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use crate::fed::FedConfig;
use crate::metrics::MetricsRow;

const MAGIC: &[u8; 8] = b"RSMAFEEL";

/// Everything but the parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CheckpointHeader {
    pub format: u32,
    pub config: FedConfig,
    /// Fingerprint of the data the run trains and evaluates on.
    pub data_fingerprint: u64,
    /// Completed rounds.
    pub round: usize,
    /// Wall-clock seconds of the run so far.
    pub elapsed_s: f64,
    pub n_params: usize,
    /// One row per completed round.
    pub metrics: Vec<MetricsRow>,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "{path}: not a checkpoint of rsma-learning ({what}); delete it or choose another --out"
    )]
    Corrupt { path: PathBuf, what: String },
}

pub fn save(path: &Path, header: &CheckpointHeader, params: &[f32]) -> Result<(), CheckpointError> {
    let io = |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    };
    let json = serde_json::to_vec(header).map_err(|e| CheckpointError::Corrupt {
        path: path.into(),
        what: e.to_string(),
    })?;
    let mut buf = Vec::with_capacity(16 + json.len() + 4 * params.len());
    buf.extend_from_slice(MAGIC);
    buf.extend_from_slice(&(json.len() as u64).to_le_bytes());
    buf.extend_from_slice(&json);
    for p in params {
        buf.extend_from_slice(&p.to_le_bytes());
    }
    let tmp = path.with_extension("bin.tmp");
    let mut f = std::fs::File::create(&tmp).map_err(io)?;
    f.write_all(&buf).map_err(io)?;
    f.sync_all().map_err(io)?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(io)
}

pub fn load(path: &Path) -> Result<(CheckpointHeader, Vec<f32>), CheckpointError> {
    let corrupt = |what: &str| CheckpointError::Corrupt {
        path: path.into(),
        what: what.into(),
    };
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|source| CheckpointError::Io {
            path: path.into(),
            source,
        })?;
    if bytes.len() < 16 || &bytes[..8] != MAGIC {
        return Err(corrupt("bad magic"));
    }
    let hlen = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes")) as usize;
    let body = bytes
        .get(16..16 + hlen)
        .ok_or_else(|| corrupt("truncated header"))?;
    let header: CheckpointHeader =
        serde_json::from_slice(body).map_err(|e| corrupt(&format!("header: {e}")))?;
    let raw = &bytes[16 + hlen..];
    if raw.len() != 4 * header.n_params {
        return Err(corrupt(&format!(
            "{} parameter bytes, expected {}",
            raw.len(),
            4 * header.n_params
        )));
    }
    let params = raw
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok((header, params))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A resumed run must log bit-identical metrics, so every f64 must survive the JSON
    /// header exactly (serde_json needs its `float_roundtrip` feature for that).
    #[test]
    fn metrics_survive_a_checkpoint_bit_for_bit() {
        let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            // a finite f64 in [0, 4) with a full 53-bit mantissa, like a loss or a time
            (s >> 11) as f64 / (1u64 << 51) as f64
        };
        let metrics: Vec<MetricsRow> = (0..5000)
            .map(|round| MetricsRow {
                round,
                train_loss: next(),
                val_loss: Some(next()),
                val_acc: Some(next() / 4.0),
                test_loss: Some(next() * 1e-3),
                test_acc: None,
                elapsed_s: next() * 1e4,
                compute_s: next() * 1e-5,
            })
            .collect();
        let header = CheckpointHeader {
            format: 1,
            config: FedConfig::default(),
            data_fingerprint: 42,
            round: metrics.len(),
            elapsed_s: next(),
            n_params: 3,
            metrics,
        };
        let dir = std::env::temp_dir().join(format!("rsma-ckpt-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("checkpoint.bin");
        save(&path, &header, &[1.0, -2.5, f32::MIN_POSITIVE]).expect("save");
        let (back, params) = load(&path).expect("load");
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(params, vec![1.0, -2.5, f32::MIN_POSITIVE]);
        let bits = |h: &CheckpointHeader| -> Vec<u64> {
            h.metrics
                .iter()
                .flat_map(|m| {
                    [
                        Some(m.train_loss),
                        m.val_loss,
                        m.val_acc,
                        m.test_loss,
                        m.test_acc,
                        Some(m.elapsed_s),
                        Some(m.compute_s),
                    ]
                })
                .map(|v| v.map_or(u64::MAX, f64::to_bits))
                .collect()
        };
        let (a, b) = (bits(&header), bits(&back));
        let differing = a.iter().zip(&b).filter(|(x, y)| x != y).count();
        assert_eq!(differing, 0, "{differing} of {} metrics changed", a.len());
        assert_eq!(back.elapsed_s.to_bits(), header.elapsed_s.to_bits());
    }
}
