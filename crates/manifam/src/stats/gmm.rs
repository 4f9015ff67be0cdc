//! Gaussian mixtures with full covariances fitted by EM (scikit-learn's `GaussianMixture`
//! semantics): k-means++ initialisation, several restarts, a covariance regulariser, tolerance on
//! the change of mean log-likelihood, an iteration cap, log-sum-exp throughout.
//! Also the paper's inverse model (§3.4.2) and variance scaling (§3.4.3).
//!
//! # The model and its fit
//! p(x) = Σᵢ wᵢ N(x; μᵢ, Σᵢ). EM (Dempster, Laird and Rubin, 1977) alternates
//! - E-step: log rᵢ(x) = ln wᵢ + ln N(x; μᵢ, Σᵢ) − ln p(x), with ln p(x) by log-sum-exp;
//!   ℓ = (1/n) Σ ln p(xₙ) is the mean log-likelihood;
//! - M-step: Nᵢ = Σₙ rᵢ(xₙ) + 10ε, μᵢ = Σₙ rᵢ xₙ / Nᵢ, Σᵢ = Σₙ rᵢ (xₙ − μᵢ)(xₙ − μᵢ)ᵀ / Nᵢ + reg·I,
//!   wᵢ = Nᵢ / Σⱼ Nⱼ,
//!
//! and stops when |ℓ_t − ℓ_{t−1}| < tol or after `max_iter` iterations, exactly as scikit-learn's
//! `GaussianMixture(covariance_type="full")` does (ℓ_t is computed in the E-step of iteration t,
//! with the parameters before that iteration's M-step). A final E-step evaluates the returned
//! parameters: [`Gmm::mean_log_likelihood`] is their mean log-likelihood (scikit-learn's
//! `score(X)`), and restarts are ranked by it.
//!
//! # Initialisation
//! [`GmmInit::KMeansPlusPlus`] follows scikit-learn: greedy k-means++ seeding (Arthur and
//! Vassilvitskii, 2007, with 2 + ⌊ln k⌋ candidate draws per centre), Lloyd iterations until the
//! labels stop changing or the squared centre shift falls below 10⁻⁴ × the mean per-dimension
//! variance (at most 300), then one M-step from the hard labels. An empty cluster takes the point
//! farthest from its centre. Restarts draw their generators from the caller's generator in order,
//! then run in parallel; the best mean log-likelihood wins (the first restart on ties). A restart
//! whose EM collapses is dropped; if all collapse, the first failure is returned.
//!
//! # Speed and determinism
//! EM keeps the data n × d column-major as given, so each dimension is contiguous over points:
//! the E-step computes y = L⁻¹x − L⁻¹μ (L the Cholesky factor) for a whole chunk of points at
//! once, row by row of L⁻¹, and the M-step's sums are dot products over points; every inner loop
//! runs over points and vectorises. k-means uses one sample per column. Work is split into fixed
//! chunks of points and every sum is reduced chunk by chunk in order, so results are
//! bit-identical whatever the number of rayon threads. The hot loops are compiled a second time
//! for AVX2 and chosen at run time; they use no fused multiply-add, so the wider vectors do not
//! change a bit of the result either.
//!
//! # Inverse model and sampling
//! The inverse model D′ of §3.4.2 keeps the Gaussians and sets w′ᵢ = (1/wᵢ) / Σⱼ (1/wⱼ).
//! [`Gmm::sample`] first draws the component counts (multinomial, as successive binomials in
//! component order), then each component's draws in component order with
//! `rand_distr::StandardNormal`; the rows come grouped by component.
//!
//! ```
//! use manifam::stats::{Gaussian, Gmm, GmmParams};
//! use nalgebra::{DMatrix, DVector};
//! let a = Gaussian::new(DVector::from_vec(vec![-4.0, 0.0]), DMatrix::identity(2, 2)).unwrap();
//! let b = Gaussian::new(DVector::from_vec(vec![4.0, 0.0]), DMatrix::identity(2, 2)).unwrap();
//! let truth = Gmm::new(vec![0.7, 0.3], vec![a, b]).unwrap();
//! let mut rng = manifam::rng::from_seed(1);
//! let (data, _) = truth.sample(2000, 1.0, &mut rng);
//! let fit = GmmParams::new(2).fit(&data, &mut rng).unwrap();
//! let big = if fit.weights()[0] > fit.weights()[1] { 0 } else { 1 };
//! assert!((fit.weights()[big] - 0.7).abs() < 0.05);
//! let inverse = fit.inverse();
//! assert!((inverse.weights()[big] - 0.3).abs() < 0.05);
//! ```

