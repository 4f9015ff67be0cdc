//! `manifam.Space`: the parameter space Ω, a box with named dimensions.

use manifam::ParamSpace;
use numpy::{PyArray1, ToPyArray};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The parameter space Ω: one lower and one upper bound per dimension, and optional names
/// (default `theta0`, `theta1`, …). Bounds are checked once: finite, lower < upper.
#[pyclass(module = "manifam._native", name = "Space", frozen)]
pub struct Space {
    pub(crate) inner: ParamSpace,
}

impl Space {
    /// Wraps a validated space.
    pub fn from_inner(inner: ParamSpace) -> Self {
        Space { inner }
    }
}

/// Rebuilds a space from its bounds and names (for pickling).
#[pyfunction]
#[pyo3(signature = (lower, upper, names=None))]
pub fn space_from_bounds(
    lower: Vec<f64>,
    upper: Vec<f64>,
    names: Option<Vec<String>>,
) -> PyResult<Space> {
    ParamSpace::new(lower, upper, names)
        .map(Space::from_inner)
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

#[pymethods]
impl Space {
    #[new]
    #[pyo3(signature = (lower, upper, names=None))]
    fn new(lower: Vec<f64>, upper: Vec<f64>, names: Option<Vec<String>>) -> PyResult<Self> {
        space_from_bounds(lower, upper, names)
    }

    /// Number of dimensions d.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// Lower bounds, shape (d,).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.lower().to_pyarray(py)
    }

    /// Upper bounds, shape (d,).
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.upper().to_pyarray(py)
    }

    /// Names of the dimensions.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.inner.names().to_vec()
    }

    /// Whether θ (a sequence of d numbers) lies inside the bounds.
    fn contains(&self, theta: Vec<f64>) -> bool {
        self.inner.contains(&theta)
    }

    fn __len__(&self) -> usize {
        self.inner.dim()
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<Space>()
            .map(|o| o.get().inner == self.inner)
            .unwrap_or(false)
    }

    fn __repr__(&self) -> String {
        format!(
            "Space(lower={:?}, upper={:?}, names={:?})",
            self.inner.lower(),
            self.inner.upper(),
            self.inner.names()
        )
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let f = py.import("manifam._native")?.getattr("space_from_bounds")?;
        let args = (
            self.inner.lower().to_vec(),
            self.inner.upper().to_vec(),
            self.inner.names().to_vec(),
        )
            .into_pyobject(py)?
            .into_any();
        Ok((f, args))
    }
}
