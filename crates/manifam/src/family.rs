//! The result: a manipulation family, a GMM in a PCA-reduced space, saved as `manifam.family.v1`.
//!
//! A sample is z ~ N(μᵢ, r·Σᵢ) in PCA space, lifted as θ = pca.mean + componentsᵀ z. Each Gaussian is
//! one strategy; its weight says how much of the family it holds.
//!
//! The file is plain JSON (numbers, strings, arrays, objects; no NaN), readable by any JSON
//! library:
//! ```text
//! { "format": "manifam.family.v1", "dim": d, "names": [...],
//!   "bounds": {"lower": [...], "upper": [...]},
//!   "pca": {"mean": [d], "components": [m rows of d], "explained_variance": [m]},
//!   "gmm": {"weights": [k], "means": [k rows of m], "covariances": [k matrices m×m]},
//!   "variance_scale": r, "success_rate": ..., "squared_distance": ..., "seed": ..., "task": "...",
//!   "strategies": [{"samples": n, "successes": s}, ... k entries],
//!   "volume": {"fraction": V, "low": ..., "high": ..., "evaluations": n} }
//! ```
//! `volume` (present when the run measured it) is the task's success volume as a fraction of Ω's
//! volume with its 95 % interval and the evaluations spent on it ([`crate::pipeline::volume`]).
//! `strategies` (present when measured) counts the run's validation samples at r by the strategy
//! [`Family::strategy_of`] assigns them to, so a planner can try strategies in the order of
//! [`Family::fallback_order`] and knows which one rarely works; with `repeats` = R each
//! sample counts as its R evaluations and `successes` counts the successful ones.
//! Extra fields may be added (at any level); readers ignore the ones they do not know, so a
//! tool can annotate a file (the command line adds `"discarded"` to candidate files) and it still
//! loads. `covariances` are the fitted ones before the common scale r; in the default variant
//! each already holds its strategy's own scale relative to r (rᵢ / r ≤ 1, docs/method.md), so
//! N(μᵢ, r·`covariances[i]`) samples every strategy at its own scale and a reader needs nothing else.
//! The default variant's models have m = d (no direction dropped); a file written by a run
//! with `"target_met": false` holds the candidate that came closest to the success target. Numbers are written with the shortest
//! representation that reads back to the same bits, so a file round-trips exactly. Samples are
//! not clipped to Ω: a caller that needs θ ∈ Ω checks [`crate::ParamSpace::contains`].
//!
//! ```
//! use manifam::family::Family;
//! use manifam::stats::{Gaussian, Gmm};
//! use nalgebra::{DMatrix, DVector};
//! let g = Gaussian::new(DVector::from_vec(vec![0.0]), DMatrix::from_element(1, 1, 0.01)).unwrap();
//! let family = Family {
//!     names: vec!["a".into(), "b".into()],
//!     lower: vec![0.0, 0.0],
//!     upper: vec![1.0, 1.0],
//!     pca_mean: DVector::from_vec(vec![0.5, 0.5]),
//!     pca_components: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
//!     explained_variance: DVector::from_vec(vec![0.01]),
//!     gmm: Gmm::new(vec![1.0], vec![g]).unwrap(),
//!     variance_scale: 0.5,
//!     success_rate: Some(0.97),
//!     squared_distance: None,
//!     seed: 1,
//!     task: "demo".into(),
//!     strategies: Vec::new(),
//!     volume: None,
//! };
//! let back = Family::from_json(&family.to_json()).unwrap();
//! assert_eq!(back.to_json(), family.to_json());
//! let theta = family.sample(10, None, &mut manifam::rng::from_seed(3)).unwrap();
//! assert_eq!(theta.shape(), (10, 2));
//! ```

use crate::error::{Error, Result};
use crate::pipeline::volume::Volume;
use crate::stats::{Gaussian, Gmm};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `format` field of a family file.
pub const FORMAT: &str = "manifam.family.v1";

