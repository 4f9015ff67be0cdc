//! Step 2, variance reduction (§3.4.3): a binary search over the covariance scale r so that
//! samples from GMM(μ, rΣ) succeed at c_succ_rate ± ε_succ.
//!
//! Probes use `n_probe` fresh samples each (stage `variance_search`, iteration = probe number):
//! first r_max (if it already reaches c − ε the search ends there: r is never raised above the
//! fitted covariances), then r_min (if even that misses c − ε the model is discarded, as the
//! paper discards models that need r < 0.2), then bisection on [r_min, r_max] until a probe lands
//! within ε or `max_probes` probes are spent, keeping the largest r seen to reach c − ε.
//! A validation batch of `n_validate` fresh samples (stage `validate`) then measures the success
//! rate reported for the candidate, with its 95 % Wilson interval ([`crate::stats::binomial`]).
//! With `repeats` = 1 the candidate is accepted when the rate reaches c − ε, as in the paper;
//! with `repeats` > 1 (an evaluator whose outcome is random) when the interval's lower end does,
//! i.e. when the rate reaches the target within ε with 97.5 % confidence. Otherwise the search
//! continues below r (up to `max_validations` validations) and a candidate never accepted is
//! discarded. Rates are means over every evaluation, repeats included. This is the `paper`
//! variant's search; the default's scale per strategy, widened past r_max where its strategies
//! allow, is `search_per_strategy`.

use super::exec::Ctx;
use super::refine::Model;
use super::Stage;
use crate::error::Result;
use crate::rng::Rng;
use crate::stats::binomial::repeated_rate;
use crate::stats::RateInterval;

/// What the search found.
pub(crate) struct Scaled {
    pub r: f64,
    pub success_rate: f64,
    /// The 95 % interval of `success_rate`.
    pub interval: RateInterval,
    pub discarded: Option<String>,
    /// The last validation batch: each θ and how many of its repeats succeeded (empty when
    /// discarded before validating).
    pub validation: Vec<(Vec<f64>, usize)>,
}

/// Evaluates `n` fresh samples at r: their θ with the successful repeats of each, the mean rate
/// and its interval. The batches are keyed by the candidate's k, `model`'s own unless given (a
/// pruned mixture has fewer Gaussians than the candidate it belongs to, and its batches must
/// not land on another candidate's keys).
fn trial_as(
    ctx: &mut Ctx,
    model: &Model,
    k: Option<usize>,
    stage: Stage,
    iteration: usize,
    n: usize,
    r: f64,
) -> Result<Trial> {
    let gmm = &model.gmm;
    let mut gen = |rng: &mut Rng, _first: usize, size: usize| model.draw(gmm, size, r, rng);
    let k = k.unwrap_or(model.gmm.k());
    let (thetas, _, hits) = ctx.run_repeated(stage, model.m, k, iteration, n, &mut gen)?;
    let (rate, interval) = repeated_rate(&hits, ctx.params.repeats);
    let batch = thetas.into_iter().zip(hits).collect();
    Ok(Trial {
        batch,
        rate,
        interval,
    })
}

/// A batch of samples at one r: θ and successful repeats, the mean rate over every evaluation,
/// its interval.
struct Trial {
    batch: Vec<(Vec<f64>, usize)>,
    rate: f64,
    interval: RateInterval,
}

impl Trial {
    /// What validation compares with c − ε: with one evaluation per θ the rate itself (the
    /// paper's rule, which keeps deterministic runs as they were), with repeats its interval's
    /// lower end (the rate reaches the target within ε with confidence).
    fn accepted_value(&self, repeats: usize) -> f64 {
        if repeats > 1 {
            self.interval.low
        } else {
            self.rate
        }
    }
}

/// Why a validated candidate is discarded: its rate (with repeats, the lower end of its
/// interval) misses c − ε.
fn missed(t: &Trial, repeats: usize, r: f64, c: f64, eps: f64) -> String {
    let v = t.rate;
    if repeats > 1 {
        format!(
            "validated success rate {v:.3} (95 % interval {:.3}–{:.3}) at r = {r:.4}: the interval's lower end is below c_succ_rate − eps_succ = {:.3}",
            t.interval.low,
            t.interval.high,
            c - eps
        )
    } else {
        format!(
            "validated success rate {v:.3} at r = {r:.4} is below c_succ_rate − eps_succ = {:.3}",
            c - eps
        )
    }
}

