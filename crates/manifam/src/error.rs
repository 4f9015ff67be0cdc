//! The crate's error type. Messages say what went wrong and what to change; an underlying cause
//! (an I/O error, a malformed JSON document, a store's failure) is kept as the error's source.

use std::path::PathBuf;

/// A boxed underlying cause.
pub type Source = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Errors returned by manifam's library functions. More variants may be added.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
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
    /// Step 1's stratified sampling found fewer than the two successes it needs.
    #[error(
        "{} in {evaluations} stratified evaluations: {}",
        match found { 0 => "no successful sample".to_string(), n => format!("only {n} successful sample") },
        if *found == 0 {
            format!("widen the parameter space, relax the success criteria, or raise pipeline.max_stratified (now {max_stratified})")
        } else {
            format!("at least 2 are needed to fit a relaxed Gaussian; raise pipeline.max_stratified (now {max_stratified}) or relax the success criteria")
        }
    )]
    TooFewSuccesses {
        /// Successes found (0 or 1).
        found: usize,
        /// Stratified evaluations made.
        evaluations: usize,
        /// The cap `pipeline.max_stratified` that stopped the search.
        max_stratified: usize,
    },
    /// No candidate model could be fitted at all.
    #[error("no candidate model could be fitted: collect more successes (raise pipeline.n_initial) or try smaller k")]
    NoCandidate,
    /// Candidates were built, but none reached the target success rate.
    #[error(
        "no model reached the target success rate {target:.3} ± {tolerance:.3} with r ≥ {r_min}: the best rate seen was {best_rate:.3} over {candidates} candidates. \
         Lower pipeline.c_succ_rate to at most the best rate seen, lower pipeline.r_min, or check the evaluator \
         (a noisy evaluator caps every model's success rate)"
    )]
    TargetMissed {
        /// c_succ_rate.
        target: f64,
        /// ε_succ.
        tolerance: f64,
        /// The smallest variance scale tried.
        r_min: f64,
        /// The highest success rate any candidate reached.
        best_rate: f64,
        /// Candidates built.
        candidates: usize,
    },
    /// The evaluator failed in a way the run cannot continue past.
    #[error("evaluator failed: {0}")]
    Evaluator(#[from] crate::evaluator::EvaluatorError),
    /// A model file does not describe a valid family.
    #[error("model file{}: {message}", path.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    ModelFile {
        /// The file, when the family was read from one.
        path: Option<PathBuf>,
        /// What is wrong with it.
        message: String,
        /// The parser's error, when there is one.
        #[source]
        source: Option<Source>,
    },
    /// A file could not be read or written.
    #[error("cannot {action} {}", path.display())]
    Io {
        /// `read` or `write`.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A store or observer hook asked the run to stop, or failed.
    #[error("run hook: {message}")]
    Hook {
        /// What happened and what to change.
        message: String,
        /// The hook's own error, when there is one.
        #[source]
        source: Option<Source>,
    },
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
    /// A hook's refusal, without an underlying error.
    pub fn hook(message: impl Into<String>) -> Self {
        Error::Hook {
            message: message.into(),
            source: None,
        }
    }
    /// A hook's failure caused by `source`.
    pub fn hook_failed(message: impl Into<String>, source: impl Into<Source>) -> Self {
        Error::Hook {
            message: message.into(),
            source: Some(source.into()),
        }
    }
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn messages_say_what_to_change_and_keep_their_sources() {
        let none = Error::TooFewSuccesses {
            found: 0,
            evaluations: 8000,
            max_stratified: 8000,
        };
        assert_eq!(
            none.to_string(),
            "no successful sample in 8000 stratified evaluations: widen the parameter space, relax the success criteria, or raise pipeline.max_stratified (now 8000)"
        );
        let one = Error::TooFewSuccesses {
            found: 1,
            evaluations: 10,
            max_stratified: 10,
        };
        assert!(
            one.to_string()
                .starts_with("only 1 successful sample in 10"),
            "{one}"
        );
        let io = Error::Io {
            action: "write",
            path: "/nowhere/model.json".into(),
            source: std::io::Error::from(std::io::ErrorKind::NotFound),
        };
        assert_eq!(io.to_string(), "cannot write /nowhere/model.json");
        assert!(io.source().is_some());
        let hook = Error::hook_failed("run store", std::io::Error::other("disk full"));
        assert_eq!(hook.source().unwrap().to_string(), "disk full");
    }
}