/// A manipulation family: a Gaussian mixture over a PCA-reduced subspace of Ω.
#[derive(Debug, Clone, PartialEq)]
pub struct Family {
    /// Parameter names, one per dimension of Ω.
    pub names: Vec<String>,
    /// Lower bounds of Ω.
    pub lower: Vec<f64>,
    /// Upper bounds of Ω.
    pub upper: Vec<f64>,
    /// PCA mean (length d).
    pub pca_mean: DVector<f64>,
    /// PCA components as rows (m × d).
    pub pca_components: DMatrix<f64>,
    /// Variance along each kept component (length m).
    pub explained_variance: DVector<f64>,
    /// The fitted mixture in PCA space, covariances before the common scale r (module docs).
    pub gmm: Gmm,
    /// Variance scale r applied when sampling.
    pub variance_scale: f64,
    /// Measured success rate at r, when known.
    pub success_rate: Option<f64>,
    /// Squared distance to the test set, when known.
    pub squared_distance: Option<f64>,
    /// Seed of the run that made it.
    pub seed: u64,
    /// Name of the task.
    pub task: String,
    /// Per strategy, the validation samples assigned to it and how many succeeded; empty when
    /// not measured, else one entry per Gaussian.
    pub strategies: Vec<StrategyTrials>,
    /// The task's success volume estimated around this model, when the run measured it
    /// ([`crate::pipeline::volume`]).
    pub volume: Option<Volume>,
}

/// How one strategy's samples fared: the run's validation samples at r that
/// [`Family::strategy_of`] assigns to it, and the successes among them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StrategyTrials {
    /// Samples assigned to the strategy (evaluations of them, with `repeats`).
    pub samples: usize,
    /// Successes among them.
    pub successes: usize,
}

impl StrategyTrials {
    /// The measured success rate, `None` without samples.
    pub fn rate(&self) -> Option<f64> {
        (self.samples > 0).then(|| self.successes as f64 / self.samples as f64)
    }
}

#[derive(Serialize, Deserialize)]
struct Bounds {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct PcaJson {
    mean: Vec<f64>,
    components: Vec<Vec<f64>>,
    explained_variance: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct GmmJson {
    weights: Vec<f64>,
    means: Vec<Vec<f64>>,
    covariances: Vec<Vec<Vec<f64>>>,
    /// Mean log-likelihood per training sample at the end of EM (absent for hand-built mixtures).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mean_log_likelihood: Option<f64>,
    #[serde(default)]
    n_iter: usize,
    #[serde(default)]
    converged: bool,
}

#[derive(Serialize, Deserialize)]
struct FamilyJson {
    format: String,
    dim: usize,
    names: Vec<String>,
    bounds: Bounds,
    pca: PcaJson,
    gmm: GmmJson,
    variance_scale: f64,
    success_rate: Option<f64>,
    squared_distance: Option<f64>,
    seed: u64,
    task: String,
    /// Derived, for readers: m and k.
    #[serde(default)]
    m: Option<usize>,
    #[serde(default)]
    k: Option<usize>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    strategies: Vec<StrategyTrials>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    volume: Option<Volume>,
}

/// The document of a family file, its format checked first (so a file of another kind gets
/// that message and not a field error).
fn read_document(text: &str) -> Result<FamilyJson> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| Error::ModelFile {
        path: None,
        message: "not valid JSON; the file may be truncated".into(),
        source: Some(e.into()),
    })?;
    match value.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        Some(other) => {
            return Err(bad(format!(
            "format is {other:?}, expected {FORMAT:?}: this is not a family file of this version"
        )))
        }
        None => {
            return Err(bad(format!(
                "no \"format\" field: expected a {FORMAT:?} document"
            )))
        }
    }
    serde_json::from_value(value).map_err(|e| bad(format!("{e}")))
}

/// The dimension, the lengths of the per-dimension fields and the bounds.
fn check_bounds(doc: &FamilyJson) -> Result<()> {
    let d = doc.dim;
    if d == 0 {
        return Err(bad("dim is 0"));
    }
    let check_len = |what: &str, len: usize, want: usize| {
        if len == want {
            Ok(())
        } else {
            Err(bad(format!("{what} has {len} entries but dim is {want}")))
        }
    };
    check_len("names", doc.names.len(), d)?;
    check_len("bounds.lower", doc.bounds.lower.len(), d)?;
    check_len("bounds.upper", doc.bounds.upper.len(), d)?;
    check_len("pca.mean", doc.pca.mean.len(), d)?;
    for (i, (lo, hi)) in doc.bounds.lower.iter().zip(&doc.bounds.upper).enumerate() {
        if lo.is_nan() || hi.is_nan() || lo >= hi {
            return Err(bad(format!(
                "bounds of dimension {i}: lower {lo} is not below upper {hi}"
            )));
        }
    }
    Ok(())
}

