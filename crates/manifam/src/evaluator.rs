//! Evaluators: whatever says whether θ achieves the goal (a simulator, a robot, a test function).
//!
//! Shaped like argmin's `CostFunction`: `&self`, one method per θ, a batch method with a default
//! parallel implementation. Results never depend on the thread count, because each θ is evaluated
//! on its own and results are returned in input order.

use crate::batch::{BatchId, BatchRequest};
use crate::space::ParamSpace;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Failure labels that manifam itself assigns.
pub mod labels {
    /// θ lay outside Ω's bounds; it was not simulated and counts as a failure.
    pub const OUT_OF_BOUNDS: &str = "out_of_bounds";
    /// The evaluator failed (crashed, hung, answered garbage) for this θ after all retries.
    pub const EVALUATOR_ERROR: &str = "evaluator_error";
    /// The evaluator reported a NaN or infinite score.
    pub const INVALID_SCORE: &str = "invalid_score";
    /// An in-process evaluator panicked on this θ.
    pub const EVALUATOR_PANIC: &str = "evaluator_panic";
}

/// The result of evaluating one θ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Whether θ achieved the goal.
    pub success: bool,
    /// The paper's score b · |s_T − s_goal|, when the evaluator defines one.
    pub score: Option<f64>,
    /// The kind of failure (or of success), for colouring plots: `dropped`, `out_of_bounds`, …
    pub label: Option<String>,
}

impl Outcome {
    /// A success without score or label.
    pub fn success() -> Self {
        Outcome {
            success: true,
            score: None,
            label: None,
        }
    }
    /// A failure with a label.
    pub fn failure(label: impl Into<String>) -> Self {
        Outcome {
            success: false,
            score: None,
            label: Some(label.into()),
        }
    }
    /// The label to show in plots: the given one, or `success` / `failure`.
    pub fn display_label(&self) -> &str {
        match &self.label {
            Some(l) => l,
            None if self.success => "success",
            None => "failure",
        }
    }
    /// Turns a NaN or infinite score into a failure labelled `invalid_score`.
    pub fn sanitized(self) -> Self {
        match self.score {
            Some(s) if !s.is_finite() => Outcome {
                success: false,
                score: None,
                label: Some(labels::INVALID_SCORE.into()),
            },
            _ => self,
        }
    }
}

/// A failure the run cannot continue past (an external command that cannot be started, say).
/// Failures of single evaluations are [`Outcome`]s with a label instead.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct EvaluatorError(pub String);

/// Says whether parameter vectors θ achieve the goal.
pub trait Evaluator: Sync {
    /// Evaluates one θ (its length is the dimension of the task's Ω).
    fn evaluate(&self, theta: &[f64]) -> Outcome;

    /// Evaluates a batch, one outcome per θ in order. The default runs [`Evaluator::evaluate`]
    /// in parallel on rayon's pool; the result does not depend on the thread count.
    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        Ok(thetas.par_iter().map(|t| self.evaluate(t)).collect())
    }

    /// Evaluates a batch of a run, with its stable key and one seed per θ
    /// ([`crate::batch`]). A run calls this, never [`Evaluator::evaluate_batch`] directly, and
    /// may call it from several threads at once when it builds candidates concurrently
    /// (`PipelineParams::concurrent_candidates`). The default ignores key and seeds.
    fn evaluate_request(&self, request: &BatchRequest<'_>) -> Result<Vec<Outcome>, EvaluatorError> {
        self.evaluate_batch(request.thetas)
    }
}

impl<E: Evaluator + ?Sized> Evaluator for &E {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        (**self).evaluate(theta)
    }
    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        (**self).evaluate_batch(thetas)
    }
    fn evaluate_request(&self, request: &BatchRequest<'_>) -> Result<Vec<Outcome>, EvaluatorError> {
        (**self).evaluate_request(request)
    }
}

impl<E: Evaluator + ?Sized + Send> Evaluator for Box<E> {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        (**self).evaluate(theta)
    }
    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        (**self).evaluate_batch(thetas)
    }
    fn evaluate_request(&self, request: &BatchRequest<'_>) -> Result<Vec<Outcome>, EvaluatorError> {
        (**self).evaluate_request(request)
    }
}

