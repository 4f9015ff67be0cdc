//! Where a run's time goes: wall time inside the evaluator (simulation, or waiting for external
//! workers) and inside the run store, per pipeline stage. The rest of a stage's time is the
//! pipeline's own numerics (PCA, EM, downsampling, distances) and sampling.
//!
//! The pipeline calls `evaluate_batch` between a batch's `replay` and its `record`, one batch at a
//! time, so the evaluator time measured since the last `record` belongs to the batch being recorded.

use manifam::batch::BatchRequest;
use manifam::{Evaluator, EvaluatorError, Outcome};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Stages counted (every `manifam::pipeline::Stage`, by number).
pub const STAGES: usize = manifam::pipeline::Stage::ALL.len();

/// An evaluator that adds the wall time of each batch to a running total.
pub struct TimedEvaluator<'a> {
    inner: &'a dyn Evaluator,
    pending: Mutex<Duration>,
}

impl<'a> TimedEvaluator<'a> {
    /// Wraps `inner`.
    pub fn new(inner: &'a dyn Evaluator) -> Self {
        TimedEvaluator {
            inner,
            pending: Mutex::new(Duration::ZERO),
        }
    }

    /// Evaluator time since the last call, reset to zero.
    pub fn take(&self) -> Duration {
        std::mem::take(&mut *self.pending.lock().unwrap_or_else(|p| p.into_inner()))
    }
}

impl Evaluator for TimedEvaluator<'_> {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        let start = Instant::now();
        let outcome = self.inner.evaluate(theta);
        *self.pending.lock().unwrap_or_else(|p| p.into_inner()) += start.elapsed();
        outcome
    }

    fn evaluate_batch(&self, thetas: &[Vec<f64>]) -> Result<Vec<Outcome>, EvaluatorError> {
        let start = Instant::now();
        let outcomes = self.inner.evaluate_batch(thetas);
        *self.pending.lock().unwrap_or_else(|p| p.into_inner()) += start.elapsed();
        outcomes
    }

    fn evaluate_request(&self, request: &BatchRequest<'_>) -> Result<Vec<Outcome>, EvaluatorError> {
        let start = Instant::now();
        let outcomes = self.inner.evaluate_request(request);
        *self.pending.lock().unwrap_or_else(|p| p.into_inner()) += start.elapsed();
        outcomes
    }
}

/// Seconds per stage spent in the evaluator and in the store, by this process.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageTimes {
    /// Evaluator wall time per stage.
    pub evaluator: [f64; STAGES],
    /// Store wall time (replay lookups and recording) per stage.
    pub store: [f64; STAGES],
}

impl StageTimes {
    /// Adds evaluator time to `stage` (ignored for an unknown stage number).
    pub fn add_evaluator(&mut self, stage: u64, d: Duration) {
        if let Some(t) = self.evaluator.get_mut(stage as usize) {
            *t += d.as_secs_f64();
        }
    }

    /// Adds store time to `stage` (ignored for an unknown stage number).
    pub fn add_store(&mut self, stage: u64, d: Duration) {
        if let Some(t) = self.store.get_mut(stage as usize) {
            *t += d.as_secs_f64();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Slow;
    impl Evaluator for Slow {
        fn evaluate(&self, _: &[f64]) -> Outcome {
            std::thread::sleep(Duration::from_millis(5));
            Outcome::failure("slow")
        }
    }

    #[test]
    fn evaluator_time_is_counted_then_reset() {
        let slow = Slow;
        let timed = TimedEvaluator::new(&slow);
        let out = timed.evaluate_batch(&[vec![0.0], vec![1.0]]).unwrap();
        assert_eq!(out.len(), 2);
        assert!(timed.take() >= Duration::from_millis(5));
        assert_eq!(timed.take(), Duration::ZERO);
        let mut times = StageTimes::default();
        times.add_evaluator(2, Duration::from_millis(1500));
        times.add_store(2, Duration::from_millis(250));
        times.add_store(99, Duration::from_secs(1));
        assert_eq!(times.evaluator[2], 1.5);
        assert_eq!(times.store[2], 0.25);
        assert_eq!(times.store.iter().sum::<f64>(), 0.25);
    }
}
