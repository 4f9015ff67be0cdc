//! The crate's error type. Messages say what went wrong and what to change.

/// Errors returned by manifam's library functions.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter space, hyper-parameter or input was rejected.
    #[error("invalid {what}: {message}")]
    Invalid {
        /// Which input was rejected (a parameter name, a field of a params struct).
        what: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// A numerical routine could not proceed (a covariance that is not positive definite, say).
    #[error("numerical failure in {context}: {message}")]
    Numerical {
        /// The routine that failed.
        context: String,
        /// What happened and what to change.
        message: String,
    },
    /// Sampling found no (or too few) successes within its budget.
    #[error("{0}")]
    NoSuccess(String),
    /// The evaluator failed in a way the run cannot continue past.
    #[error("evaluator failed: {0}")]
    Evaluator(#[from] crate::evaluator::EvaluatorError),
    /// A model file could not be read or does not describe a valid family.
    #[error("model file: {0}")]
    ModelFile(String),
    /// A store or observer hook asked the run to stop, or failed.
    #[error("run hook: {0}")]
    Hook(String),
}

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(what: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            message: message.into(),
        }
    }
    /// Shorthand for [`Error::Numerical`].
    pub fn numerical(context: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Numerical {
            context: context.into(),
            message: message.into(),
        }
    }
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
