//! From-scratch rate evaluator (eqs 6-10 with the CSIT error treated as noise, eqs 11-12).
//!
//! Works in physical units straight from the [`SlotProblem`] and the precoders, sharing no
//! code with the SCA builder, so that tests and the CLI can check that the rates the solver
//! reports are the rates its precoders achieve.

use num_complex::Complex64 as C;
use serde::{Deserialize, Serialize};

use crate::csit;
use crate::error::DownlinkError;
use crate::linalg::{dot_h, norm2};
use crate::problem::{Scheme, SlotProblem};

/// Precoders in physical units (amplitude sqrt(W)); `common` is None for NOMA.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Precoders {
    /// p_c (eq 4), M complex entries.
    pub common: Option<Vec<C>>,
    /// p_1..p_K (eq 4), K vectors of M complex entries.
    pub private: Vec<Vec<C>>,
}

impl Precoders {
    /// Total transmit power trace(P P^H) in watts (19f).
    pub fn power_w(&self) -> f64 {
        self.common.as_deref().map_or(0.0, norm2)
            + self.private.iter().map(|p| norm2(p)).sum::<f64>()
    }
}

/// Rates achieved by given precoders, all in bit/s.
#[derive(Debug, Clone, PartialEq)]
pub struct RateReport {
    /// R^c_k (eq 8) for every follower; None for NOMA.
    pub common_per_user_bps: Option<Vec<f64>>,
    /// min_k R^c_k (the common stream's rate, 19d); None for NOMA.
    pub common_rate_bps: Option<f64>,
    /// R^p_k (eq 9); for NOMA the rate of user k's own stream, min over all its decoders.
    pub private_bps: Vec<f64>,
    /// RS: the smallest split C_k = max(0, R^th_k - R^p_k) meeting (19b); MU-LP: zeros;
    /// None for NOMA.
    pub split_bps: Option<Vec<f64>>,
    /// Multicast rate C0 achieved with that split: RS/MU-LP min_k R^c_k - sum_k C_k,
    /// NOMA min_k (R_k - R^th_k). Negative when the demands are not met.
    pub multicast_bps: f64,
    /// All unicast demands met and C0 >= 0.
    pub feasible: bool,
    /// NOMA decoding order (ascending ||h_k||), None otherwise.
    pub decoding_order: Option<Vec<usize>>,
}

/// NOMA SIC decoding order: ascending ||h_k||, ties by index (the paper's baseline rule).
pub fn noma_order(channels: &[Vec<C>]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..channels.len()).collect();
    order.sort_by(|&a, &b| {
        norm2(&channels[a])
            .partial_cmp(&norm2(&channels[b]))
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.cmp(&b))
    });
    order
}

/// Evaluate the design rates of `precoders` on `problem` (estimated channels, error as noise).
pub fn evaluate(problem: &SlotProblem, precoders: &Precoders) -> Result<RateReport, DownlinkError> {
    problem.validate()?;
    let k = problem.users();
    let m = problem.antennas();
    let sigma2 = problem.noise_power_w();
    let b = problem.bandwidth_hz;
    if precoders.private.len() != k {
        return Err(DownlinkError::Dimension {
            field: "precoders.private".into(),
            expected: k,
            got: precoders.private.len(),
        });
    }
    for (i, p) in precoders.private.iter().enumerate() {
        if p.len() != m {
            return Err(DownlinkError::Dimension {
                field: format!("precoders.private[{i}]"),
                expected: m,
                got: p.len(),
            });
        }
    }
    let s: Vec<f64> = (0..k)
        .map(|u| csit::error_variance(problem.csit_error[u], &problem.channels[u], m))
        .collect();
    let priv_power: f64 = precoders.private.iter().map(|p| norm2(p)).sum();
    match problem.scheme {
        Scheme::Rsma | Scheme::Mulp => {
            let pc = precoders.common.as_ref().ok_or_else(|| {
                DownlinkError::invalid("precoders.common", "RS and MU-LP need a common precoder")
            })?;
            if pc.len() != m {
                return Err(DownlinkError::Dimension {
                    field: "precoders.common".into(),
                    expected: m,
                    got: pc.len(),
                });
            }
            let mut rc = Vec::with_capacity(k);
            let mut rp = Vec::with_capacity(k);
            for u in 0..k {
                let h = &problem.channels[u];
                let inter: Vec<f64> = precoders
                    .private
                    .iter()
                    .map(|p| dot_h(h, p).norm_sqr())
                    .collect();
                let all: f64 = inter.iter().sum();
                // eq 6 with the error term s_k (||p_c||^2 + sum_i ||p_i||^2).
                let gc = dot_h(h, pc).norm_sqr() / (all + s[u] * (norm2(pc) + priv_power) + sigma2);
                // eq 7 with the error term s_k sum_i ||p_i||^2 (p_c removed by SIC).
                let gp = inter[u] / (all - inter[u] + s[u] * priv_power + sigma2);
                rc.push(b * (1.0 + gc).log2()); // eq 8
                rp.push(b * (1.0 + gp).log2()); // eq 9
            }
            let common = rc.iter().cloned().fold(f64::INFINITY, f64::min);
            let (split, c0, feasible) = if problem.scheme == Scheme::Rsma {
                let split: Vec<f64> = (0..k)
                    .map(|u| (problem.unicast_min_bps[u] - rp[u]).max(0.0))
                    .collect();
                let c0 = common - split.iter().sum::<f64>(); // 19d with equality
                (split, c0, c0 >= 0.0)
            } else {
                let ok = (0..k).all(|u| rp[u] >= problem.unicast_min_bps[u]);
                (vec![0.0; k], common, ok)
            };
            Ok(RateReport {
                common_per_user_bps: Some(rc),
                common_rate_bps: Some(common),
                private_bps: rp,
                split_bps: Some(split),
                multicast_bps: c0,
                feasible,
                decoding_order: None,
            })
        }
        Scheme::Noma => {
            let order = noma_order(&problem.channels);
            let mut rate = vec![f64::INFINITY; k];
            for (i, &si) in order.iter().enumerate() {
                for &uj in &order[i..] {
                    let h = &problem.channels[uj];
                    let later = &order[i + 1..];
                    let inter: f64 = later
                        .iter()
                        .map(|&l| dot_h(h, &precoders.private[l]).norm_sqr())
                        .sum();
                    let err_pow: f64 = order[i..]
                        .iter()
                        .map(|&l| norm2(&precoders.private[l]))
                        .sum();
                    let sinr = dot_h(h, &precoders.private[si]).norm_sqr()
                        / (inter + s[uj] * err_pow + sigma2);
                    rate[si] = rate[si].min(b * (1.0 + sinr).log2());
                }
            }
            let c0 = (0..k)
                .map(|u| rate[u] - problem.unicast_min_bps[u])
                .fold(f64::INFINITY, f64::min);
            Ok(RateReport {
                common_per_user_bps: None,
                common_rate_bps: None,
                private_bps: rate,
                split_bps: None,
                multicast_bps: c0,
                feasible: c0 >= 0.0,
                decoding_order: Some(order),
            })
        }
    }
}
