//! The crate's error type. Messages say what went wrong and what to change.

/// Errors returned by the simulators and renderers.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A scene parameter was rejected.
    #[error("invalid scene parameter {field}: {message}")]
    InvalidParam {
        /// The rejected field of the params struct.
        field: &'static str,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// θ has the wrong length or holds non-finite values.
    #[error("invalid theta: {0}")]
    InvalidTheta(String),
    /// The scene could not reach a resting grasp before the action starts.
    #[error("the initial grasp did not settle: {0}")]
    Unsettled(String),
    /// Drawing or writing a picture failed.
    #[error("rendering {path}: {message}")]
    Render {
        /// The output file.
        path: String,
        /// What failed.
        message: String,
    },
}

/// `Result` with this crate's [`SimError`].
pub type Result<T, E = SimError> = std::result::Result<T, E>;
