//! Conversions between NumPy arrays and the core's θ lists and matrices.

use nalgebra::DMatrix;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Rows of `x` (anything `numpy.asarray` takes: an (n, d) array or a list of lists) as θ
/// vectors of length `d`.
pub fn thetas_from(x: &Bound<'_, PyAny>, d: usize) -> PyResult<Vec<Vec<f64>>> {
    let py = x.py();
    let arr = py
        .import("numpy")?
        .call_method1("ascontiguousarray", (x, "float64"))?;
    let arr: PyReadonlyArray2<'_, f64> = arr.extract().map_err(|_| {
        PyValueError::new_err(format!("give a 2-D array of shape (n, {d}): one row per θ"))
    })?;
    let view = arr.as_array();
    if view.ncols() != d {
        return Err(PyValueError::new_err(format!(
            "the array has {} columns, the space has {d} dimensions: give shape (n, {d})",
            view.ncols()
        )));
    }
    Ok(view.outer_iter().map(|row| row.to_vec()).collect())
}

/// θ vectors as an (n, d) float64 array.
pub fn thetas_to<'py>(py: Python<'py>, thetas: &[Vec<f64>], d: usize) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = thetas.iter().flatten().copied().collect();
    Array2::from_shape_vec((thetas.len(), d), flat)
        .expect("every θ has d values")
        .into_pyarray(py)
}

/// A matrix as a 2-D float64 array.
pub fn matrix_to<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}
