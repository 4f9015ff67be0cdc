//! Step 2, variance reduction (§3.4.3): a binary search over the covariance scale r so that
//! samples from GMM(μ, rΣ) succeed at c_succ_rate ± ε_succ.
//!
//! Probes use `n_probe` fresh samples each (stage `variance_search`, iteration = probe number):
//! first r_max (if it already reaches c − ε the search ends there: r is never raised above the
//! fitted covariances), then r_min (if even that misses c − ε the model is discarded, as the
//! paper discards models that need r < 0.2), then bisection on [r_min, r_max] until a probe lands
//! within ε or `max_probes` probes are spent, keeping the largest r seen to reach c − ε.
//! A validation batch of `n_validate` fresh samples (stage `validate`) then measures the success
//! rate reported for the candidate. If it falls below c − ε the search continues below r (up to
//! `max_validations` validations).

use super::exec::Ctx;
use super::refine::Model;
use super::Stage;
use crate::error::Result;
use crate::rng::Rng;

/// What the search found.
pub(crate) struct Scaled {
    pub r: f64,
    pub success_rate: f64,
    pub discarded: Option<String>,
    /// The last validation batch, θ and success (empty when discarded before validating).
    pub validation: Vec<(Vec<f64>, bool)>,
}

/// Evaluates `n` fresh samples at r; their θ and successes.
fn trial(
    ctx: &mut Ctx,
    model: &Model,
    stage: Stage,
    iteration: usize,
    n: usize,
    r: f64,
) -> Result<Vec<(Vec<f64>, bool)>> {
    let gmm = &model.gmm;
    let mut gen = |rng: &mut Rng, _first: usize, size: usize| model.draw(gmm, size, r, rng);
    let k = model.gmm.k();
    let (thetas, outcomes) = ctx.run(stage, model.m, k, iteration, n, &mut gen)?;
    Ok(thetas
        .into_iter()
        .zip(outcomes)
        .map(|(t, o)| (t, o.success))
        .collect())
}

fn success_rate(batch: &[(Vec<f64>, bool)]) -> f64 {
    batch.iter().filter(|(_, ok)| *ok).count() as f64 / batch.len() as f64
}

fn rate(
    ctx: &mut Ctx,
    model: &Model,
    stage: Stage,
    iteration: usize,
    n: usize,
    r: f64,
) -> Result<f64> {
    Ok(success_rate(&trial(ctx, model, stage, iteration, n, r)?))
}

pub(crate) fn search(ctx: &mut Ctx, model: &Model) -> Result<Scaled> {
    let p = ctx.params;
    let (c, eps) = (p.c_succ_rate, p.eps_succ);
    let mut probe = 0usize;
    let next = |ctx: &mut Ctx, probe: &mut usize, r: f64| -> Result<f64> {
        let v = rate(ctx, model, Stage::VarianceSearch, *probe, p.n_probe, r);
        *probe += 1;
        v
    };
    // (lo, hi): the largest r known to reach c − ε, and the smallest known to miss it.
    let at_max = next(ctx, &mut probe, p.r_max)?;
    let (mut lo, mut hi, mut r) = (p.r_max, p.r_max, p.r_max);
    if at_max < c - eps {
        let at_min = next(ctx, &mut probe, p.r_min)?;
        if at_min < c - eps {
            return Ok(Scaled {
                r: p.r_min,
                success_rate: at_min,
                validation: Vec::new(),
                discarded: Some(format!(
                    "success rate {at_min:.3} at r = r_min = {} is below c_succ_rate − eps_succ = {:.3}",
                    p.r_min,
                    c - eps
                )),
            });
        }
        lo = p.r_min;
        r = p.r_min;
        let mut within = (at_min - c).abs() < eps;
        while !within && probe < p.max_probes {
            let mid = 0.5 * (lo + hi);
            let v = next(ctx, &mut probe, mid)?;
            if v >= c - eps {
                lo = mid;
                r = mid;
            } else {
                hi = mid;
            }
            within = (v - c).abs() < eps;
        }
    }
    let mut validations = 0usize;
    loop {
        let batch = trial(ctx, model, Stage::Validate, validations, p.n_validate, r)?;
        let v = success_rate(&batch);
        validations += 1;
        if v >= c - eps || validations >= p.max_validations || r <= p.r_min {
            let discarded = (v < c - eps).then(|| {
                format!("validated success rate {v:.3} at r = {r:.4} is below c_succ_rate − eps_succ = {:.3}", c - eps)
            });
            return Ok(Scaled {
                r,
                success_rate: v,
                discarded,
                validation: batch,
            });
        }
        // The probe was lucky: search below r.
        hi = r;
        lo = (lo.min(r) * 0.5 + p.r_min * 0.5).max(p.r_min).min(r);
        r = (0.5 * (lo + hi)).max(p.r_min);
    }
}