/// The PCA's m × d unit rows, checked against its explained variances.
fn pca_components(pca: &PcaJson, d: usize) -> Result<DMatrix<f64>> {
    let m = pca.components.len();
    if m == 0 || m > d {
        return Err(bad(format!(
            "pca.components has {m} rows: expected between 1 and dim = {d}"
        )));
    }
    let components = matrix(&pca.components, d, "pca.components")?;
    for i in 0..m {
        let norm = components.row(i).norm();
        if (norm - 1.0).abs() > 1e-6 {
            return Err(bad(format!(
                "pca.components row {i} has length {norm}, expected a unit vector"
            )));
        }
    }
    if pca.explained_variance.len() != m {
        return Err(bad(format!(
            "pca.explained_variance has {} entries for {m} components",
            pca.explained_variance.len()
        )));
    }
    Ok(components)
}

/// The mixture in the PCA's m coordinates.
fn gmm_of(g: &GmmJson, m: usize) -> Result<Gmm> {
    let k = g.weights.len();
    if k == 0 {
        return Err(bad(
            "gmm.weights is empty: a family needs at least one strategy",
        ));
    }
    if g.means.len() != k || g.covariances.len() != k {
        return Err(bad(format!(
            "gmm has {k} weights, {} means and {} covariances: they must agree",
            g.means.len(),
            g.covariances.len()
        )));
    }
    let sum: f64 = g.weights.iter().sum();
    if g.weights.iter().any(|w| w.is_nan() || *w <= 0.0) || (sum - 1.0).abs() > 1e-9 {
        return Err(bad(format!(
            "gmm.weights must be positive and sum to 1; they sum to {sum}"
        )));
    }
    let mut gaussians = Vec::with_capacity(k);
    for i in 0..k {
        if g.means[i].len() != m {
            return Err(bad(format!(
                "gmm.means[{i}] has {} numbers but the PCA keeps m = {m}",
                g.means[i].len()
            )));
        }
        if g.covariances[i].len() != m {
            return Err(bad(format!(
                "gmm.covariances[{i}] has {} rows, expected m = {m}",
                g.covariances[i].len()
            )));
        }
        let cov = matrix(&g.covariances[i], m, &format!("gmm.covariances[{i}]"))?;
        let gaussian = Gaussian::new(DVector::from_vec(g.means[i].clone()), cov).map_err(|e| {
            bad(format!(
                "gmm.covariances[{i}] is not a valid covariance ({e})"
            ))
        })?;
        gaussians.push(gaussian);
    }
    let mut gmm = Gmm::new(g.weights.clone(), gaussians).map_err(|e| bad(format!("gmm: {e}")))?;
    gmm.mean_log_likelihood = g.mean_log_likelihood.unwrap_or(f64::NAN);
    gmm.n_iter = g.n_iter;
    gmm.converged = g.converged;
    Ok(gmm)
}

/// The variance scale, the derived m and k fields, and the per-strategy counts.
fn check_scale_and_counts(doc: &FamilyJson, m: usize, k: usize) -> Result<()> {
    if !(doc.variance_scale > 0.0 && doc.variance_scale.is_finite()) {
        return Err(bad(format!(
            "variance_scale is {}: it must be a positive number",
            doc.variance_scale
        )));
    }
    if doc.m.is_some_and(|v| v != m) || doc.k.is_some_and(|v| v != k) {
        return Err(bad(format!(
            "m and k fields disagree with the arrays (m = {m}, k = {k})"
        )));
    }
    if !doc.strategies.is_empty() && doc.strategies.len() != k {
        return Err(bad(format!(
            "strategies has {} entries for k = {k} strategies",
            doc.strategies.len()
        )));
    }
    if let Some(i) = doc.strategies.iter().position(|t| t.successes > t.samples) {
        return Err(bad(format!(
            "strategies[{i}] has more successes than samples"
        )));
    }
    Ok(())
}

fn bad(msg: impl Into<String>) -> Error {
    Error::ModelFile {
        path: None,
        message: msg.into(),
        source: None,
    }
}

/// A matrix from rows that must all have `ncols` entries.
fn matrix(rows: &[Vec<f64>], ncols: usize, what: &str) -> Result<DMatrix<f64>> {
    if let Some(i) = rows.iter().position(|r| r.len() != ncols) {
        return Err(bad(format!(
            "{what}: row {i} has {} numbers, expected {ncols}",
            rows[i].len()
        )));
    }
    Ok(crate::stats::matrix_of(rows, ncols))
}

