//! Problem data of one slot (physical units) and its normalised form.
//!
//! Normalisation (see docs/model/downlink.md, "Normalisation"): channels are divided by the
//! noise amplitude sigma and multiplied by sqrt(P), precoders are divided by sqrt(P), rates
//! are in bit/s/Hz. Then the power budget (19f) reads `sum ||q||^2 <= 1`, the noise power is 1
//! and the SINRs of eqs 6-7 are unchanged.

use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use crate::csit;
use crate::error::DownlinkError;

/// Transmission scheme of the downlink.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scheme {
    /// RS-assisted NOUM (eqs 8-10): multicast and unicast common parts share the common stream.
    Rsma,
    /// NOUM MU-LP: RS with all common parts C_k = 0 (multicast alone in the common stream).
    Mulp,
    /// Unicast NOMA with superposition coding and SIC; the model is carried in every stream.
    Noma,
}

impl Scheme {
    /// Lower-case name as used in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Rsma => "rsma",
            Scheme::Mulp => "mulp",
            Scheme::Noma => "noma",
        }
    }
}

impl std::str::FromStr for Scheme {
    type Err = DownlinkError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "rsma" => Ok(Scheme::Rsma),
            "mulp" => Ok(Scheme::Mulp),
            "noma" => Ok(Scheme::Noma),
            other => Err(DownlinkError::invalid(
                "scheme",
                format!("unknown scheme \"{other}\"; use \"rsma\", \"mulp\" or \"noma\""),
            )),
        }
    }
}

/// One slot of the downlink in physical units (the input of [`crate::solve_slot`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SlotProblem {
    /// Transmission scheme.
    pub scheme: Scheme,
    /// Bandwidth B in Hz (eqs 8-9).
    pub bandwidth_hz: f64,
    /// Noise power spectral density in dBm/Hz; sigma^2 = N0 * B (eq 5).
    pub noise_psd_dbm_hz: f64,
    /// Transmit power budget P_t in dBm (19f).
    pub power_dbm: f64,
    /// Estimated channels h_k (eq 11), K vectors of M complex gains (amplitude, linear).
    pub channels: Vec<Vec<Complex64>>,
    /// CSIT error coefficient eps_k in [0, 1) of every follower (eqs 11-12).
    pub csit_error: Vec<f64>,
    /// Unicast demand R^th_k in bit/s (19b).
    pub unicast_min_bps: Vec<f64>,
}

impl SlotProblem {
    /// A problem with perfect CSIT (eps = 0).
    pub fn new(
        scheme: Scheme,
        bandwidth_hz: f64,
        noise_psd_dbm_hz: f64,
        power_dbm: f64,
        channels: Vec<Vec<Complex64>>,
        unicast_min_bps: Vec<f64>,
    ) -> Self {
        let k = channels.len();
        SlotProblem {
            scheme,
            bandwidth_hz,
            noise_psd_dbm_hz,
            power_dbm,
            channels,
            csit_error: vec![0.0; k],
            unicast_min_bps,
        }
    }

    /// Same problem with another scheme.
    pub fn with_scheme(&self, scheme: Scheme) -> Self {
        SlotProblem {
            scheme,
            ..self.clone()
        }
    }

    /// Number of followers K.
    pub fn users(&self) -> usize {
        self.channels.len()
    }

    /// Number of LV antennas M.
    pub fn antennas(&self) -> usize {
        self.channels.first().map_or(0, Vec::len)
    }

    /// Noise power sigma^2 = N0 * B in watts (eq 5).
    pub fn noise_power_w(&self) -> f64 {
        dbm_to_w(self.noise_psd_dbm_hz) * self.bandwidth_hz
    }

    /// Transmit power budget P_t in watts (19f).
    pub fn power_w(&self) -> f64 {
        dbm_to_w(self.power_dbm)
    }