use crate::error::{Error, Result};
use crate::rng::Rng;
use crate::stats::mvn::{cholesky_lower, Gaussian};
use nalgebra::{DMatrix, DVector};
use rand::{Rng as _, SeedableRng};
use rand_distr::{Binomial, Distribution};
use rayon::prelude::*;

/// Samples per parallel task in k-means.
const CHUNK: usize = 1024;

/// How EM starts.
#[derive(Debug, Clone, PartialEq)]
pub enum GmmInit {
    /// k-means++ seeding followed by Lloyd iterations, then responsibilities from the clusters
    /// (scikit-learn's `init_params="k-means++"` / `"kmeans"`).
    KMeansPlusPlus,
    /// Start from given parameters (used to compare with scikit-learn from identical starts).
    Given {
        /// Mixture weights, length k, summing to 1.
        weights: Vec<f64>,
        /// Means, k rows of m.
        means: Vec<Vec<f64>>,
        /// Covariances, k matrices m × m.
        covariances: Vec<DMatrix<f64>>,
    },
}

/// Hyper-parameters of the EM fit.
#[derive(Debug, Clone, PartialEq)]
pub struct GmmParams {
    /// Number of components k (≥ 1). No default.
    pub k: usize,
    /// Cap on EM iterations per restart. Default 100 (scikit-learn's).
    pub max_iter: usize,
    /// Convergence tolerance on the change of mean log-likelihood per sample. Default 1e-3.
    pub tol: f64,
    /// Added to every covariance diagonal. Default 1e-6.
    pub reg_covar: f64,
    /// Restarts; the best mean log-likelihood is kept. Default 1.
    pub n_init: usize,
    /// Initialisation. Default k-means++.
    pub init: GmmInit,
}

