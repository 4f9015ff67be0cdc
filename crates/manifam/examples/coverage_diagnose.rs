//! Why a default model covers less than the oracle: per true mode and per strategy of the
//! winner of one run, measured with the task's exact answer (no evaluations of the run).
//!
//! ```text
//! cargo run -p manifam --release --example coverage_diagnose -- TASK SEED
//! ```
//!
//! Prints, for the winner and for the oracle ([`manifam::testfns::oracle`]):
//! - per true mode: its volume share, the share of samples, the coverage of the exact points in
//!   that mode, and the standard deviation of the successful samples in the mode along each
//!   principal axis of the mode's exact points, as a ratio to the exact one (sorted over the
//!   axes: below 1 the direction is narrower than the region);
//! - per strategy: its weight, the mode its centre lies in, its share of each mode's volume as
//!   step-1 successes assign it, and its headroom: the largest factor on its sampled covariance
//!   at which its own samples still reach the target (above 1: it could be wider).
//!
//! Then the coverage of counterfactual models built from the same step-1 successes, each scaled
//! to the target with the exact answer: every strategy widened to its headroom; the winner's
//! Gaussians refitted by EM to the step-1 successes held for fitting; a fresh k = 7 fit to them
//! with one r (the oracle's recipe on the run's data).

use manifam::family::Family;
use manifam::pipeline::{
    build_candidates, collect, find_groups, select, Executor, NoHooks, PipelineParams,
};
use manifam::stats::{Gaussian, Gmm, GmmParams};
use manifam::testfns::{builtin_known, coverage, mode_histogram, oracle, outcomes, KnownAnswer};
use nalgebra::DMatrix;

const N: usize = 4_000;

fn rate_of(task: &dyn KnownAnswer, x: &DMatrix<f64>) -> f64 {
    let ok = outcomes(task, x);
    ok.iter().filter(|&&b| b).count() as f64 / x.nrows().max(1) as f64
}