/// Passes the weights through [`Gmm::new`] until they no longer change, so that a mixture
/// written to a file and read back has bit-identical weights.
pub(crate) fn canonical_gmm(gmm: &Gmm) -> Result<Gmm> {
    let mut weights: Vec<f64> = gmm.weights().iter().copied().collect();
    // Put the rounding into the last weight: w_k = 1 − (w₁ + … + w_{k−1}) makes the sequential
    // sum (the one `Gmm::new` divides by) exactly 1, so renormalising leaves every weight as is.
    let last = weights.len() - 1;
    let head: f64 = weights[..last].iter().sum();
    weights[last] = 1.0 - head;
    if weights[last].is_nan() || weights[last] <= 0.0 || weights.iter().sum::<f64>() != 1.0 {
        return Err(Error::numerical(
            "family weights",
            "mixture weights cannot be written so that they sum to exactly 1",
        ));
    }
    let mut g = Gmm::new(weights, gmm.components().to_vec())?;
    g.mean_log_likelihood = gmm.mean_log_likelihood;
    g.n_iter = gmm.n_iter;
    g.converged = gmm.converged;
    Ok(g)
}

impl Family {
    /// Dimension d of Ω.
    pub fn dim(&self) -> usize {
        self.pca_mean.len()
    }
    /// PCA dimension m.
    pub fn m(&self) -> usize {
        self.pca_components.nrows()
    }
    /// Number of strategies (Gaussians) k.
    pub fn k(&self) -> usize {
        self.gmm.k()
    }

    /// Lifts rows of `z` (n × m) to Ω: θ = mean + componentsᵀ z.
    pub fn lift(&self, z: &DMatrix<f64>) -> DMatrix<f64> {
        let mut out = z * &self.pca_components;
        for (j, mut col) in out.column_iter_mut().enumerate() {
            col.add_scalar_mut(self.pca_mean[j]);
        }
        out
    }

    /// PCA coordinates z = components (θ − mean) of one θ.
    pub fn project(&self, theta: &[f64]) -> DVector<f64> {
        assert_eq!(theta.len(), self.dim(), "theta has the wrong dimension");
        let centred = DVector::from_iterator(
            self.dim(),
            theta.iter().zip(self.pca_mean.iter()).map(|(t, m)| t - m),
        );
        &self.pca_components * centred
    }

    /// `n` actions θ (rows, n × d), from the whole family or from one strategy.
    /// Errors if `strategy` is out of range.
    pub fn sample(
        &self,
        n: usize,
        strategy: Option<usize>,
        rng: &mut crate::rng::Rng,
    ) -> Result<DMatrix<f64>> {
        let z = match strategy {
            None => self.gmm.sample(n, self.variance_scale, rng).0,
            Some(i) if i < self.k() => self.gmm.sample_component(i, n, self.variance_scale, rng),
            Some(i) => {
                return Err(Error::invalid(
                    "strategy",
                    format!(
                    "strategy {i} does not exist: the family has {} strategies, numbered 0 to {}",
                    self.k(),
                    self.k() - 1
                ),
                ))
            }
        };
        Ok(self.lift(&z))
    }

    /// log wᵢ + log N(z; μᵢ, rΣᵢ) for each strategy, from the unscaled component's log-pdf:
    /// log N(z; μ, rΣ) = log N(z; μ, Σ) − ½ D²(1/r − 1) − ½ m ln r, with D² the Mahalanobis².
    fn weighted_log_pdfs(&self, theta: &[f64]) -> Vec<f64> {
        let z = self.project(theta);
        let r = self.variance_scale;
        let m = self.m() as f64;
        self.gmm
            .components()
            .iter()
            .zip(self.gmm.weights().iter())
            .map(|(g, w)| {
                let d2 = g.mahalanobis_sq(z.as_slice());
                w.ln() + g.log_pdf(z.as_slice()) - 0.5 * d2 * (1.0 / r - 1.0) - 0.5 * m * r.ln()
            })
            .collect()
    }

    /// Log-density of θ under the scaled mixture, in PCA coordinates.
    pub fn log_density(&self, theta: &[f64]) -> f64 {
        crate::stats::log_sum_exp(&self.weighted_log_pdfs(theta))
    }

    /// The strategy (Gaussian) θ belongs to.
    pub fn strategy_of(&self, theta: &[f64]) -> usize {
        crate::stats::argmax(&self.weighted_log_pdfs(theta))
    }