impl GmmParams {
    /// Defaults for `k` components.
    pub fn new(k: usize) -> Self {
        GmmParams {
            k,
            max_iter: 100,
            tol: 1e-3,
            reg_covar: 1e-6,
            n_init: 1,
            init: GmmInit::KMeansPlusPlus,
        }
    }
    /// Checks every field; one error per rejected value.
    pub fn validate(&self) -> Result<()> {
        if self.k == 0 {
            return Err(Error::invalid("k", "a mixture needs at least 1 component"));
        }
        if self.max_iter == 0 {
            return Err(Error::invalid("max_iter", "EM needs at least 1 iteration"));
        }
        if !(self.tol > 0.0 && self.tol.is_finite()) {
            return Err(Error::invalid(
                "tol",
                format!("tolerance must be finite and > 0, got {}", self.tol),
            ));
        }
        if !(self.reg_covar >= 0.0 && self.reg_covar.is_finite()) {
            return Err(Error::invalid(
                "reg_covar",
                format!("must be finite and ≥ 0, got {}", self.reg_covar),
            ));
        }
        if self.n_init == 0 {
            return Err(Error::invalid("n_init", "at least 1 restart is needed"));
        }
        if let GmmInit::Given {
            weights,
            means,
            covariances,
        } = &self.init
        {
            let k = self.k;
            for (name, len) in [
                ("weights", weights.len()),
                ("means", means.len()),
                ("covariances", covariances.len()),
            ] {
                if len != k {
                    return Err(Error::invalid(
                        format!("init.{name}"),
                        format!("{len} given for k = {k} components"),
                    ));
                }
            }
            let m = means[0].len();
            if m == 0 {
                return Err(Error::invalid(
                    "init.means",
                    "means must have at least one coordinate",
                ));
            }
            if let Some(i) = means.iter().position(|mu| mu.len() != m) {
                return Err(Error::invalid(
                    "init.means",
                    format!("mean {i} has length {} but mean 0 has {m}", means[i].len()),
                ));
            }
            if let Some(i) = covariances.iter().position(|c| c.shape() != (m, m)) {
                let (r, c) = covariances[i].shape();
                return Err(Error::invalid(
                    "init.covariances",
                    format!("covariance {i} is {r}×{c}, expected {m}×{m}"),
                ));
            }
            if weights.iter().any(|w| !(*w > 0.0 && w.is_finite())) {
                return Err(Error::invalid(
                    "init.weights",
                    "weights must be finite and > 0",
                ));
            }
            let sum: f64 = weights.iter().sum();
            if (sum - 1.0).abs() > 1e-6 {
                return Err(Error::invalid(
                    "init.weights",
                    format!("weights sum to {sum}, not 1"),
                ));
            }
        }
        Ok(())
    }
    /// Fits to the rows of `data` (n × m). Errors when n < k or the parameters are invalid.
    pub fn fit(&self, data: &DMatrix<f64>, rng: &mut crate::rng::Rng) -> Result<Gmm> {
        self.validate()?;
        let (n, m) = data.shape();
        if m == 0 {
            return Err(Error::invalid("data", "data has no columns"));
        }
        if n < self.k {
            return Err(Error::invalid(
                "data",
                format!("{n} rows cannot support k = {} components: lower k", self.k),
            ));
        }
        if data.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid("data", "data has a NaN or infinite entry"));
        }
        match &self.init {
            GmmInit::Given {
                weights,
                means,
                covariances,
            } => {
                if means[0].len() != m {
                    return Err(Error::invalid(
                        "init.means",
                        format!(
                            "given means have {} coordinates but the data has {m} columns",
                            means[0].len()
                        ),
                    ));
                }
                let sum: f64 = weights.iter().sum();
                let mut comps = Vec::with_capacity(self.k);
                for (i, (mu, cov)) in means.iter().zip(covariances).enumerate() {
                    let chol = cholesky_lower(cov).ok_or_else(|| {
                        Error::invalid(
                            "init.covariances",
                            format!("covariance {i} is not positive definite"),
                        )
                    })?;
                    comps.push(Gaussian::from_parts(
                        DVector::from_column_slice(mu),
                        cov.clone(),
                        chol,
                    ));
                }
                let start = State {
                    weights: weights.iter().map(|w| w / sum).collect(),
                    comps,
                };
                // The same start gives the same result: restarts would repeat it.
                self.em(data, start)
            }
            GmmInit::KMeansPlusPlus => {
                // k-means works on one sample per column.
                let xt = data.transpose();
                let mut rngs: Vec<Rng> =
                    (0..self.n_init).map(|_| Rng::from_rng(&mut *rng)).collect();
                let fits: Vec<Result<Gmm>> = rngs
                    .par_iter_mut()
                    .map(|r| {
                        let labels = kmeans(&xt, self.k, r);
                        let start = m_step_hard(data, &labels, self.k, self.reg_covar)?;
                        self.em(data, start)
                    })
                    .collect();
                let mut best: Option<Gmm> = None;
                let mut first_err = None;
                for fit in fits {
                    match fit {
                        Ok(g) => {
                            if best
                                .as_ref()
                                .is_none_or(|b| g.mean_log_likelihood > b.mean_log_likelihood)
                            {
                                best = Some(g);
                            }
                        }
                        Err(e) => {
                            first_err.get_or_insert(e);
                        }
                    }
                }
                best.ok_or_else(|| first_err.expect("n_init ≥ 1"))
            }
        }
    }

    /// EM from `state` until convergence or `max_iter`, then a final E-step.
    fn em(&self, x: &DMatrix<f64>, mut state: State) -> Result<Gmm> {
        let mut lower = f64::NEG_INFINITY;
        let mut converged = false;
        let mut n_iter = 0;
        for it in 1..=self.max_iter {
            let prev = lower;
            let chunks = em::e_step(x, &state.weights, &state.comps);
            let (weights, comps) =
                em::m_step(x, &chunks, self.reg_covar).map_err(|j| collapse_error(j, it, self))?;
            state = State { weights, comps };
            lower = em::mean_log_likelihood(&chunks);
            n_iter = it;
            if (lower - prev).abs() < self.tol {
                converged = true;
                break;
            }
        }
        let ll = em::mean_log_likelihood(&em::e_step(x, &state.weights, &state.comps));
        Ok(Gmm {
            weights: DVector::from_vec(state.weights),
            components: state.comps,
            mean_log_likelihood: ll,
            n_iter,
            converged,
        })
    }
}

fn collapse_error(component: usize, iteration: usize, p: &GmmParams) -> Error {
    Error::numerical(
        "Gaussian mixture EM",
        format!(
            "component {component} collapsed at iteration {iteration} (its covariance is not positive definite): \
             raise reg_covar (now {}) or lower k (now {})",
            p.reg_covar, p.k
        ),
    )
}

/// Mixture parameters during EM.
struct State {
    weights: Vec<f64>,
    comps: Vec<Gaussian>,
}

