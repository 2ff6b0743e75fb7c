//! Errors of the downlink engine. Every variant names the offending field and, where
//! there is one, the fix.

use thiserror::Error;

/// Everything that can go wrong when building or solving a downlink problem.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum DownlinkError {
    /// A user-supplied field is out of its domain (NaN, infinite, negative, wrong length...).
    #[error("invalid `{field}`: {reason}")]
    InvalidField {
        /// Path of the field, e.g. `channels[2][1]` or `csit_error[0]`.
        field: String,
        /// What is wrong and how to fix it.
        reason: String,
    },
    /// Dimensions of two fields disagree.
    #[error("dimension mismatch in `{field}`: expected {expected}, got {got}")]
    Dimension {
        /// Path of the field.
        field: String,
        /// Expected size.
        expected: usize,
        /// Actual size.
        got: usize,
    },
    /// The conic solver could not be set up (a bug in the subproblem builder if it happens).
    #[error("conic solver setup failed: {0}")]
    Solver(String),
    /// The input could not be parsed.
    #[error("malformed input: {0}")]
    Parse(String),
    /// The caller asked the work to stop (e.g. Ctrl-C in the Python binding) before it ended;
    /// nothing of it is returned.
    #[error("stopped on request before slot {slot}")]
    Stopped {
        /// The first slot not solved.
        slot: usize,
    },
}

impl DownlinkError {
    /// Shorthand for [`DownlinkError::InvalidField`].
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        DownlinkError::InvalidField {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl DownlinkError {
    /// The same error with `prefix` put before its field name (e.g. `slots[3].`), so that an
    /// error inside a nested object names the full path; other errors are unchanged.
    pub fn with_field_prefix(self, prefix: &str) -> DownlinkError {
        match self {
            DownlinkError::InvalidField { field, reason } => DownlinkError::InvalidField {
                field: format!("{prefix}{field}"),
                reason,
            },
            DownlinkError::Dimension {
                field,
                expected,
                got,
            } => DownlinkError::Dimension {
                field: format!("{prefix}{field}"),
                expected,
                got,
            },
            other => other,
        }
    }
}
