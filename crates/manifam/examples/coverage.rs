//! Measures how much of each test task's success region the chosen model covers.
//!
//! Per task and seed: the model's success rate on fresh samples (for a noisy task also the
//! noise-free rate, the success ceiling times the fraction of samples in the true region),
//! the modes receiving ≥ 1 % of the samples, the mode shares, the coverage
//! ([`manifam::testfns::coverage`]), the oracle's coverage ([`manifam::testfns::oracle`]), the
//! same two with the wider δ of twice the median nearest-neighbour distance
//! ([`manifam::testfns::coverage_at`]), and the run's evaluations.
//!
//! ```text
//! cargo run -p manifam --release --example coverage -- [--quick] [--seeds 1,2,3]
//!     [--tasks balls8,basins8] [--variant manifam|paper] [--m-set 8] [--selection]
//!     [--params '{"n_initial": 3000}']
//! ```
//!
//! `--params` overrides fields of the pipeline parameters (a JSON object, keys as in
//! `[pipeline]` of a run configuration). Each run's evaluations by stage go to stderr.
//!
//! `--break` instead measures the metric itself: the oracle's mixture as a model, then broken on
//! purpose (covariances × 0.3 and × 0.1, the largest or smallest mode dropped, every sample
//! squeezed to a tenth of its distance from its Gaussian's mean in all but two directions),
//! each scored with δ = 2 × and 1 × the median nearest-neighbour distance.
//!
//! `--selection` also prints, per run, each kept candidate's mean log-density of the held-out
//! step-1 successes (the default's selection score), of Θ_test (a downsample of every success,
//! fitted points included), of exact samples of the true region, and its coverage; then the
//! candidate each of the first two scores picks and the coverage of that pick.
//!
//! The success target is 0.97, or 0.85 for tasks whose evaluator fails at random inside the
//! region (`noisy-*`).

use manifam::pipeline::{run, NoHooks, PipelineParams, Variant};
use manifam::testfns::{
    builtin_known, coverage, coverage_at, mode_histogram, oracle, outcomes, KnownAnswer,
};

/// Fresh samples per measurement.
const N: usize = 4_000;

/// The success target for a task: 0.85 where 10 % of the region fails at random.
fn target(task: &dyn KnownAnswer) -> f64 {
    if task.success_ceiling() < 1.0 {
        0.85
    } else {
        0.97
    }
}

fn arg(args: &[String], key: &str) -> Option<String> {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1).cloned())
}

