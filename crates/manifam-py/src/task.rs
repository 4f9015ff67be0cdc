//! `manifam.tasks()` and `manifam.task(name)`: the built-in tasks, each with its space and a
//! batch `evaluate`.

use crate::arrays::thetas_from;
use crate::space::Space;
use manifam::evaluator::labels;
use manifam::{Outcome, Task};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// A built-in task: a parameter space Ω and an evaluator over it.
#[pyclass(module = "manifam._native", name = "Task", frozen)]
pub struct PyTask {
    inner: Box<dyn Task>,
}

/// An outcome as the protocol's dict: `{"success", "score", "label"}`.
pub fn outcome_dict<'py>(py: Python<'py>, o: &Outcome) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("success", o.success)?;
    d.set_item("score", o.score)?;
    d.set_item("label", o.label.as_deref())?;
    Ok(d)
}

/// Every built-in task, in the order `manifam tasks` lists them.
#[pyfunction]
pub fn tasks() -> Vec<PyTask> {
    manifam_run::tasks::builtin_tasks()
        .into_iter()
        .map(|inner| PyTask { inner })
        .collect()
}

/// The built-in task called `name`.
#[pyfunction]
pub fn task(name: &str) -> PyResult<PyTask> {
    manifam_run::tasks::find(name)
        .map(|inner| PyTask { inner })
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

#[pymethods]
impl PyTask {
    /// The task's name, e.g. `rotate2d-a`.
    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    /// What succeeds.
    #[getter]
    fn description(&self) -> &str {
        self.inner.description()
    }

    /// The parameter space Ω.
    #[getter]
    fn space(&self) -> Space {
        Space::from_inner(self.inner.space().clone())
    }

    /// The two dimensions plots of this task slice by.
    #[getter]
    fn slice_dims(&self) -> (usize, usize) {
        self.inner.slice_dims()
    }

    /// Evaluates each row of `thetas` (shape (n, d)) and returns n outcome dicts
    /// `{"success", "score", "label"}`. θ outside Ω are failures labelled `out_of_bounds`, not
    /// simulated. Runs on all cores with the GIL released.
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        thetas: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyList>> {
        let space = self.inner.space();
        let thetas = thetas_from(thetas, space.dim())?;
        let inside: Vec<usize> = (0..thetas.len())
            .filter(|&i| space.contains(&thetas[i]))
            .collect();
        let todo: Vec<Vec<f64>> = inside.iter().map(|&i| thetas[i].clone()).collect();
        let evaluator = &self.inner;
        let results = py
            .detach(|| evaluator.evaluate_batch(&todo))
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let mut out = vec![Outcome::failure(labels::OUT_OF_BOUNDS); thetas.len()];
        for (i, o) in inside.into_iter().zip(results) {
            out[i] = o.sanitized();
        }
        let items = out
            .iter()
            .map(|o| outcome_dict(py, o))
            .collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, items)
    }

    fn __call__<'py>(
        &self,
        py: Python<'py>,
        thetas: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyList>> {
        self.evaluate(py, thetas)
    }

    fn __repr__(&self) -> String {
        format!(
            "Task({:?}, d={}: {})",
            self.inner.name(),
            self.inner.space().dim(),
            self.inner.description()
        )
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let f = py.import("manifam._native")?.getattr("task")?;
        Ok((f, (self.inner.name().to_string(),)))
    }
}
