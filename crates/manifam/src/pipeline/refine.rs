//! Step 2, refinement (Algorithm 2, BuildModelOnPCA, iterated as in Algorithm 1, §3.4.1–3.4.2).
//!
//! One call: Θ_newRed = downsample(Θ_new, n_sub); Θ = Θ_old ∪ Θ_newRed (downsampled again to
//! `max_fit_points` if larger, so EM never sees more); PCA(Θ) to m dimensions; a GMM with k
//! components by EM in PCA space; n_refine draws from the inverse model (weights ∝ 1/wᵢ), lifted
//! to Ω and evaluated; Θ_new = the successes, Θ_old = Θ.
//!
//! The calls repeat until the weights are even, max |wᵢ − 1/k| < ε_w_std, or progress stalls, or
//! `max_refine_iterations` calls. Stall rule: the paper's sum(w_old − w_new) is 0 for any two
//! normalised weight vectors, and components are unordered between fits, so we compare the
//! sorted weights: the loop stops when Σᵢ |sort(w_old)ᵢ − sort(w_new)ᵢ| ≤ ε_w_diff.
//! The model returned is the last one fitted. For `paper` its own n_refine draws are still
//! evaluated and join Θ_all (Algorithm 1's loop draws before it tests the stop); `manifam`
//! skips them: no fit sees them, and its selection scores held-out step-1 successes (Θ_test,
//! which they would join, only gives the reported SS).
//!
//! With groups from the segment test (`manifam` variant, [`super::groups`]) the basis is
//! [`Pca::fit_leading`] with the groups' separating directions first, and EM starts with
//! components of its own for every group.

use super::exec::{matrix_of, rows_of, Ctx};
use super::groups::Groups;
use super::params::Variant;
use super::{Event, Stage};
use crate::error::Result;
use crate::rng::Rng;
use crate::stats::cluster::grouped_start;
use crate::stats::{Gaussian, Gmm, GmmParams, Pca};
use nalgebra::DMatrix;
use std::time::Instant;

/// A fitted model: the PCA of Ω and a GMM in its first m coordinates, as fitted or as
/// rescaled by the variance search (unscaled by r, and in the component order of the fit, which
/// the family file canonicalises).
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The PCA (all d directions).
    pub pca: Pca,
    /// The PCA dimension kept.
    pub m: usize,
    /// The mixture in PCA coordinates, before the scale r.
    pub gmm: Gmm,
}

impl Model {
    /// `n` θ drawn from `gmm` (this model's mixture, or its inverse) with covariance scale
    /// `scale`, lifted to Ω.
    pub fn draw(&self, gmm: &Gmm, n: usize, scale: f64, rng: &mut Rng) -> Vec<Vec<f64>> {
        let (z, _) = gmm.sample(n, scale, rng);
        rows_of(&self.pca.lift(&z))
    }
}

/// The outcome of refining one candidate.
pub(crate) struct Refined {
    pub model: Model,
    pub iterations: usize,
}

fn select(data: &DMatrix<f64>, idx: &[usize]) -> DMatrix<f64> {
    data.select_rows(idx)
}

/// EM on PCA coordinates divided by their standard deviations, mapped back (μ ← Dμ, Σ ← DΣD).
/// EM's likelihood does not care, but its k-means++ start does: unwhitened, the directions of
/// largest spread (often loose ones) decide the start, and a small mode separated only along
/// low-variance directions shares a component with a large one.
///
/// With group `labels` (one per row) the EM starts from [`grouped_start`]: every group has
/// components of its own (k-means++ over the whole set when that start cannot be made).
fn fit_whitened(
    fit: &GmmParams,
    z: &DMatrix<f64>,
    var: &[f64],
    labels: Option<&[usize]>,
    rng: &mut Rng,
) -> Result<Gmm> {
    let sd: Vec<f64> = var.iter().map(|v| v.sqrt().max(1e-300)).collect();
    let mut zw = z.clone();
    for (j, mut col) in zw.column_iter_mut().enumerate() {
        col /= sd[j];
    }
    let mean_var = var.iter().sum::<f64>() / var.len() as f64;
    let mut fit = GmmParams {
        reg_covar: fit.reg_covar / mean_var.max(f64::MIN_POSITIVE),
        ..fit.clone()
    };
    if let Some(labels) = labels.filter(|l| l.iter().any(|&g| g > 0)) {
        if let Ok(init) = grouped_start(&zw, labels, fit.k, &fit, rng) {
            fit.init = init;
        }
    }
    let g = fit.fit(&zw, rng)?;
    let dm = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(sd.clone()));
    let comps = g
        .components()
        .iter()
        .map(|c| {
            let mean = c
                .mean()
                .component_mul(&nalgebra::DVector::from_vec(sd.clone()));
            let cov = &dm * c.cov() * &dm;
            Gaussian::new(mean, (&cov + cov.transpose()) * 0.5)
        })
        .collect::<Result<Vec<_>>>()?;
    let mut out = Gmm::new(g.weights().iter().copied().collect(), comps)?;
    out.mean_log_likelihood = g.mean_log_likelihood;
    out.n_iter = g.n_iter;
    out.converged = g.converged;
    Ok(out)
}