fn list<T: std::str::FromStr>(text: &str) -> Vec<T> {
    text.split(',')
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().ok().expect("a comma-separated list"))
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "--quick");
    let seeds: Vec<u64> = arg(&args, "--seeds").map_or(vec![1, 2, 3], |s| list(&s));
    let names: Option<Vec<String>> = arg(&args, "--tasks").map(|s| list(&s));
    let variant = match arg(&args, "--variant").as_deref() {
        Some("paper") => Variant::Paper,
        _ => Variant::Manifam,
    };
    let m_set: Vec<usize> = arg(&args, "--m-set").map_or(Vec::new(), |s| list(&s));
    let compare = args.iter().any(|a| a == "--selection");
    let overrides: serde_json::Value = arg(&args, "--params").map_or(serde_json::json!({}), |s| {
        serde_json::from_str(&s).expect("--params takes a JSON object")
    });
    if args.iter().any(|a| a == "--break") {
        broken_models(names.as_deref());
        return;
    }
    println!("| task | seed | target | success rate | noise-free rate | modes ≥ 1 % | shares (true) | coverage | oracle | ratio | wide δ | oracle, wide δ | ratio, wide δ | (m, k) | target met | evaluations |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for task in builtin_known() {
        if names
            .as_ref()
            .is_some_and(|n| !n.iter().any(|x| x == task.name()))
        {
            continue;
        }
        let c = target(task.as_ref());
        let oracle = oracle(task.as_ref(), c, N, 99).expect("oracle fit");
        eprintln!(
            "{}: d = {}, success fraction {:.5}, shares {:?}; oracle r = {:.4}, rate {:.3}, coverage {:.3}",
            task.name(),
            task.space().dim(),
            task.success_volume_fraction(),
            task.mode_shares(),
            oracle.r,
            oracle.success_rate,
            oracle.coverage
        );
        for &seed in &seeds {
            let base = if quick {
                PipelineParams::quick()
            } else {
                PipelineParams::default()
            };
            let params = with_overrides(
                PipelineParams {
                    variant,
                    c_succ_rate: c,
                    m_set: m_set.clone(),
                    ..base
                },
                &overrides,
            );
            let res = run(
                task.space(),
                task.as_ref(),
                &params,
                seed,
                task.name(),
                &mut NoHooks,
            )
            .expect("run");
            let stages: Vec<String> = res
                .stages
                .iter()
                .map(|s| format!("{} {}", s.stage.as_str(), s.evaluations))
                .collect();
            eprintln!(
                "{} seed {seed}: evaluations by stage: {}",
                task.name(),
                stages.join(", ")
            );
            let Some(model) = res.model_candidate() else {
                println!(
                    "| {} | {seed} | {c} | no model | | | | | | | | | | | | {} |",
                    task.name(),
                    res.evaluations
                );
                continue;
            };
            let pts = model
                .family
                .sample(N, None, &mut manifam::rng::from_seed(1_000 + seed))
                .expect("sample");
            let ok = outcomes(task.as_ref(), &pts);
            let rate = ok.iter().filter(|&&b| b).count() as f64 / N as f64;
            let hist = mode_histogram(task.as_ref(), &pts);
            let inside: f64 = hist[..task.n_modes()].iter().sum();
            let found = hist[..task.n_modes()]
                .iter()
                .filter(|&&s| s >= 0.01)
                .count();
            let shares: Vec<String> = hist[..task.n_modes()]
                .iter()
                .zip(task.mode_shares())
                .map(|(s, t)| format!("{:.0} ({:.0})", 100.0 * s, 100.0 * t))
                .collect();
            let cov = coverage(task.as_ref(), &pts, &ok, 2_000 + seed);
            let wide = coverage_at(task.as_ref(), &pts, &ok, 2_000 + seed, 2.0);
            if compare {
                compare_selection(task.as_ref(), &res, seed);
            }
            println!(
                "| {} | {seed} | {c} | {rate:.3} | {:.3} | {found} / {} | {} | {cov:.3} | {:.3} | {:.2} | {wide:.3} | {:.3} | {:.2} | {}, {} | {} | {} |",
                task.name(),
                task.success_ceiling() * inside,
                task.n_modes(),
                shares.join(" / "),
                oracle.coverage,
                cov / oracle.coverage,
                oracle.coverage_wide,
                wide / oracle.coverage_wide,
                model.m,
                model.k,
                res.best.is_some(),
                res.evaluations
            );
        }
    }
}

/// `params` with the fields of the JSON object `overrides` replaced.
fn with_overrides(params: PipelineParams, overrides: &serde_json::Value) -> PipelineParams {
    let mut value = serde_json::to_value(&params).expect("parameters serialise");
    for (key, v) in overrides.as_object().expect("--params takes a JSON object") {
        value[key] = v.clone();
    }
    serde_json::from_value(value).expect("--params names fields of the pipeline parameters")
}

/// Mean log-density of the rows under `family` as sampled.
fn mean_log_density(family: &manifam::family::Family, rows: &nalgebra::DMatrix<f64>) -> f64 {
    let n = rows.nrows();
    (0..n)
        .map(|i| family.log_density(&rows.row(i).iter().copied().collect::<Vec<_>>()))
        .sum::<f64>()
        / n as f64
}

/// (candidate index, held-out score, Θ_test score, coverage).
type Scored = (usize, f64, f64, f64);

/// The `--selection` lines (module docs).
fn compare_selection(task: &dyn KnownAnswer, res: &manifam::pipeline::RunResult, seed: u64) {
    let exact = task.sample_region(N, &mut manifam::rng::from_seed(3_000 + seed));
    let mut rows = Vec::new();
    for (i, c) in res.candidates.iter().enumerate() {
        let Some(held) = c.log_likelihood.filter(|_| c.discarded.is_none()) else {
            continue;
        };
        let test = mean_log_density(&c.family, &res.test_set);
        let truth = mean_log_density(&c.family, &exact);
        let pts = c
            .family
            .sample(N, None, &mut manifam::rng::from_seed(1_000 + seed))
            .expect("sample");
        let ok = outcomes(task, &pts);
        let cov = coverage(task, &pts, &ok, 2_000 + seed);
        eprintln!(
            "  {} seed {seed}: k = {:2}, held-out {held:8.3}, Θ_test {test:8.3}, exact {truth:8.3}, coverage {cov:.3}",
            task.name(),
            c.k
        );
        rows.push((i, held, test, cov));
    }
    let pick = |f: &dyn Fn(&Scored) -> f64| {
        rows.iter()
            .copied()
            .max_by(|a, b| f(a).total_cmp(&f(b)))
            .map(|r| (res.candidates[r.0].k, r.3))
    };
    eprintln!(
        "  {} seed {seed}: held-out picks {:?}, Θ_test picks {:?}, best coverage {:?} ((k, coverage))",
        task.name(),
        pick(&|r| r.1),
        pick(&|r| r.2),
        pick(&|r| r.3)
    );
}