    /// Check every field; errors name the field and the fix.
    pub fn validate(&self) -> Result<(), DownlinkError> {
        finite_positive("bandwidth_hz", self.bandwidth_hz)?;
        finite("noise_psd_dbm_hz", self.noise_psd_dbm_hz)?;
        finite("power_dbm", self.power_dbm)?;
        if self.power_dbm > 100.0 || self.power_dbm < -100.0 {
            return Err(DownlinkError::invalid(
                "power_dbm",
                format!("{} dBm is outside [-100, 100] dBm", self.power_dbm),
            ));
        }
        let k = self.channels.len();
        if k == 0 {
            return Err(DownlinkError::invalid(
                "channels",
                "needs at least one follower (a list of K channel vectors)",
            ));
        }
        let m = self.channels[0].len();
        if m == 0 {
            return Err(DownlinkError::invalid(
                "channels[0]",
                "needs at least one antenna coefficient",
            ));
        }
        for (i, h) in self.channels.iter().enumerate() {
            if h.len() != m {
                return Err(DownlinkError::Dimension {
                    field: format!("channels[{i}]"),
                    expected: m,
                    got: h.len(),
                });
            }
            for (j, c) in h.iter().enumerate() {
                if !c.re.is_finite() || !c.im.is_finite() {
                    return Err(DownlinkError::invalid(
                        format!("channels[{i}][{j}]"),
                        "must be a finite complex number [re, im]",
                    ));
                }
            }
            if h.iter().map(|c| c.norm_sqr()).sum::<f64>() <= 0.0 {
                return Err(DownlinkError::invalid(
                    format!("channels[{i}]"),
                    "is all zeros: a follower without a channel cannot be served",
                ));
            }
        }
        if self.csit_error.len() != k {
            return Err(DownlinkError::Dimension {
                field: "csit_error".into(),
                expected: k,
                got: self.csit_error.len(),
            });
        }
        for (i, &e) in self.csit_error.iter().enumerate() {
            if !e.is_finite() || !(0.0..1.0).contains(&e) {
                return Err(DownlinkError::invalid(
                    format!("csit_error[{i}]"),
                    format!("{e} is outside [0, 1) (eps of eq 12)"),
                ));
            }
        }
        if self.unicast_min_bps.len() != k {
            return Err(DownlinkError::Dimension {
                field: "unicast_min_bps".into(),
                expected: k,
                got: self.unicast_min_bps.len(),
            });
        }
        for (i, &r) in self.unicast_min_bps.iter().enumerate() {
            if !r.is_finite() || r < 0.0 {
                return Err(DownlinkError::invalid(
                    format!("unicast_min_bps[{i}]"),
                    format!("{r} must be a finite rate >= 0 in bit/s"),
                ));
            }
        }
        let snr = self.power_w() / self.noise_power_w();
        if !snr.is_finite() || snr <= 0.0 {
            return Err(DownlinkError::invalid(
                "power_dbm",
                "power / noise power is not a finite positive number",
            ));
        }
        Ok(())
    }

    /// The normalised problem (validated first).
    pub fn normalize(&self) -> Result<NormalizedProblem, DownlinkError> {
        self.validate()?;
        let scale = (self.power_w() / self.noise_power_w()).sqrt();
        let m = self.antennas();
        let g: Vec<Vec<Complex64>> = self
            .channels
            .iter()
            .map(|h| h.iter().map(|c| c * scale).collect())
            .collect();
        let err_var = g
            .iter()
            .zip(&self.csit_error)
            .map(|(gk, &e)| csit::error_variance(e, gk, m))
            .collect();
        Ok(NormalizedProblem {
            scheme: self.scheme,
            m,
            g,
            err_var,
            rth: self
                .unicast_min_bps
                .iter()
                .map(|r| r / self.bandwidth_hz)
                .collect(),
        })
    }
}

/// The problem after normalisation (noise power 1, power budget 1, rates in bit/s/Hz).
#[derive(Debug, Clone, PartialEq)]
pub struct NormalizedProblem {
    /// Scheme.
    pub scheme: Scheme,
    /// Antennas M.
    pub m: usize,
    /// Normalised channels g_k = h_k sqrt(P) / sigma.
    pub g: Vec<Vec<Complex64>>,
    /// Normalised CSIT error variance per antenna, s_k P / sigma^2 (eqs 11-12).
    pub err_var: Vec<f64>,
    /// Unicast demands in bit/s/Hz.
    pub rth: Vec<f64>,
}

impl NormalizedProblem {
    /// Number of users K.
    pub fn k(&self) -> usize {
        self.g.len()
    }
}

/// dBm to watts.
pub fn dbm_to_w(dbm: f64) -> f64 {
    10f64.powf(dbm / 10.0) * 1e-3
}

/// Watts to dBm.
pub fn w_to_dbm(w: f64) -> f64 {
    10.0 * (w * 1e3).log10()
}

fn finite(field: &str, v: f64) -> Result<(), DownlinkError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(DownlinkError::invalid(
            field,
            format!("{v} is not a finite number"),
        ))
    }
}

fn finite_positive(field: &str, v: f64) -> Result<(), DownlinkError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(DownlinkError::invalid(field, format!("{v} must be > 0")))
    }
}
