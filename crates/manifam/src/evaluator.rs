//! Evaluators: whatever says whether θ achieves the goal (a simulator, a robot, a test function).
//!
//! Shaped like argmin's `CostFunction`: `&self`, one method per θ, a batch method with a default
//! parallel implementation. Results never depend on the thread count, because each θ is evaluated
//! on its own and results are returned in input order.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};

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
}

impl<E: Evaluator + ?Sized> Evaluator for &E {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        (**self).evaluate(theta)
    }
    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        (**self).evaluate_batch(thetas)
    }
}

impl<E: Evaluator + ?Sized + Send> Evaluator for Box<E> {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        (**self).evaluate(theta)
    }
    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        (**self).evaluate_batch(thetas)
    }
}

/// Wraps an evaluator to count evaluations (argmin's `Problem` does the same for cost calls).
pub struct Counted<E> {
    inner: E,
    count: AtomicU64,
}

impl<E: Evaluator> Counted<E> {
    /// Wraps `inner` with a zero count.
    pub fn new(inner: E) -> Self {
        Counted {
            inner,
            count: AtomicU64::new(0),
        }
    }
    /// Evaluations so far.
    pub fn count(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }
    /// The wrapped evaluator.
    pub fn inner(&self) -> &E {
        &self.inner
    }
}

impl<E: Evaluator> Evaluator for Counted<E> {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        self.count.fetch_add(1, Ordering::Relaxed);
        self.inner.evaluate(theta)
    }
    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        self.count.fetch_add(thetas.len() as u64, Ordering::Relaxed);
        self.inner.evaluate_batch(thetas)
    }
}

/// The paper's score (§3.1): score = Σᵢ bᵢ · |s_T,i − s_goal,i|.
///
/// The paper calls θ successful when score > c_minScore; with b ≥ 0 and an error, a small score is
/// close to the goal, so a user usually chooses negative weights b (score ≤ 0, best at 0) or
/// compares with [`GoalScore::succeeds`], which implements the paper's `score > c_minScore` rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalScore {
    /// The goal state s_goal.
    pub goal: Vec<f64>,
    /// The weights b, one per state component.
    pub weights: Vec<f64>,
    /// The threshold c_minScore.
    pub min_score: f64,
}

impl GoalScore {
    /// b · |s_T − s_goal|.
    pub fn score(&self, final_state: &[f64]) -> f64 {
        assert_eq!(
            final_state.len(),
            self.goal.len(),
            "state and goal differ in length"
        );
        assert_eq!(
            self.weights.len(),
            self.goal.len(),
            "weights and goal differ in length"
        );
        final_state
            .iter()
            .zip(&self.goal)
            .zip(&self.weights)
            .map(|((s, g), b)| b * (s - g).abs())
            .sum()
    }
    /// The paper's indicator 1(score > c_minScore).
    pub fn succeeds(&self, score: f64) -> bool {
        score > self.min_score
    }
    /// An [`Outcome`] for a final state: success by the indicator, the score attached.
    pub fn outcome(&self, final_state: &[f64]) -> Outcome {
        let score = self.score(final_state);
        let success = self.succeeds(score);
        Outcome {
            success,
            score: Some(score),
            label: None,
        }
        .sanitized()
    }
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
    fn batch_keeps_order_and_counts() {
        let e = Counted::new(Half);
        let thetas: Vec<Vec<f64>> = (0..100).map(|i| vec![i as f64 / 100.0]).collect();
        let out = e.evaluate_batch(&thetas).unwrap();
        assert_eq!(e.count(), 100);
        for (t, o) in thetas.iter().zip(&out) {
            assert_eq!(o.success, t[0] < 0.5);
        }
    }

    #[test]
    fn goal_score_is_weighted_abs_error() {
        let g = GoalScore {
            goal: vec![1.0, 2.0],
            weights: vec![-1.0, -0.5],
            min_score: -0.3,
        };
        assert!((g.score(&[1.2, 1.0]) - (-0.2 - 0.5)).abs() < 1e-12);
        assert!(!g.outcome(&[1.2, 1.0]).success);
        assert!(g.outcome(&[1.1, 2.2]).success);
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