    /// Strategies in the order a planner should try them: by measured success rate, highest
    /// first (strategies without samples last), ties by weight. Without measurements, by weight.
    pub fn fallback_order(&self) -> Vec<usize> {
        let rate = |i: usize| {
            self.strategies
                .get(i)
                .and_then(StrategyTrials::rate)
                .unwrap_or(-1.0)
        };
        let w = self.gmm.weights();
        let mut order: Vec<usize> = (0..self.k()).collect();
        order.sort_by(|&i, &j| {
            rate(j)
                .total_cmp(&rate(i))
                .then(w[j].total_cmp(&w[i]))
                .then(i.cmp(&j))
        });
        order
    }

    /// Serialises as `manifam.family.v1` JSON (pretty, deterministic).
    pub fn to_json(&self) -> String {
        let finite = |v: f64| v.is_finite().then_some(v);
        let doc = FamilyJson {
            format: FORMAT.into(),
            dim: self.dim(),
            names: self.names.clone(),
            bounds: Bounds {
                lower: self.lower.clone(),
                upper: self.upper.clone(),
            },
            pca: PcaJson {
                mean: self.pca_mean.iter().copied().collect(),
                components: crate::stats::rows_of(&self.pca_components),
                explained_variance: self.explained_variance.iter().copied().collect(),
            },
            gmm: GmmJson {
                weights: self.gmm.weights().iter().copied().collect(),
                means: self
                    .gmm
                    .components()
                    .iter()
                    .map(|g| g.mean().iter().copied().collect())
                    .collect(),
                covariances: self
                    .gmm
                    .components()
                    .iter()
                    .map(|g| crate::stats::rows_of(g.cov()))
                    .collect(),
                mean_log_likelihood: finite(self.gmm.mean_log_likelihood),
                n_iter: self.gmm.n_iter,
                converged: self.gmm.converged,
            },
            variance_scale: self.variance_scale,
            success_rate: self.success_rate.and_then(finite),
            squared_distance: self.squared_distance.and_then(finite),
            seed: self.seed,
            task: self.task.clone(),
            m: Some(self.m()),
            k: Some(self.k()),
            strategies: self.strategies.clone(),
            volume: self.volume,
        };
        let mut s = serde_json::to_string_pretty(&doc).expect("a family always serialises");
        s.push('\n');
        s
    }

    /// Parses and validates a `manifam.family.v1` document.
    pub fn from_json(text: &str) -> Result<Family> {
        let doc = read_document(text)?;
        let d = doc.dim;
        check_bounds(&doc)?;
        let components = pca_components(&doc.pca, d)?;
        let m = components.nrows();
        let gmm = gmm_of(&doc.gmm, m)?;
        let k = gmm.k();
        check_scale_and_counts(&doc, m, k)?;
        Ok(Family {
            names: doc.names,
            lower: doc.bounds.lower,
            upper: doc.bounds.upper,
            pca_mean: DVector::from_vec(doc.pca.mean),
            pca_components: components,
            explained_variance: DVector::from_vec(doc.pca.explained_variance),
            gmm,
            variance_scale: doc.variance_scale,
            success_rate: doc.success_rate,
            squared_distance: doc.squared_distance,
            seed: doc.seed,
            task: doc.task,
            strategies: doc.strategies,
            volume: doc.volume,
        })
    }