fn sorted(w: &[f64]) -> Vec<f64> {
    let mut v = w.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// Refines GMM_{m,k} from Θ_initial; errors are numerical failures of the fit.
pub(crate) fn refine(
    ctx: &mut Ctx,
    initial: &[Vec<f64>],
    groups: Option<&Groups>,
    m: usize,
    k: usize,
) -> Result<Refined> {
    let p = ctx.params;
    let d = ctx.d();
    let ds = p.downsampler();
    let fit = GmmParams {
        max_iter: p.gmm_max_iter,
        n_init: p.gmm_n_init,
        ..GmmParams::new(k)
    };
    let mut old = DMatrix::<f64>::zeros(0, d);
    let mut new = matrix_of(initial, d);
    let mut w_old: Option<Vec<f64>> = None;
    let mut iteration = 0;
    loop {
        let t0 = Instant::now();
        let newred = select(&new, &ds.select(&new, p.n_sub));
        let mut theta = DMatrix::zeros(old.nrows() + newred.nrows(), d);
        theta.rows_mut(0, old.nrows()).copy_from(&old);
        theta
            .rows_mut(old.nrows(), newred.nrows())
            .copy_from(&newred);
        if theta.nrows() > p.max_fit_points {
            theta = select(&theta, &ds.select(&theta, p.max_fit_points));
        }
        let pca = match groups {
            Some(g) => Pca::fit_leading(&theta, &g.directions)?,
            None => Pca::fit(&theta)?,
        };
        let z = pca.project(&theta, m);
        // EM's covariance regulariser in PCA units: the same relative size in every direction.
        let scale = pca.explained_variance.iter().take(m).sum::<f64>() / m as f64;
        let fit = GmmParams {
            reg_covar: p.reg_covar * scale.max(f64::MIN_POSITIVE),
            ..fit.clone()
        };
        let mut rng = ctx.fit_rng(Stage::Refine, m, k, iteration);
        let gmm = match p.variant {
            Variant::Paper => fit.fit(&z, &mut rng)?,
            Variant::Manifam => {
                let labels = groups.map(|g| g.labels(&theta));
                fit_whitened(
                    &fit,
                    &z,
                    &pca.explained_variance.as_slice()[..m],
                    labels.as_deref(),
                    &mut rng,
                )?
            }
        };
        let model = Model { pca, m, gmm };
        ctx.add_seconds(Stage::Refine, t0.elapsed().as_secs_f64());
        iteration += 1;
        let w_new: Vec<f64> = model.gmm.weights().iter().copied().collect();
        let even = w_new
            .iter()
            .map(|w| (w - 1.0 / k as f64).abs())
            .fold(0.0, f64::max)
            < p.eps_w_std;
        let stalled = w_old.as_ref().is_some_and(|w_old| {
            sorted(w_old)
                .iter()
                .zip(sorted(&w_new))
                .map(|(a, b)| (a - b).abs())
                .sum::<f64>()
                <= p.eps_w_diff
        });
        let last = even || stalled || iteration >= p.max_refine_iterations();
        // No later fit would see the last model's own draws: `manifam` does not spend them
        // (`paper` does, as Algorithm 1 writes it; its draws join Θ_all and so Θ_test).
        if last && p.variant == Variant::Manifam {
            return Ok(Refined {
                model,
                iterations: iteration,
            });
        }
        ctx.event(Event::StageStarted {
            stage: Stage::Refine,
            m,
            k,
            planned: Some(p.n_refine as u64),
        });

        let inverse = model.gmm.inverse();
        let mut gen =
            |rng: &mut Rng, _first: usize, size: usize| model.draw(&inverse, size, 1.0, rng);
        let (thetas, outcomes) =
            ctx.run(Stage::Refine, m, k, iteration - 1, p.n_refine, &mut gen)?;
        let succ: Vec<Vec<f64>> = thetas
            .into_iter()
            .zip(outcomes)
            .filter(|(_, o)| o.success)
            .map(|(t, _)| t)
            .collect();
        new = matrix_of(&succ, d);
        old = theta;
        if last || new.nrows() == 0 {
            return Ok(Refined {
                model,
                iterations: iteration,
            });
        }
        w_old = Some(w_new);
    }
}
