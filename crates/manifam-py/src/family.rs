//! `manifam.Family`: a family file (`manifam.family.v1`) to sample actions from, score and
//! classify θ, and read the strategies and their fallback order.

use crate::arrays::{matrix_to, thetas_from};
use manifam::family::Family;
use numpy::ndarray::{Array1, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, ToPyArray};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// Sampled actions θ (n × d) and the strategy each came from (n).
type Draws<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<i64>>);

/// A family of successful actions: a Gaussian mixture in a PCA-reduced space of Ω. Each
/// Gaussian is one strategy.
#[pyclass(module = "manifam._native", name = "Family", frozen)]
pub struct PyFamily {
    inner: Family,
}

/// A family from the text of a `manifam.family.v1` file (what pickling stores).
#[pyfunction]
pub fn family_from_json(text: &str) -> PyResult<PyFamily> {
    Family::from_json(text)
        .map(|inner| PyFamily { inner })
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

impl PyFamily {
    /// The covariance of strategy i in Ω at the family's variance scale: r · Cᵀ Σᵢ C.
    fn covariance_in_omega(&self, i: usize) -> nalgebra::DMatrix<f64> {
        let f = &self.inner;
        let c = &f.pca_components;
        c.transpose() * f.gmm.components()[i].cov() * c * f.variance_scale
    }
}

#[pymethods]
impl PyFamily {
    /// Reads a model file: `model.json` or a candidate (`candidates/m{m}_k{k}.json`).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyFamily> {
        if !path.is_file() {
            return Err(PyOSError::new_err(format!(
                "no model file {}",
                path.display()
            )));
        }
        manifam_run::output::load_model(&path)
            .map(|inner| PyFamily { inner })
            .map_err(|e| PyValueError::new_err(format!("{e:#}")))
    }

    /// A family from the text of a `manifam.family.v1` file.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<PyFamily> {
        family_from_json(text)
    }

    /// The `manifam.family.v1` text.
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// Writes the family file to `path`.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.inner
            .save(&path)
            .map_err(|e| PyOSError::new_err(e.to_string()))
    }

    /// `n` actions θ, shape (n, d), and the strategy each was drawn from, shape (n,); from the
    /// whole family or, with `strategy`, from that Gaussian only. The same numbers as
    /// `manifam sample MODEL -n N --seed SEED [--strategy I]`.
    #[pyo3(signature = (n, seed=0, strategy=None))]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        n: usize,
        seed: u64,
        strategy: Option<usize>,
    ) -> PyResult<Draws<'py>> {
        let f = &self.inner;
        let mut rng = manifam::rng::from_seed(seed);
        let (x, which) = py
            .detach(|| match strategy {
                // The draws of `Family::sample`, with the component of each row kept.
                None => {
                    let (z, which) = f.gmm.sample(n, f.variance_scale, &mut rng);
                    Ok((f.lift(&z), which))
                }
                Some(i) => f.sample(n, Some(i), &mut rng).map(|x| (x, vec![i; n])),
            })
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let which: Vec<i64> = which.into_iter().map(|i| i as i64).collect();
        Ok((matrix_to(py, &x), which.into_pyarray(py)))
    }

    /// Log-density of each row of `x` (shape (n, d)) under the scaled mixture, in PCA
    /// coordinates.
    fn score_samples<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let thetas = thetas_from(x, self.inner.dim())?;
        let f = &self.inner;
        let v: Vec<f64> = py.detach(|| thetas.iter().map(|t| f.log_density(t)).collect());
        Ok(v.into_pyarray(py))
    }

    /// The strategy each row of `x` belongs to: the Gaussian of highest weighted density.
    fn predict<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let thetas = thetas_from(x, self.inner.dim())?;
        let f = &self.inner;
        let v: Vec<i64> = py.detach(|| thetas.iter().map(|t| f.strategy_of(t) as i64).collect());
        Ok(v.into_pyarray(py))
    }

    /// Strategies in the order a planner should try them: by measured success rate, highest
    /// first.
    fn fallback_order(&self) -> Vec<usize> {
        self.inner.fallback_order()
    }

    /// Mixture weights, shape (k,).
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.gmm.weights().as_slice().to_pyarray(py)
    }

    /// Each strategy's mean in Ω, shape (k, d).
    #[getter]
    fn means<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let f = &self.inner;
        let mut z = nalgebra::DMatrix::zeros(f.k(), f.m());
        for (i, g) in f.gmm.components().iter().enumerate() {
            z.row_mut(i).copy_from(&g.mean().transpose());
        }
        matrix_to(py, &f.lift(&z))
    }

    /// Each strategy's covariance in Ω at the variance scale samples are drawn with,
    /// r · Cᵀ Σᵢ C, shape (k, d, d) (rank m: the family lives in an m-dimensional subspace).
    #[getter]
    fn covariances<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let (k, d) = (self.inner.k(), self.inner.dim());
        let covs: Vec<_> = (0..k).map(|i| self.covariance_in_omega(i)).collect();
        Array3::from_shape_fn((k, d, d), |(i, a, b)| covs[i][(a, b)]).into_pyarray(py)
    }

    /// The variance scale r the covariances were shrunk by to reach the target success rate.
    #[getter]
    fn variance_scale(&self) -> f64 {
        self.inner.variance_scale
    }

    /// Per strategy: validation `samples`, `successes` and their `rate` (None without samples).
    #[getter]
    fn strategies<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner
            .strategies
            .iter()
            .map(|s| {
                let d = PyDict::new(py);
                d.set_item("samples", s.samples)?;
                d.set_item("successes", s.successes)?;
                d.set_item("rate", s.rate())?;
                Ok(d)
            })
            .collect()
    }

    /// The PCA basis, shape (m, d): θ = pca_mean + componentsᵀ z.
    #[getter]
    fn pca_components<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_to(py, &self.inner.pca_components)
    }

    /// The PCA centre in Ω, shape (d,).
    #[getter]
    fn pca_mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        Array1::from_iter(self.inner.pca_mean.iter().copied()).into_pyarray(py)
    }

    /// Names of Ω's dimensions.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.inner.names.clone()
    }

    /// Dimension d of Ω.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// PCA dimension m.
    #[getter]
    fn m(&self) -> usize {
        self.inner.m()
    }

    /// Number of strategies k.
    #[getter]
    fn k(&self) -> usize {
        self.inner.k()
    }

    /// The task the family was built for.
    #[getter]
    fn task(&self) -> String {
        self.inner.task.clone()
    }

    /// The measured success rate of samples at the variance scale, if measured.
    #[getter]
    fn success_rate(&self) -> Option<f64> {
        self.inner.success_rate
    }

    fn __len__(&self) -> usize {
        self.inner.k()
    }

    fn __repr__(&self) -> String {
        let f = &self.inner;
        format!(
            "Family(task={:?}, d={}, m={}, k={}, variance_scale={})",
            f.task,
            f.dim(),
            f.m(),
            f.k(),
            f.variance_scale
        )
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let f = py.import("manifam._native")?.getattr("family_from_json")?;
        Ok((f, (self.inner.to_json(),)))
    }
}
