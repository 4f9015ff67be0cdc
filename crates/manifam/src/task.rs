//! A named task: a parameter space Ω and an evaluator over it. Built-in tasks (test functions,
//! the soft-hand simulators) implement this so the command line can list and run them by name.

use crate::evaluator::Evaluator;
use crate::space::ParamSpace;

/// A task manifam can run by name.
pub trait Task: Evaluator + Send {
    /// Short unique name, e.g. `rotate2d-a`.
    fn name(&self) -> &str;
    /// One line: what succeeds.
    fn description(&self) -> &str;
    /// The parameter space Ω.
    fn space(&self) -> &ParamSpace;
    /// The two θ dimensions (0-based) that make the most telling 2-D slice for plots.
    fn slice_dims(&self) -> (usize, usize) {
        (0, 1.min(self.space().dim() - 1))
    }
}
