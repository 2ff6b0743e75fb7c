//! `rsma-system`: the coupled system of the paper (section "Block Coordinate Descent Framework",
//! Algorithm 1): the downlink (`rsma-downlink`) and the platoon (`rsma-platoon`) solved in turn,
//! coupled through the vehicle positions (eq 13), the CSIT error (eq 12) and the communication
//! term of the control cost (eq 31), with federated learning (`rsma-learning`) on top.

pub mod bcd;
pub mod config;
pub mod coupling;
pub mod feel;
pub mod output;
pub mod run;
pub mod store;
pub mod sweep;

pub use config::{Config, ConfigError, SchemeName};

/// Parameter count of the FedAvg CNN (two 5x5 convolutions with 32 and 64 channels, each with
/// 2x2 max-pooling, a 512-unit dense layer, 10 outputs) for 28 x 28 inputs.
pub const CNN_PARAMETERS: u64 =
    (5 * 5 * 32 + 32) + (5 * 5 * 32 * 64 + 64) + (7 * 7 * 64 * 512 + 512) + (512 * 10 + 10);

/// B_0 of the configuration: `downlink.model_bits`, or the CNN's parameters x 32 bits when 0.
pub fn model_bits(config: &Config) -> f64 {
    if config.downlink.model_bits > 0.0 {
        config.downlink.model_bits
    } else {
        (CNN_PARAMETERS * 32) as f64
    }
}

/// Evaluates one sweep point: the coupled run of its configuration, as the JSON summary.
pub fn evaluate_point(point: &sweep::Point) -> Result<serde_json::Value, String> {
    Err(format!(
        "the coupled run is not wired to the solvers yet (point {})",
        point.label()
    ))
}