    /// Writes atomically (temporary file, then rename), so a crash never leaves half a file.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, self.to_json().as_bytes())
    }

    /// Reads and validates a family file; errors name the file and the problem.
    pub fn load(path: &Path) -> Result<Family> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            action: "read",
            path: path.to_path_buf(),
            source,
        })?;
        Family::from_json(&text).map_err(|e| match e {
            Error::ModelFile {
                path: None,
                message,
                source,
            } => Error::ModelFile {
                path: Some(path.to_path_buf()),
                message,
                source,
            },
            other => other,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::from_seed;
    use approx::assert_relative_eq;

    fn family() -> Family {
        let g0 = Gaussian::new(
            DVector::from_vec(vec![0.1, -0.2]),
            DMatrix::from_row_slice(2, 2, &[0.04, 0.01, 0.01, 0.02]),
        )
        .unwrap();
        let g1 = Gaussian::new(
            DVector::from_vec(vec![-0.3, 0.25]),
            DMatrix::from_row_slice(2, 2, &[0.01, 0.0, 0.0, 0.03]),
        )
        .unwrap();
        let s = (0.5f64).sqrt();
        let mut gmm = Gmm::new(vec![0.7, 0.3], vec![g0, g1]).unwrap();
        gmm.mean_log_likelihood = -1.234_567_890_123_456_7;
        Family {
            names: vec!["x".into(), "y".into(), "z".into()],
            lower: vec![-1.0, -1.0, 0.0],
            upper: vec![1.0, 1.0, 2.0],
            pca_mean: DVector::from_vec(vec![0.1, 0.2, 1.0 / 3.0]),
            pca_components: DMatrix::from_row_slice(2, 3, &[s, s, 0.0, 0.0, 0.0, 1.0]),
            explained_variance: DVector::from_vec(vec![0.05, 0.02]),
            gmm,
            variance_scale: 0.37,
            success_rate: Some(0.971),
            squared_distance: Some(123.456),
            seed: u64::MAX,
            task: "test".into(),
            strategies: vec![
                StrategyTrials {
                    samples: 70,
                    successes: 66,
                },
                StrategyTrials {
                    samples: 30,
                    successes: 29,
                },
            ],
            volume: Some(Volume {
                fraction: 0.001_234,
                low: 0.001_2,
                high: 0.001_27,
                evaluations: 20_000,
            }),
        }
    }

    #[test]
    fn round_trips_bit_for_bit() {
        let f = family();
        let text = f.to_json();
        let back = Family::from_json(&text).unwrap();
        assert_eq!(back, f);
        assert_eq!(back.to_json(), text);
        assert_eq!(back.pca_mean[2].to_bits(), (1.0f64 / 3.0).to_bits());
    }

    #[test]
    fn file_is_plain_json_with_the_pinned_shape() {
        // What Python's json module sees: plain objects, arrays and numbers.
        let v: serde_json::Value = serde_json::from_str(&family().to_json()).unwrap();
        assert_eq!(v["format"], FORMAT);
        assert_eq!(v["dim"], 3);
        assert_eq!(v["bounds"]["lower"].as_array().unwrap().len(), 3);
        assert_eq!(v["pca"]["components"].as_array().unwrap().len(), 2);
        assert_eq!(v["pca"]["components"][0].as_array().unwrap().len(), 3);
        assert_eq!(v["gmm"]["weights"].as_array().unwrap().len(), 2);
        assert_eq!(v["gmm"]["means"][1].as_array().unwrap().len(), 2);
        assert_eq!(v["gmm"]["covariances"][0][1][0].as_f64(), Some(0.01));
        assert_eq!(v["variance_scale"].as_f64(), Some(0.37));
        assert!(v["seed"].is_u64());
        let text = family().to_json();
        assert!(!text.contains("NaN") && !text.contains("Infinity"));
    }

    fn edit(f: impl Fn(&mut serde_json::Value)) -> Result<Family> {
        let mut v: serde_json::Value = serde_json::from_str(&family().to_json()).unwrap();
        f(&mut v);
        Family::from_json(&v.to_string())
    }

    fn expect_err(r: Result<Family>, needle: &str) {
        let e = r.unwrap_err().to_string();
        assert!(e.contains(needle), "error {e:?} should mention {needle:?}");
    }

    #[test]
    fn rejects_corrupted_files() {
        let text = family().to_json();
        expect_err(Family::from_json(&text[..text.len() / 2]), "truncated");
        expect_err(edit(|v| v["format"] = "manifam.family.v0".into()), "format");
        expect_err(edit(|v| v["dim"] = 4.into()), "dim is 4");
        expect_err(
            edit(|v| v["pca"]["mean"] = serde_json::json!([0.0, 0.0])),
            "pca.mean",
        );
        expect_err(
            edit(|v| v["gmm"]["weights"] = serde_json::json!([0.7, 0.4])),
            "sum to 1",
        );
        expect_err(
            edit(|v| v["gmm"]["covariances"][0] = serde_json::json!([[1.0, 2.0], [2.0, 1.0]])),
            "covariances[0]",
        );
        expect_err(
            edit(|v| v["gmm"]["means"][1] = serde_json::json!([0.0])),
            "gmm.means[1]",
        );
        expect_err(
            edit(|v| v["variance_scale"] = (-1.0).into()),
            "variance_scale",
        );
        expect_err(
            edit(|v| v["pca"]["components"][0] = serde_json::json!([1.0, 1.0, 0.0])),
            "unit vector",
        );
        expect_err(
            edit(|v| v["strategies"] = serde_json::json!([{"samples": 3, "successes": 1}])),
            "strategies has 1 entries for k = 2",
        );
        expect_err(
            edit(|v| v["strategies"][1]["successes"] = 31.into()),
            "strategies[1]",
        );
    }

    #[test]
    fn a_file_without_strategy_counts_loads_and_orders_fallbacks_by_weight() {
        let back = edit(|v| {
            v.as_object_mut().unwrap().remove("strategies");
        })
        .unwrap();
        assert!(back.strategies.is_empty());
        assert_eq!(back.fallback_order(), vec![0, 1]);
        assert!(
            !back.to_json().contains("strategies"),
            "nothing measured, nothing written"
        );
    }

    #[test]
    fn fallbacks_go_by_measured_success_first() {
        let mut f = family();
        // Strategy 1 (weight 0.3) succeeded 29 of 30 times, strategy 0 (weight 0.7) 66 of 70.
        assert_eq!(f.fallback_order(), vec![1, 0]);
        assert_eq!(f.strategies[0].rate(), Some(66.0 / 70.0));
        f.strategies[1] = StrategyTrials {
            samples: 0,
            successes: 0,
        };
        assert_eq!(f.strategies[1].rate(), None);
        assert_eq!(
            f.fallback_order(),
            vec![0, 1],
            "a strategy never sampled goes last"
        );
    }

    #[test]
    fn extra_fields_are_ignored() {
        let back = edit(|v| {
            v["discarded"] = "success rate 0.5 at r = r_min".into();
            v["gmm"]["note"] = serde_json::json!({"any": [1, 2]});
            v["pca"]["source"] = 7.into();
        })
        .unwrap();
        assert_eq!(back, family());
        // Extra fields do not weaken the checks on the known ones.
        expect_err(
            edit(|v| {
                v["discarded"] = true.into();
                v["dim"] = 4.into();
            }),
            "dim is 4",
        );
    }

    #[test]
    fn samples_lift_through_the_pca_and_follow_the_scale() {
        let f = family();
        let n = 40_000;
        let theta = f.sample(n, Some(1), &mut from_seed(1)).unwrap();
        assert_eq!(theta.shape(), (n, 3));
        // Strategy 1 has mean z = (−0.3, 0.25) and variance r·0.03 along the second component (θ₂).
        let z2: Vec<f64> = (0..n).map(|i| theta[(i, 2)] - 1.0 / 3.0).collect();
        let mean = z2.iter().sum::<f64>() / n as f64;
        let var = z2.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
        assert_relative_eq!(mean, 0.25, epsilon = 0.005);
        assert_relative_eq!(var, 0.37 * 0.03, max_relative = 0.03);
        assert!(f.sample(1, Some(2), &mut from_seed(1)).is_err());
    }

    #[test]
    fn density_and_strategy_use_the_scaled_mixture() {
        let f = family();
        let theta = f.lift(&DMatrix::from_row_slice(1, 2, &[-0.3, 0.25]));
        let t: Vec<f64> = theta.row(0).iter().copied().collect();
        assert_eq!(f.strategy_of(&t), 1);
        let scaled = f.gmm.scaled(f.variance_scale);
        assert_relative_eq!(
            f.log_density(&t),
            scaled.log_density(f.project(&t).as_slice()),
            epsilon = 1e-10
        );
    }

    #[test]
    fn canonical_weights_survive_a_reload() {
        let g = || {
            Gaussian::new(
                DVector::from_vec(vec![0.0]),
                DMatrix::from_element(1, 1, 1.0),
            )
            .unwrap()
        };
        let w = vec![0.1, 0.2, 0.3, 0.4 - 1e-12];
        let gmm = Gmm::new(w, vec![g(), g(), g(), g()]).unwrap();
        let c = canonical_gmm(&gmm).unwrap();
        let again = Gmm::new(
            c.weights().iter().copied().collect(),
            c.components().to_vec(),
        )
        .unwrap();
        assert_eq!(again.weights(), c.weights());
    }

    #[test]
    fn save_and_load_name_the_file() {
        let dir = std::env::temp_dir().join(format!("manifam-family-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("model.json");
        family().save(&path).unwrap();
        assert_eq!(Family::load(&path).unwrap(), family());
        std::fs::write(&path, "{").unwrap();
        let e = Family::load(&path).unwrap_err().to_string();
        assert!(e.contains("model.json"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