/// The `--break` table (module docs).
fn broken_models(names: Option<&[String]>) {
    println!("| task | d | model | success rate | modes ≥ 1 % | fraction within δ = 2 × median | coverage (δ = median, ÷ 0.5) |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for task in builtin_known() {
        if names.is_some_and(|n| !n.iter().any(|x| x == task.name())) {
            continue;
        }
        let task = task.as_ref();
        let c = target(task);
        let o = oracle(task, c, N, 99).expect("oracle fit");
        let mut rng = manifam::rng::from_seed(5);
        let hist_of = |x: &nalgebra::DMatrix<f64>| mode_histogram(task, x);
        // Keep N samples whose true mode is not `drop` (outside points are kept).
        let without = |drop: usize, rng: &mut manifam::rng::Rng| {
            let (x, _) = o.gmm.sample(4 * N, o.r, rng);
            let keep: Vec<usize> = (0..x.nrows())
                .filter(|&i| {
                    task.true_mode(&x.row(i).iter().copied().collect::<Vec<_>>()) != Some(drop)
                })
                .collect();
            // Rows come grouped by component: take N spread over all of them.
            let pick: Vec<usize> = (0..N.min(keep.len()))
                .map(|j| keep[j * keep.len() / N])
                .collect();
            x.select_rows(&pick)
        };
        let shares = task.mode_shares();
        let largest = (0..shares.len())
            .max_by(|&a, &b| shares[a].total_cmp(&shares[b]))
            .unwrap();
        let smallest = (0..shares.len())
            .min_by(|&a, &b| shares[a].total_cmp(&shares[b]))
            .unwrap();
        let squeezed = |rng: &mut manifam::rng::Rng| {
            let (x, labels) = o.gmm.sample(N, o.r, rng);
            let mut y = x.clone();
            for i in 0..x.nrows() {
                let g = &o.gmm.components()[labels[i]];
                // The Gaussian's own axes: keep the two widest, squeeze the others to a tenth.
                let eig = g.cov().clone().symmetric_eigen();
                let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
                order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
                let dev = x.row(i).transpose() - g.mean();
                let mut out = g.mean().clone();
                for (rank, &j) in order.iter().enumerate() {
                    let v = eig.eigenvectors.column(j);
                    let t = v.dot(&dev) * if rank < 2 { 1.0 } else { 0.1 };
                    out += v * t;
                }
                y.set_row(i, &out.transpose());
            }
            y
        };
        let models: Vec<(&str, nalgebra::DMatrix<f64>)> = vec![
            ("oracle", o.gmm.sample(N, o.r, &mut rng).0),
            ("covariances × 0.3", o.gmm.sample(N, o.r * 0.3, &mut rng).0),
            ("covariances × 0.1", o.gmm.sample(N, o.r * 0.1, &mut rng).0),
            ("largest mode dropped", without(largest, &mut rng)),
            ("smallest mode dropped", without(smallest, &mut rng)),
            ("2-D slice of each Gaussian", squeezed(&mut rng)),
        ];
        for (name, x) in models {
            let ok = outcomes(task, &x);
            let rate = ok.iter().filter(|&&b| b).count() as f64 / x.nrows() as f64;
            let found = hist_of(&x)[..task.n_modes()]
                .iter()
                .filter(|&&s| s >= 0.01)
                .count();
            let wide = coverage_at(task, &x, &ok, 7, 2.0);
            let strict = coverage(task, &x, &ok, 7);
            println!(
                "| {} | {} | {name} | {rate:.3} | {found} / {} | {wide:.3} | {strict:.3} |",
                task.name(),
                task.space().dim(),
                task.n_modes()
            );
        }
    }
}
