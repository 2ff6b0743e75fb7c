//! `rsma-system`: the coupled system of the paper (section "Block Coordinate Descent Framework",
//! Algorithm 1): the downlink (`rsma-downlink`) and the platoon (`rsma-platoon`) solved in turn,
//! coupled through the vehicle positions (eq 13), the CSIT error (eq 12) and the communication
//! term of the control cost (eq 31), with federated learning (`rsma-learning`) on top.

pub mod bcd;
pub mod config;
pub mod coupling;
pub mod store;
pub mod sweep;

pub use config::{Config, ConfigError, SchemeName};

/// Evaluates one sweep point: the coupled run of its configuration, as the JSON summary.
pub fn evaluate_point(point: &sweep::Point) -> Result<serde_json::Value, String> {
    Err(format!(
        "the coupled run is not wired to the solvers yet (point {})",
        point.label()
    ))
}