/// The M-step from hard labels (the k-means initialisation).
fn m_step_hard(x: &DMatrix<f64>, labels: &[usize], k: usize, reg: f64) -> Result<State> {
    let (weights, comps) = em::m_step(x, &em::hard_chunks(labels, k), reg).map_err(|j| {
        Error::numerical(
            "Gaussian mixture initialisation",
            format!("k-means cluster {j} has a singular covariance: raise reg_covar (now {reg}) or lower k (now {k})"),
        )
    })?;
    Ok(State { weights, comps })
}

fn sq_dist(x: &[f64], c: &[f64]) -> f64 {
    x.iter().zip(c).map(|(a, b)| (a - b) * (a - b)).sum()
}

/// k-means++ seeding (scikit-learn's greedy variant) on the columns of `xt`: centres d × k.
fn kmeans_plus_plus(xt: &DMatrix<f64>, k: usize, rng: &mut Rng) -> DMatrix<f64> {
    let (d, n) = xt.shape();
    let col = |i: usize| xt.column(i);
    let trials = 2 + (k as f64).ln().floor() as usize;
    let mut centres = DMatrix::zeros(d, k);
    let first = rng.random_range(0..n);
    centres.set_column(0, &col(first));
    let dists_to = |c: usize| -> Vec<f64> {
        let cv = col(c);
        let cs = cv.as_slice();
        let mut out = vec![0.0; n];
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(ci, chunk)| {
                for (t, o) in chunk.iter_mut().enumerate() {
                    *o = sq_dist(xt.column(ci * CHUNK + t).as_slice(), cs);
                }
            });
        out
    };
    let mut closest = dists_to(first);
    let mut pot: f64 = closest.iter().sum();
    for c in 1..k {
        let mut cumsum = Vec::with_capacity(n);
        let mut acc = 0.0;
        for &v in &closest {
            acc += v;
            cumsum.push(acc);
        }
        let mut best: Option<(f64, usize, Vec<f64>)> = None;
        for _ in 0..trials {
            let target = rng.random::<f64>() * pot;
            // The first index whose cumulative sum reaches the target (numpy's searchsorted).
            let cand = cumsum.partition_point(|&s| s < target).min(n - 1);
            let mut dist = dists_to(cand);
            for (a, &b) in dist.iter_mut().zip(&closest) {
                *a = a.min(b);
            }
            let cand_pot: f64 = dist.iter().sum();
            if best.as_ref().is_none_or(|b| cand_pot < b.0) {
                best = Some((cand_pot, cand, dist));
            }
        }
        let (p, cand, dist) = best.expect("at least 2 trials");
        pot = p;
        closest = dist;
        centres.set_column(c, &col(cand));
    }
    centres
}

/// Nearest centre (lowest index on ties) and the squared distance to it, for every column.
fn assign(xt: &DMatrix<f64>, centres: &DMatrix<f64>) -> (Vec<usize>, Vec<f64>) {
    let n = xt.ncols();
    let mut labels = vec![0usize; n];
    let mut dist = vec![0.0; n];
    labels
        .par_chunks_mut(CHUNK)
        .zip(dist.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(ci, (ls, ds))| {
            for (t, (l, dd)) in ls.iter_mut().zip(ds.iter_mut()).enumerate() {
                let x = xt.column(ci * CHUNK + t);
                let mut best = (0, f64::INFINITY);
                for (j, c) in centres.column_iter().enumerate() {
                    let v = sq_dist(x.as_slice(), c.as_slice());
                    if v < best.1 {
                        best = (j, v);
                    }
                }
                *l = best.0;
                *dd = best.1;
            }
        });
    (labels, dist)
}

/// Gives every empty cluster the point farthest from its centre among clusters of ≥ 2 points.
fn fill_empty(labels: &mut [usize], dist: &mut [f64], k: usize) -> bool {
    let mut counts = vec![0usize; k];
    for &l in labels.iter() {
        counts[l] += 1;
    }
    let mut moved = false;
    while let Some(j) = counts.iter().position(|&c| c == 0) {
        let mut far: Option<usize> = None;
        for i in 0..labels.len() {
            if counts[labels[i]] >= 2 && far.is_none_or(|f| dist[i] > dist[f]) {
                far = Some(i);
            }
        }
        let Some(i) = far else { break };
        counts[labels[i]] -= 1;
        counts[j] += 1;
        labels[i] = j;
        dist[i] = 0.0;
        moved = true;
    }
    moved
}

