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
