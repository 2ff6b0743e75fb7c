//! Imperfect CSIT (eqs 11-12).
//!
//! The transmitter knows the estimate h_k; the true channel is h_k + e_k with
//! e_k ~ CN(0, s_k I). Eq 11 splits the average gain Gamma_k into an estimated part
//! (1 - eps^2) Gamma_k and an error part eps^2 Gamma_k; reading Gamma as the average
//! channel power gain, the error-to-estimate power ratio is eps^2 / (1 - eps^2), spread
//! equally over the M antennas.

use num_complex::Complex64;

/// Per-antenna CSIT error variance s_k = eps^2 / (1 - eps^2) * ||h_k||^2 / M (eqs 11-12).
pub fn error_variance(eps: f64, h: &[Complex64], m: usize) -> f64 {
    let norm2: f64 = h.iter().map(|c| c.norm_sqr()).sum();
    eps * eps / (1.0 - eps * eps) * norm2 / m as f64
}

/// Motion-related CSIT coefficient of eq 12: eps = ||z - z_est|| / (2 ||z_max||),
/// clamped into [0, `max_eps`] so that it is a valid coefficient (the paper does not bound it;
/// eq 11 needs eps < 1).
pub fn motion_epsilon(z: &[f64], z_est: &[f64], z_max: &[f64], max_eps: f64) -> f64 {
    let diff: f64 = z
        .iter()
        .zip(z_est)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let zmax: f64 = z_max.iter().map(|a| a * a).sum::<f64>().sqrt();
    if zmax <= 0.0 {
        return 0.0;
    }
    (diff / (2.0 * zmax)).clamp(0.0, max_eps)
}

/// Error part of the average channel gain used in the Q_h penalty of (20a):
/// Gamma-hat_k = eps_k^2 Gamma_k with Gamma_k = ||p_k||^2 ||h_k||^2 (our reading of eq 11's
/// printed `|p^H p|^2 E||h||^2`, see docs/model/downlink.md), in watts.
pub fn gamma_hat(eps: f64, private_power_w: f64, h: &[Complex64]) -> f64 {
    let norm2: f64 = h.iter().map(|c| c.norm_sqr()).sum();
    eps * eps * private_power_w * norm2
}