/// Evaluates a batch the way a run does: θ outside `space` become failures labelled
/// `out_of_bounds` without reaching the evaluator, a panic inside the evaluator becomes a
/// failure labelled `evaluator_panic` (the other θ keep their outcomes), and NaN or infinite
/// scores become `invalid_score` failures. One outcome per θ, in order.
///
/// Errors when the evaluator fails as a whole or returns the wrong number of outcomes.
pub fn evaluate_within(
    evaluator: &dyn Evaluator,
    space: &ParamSpace,
    thetas: &[Vec<f64>],
) -> crate::Result<Vec<Outcome>> {
    within(evaluator, space, thetas, None)
}

/// [`evaluate_within`] for batch `id` of a run: the θ inside Ω reach
/// [`Evaluator::evaluate_request`] with the batch's key and their seeds ([`crate::batch`]).
pub fn evaluate_batch_within(
    evaluator: &dyn Evaluator,
    space: &ParamSpace,
    thetas: &[Vec<f64>],
    id: &BatchId,
) -> crate::Result<Vec<Outcome>> {
    within(evaluator, space, thetas, Some(id))
}

fn within(
    evaluator: &dyn Evaluator,
    space: &ParamSpace,
    thetas: &[Vec<f64>],
    id: Option<&BatchId>,
) -> crate::Result<Vec<Outcome>> {
    let inside: Vec<usize> = (0..thetas.len())
        .filter(|&i| space.contains(&thetas[i]))
        .collect();
    let mut out: Vec<Outcome> = vec![Outcome::failure(labels::OUT_OF_BOUNDS); thetas.len()];
    if inside.is_empty() {
        return Ok(out);
    }
    let todo: Vec<Vec<f64>> = inside.iter().map(|&i| thetas[i].clone()).collect();
    let whole = || match id {
        Some(id) => evaluator.evaluate_request(&BatchRequest {
            key: &id.key_text(),
            thetas: &todo,
            seeds: &id.seeds(todo.len()),
        }),
        None => evaluator.evaluate_batch(&todo),
    };
    let results = match catch_unwind(AssertUnwindSafe(whole)) {
        Ok(r) => r?,
        // Find the θ that panic one by one; the others keep their outcomes.
        Err(_) => todo
            .par_iter()
            .map(|t| {
                catch_unwind(AssertUnwindSafe(|| evaluator.evaluate(t)))
                    .unwrap_or_else(|_| Outcome::failure(labels::EVALUATOR_PANIC))
            })
            .collect(),
    };
    if results.len() != todo.len() {
        return Err(crate::Error::Evaluator(EvaluatorError(format!(
            "the evaluator returned {} outcomes for {} parameter vectors",
            results.len(),
            todo.len()
        ))));
    }
    for (i, o) in inside.into_iter().zip(results) {
        out[i] = o.sanitized();
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Half;
    impl Evaluator for Half {
        fn evaluate(&self, theta: &[f64]) -> Outcome {
            if theta[0] < 0.5 {
                Outcome::success()
            } else {
                Outcome::failure("right_half")
            }
        }
    }

    #[test]
    fn batch_keeps_order() {
        let thetas: Vec<Vec<f64>> = (0..100).map(|i| vec![i as f64 / 100.0]).collect();
        let out = Half.evaluate_batch(&thetas).unwrap();
        assert_eq!(out.len(), 100);
        for (t, o) in thetas.iter().zip(&out) {
            assert_eq!(o.success, t[0] < 0.5);
        }
    }

    #[test]
    fn evaluation_within_omega_labels_what_it_does_not_evaluate() {
        struct PanicsAbove(f64);
        impl Evaluator for PanicsAbove {
            fn evaluate(&self, theta: &[f64]) -> Outcome {
                assert!(theta[0] <= self.0, "boom");
                Outcome::success()
            }
        }
        let space = ParamSpace::unit(1).unwrap();
        let thetas = vec![vec![0.2], vec![1.5], vec![0.9]];
        let out = evaluate_within(&PanicsAbove(0.5), &space, &thetas).unwrap();
        let labels: Vec<&str> = out.iter().map(Outcome::display_label).collect();
        assert_eq!(
            labels,
            ["success", labels::OUT_OF_BOUNDS, labels::EVALUATOR_PANIC]
        );
    }

    #[test]
    fn non_finite_score_becomes_invalid_score_failure() {
        let o = Outcome {
            success: true,
            score: Some(f64::NAN),
            label: None,
        }
        .sanitized();
        assert!(!o.success);
        assert_eq!(o.label.as_deref(), Some(labels::INVALID_SCORE));
    }
}