/// Largest factor f in [0.01, 64] (bisection on log f) at which `sample(f)` reaches `target`;
/// 0 when even 0.01 misses it.
fn headroom(task: &dyn KnownAnswer, target: f64, sample: &dyn Fn(f64) -> DMatrix<f64>) -> f64 {
    let (mut lo, mut hi) = (0.01f64.ln(), 64f64.ln());
    if rate_of(task, &sample(64.0)) >= target {
        return 64.0;
    }
    if rate_of(task, &sample(0.01)) < target {
        return 0.0;
    }
    for _ in 0..12 {
        let mid = 0.5 * (lo + hi);
        if rate_of(task, &sample(mid.exp())) >= target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo.exp()
}

/// Maximum-likelihood covariance of the rows.
fn cov_of(x: &DMatrix<f64>) -> DMatrix<f64> {
    let mean = x.row_mean();
    let mut c = x.clone();
    for mut row in c.row_iter_mut() {
        row -= &mean;
    }
    c.transpose() * &c / x.nrows() as f64
}

/// Per-mode lines for samples `x` (θ rows).
fn per_mode(task: &dyn KnownAnswer, what: &str, x: &DMatrix<f64>, seed: u64) {
    let ok = outcomes(task, x);
    let hist = mode_histogram(task, x);
    let mut rng = manifam::rng::from_seed(seed);
    let exact = task.sample_region(N, &mut rng);
    let independent = task.sample_region(N, &mut rng);
    let mut nn = manifam::testfns::nearest_distances(&exact, &independent);
    nn.sort_by(f64::total_cmp);
    let delta = 0.5 * (nn[N / 2 - 1] + nn[N / 2]);
    let hits: Vec<usize> = (0..x.nrows()).filter(|&i| ok[i]).collect();
    let near = manifam::testfns::nearest_distances(&exact, &x.select_rows(&hits));
    let mode_of =
        |m: &DMatrix<f64>, i: usize| task.true_mode(&m.row(i).iter().copied().collect::<Vec<_>>());
    let shares = task.mode_shares();
    for j in 0..task.n_modes() {
        let ej: Vec<usize> = (0..N).filter(|&i| mode_of(&exact, i) == Some(j)).collect();
        let cov_j = ej.iter().filter(|&&i| near[i] <= delta).count() as f64 / ej.len() as f64 / 0.5;
        let xj: Vec<usize> = hits
            .iter()
            .copied()
            .filter(|&i| mode_of(x, i) == Some(j))
            .collect();
        let spread = if xj.len() > task.space().dim() + 1 {
            let ce = cov_of(&exact.select_rows(&ej));
            let cx = cov_of(&x.select_rows(&xj));
            let eig = ce.symmetric_eigen();
            let mut ratios: Vec<f64> = (0..eig.eigenvalues.len())
                .map(|a| {
                    let v = eig.eigenvectors.column(a);
                    ((v.transpose() * &cx * v)[(0, 0)] / eig.eigenvalues[a]).sqrt()
                })
                .collect();
            ratios.sort_by(f64::total_cmp);
            let shown: Vec<String> = ratios.iter().map(|r| format!("{r:.2}")).collect();
            shown.join(" ")
        } else {
            "too few samples".into()
        };
        println!(
            "  {what} mode {j}: volume {:.0} %, samples {:.1} %, coverage {cov_j:.3}, sd ratio along the mode's axes: {spread}",
            100.0 * shares[j],
            100.0 * hist[j]
        );
    }
}

/// Coverage and rate of `gmm` in Ω coordinates scaled to the target by one r (0.01 when even
/// that misses it).
fn scaled_coverage(task: &dyn KnownAnswer, target: f64, gmm: &Gmm, seed: u64) -> (f64, f64, f64) {
    let sample = |f: f64| gmm.sample(N, f, &mut manifam::rng::from_seed(11)).0;
    // No factor reaching the target: show the smallest tried (its rate says by how much).
    let r = headroom(task, target, &sample).max(0.01);
    let x = gmm
        .sample(N, r, &mut manifam::rng::from_seed(1_000 + seed))
        .0;
    let ok = outcomes(task, &x);
    let rate = ok.iter().filter(|&&b| b).count() as f64 / N as f64;
    (r, rate, coverage(task, &x, &ok, 2_000 + seed))
}

/// The family's mixture in Ω coordinates (m = d), covariances times r.
fn in_omega(f: &Family) -> Gmm {
    let q = &f.pca_components; // m × d, rows orthonormal
    let comps = f
        .gmm
        .components()
        .iter()
        .map(|g| {
            let mean = &f.pca_mean + q.transpose() * g.mean();
            let cov = q.transpose() * g.cov() * q * f.variance_scale;
            Gaussian::new(mean, (&cov + cov.transpose()) * 0.5).expect("a covariance")
        })
        .collect();
    Gmm::new(f.gmm.weights().iter().copied().collect(), comps).expect("a mixture")
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let tasks = builtin_known();
    let names: Vec<&str> = tasks.iter().map(|t| t.name()).collect();
    let usage = || -> ! {
        eprintln!(
            "usage: coverage_diagnose TASK SEED (TASK one of {}, SEED a non-negative integer)",
            names.join(", ")
        );
        std::process::exit(2)
    };
    let [name, seed] = args.as_slice() else {
        usage()
    };
    let Some(task) = tasks.iter().find(|t| t.name() == name) else {
        usage()
    };
    let task = task.as_ref();
    let Ok(seed) = seed.parse::<u64>() else {
        usage()
    };
    let target = if task.success_ceiling() < 1.0 {
        0.85
    } else {
        0.97
    };
    let params = PipelineParams {
        c_succ_rate: target,
        ..PipelineParams::default()
    }
    .check(task.space().dim())
    .expect("parameters");
    let mut hooks = NoHooks;
    let mut exec = Executor::new(task.space(), task, &params, seed, task.name(), &mut hooks)
        .expect("executor");
    let initial = collect(&mut exec).expect("step 1");
    let groups = find_groups(&mut exec, &initial).expect("groups");
    let cands = build_candidates(&mut exec, &initial, groups.as_ref()).expect("candidates");
    let selected = select(&mut exec, &initial, cands);
    let best = selected.best_candidate().expect("a winner");
    let fam = &best.family;
    println!(
        "{} seed {seed}: winner m = {}, k = {} ({} strategies), r = {:.3}, rate {:.3}",
        task.name(),
        best.m,
        best.k,
        fam.k(),
        fam.variance_scale,
        best.success_rate
    );
    let x = fam
        .sample(N, None, &mut manifam::rng::from_seed(1_000 + seed))
        .expect("sample");
    let ok = outcomes(task, &x);
    println!(
        "  model: rate {:.3}, coverage {:.3}",
        rate_of(task, &x),
        coverage(task, &x, &ok, 2_000 + seed)
    );
    per_mode(task, "model", &x, 2_000 + seed);
    let o = oracle(task, target, N, 99).expect("oracle");
    let ox = o.gmm.sample(N, o.r, &mut manifam::rng::from_seed(5)).0;
    println!("  oracle: r = {:.3}, coverage {:.3}", o.r, o.coverage);
    per_mode(task, "oracle", &ox, 2_000 + seed);

    // Per strategy.
    let rows = initial.fit_points(params.selection());
    let d = task.space().dim();
    let fit = DMatrix::from_row_iterator(rows.len(), d, rows.iter().flatten().copied());
    let omega = in_omega(fam);
    let resp = omega.responsibilities(&fit);
    let mut widened = Vec::new();
    for (i, g) in omega.components().iter().enumerate() {
        let centre: Vec<f64> = g.mean().iter().copied().collect();
        let home = task.true_mode(&centre);
        let explained = resp.column(i).sum() / fit.nrows() as f64;
        let sample = |f: f64| g.sample_n(1_000, f, &mut manifam::rng::from_seed(7));
        let h = headroom(task, target, &sample);
        println!(
            "  strategy {i}: weight {:.3}, explains {:.3} of the step-1 successes, centre in mode {home:?}, headroom × {h:.2}",
            omega.weights()[i],
            explained,
        );
        widened.push(g.scaled(h.max(1e-3)));
    }
    let wide = Gmm::new(omega.weights().iter().copied().collect(), widened).expect("a mixture");
    let (r, rate, cov) = scaled_coverage(task, target, &wide, seed);
    println!("  counterfactual, every strategy at its headroom: then × {r:.3}, rate {rate:.3}, coverage {cov:.3}");
    let even = Gmm::new(
        vec![1.0 / omega.k() as f64; omega.k()],
        omega.components().to_vec(),
    )
    .unwrap();
    let (r, rate, cov) = scaled_coverage(task, target, &even, seed);
    println!("  counterfactual, even weights, one r: × {r:.3}, rate {rate:.3}, coverage {cov:.3}");
    let vol_weights = Gmm::new(
        (0..omega.k())
            .map(|i| resp.column(i).sum() / fit.nrows() as f64)
            .collect(),
        omega.components().to_vec(),
    )
    .unwrap();
    let (r, rate, cov) = scaled_coverage(task, target, &vol_weights, seed);
    println!("  counterfactual, responsibility weights, one r: × {r:.3}, rate {rate:.3}, coverage {cov:.3}");
    per_mode(task, "step-1 fit points", &fit, 2_000 + seed);
    for (n, what) in [
        (fit.nrows(), "as many exact samples"),
        (5_000, "5000 exact samples"),
    ] {
        for k in [5, 7] {
            let exact = task.sample_region(n, &mut manifam::rng::from_seed(77));
            let g = GmmParams {
                n_init: 2,
                ..GmmParams::new(k)
            }
            .fit(&exact, &mut manifam::rng::from_seed(3))
            .expect("a fit");
            let (r, rate, cov) = scaled_coverage(task, target, &g, seed);
            println!("  counterfactual, k = {k} fitted to {what} ({n}), one r: {r:.3}, rate {rate:.3}, coverage {cov:.3}");
        }
    }
    for k in [omega.k(), 7, 11] {
        let g = GmmParams {
            n_init: 2,
            ..GmmParams::new(k)
        }
        .fit(&fit, &mut manifam::rng::from_seed(3))
        .expect("a fit");
        let (r, rate, cov) = scaled_coverage(task, target, &g, seed);
        println!(
            "  counterfactual, k = {k} fitted to the {} step-1 successes, one r: {r:.3}, rate {rate:.3}, coverage {cov:.3}",
            fit.nrows()
        );
        // The same with a scale per Gaussian.
        let comps: Vec<Gaussian> = g
            .components()
            .iter()
            .map(|c| {
                let s = |f: f64| c.sample_n(1_000, f, &mut manifam::rng::from_seed(7));
                c.scaled(headroom(task, target, &s).max(1e-3))
            })
            .collect();
        let per = Gmm::new(g.weights().iter().copied().collect(), comps).unwrap();
        let (r, rate, cov) = scaled_coverage(task, target, &per, seed);
        println!("    with a scale per Gaussian: then × {r:.3}, rate {rate:.3}, coverage {cov:.3}");
    }
}