/// Lloyd's k-means from k-means++ seeds; hard labels for the columns of `xt`.
fn kmeans(xt: &DMatrix<f64>, k: usize, rng: &mut Rng) -> Vec<usize> {
    let (d, n) = xt.shape();
    let mut centres = kmeans_plus_plus(xt, k, rng);
    // scikit-learn's tolerance: 1e-4 times the mean per-dimension variance.
    let tol = 1e-4
        * (0..d)
            .map(|i| {
                let row = xt.row(i);
                let m = row.mean();
                row.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64
            })
            .sum::<f64>()
        / d as f64;
    let mut prev: Option<Vec<usize>> = None;
    for _ in 0..300 {
        let (mut labels, mut dist) = assign(xt, &centres);
        fill_empty(&mut labels, &mut dist, k);
        if prev.as_ref() == Some(&labels) {
            return labels;
        }
        let mut sums = DMatrix::zeros(d, k);
        let mut counts = vec![0usize; k];
        for (i, &l) in labels.iter().enumerate() {
            let mut s = sums.column_mut(l);
            s += xt.column(i);
            counts[l] += 1;
        }
        let mut shift = 0.0;
        for (j, &count) in counts.iter().enumerate() {
            let new = sums.column(j) / count.max(1) as f64;
            shift += (&new - centres.column(j)).norm_squared();
            centres.set_column(j, &new);
        }
        prev = Some(labels);
        if shift <= tol {
            break;
        }
    }
    let (mut labels, mut dist) = assign(xt, &centres);
    fill_empty(&mut labels, &mut dist, k);
    labels
}

/// A fitted (or constructed) Gaussian mixture Σᵢ wᵢ N(μᵢ, Σᵢ).
#[derive(Debug, Clone, PartialEq)]
pub struct Gmm {
    weights: DVector<f64>,
    components: Vec<Gaussian>,
    /// Mean log-likelihood per sample on the training data at the end of the fit (NaN if built by hand).
    pub mean_log_likelihood: f64,
    /// EM iterations of the kept restart.
    pub n_iter: usize,
    /// Whether the kept restart converged within `max_iter`.
    pub converged: bool,
}