fn trial(
    ctx: &mut Ctx,
    model: &Model,
    stage: Stage,
    iteration: usize,
    n: usize,
    r: f64,
) -> Result<Trial> {
    trial_as(ctx, model, None, stage, iteration, n, r)
}

pub(crate) fn search(ctx: &mut Ctx, model: &Model) -> Result<Scaled> {
    let p = ctx.params;
    let (c, eps) = (p.c_succ_rate, p.eps_succ);
    let mut probe = 0usize;
    let next = |ctx: &mut Ctx, probe: &mut usize, r: f64| -> Result<Trial> {
        let v = trial(ctx, model, Stage::VarianceSearch, *probe, p.n_probe, r);
        *probe += 1;
        v
    };
    // (lo, hi): the largest r known to reach c − ε, and the smallest known to miss it.
    let at_max = next(ctx, &mut probe, p.r_max)?.rate;
    let (mut lo, mut hi, mut r) = (p.r_max, p.r_max, p.r_max);
    if at_max < c - eps {
        let min_trial = next(ctx, &mut probe, p.r_min)?;
        let at_min = min_trial.rate;
        if at_min < c - eps {
            return Ok(Scaled {
                r: p.r_min,
                success_rate: at_min,
                interval: min_trial.interval,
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
            let v = next(ctx, &mut probe, mid)?.rate;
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
        let t = trial(ctx, model, Stage::Validate, validations, p.n_validate, r)?;
        validations += 1;
        let ok = t.accepted_value(p.repeats) >= c - eps;
        if ok || validations >= p.max_validations || r <= p.r_min {
            return Ok(Scaled {
                r,
                success_rate: t.rate,
                interval: t.interval,
                discarded: (!ok).then(|| missed(&t, p.repeats, r, c, eps)),
                validation: t.batch,
            });
        }
        // The probe was lucky: search below r.
        hi = r;
        lo = (lo.min(r) * 0.5 + p.r_min * 0.5).max(p.r_min).min(r);
        r = (0.5 * (lo + hi)).max(p.r_min);
    }
}

/// Smallest per-strategy scale tried, as a fraction of r_min: a strategy that misses the target
/// there fails at its own centre (its samples lie within ≈ 0.07 of its standard deviations
/// per direction at r_min = 0.2). At 0.1 · r_min, strategies of the 2-D hand whose centre and
/// every point of a small ball around it succeed were pruned at 0.96 (docs/method.md).
const PRUNE_FRACTION: f64 = 0.025;

/// Samples per strategy and probe round, at least.
const MIN_PER_STRATEGY: usize = 40;

/// The default variant's step 2b: a variance scale rᵢ per strategy, splitting or pruning the
/// strategies that fail near their centre, volume weights.
///
/// 1. Every probe round draws the same number of samples from each live strategy i at its own
///    rᵢ (stage `variance_search`, iteration = round). A strategy that reaches c_succ_rate keeps
///    its rᵢ as its largest known pass, one that misses it as its smallest known fail; the next
///    rᵢ is the geometric midpoint of the two (a quarter of rᵢ while no pass is known, twice rᵢ
///    while no fail is known, up to [`WIDEN_LIMIT`] · r_max: [`next_scale`]). A strategy that
///    misses at r_min · 0.025 fails near its own centre.
/// 2. **Split before pruning**: each strategy that failed near its centre is split in two along
///    its widest axis ([`split`]), each half fitted to the successes of `unbiased` it is
///    responsible for (a Gaussian over two arcs of a curved region has its centre between them;
///    each half lies on one), and the halves are probed as in 1 (iterations `max_probes` and
///    on). Halves that fail near their centre too are pruned.
/// 3. The weights are refitted to `unbiased` (successes close to uniform on the success set,
///    in PCA coordinates): weights-only EM with the fitted Gaussians, so each strategy's weight
///    is the share of the success volume it explains rather than the even weights the inverse
///    model drives refinement to. Every strategy keeps a weight of at least 10⁻³.
/// 4. The mixture is rebuilt with covariances (rᵢ / r)·Σᵢ and r = maxᵢ rᵢ, so a reader that
///    samples N(μᵢ, r·Σᵢ') gets each strategy at its own scale. Validation aims r at the middle
///    of the band from both sides ([`centre_in_band`]); the candidate is discarded when the
///    validation handed out misses c − ε (with `repeats` > 1: when its interval's lower end
///    does).
pub(crate) fn search_per_strategy(
    ctx: &mut Ctx,
    model: &Model,
    unbiased: &nalgebra::DMatrix<f64>,
) -> Result<(Model, Scaled)> {
    let p = ctx.params;
    let (c, eps) = (p.c_succ_rate, p.eps_succ);
    let k = model.gmm.k();
    let floor = p.r_min * PRUNE_FRACTION;
    let parents = model.gmm.components().to_vec();
    let (parent_scale, parent_history) = probe_strategies(ctx, model, &parents, 0)?;
    let mut fitted: Vec<crate::stats::Gaussian> = Vec::new();
    let mut scale: Vec<f64> = Vec::new();
    let mut log = strategy_log(model, "", &parent_history, &parent_scale);
    for (g, s) in parents.iter().zip(&parent_scale) {
        if let Some(s) = s {
            fitted.push(g.clone());
            scale.push(*s);
        }
    }
    let failed: Vec<usize> = (0..k).filter(|&i| parent_scale[i].is_none()).collect();
    let halves: Vec<crate::stats::Gaussian> = failed
        .iter()
        .flat_map(|&i| split(&model.gmm, i, unbiased))
        .collect();
    if !halves.is_empty() {
        let (half_scale, half_history) = probe_strategies(ctx, model, &halves, p.max_probes)?;
        log.push_str(&strategy_log(model, "half ", &half_history, &half_scale));
        for (g, s) in halves.iter().zip(&half_scale) {
            if let Some(s) = s {
                fitted.push(g.clone());
                scale.push(*s);
            }
        }
    }
    ctx.message(format!(
        "per-strategy scales of m = {}, k = {k} ({} of {k} failed near their centre, split into {} halves; {} strategies kept):{log}",
        model.m,
        failed.len(),
        halves.len(),
        fitted.len()
    ));
    if fitted.is_empty() {
        // Every strategy misses the target even near its centre: measure the whole mixture there
        // once (its own validation key, never a probe's), so the candidate still has a rate and
        // can be handed out as the closest one.
        let t = trial(ctx, model, Stage::Validate, 0, p.n_validate, floor)?;
        let v = t.rate;
        let scaled = Scaled {
            r: floor,
            success_rate: v,
            interval: t.interval,
            discarded: Some(format!(
                "every strategy misses c_succ_rate = {c} at its own r = {floor} (r_min · {PRUNE_FRACTION}); the whole mixture succeeds at {v:.3} there"
            )),
            validation: t.batch,
        };
        return Ok((model.clone(), scaled));
    }
    let r_top = scale.iter().copied().fold(0.0, f64::max);
    let comps: Vec<crate::stats::Gaussian> = fitted
        .iter()
        .zip(&scale)
        .map(|(g, s)| g.scaled(s / r_top))
        .collect();
    let weights = volume_weights(&fitted, unbiased)?;
    let gmm = crate::stats::Gmm::new(weights, comps)?;
    let scaled_model = Model {
        pca: model.pca.clone(),
        m: model.m,
        gmm,
    };
    let (rr, t) = centre_in_band(ctx, &scaled_model, k, r_top)?;
    let ok = t.accepted_value(p.repeats) >= c - eps;
    Ok((
        scaled_model,
        Scaled {
            r: rr,
            success_rate: t.rate,
            interval: t.interval,
            discarded: (!ok).then(|| missed(&t, p.repeats, rr, c, eps)),
            validation: t.batch,
        },
    ))
}

/// Validations of the default variant's rescaled mixture (batches keyed by the candidate's `k`).
/// Three at most: a fourth cost a noisy task 3 000 evaluations per run and passed the
/// 150 000-evaluation budget (docs/method.md).
const CENTRE_VALIDATIONS: usize = 3;

/// The `validation`-th validation of `model` with k Gaussians at scale `r`.
fn validate(ctx: &mut Ctx, model: &Model, k: usize, validation: usize, r: f64) -> Result<Trial> {
    let n = ctx.params.n_validate;
    trial_as(ctx, model, Some(k), Stage::Validate, validation, n, r)
}

/// Validates `model` from scale `r` on, aiming at the middle of the band c ± ε/2: a rate under
/// it shrinks r (probes that passed by luck leave the mixture a little below c), a rate over it
/// widens r (strategies whose probes fell below c by chance, or an evaluator that fails at
/// random, leave it above), by [`next_validation_scale`], at most [`CENTRE_VALIDATIONS`]
/// validations. The validation handed out is the one in the middle of the band, else the one
/// closest to c of those reaching c − ε/2 (c itself for a widened r), else the last: (r, trial).
/// With `repeats` > 1 it is [`shrink_to_bound`] instead.
fn centre_in_band(ctx: &mut Ctx, model: &Model, k: usize, r: f64) -> Result<(f64, Trial)> {
    let p = ctx.params;
    let (c, eps) = (p.c_succ_rate, p.eps_succ);
    if p.repeats > 1 {
        return shrink_to_bound(ctx, model, k, r);
    }
    let mut rr = r;
    let mut seen: Vec<(f64, Trial)> = Vec::new();
    for validation in 0..CENTRE_VALIDATIONS {
        let t = validate(ctx, model, k, validation, rr)?;
        let v = t.rate;
        seen.push((rr, t));
        if (v - c).abs() <= 0.5 * eps {
            break;
        }
        let passed_before = seen[..seen.len() - 1]
            .iter()
            .any(|(_, u)| u.rate >= c - 0.5 * eps);
        if v < c - 0.5 * eps && passed_before {
            // Widened past the band: the earlier pass stands.
            break;
        }
        let so_far: Vec<(f64, f64)> = seen.iter().map(|(s, u)| (*s, u.rate)).collect();
        rr = next_validation_scale(&so_far, c);
    }
    // A widened scale must reach c itself: the widest of several lucky batches would otherwise
    // be handed out below the band.
    let best = seen
        .iter()
        .enumerate()
        .filter(|(_, (s, t))| t.rate >= if *s > r { c } else { c - 0.5 * eps })
        .min_by(|a, b| (a.1 .1.rate - c).abs().total_cmp(&(b.1 .1.rate - c).abs()))
        .map_or(seen.len() - 1, |(i, _)| i);
    Ok(seen.swap_remove(best))
}

/// Validation with `repeats` > 1: the interval's lower end must reach c − ε, which already keeps
/// the rate off the band's lower edge, while a rate centred at c would leave the lower end of a
/// few hundred repeated trials below it. r shrinks by [`CENTRE_STEP`] until the lower end
/// reaches c − ε, at most [`CENTRE_VALIDATIONS`] validations; the last is handed out.
fn shrink_to_bound(ctx: &mut Ctx, model: &Model, k: usize, r: f64) -> Result<(f64, Trial)> {
    let p = ctx.params;
    let bound = p.c_succ_rate - p.eps_succ;
    let mut rr = r;
    let mut validation = 0;
    loop {
        let t = validate(ctx, model, k, validation, rr)?;
        validation += 1;
        if t.interval.low >= bound || validation >= CENTRE_VALIDATIONS {
            return Ok((rr, t));
        }
        rr *= CENTRE_STEP;
    }
}

/// Fixed factor of a validation's scale step: down when the rate is below c, up (1 / it) above.
const CENTRE_STEP: f64 = 0.85;

/// The scale of the next validation from the validations so far, (r, rate) in order, aiming at
/// rate c: the secant through the last two on log r, its step clamped to a factor of ½ to 2,
/// when their rates fall as r grows (as they must, up to sampling noise); else r times
/// [`CENTRE_STEP`] (rate below c) or divided by it (above).
fn next_validation_scale(seen: &[(f64, f64)], c: f64) -> f64 {
    let &(r1, v1) = seen.last().expect("at least one validation");
    let fixed = r1
        * if v1 > c {
            1.0 / CENTRE_STEP
        } else {
            CENTRE_STEP
        };
    let [.., (r0, v0), _] = seen else {
        return fixed;
    };
    let slope = (v1 - v0) / (r1.ln() - r0.ln());
    if !(slope.is_finite() && slope < 0.0) {
        return fixed;
    }
    r1 * ((c - v1) / slope)
        .clamp(-std::f64::consts::LN_2, std::f64::consts::LN_2)
        .exp()
}

/// Step 1 of [`search_per_strategy`] for the Gaussians `comps` (PCA coordinates of `model`),
/// probe rounds numbered from `first_round`: each Gaussian's largest scale seen to reach
/// c_succ_rate (`None`: it missed even at r_min · [`PRUNE_FRACTION`]), and its probes (r, rate).
#[allow(clippy::type_complexity)]
fn probe_strategies(
    ctx: &mut Ctx,
    model: &Model,
    comps: &[crate::stats::Gaussian],
    first_round: usize,
) -> Result<(Vec<Option<f64>>, Vec<Vec<(f64, f64)>>)> {
    let p = ctx.params;
    let c = p.c_succ_rate;
    let eps = p.eps_succ;
    let k = comps.len();
    let key_k = model.gmm.k();
    let floor = p.r_min * PRUNE_FRACTION;
    let mut r = vec![p.r_max; k];
    let mut pass: Vec<Option<f64>> = vec![None; k];
    let mut fail: Vec<Option<f64>> = vec![None; k];
    let mut pruned = vec![false; k];
    let mut settled = vec![false; k];
    let mut history: Vec<Vec<(f64, f64)>> = vec![Vec::new(); k];
    for round in 0..p.max_probes {
        let live: Vec<usize> = (0..k).filter(|&i| !pruned[i] && !settled[i]).collect();
        if live.is_empty() {
            break;
        }
        let per = (p.n_probe / live.len()).max(MIN_PER_STRATEGY);
        let scales = r.clone();
        let mut gen = |rng: &mut Rng, first: usize, size: usize| {
            // Sample index j belongs to live strategy j / per, whatever the batch split.
            let mut out = Vec::with_capacity(size);
            let mut j = first;
            while j < first + size {
                let s = live[j / per];
                let run = ((j / per + 1) * per).min(first + size) - j;
                let z = comps[s].sample_n(run, scales[s], rng);
                out.extend(super::exec::rows_of(&model.pca.lift(&z)));
                j += run;
            }
            out
        };
        let (_, _, hits) = ctx.run_repeated(
            Stage::VarianceSearch,
            model.m,
            key_k,
            first_round + round,
            per * live.len(),
            &mut gen,
        )?;
        for (slot, &s) in live.iter().enumerate() {
            let ok: usize = hits[slot * per..(slot + 1) * per].iter().sum();
            let rate = ok as f64 / (per * p.repeats.max(1)) as f64;
            history[s].push((r[s], rate));
            if rate >= c {
                pass[s] = Some(r[s]);
            } else {
                fail[s] = Some(r[s]);
            }
            match next_scale(pass[s], fail[s], floor, p.r_max * WIDEN_LIMIT) {
                Next::Prune => pruned[s] = true,
                Next::Settle => settled[s] = true,
                Next::Probe(next) => {
                    r[s] = next;
                    settled[s] = matches!((pass[s], fail[s]),
                        (Some(a), Some(b)) if b / a < 1.3 || (rate - c).abs() < 0.5 * eps);
                }
            }
        }
    }
    // Strategies still unsettled keep their largest known pass; one never seen to pass has none.
    let scale = (0..k)
        .map(|i| if pruned[i] { None } else { pass[i] })
        .collect();
    Ok((scale, history))
}

/// Largest per-strategy scale, as a multiple of r_max: a strategy that still passes there
/// stays there. Strategies fitted to the interior of a region (the Gaussians of step 1's
/// successes sit inside it) often pass at r_max and cover more of it when widened.
const WIDEN_LIMIT: f64 = 4.0;

/// What a strategy's probes say next.
#[derive(Debug, PartialEq)]
enum Next {
    /// Probe at this scale.
    Probe(f64),
    /// Keep its largest pass.
    Settle,
    /// It failed near its own centre.
    Prune,
}

/// The next probe of one strategy from its largest known pass and smallest known fail: twice
/// the pass while no fail is known (up to `limit`), a quarter of the fail while no pass is
/// known (down to `floor`), else their geometric midpoint.
fn next_scale(pass: Option<f64>, fail: Option<f64>, floor: f64, limit: f64) -> Next {
    match (pass, fail) {
        (Some(a), None) if a >= limit => Next::Settle,
        (Some(a), None) => Next::Probe((2.0 * a).min(limit)),
        (None, Some(f)) if f <= floor => Next::Prune,
        (None, Some(f)) => Next::Probe((f * 0.25).max(floor)),
        (Some(a), Some(b)) => Next::Probe((a * b).sqrt()),
        (None, None) => unreachable!("every probed strategy passed or failed"),
    }
}

/// Component `i` of `gmm` split in two along its widest axis: the rows of `data` (PCA
/// coordinates) it is most responsible for, divided by the sign of their offset along that
/// axis; each half is N(its mean, its covariance shrunk toward the parent's with the axis
/// narrowed to 0.36 of its variance, m + 1 pseudo-points). Empty when either half has fewer
/// than two points or cannot be fitted.
fn split(
    gmm: &crate::stats::Gmm,
    i: usize,
    data: &nalgebra::DMatrix<f64>,
) -> Vec<crate::stats::Gaussian> {
    let g = &gmm.components()[i];
    let m = g.dim();
    let resp = gmm.responsibilities(data);
    let eig = g.cov().clone().symmetric_eigen();
    let top = (0..m)
        .max_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))
        .expect("a Gaussian has a dimension");
    let axis = eig.eigenvectors.column(top).into_owned();
    let lambda = eig.eigenvalues[top];
    // The moment-preserving split N(μ ± 0.8√λ v, Σ − 0.64 λ vvᵀ) gives each half's prior.
    let prior = g.cov() - &axis * axis.transpose() * (0.64 * lambda);
    let mut sides: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
    for row in 0..data.nrows() {
        let mine = (0..gmm.k()).all(|j| resp[(row, j)] <= resp[(row, i)]);
        if mine {
            let offset: f64 = (0..m)
                .map(|c| (data[(row, c)] - g.mean()[c]) * axis[c])
                .sum();
            sides[usize::from(offset > 0.0)].push(row);
        }
    }
    if sides.iter().any(|s| s.len() < 2) {
        return Vec::new();
    }
    let nu = (m + 1) as f64;
    let mut out = Vec::new();
    for side in &sides {
        let pts = data.select_rows(side);
        let n = side.len() as f64;
        let mean = pts.row_mean().transpose();
        let cov = (crate::stats::mvn::ml_covariance(&pts) * n + &prior * nu) / (n + nu);
        let cov = (&cov + cov.transpose()) * 0.5;
        match crate::stats::Gaussian::new(mean, cov) {
            Ok(h) => out.push(h),
            Err(_) => return Vec::new(),
        }
    }
    out
}

/// Lines per strategy: its fitted weight, every probe (r: rate) and whether it was kept.
fn strategy_log(
    model: &Model,
    what: &str,
    history: &[Vec<(f64, f64)>],
    scale: &[Option<f64>],
) -> String {
    let mut out = String::new();
    for (i, h) in history.iter().enumerate() {
        let probes: Vec<String> = h.iter().map(|(r, v)| format!("{r:.3}: {v:.2}")).collect();
        let end = match scale[i] {
            Some(r) => format!("kept at r = {r:.3}"),
            None => "failed near its centre".to_string(),
        };
        let weight = if what.is_empty() {
            format!(" (weight {:.3})", model.gmm.weights()[i])
        } else {
            String::new()
        };
        out.push_str(&format!(
            "\n  {what}strategy {i}{weight}: {}; {end}",
            probes.join(", ")
        ));
    }
    out
}

/// Weights-only EM of `components` on `data` (rows in their space): each weight becomes the
/// share of the points its Gaussian explains. Starts even; 50 iterations; weights ≥ 10⁻³.
fn volume_weights(
    components: &[crate::stats::Gaussian],
    data: &nalgebra::DMatrix<f64>,
) -> Result<Vec<f64>> {
    let k = components.len();
    let mut w = vec![1.0 / k as f64; k];
    if data.nrows() == 0 {
        return Ok(w);
    }
    for _ in 0..50 {
        let gmm = crate::stats::Gmm::new(w.clone(), components.to_vec())?;
        let resp = gmm.responsibilities(data);
        let n = data.nrows() as f64;
        let raw: Vec<f64> = (0..k)
            .map(|j| (resp.column(j).sum() / n).max(1e-3))
            .collect();
        let sum: f64 = raw.iter().sum();
        w = raw.iter().map(|v| v / sum).collect();
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    const FLOOR: f64 = 0.005;
    const LIMIT: f64 = 4.0;

    #[test]
    fn a_strategy_passing_without_a_fail_widens_up_to_the_limit() {
        assert_eq!(next_scale(Some(1.0), None, FLOOR, LIMIT), Next::Probe(2.0));
        assert_eq!(next_scale(Some(3.0), None, FLOOR, LIMIT), Next::Probe(4.0));
        assert_eq!(next_scale(Some(4.0), None, FLOOR, LIMIT), Next::Settle);
    }

    #[test]
    fn a_strategy_failing_without_a_pass_narrows_down_to_the_floor_then_is_pruned() {
        assert_eq!(next_scale(None, Some(1.0), FLOOR, LIMIT), Next::Probe(0.25));
        assert_eq!(
            next_scale(None, Some(0.01), FLOOR, LIMIT),
            Next::Probe(FLOOR)
        );
        assert_eq!(next_scale(None, Some(FLOOR), FLOOR, LIMIT), Next::Prune);
    }

    #[test]
    fn the_first_validation_step_is_fixed() {
        assert_eq!(
            next_validation_scale(&[(1.0, 0.99)], 0.97),
            1.0 / CENTRE_STEP
        );
        assert_eq!(next_validation_scale(&[(1.0, 0.90)], 0.97), CENTRE_STEP);
    }

    #[test]
    fn later_validation_steps_follow_the_secant_on_log_r() {
        // Rate 0.99 at r = 1 and 0.98 at r = √e: the secant reaches 0.97 at r = e.
        let e = std::f64::consts::E;
        let r = next_validation_scale(&[(1.0, 0.99), (e.sqrt(), 0.98)], 0.97);
        assert!((r - e).abs() < 1e-9, "r = {r}");
        // Far from c: at most a factor of 2 either way.
        let r = next_validation_scale(&[(1.0, 0.99), (1.1, 0.989)], 0.97);
        assert!((r - 2.2).abs() < 1e-12, "r = {r}");
        let r = next_validation_scale(&[(1.0, 0.90), (0.9, 0.905)], 0.97);
        assert!((r - 0.45).abs() < 1e-12, "r = {r}");
    }

    #[test]
    fn a_rate_rising_with_r_falls_back_to_the_fixed_step() {
        // Sampling noise: a wider r measured a higher rate.
        let r = next_validation_scale(&[(1.0, 0.95), (0.85, 0.94)], 0.97);
        assert!((r - 0.85 * CENTRE_STEP).abs() < 1e-12, "r = {r}");
    }

    #[test]
    fn a_pass_and_a_fail_bisect_on_the_log_scale() {
        assert_eq!(
            next_scale(Some(1.0), Some(4.0), FLOOR, LIMIT),
            Next::Probe(2.0)
        );
        assert_eq!(
            next_scale(Some(0.25), Some(1.0), FLOOR, LIMIT),
            Next::Probe(0.5)
        );
    }
}
