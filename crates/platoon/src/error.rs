//! Errors of the platoon crate: every variant names the offending field and the fix.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum PlatoonError {
    /// A user-supplied value is out of range or inconsistent.
    #[error("invalid {field}: {message}")]
    InvalidInput { field: String, message: String },
    /// The scenario has no feasible way through (e.g. obstacles block every lane).
    #[error("infeasible scenario: {0}")]
    Infeasible(String),
    /// The NLP backend could not be created or called (not a failed solve: those are
    /// handled by the closed loop's fallback and counted).
    #[error("solver backend error: {0}")]
    Backend(String),
    /// The caller asked the simulation to stop (e.g. Ctrl-C in the Python binding) before it
    /// ended; nothing of it is returned.
    #[error("stopped on request before step {step}")]
    Stopped { step: usize },
}

impl PlatoonError {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::InvalidInput {
            field: field.into(),
            message: message.into(),
        }
    }
}

pub type Result<T> = std::result::Result<T, PlatoonError>;