impl Gmm {
    /// A mixture from parts; errors if the weights are not positive and summing to 1 (±1e-9,
    /// then renormalised) or the components differ in dimension.
    pub fn new(weights: Vec<f64>, components: Vec<Gaussian>) -> Result<Gmm> {
        if components.is_empty() {
            return Err(Error::invalid(
                "components",
                "a mixture needs at least one Gaussian",
            ));
        }
        if weights.len() != components.len() {
            return Err(Error::invalid(
                "weights",
                format!(
                    "{} weights for {} components",
                    weights.len(),
                    components.len()
                ),
            ));
        }
        if weights.iter().any(|w| !(*w > 0.0 && w.is_finite())) {
            return Err(Error::invalid("weights", "weights must be finite and > 0"));
        }
        let sum: f64 = weights.iter().sum();
        if (sum - 1.0).abs() > 1e-9 {
            return Err(Error::invalid(
                "weights",
                format!("weights sum to {sum}, not 1"),
            ));
        }
        let d = components[0].dim();
        if let Some(i) = components.iter().position(|g| g.dim() != d) {
            return Err(Error::invalid(
                "components",
                format!(
                    "component {i} has dimension {} but component 0 has {d}",
                    components[i].dim()
                ),
            ));
        }
        Ok(Gmm {
            weights: DVector::from_iterator(weights.len(), weights.iter().map(|w| w / sum)),
            components,
            mean_log_likelihood: f64::NAN,
            n_iter: 0,
            converged: false,
        })
    }
    /// Number of components k.
    pub fn k(&self) -> usize {
        self.components.len()
    }
    /// Dimension m.
    pub fn dim(&self) -> usize {
        self.components[0].dim()
    }
    /// Weights wᵢ.
    pub fn weights(&self) -> &DVector<f64> {
        &self.weights
    }
    /// The Gaussians.
    pub fn components(&self) -> &[Gaussian] {
        &self.components
    }
    fn weighted_log_pdfs(&self, x: &[f64]) -> Vec<f64> {
        self.components
            .iter()
            .zip(self.weights.iter())
            .map(|(g, w)| w.ln() + g.log_pdf(x))
            .collect()
    }
    /// log p(x) by log-sum-exp.
    pub fn log_density(&self, x: &[f64]) -> f64 {
        super::log_sum_exp(&self.weighted_log_pdfs(x))
    }
    fn check_cols(&self, data: &DMatrix<f64>) {
        assert_eq!(
            data.ncols(),
            self.dim(),
            "data has {} columns but the mixture has dimension {}",
            data.ncols(),
            self.dim()
        );
    }
    /// log p(x) for every row of `data`.
    pub fn log_density_rows(&self, data: &DMatrix<f64>) -> DVector<f64> {
        self.check_cols(data);
        if data.nrows() == 0 {
            return DVector::zeros(0);
        }
        let chunks = em::e_step(data, self.weights.as_slice(), &self.components);
        DVector::from_iterator(
            data.nrows(),
            chunks.iter().flat_map(|c| c.norm.iter().copied()),
        )
    }
    /// Responsibilities p(i | x), n × k.
    pub fn responsibilities(&self, data: &DMatrix<f64>) -> DMatrix<f64> {
        self.check_cols(data);
        if data.nrows() == 0 {
            return DMatrix::zeros(0, self.k());
        }
        let chunks = em::e_step(data, self.weights.as_slice(), &self.components);
        let mut out = DMatrix::zeros(data.nrows(), self.k());
        for (ci, ch) in chunks.iter().enumerate() {
            let len = ch.norm.len();
            for j in 0..self.k() {
                for p in 0..len {
                    out[(ci * em::CHUNK + p, j)] = ch.resp[j * len + p];
                }
            }
        }
        out
    }
    /// The most responsible component for x.
    pub fn predict(&self, x: &[f64]) -> usize {
        super::argmax(&self.weighted_log_pdfs(x))
    }
    /// The same Gaussians with weights 1/wᵢ normalised: the inverse model D′ of §3.4.2.
    pub fn inverse(&self) -> Gmm {
        let inv: Vec<f64> = self.weights.iter().map(|w| 1.0 / w).collect();
        let sum: f64 = inv.iter().sum();
        Gmm {
            weights: DVector::from_iterator(inv.len(), inv.iter().map(|v| v / sum)),
            components: self.components.clone(),
            mean_log_likelihood: f64::NAN,
            n_iter: self.n_iter,
            converged: self.converged,
        }
    }
    /// The same mixture with every covariance multiplied by `r` (§3.4.3).
    pub fn scaled(&self, r: f64) -> Gmm {
        Gmm {
            weights: self.weights.clone(),
            components: self.components.iter().map(|g| g.scaled(r)).collect(),
            mean_log_likelihood: f64::NAN,
            n_iter: self.n_iter,
            converged: self.converged,
        }
    }
    /// `n` draws (rows) from the mixture with covariances scaled by `scale`, and the component
    /// each came from. Component counts are drawn first, so the result is deterministic per rng.
    /// Rows are grouped by component, in component order.
    pub fn sample(
        &self,
        n: usize,
        scale: f64,
        rng: &mut crate::rng::Rng,
    ) -> (DMatrix<f64>, Vec<usize>) {
        let k = self.k();
        let mut counts = vec![0usize; k];
        let mut left = n as u64;
        let mut mass = 1.0;
        // Multinomial counts as successive binomials: cᵢ ~ Bin(left, wᵢ / remaining mass).
        for (count, &w) in counts.iter_mut().zip(self.weights.iter()).take(k - 1) {
            if left == 0 {
                break;
            }
            let p = (w / mass).clamp(0.0, 1.0);
            let c = Binomial::new(left, p).expect("p in [0, 1]").sample(rng);
            *count = c as usize;
            left -= c;
            mass -= w;
        }
        counts[k - 1] += left as usize;
        let mut out = DMatrix::zeros(n, self.dim());
        let mut labels = Vec::with_capacity(n);
        let mut row = 0;
        for (i, &c) in counts.iter().enumerate() {
            if c == 0 {
                continue;
            }
            let draws = self.components[i].sample_n(c, scale, rng);
            out.rows_mut(row, c).copy_from(&draws);
            labels.extend(std::iter::repeat_n(i, c));
            row += c;
        }
        (out, labels)
    }
    /// `n` draws from component `i` alone, covariance scaled by `scale`.
    pub fn sample_component(
        &self,
        i: usize,
        n: usize,
        scale: f64,
        rng: &mut crate::rng::Rng,
    ) -> DMatrix<f64> {
        assert!(i < self.k(), "component {i} of a mixture of {}", self.k());
        self.components[i].sample_n(n, scale, rng)
    }
}

mod em;
#[cfg(test)]
mod tests;
