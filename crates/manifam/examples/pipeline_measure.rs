//! Measurements behind the defaults (downsampler, reading of Σ_lost, the segment test), printed
//! for docs/method.md: `cargo run -p manifam --release --example pipeline_measure -- NAME`, NAME
//! one of `explore`, `initial_shares`, `compare_choices`, `candidate_modes`,
//! `single_linkage_of_regions`, `true_group_models` (none: all of them).

use manifam::pipeline::{run, PipelineParams, Variant};
use manifam::rng::from_seed;
use manifam::testfns::{ellipsoids16, mode_histogram, regions12, ring6, KnownAnswer};
use std::time::Instant;

fn report(task: &dyn KnownAnswer, params: &PipelineParams, seed: u64) {
    let t = Instant::now();
    struct Print;
    impl manifam::pipeline::RunHooks for Print {
        fn event(&mut self, e: &manifam::pipeline::Event) {
            if let manifam::pipeline::Event::Message(m) = e {
                println!("   > {m}");
            }
        }
    }
    let res = run(task.space(), task, params, seed, task.name(), &mut Print).unwrap();
    println!(
        "{} seed {seed} variant {:?}: {} evals, {} initial successes, {:.1}s",
        task.name(),
        params.variant,
        res.evaluations,
        res.initial_successes,
        t.elapsed().as_secs_f64()
    );
    for s in &res.stages {
        println!(
            "   stage {:?}: {} evals, {} succ, {:.2}s",
            s.stage, s.evaluations, s.successes, s.seconds
        );
    }
    for (i, c) in res.candidates.iter().enumerate() {
        let pts = c.family.sample(4000, None, &mut from_seed(99)).unwrap();
        let h = mode_histogram(task, &pts);
        println!(
            "  {} m {:2} k {:2} r {:.3} rate {:.3} SS_std {:?} SS_var {:?} iters {} evals {} modes {:?} {:?}",
            if res.best == Some(i) { "*" } else { " " },
            c.m,
            c.k,
            c.r,
            c.success_rate,
            c.squared_distance_std.map(|v| v.round()),
            c.squared_distance_variance.map(|v| v.round()),
            c.refine_iterations,
            c.evaluations,
            h.iter().map(|v| (v * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
            c.discarded
        );
        let tm: Vec<usize> = (0..res.test_set.nrows())
            .filter_map(|i| {
                task.true_mode(&res.test_set.row(i).iter().copied().collect::<Vec<_>>())
            })
            .collect();
        let mut counts = vec![0; task.n_modes()];
        for m in tm {
            counts[m] += 1;
        }
        println!(
            "      weights {:?} test-set modes {:?}",
            c.family
                .gmm
                .weights()
                .iter()
                .map(|w| (w * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>(),
            counts
        );
    }
}

fn explore() {
    let seed: u64 = std::env::var("SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let variant = if std::env::var("PAPER").is_ok() {
        Variant::Paper
    } else {
        Variant::Manifam
    };
    let n_init: usize = std::env::var("N_INIT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let base = if std::env::var("QUICK").is_ok() {
        PipelineParams::quick()
    } else {
        PipelineParams::default()
    };
    let p = PipelineParams {
        variant,
        gmm_n_init: n_init,
        ..base
    };
    for task in [
        Box::new(ellipsoids16()) as Box<dyn KnownAnswer>,
        Box::new(regions12()),
        Box::new(ring6()),
    ] {
        report(task.as_ref(), &p, seed);
    }
}

struct Collect(Vec<(u64, Vec<f64>)>);
impl manifam::pipeline::RunHooks for Collect {
    fn record(
        &mut self,
        key: &manifam::pipeline::StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[manifam::Outcome],
    ) -> manifam::Result<()> {
        // The segment test's points are not step-1 samples of the success set.
        if key.stage == manifam::pipeline::Stage::SegmentTest as u64 {
            return Ok(());
        }
        for (t, o) in thetas.iter().zip(outcomes) {
            if o.success {
                self.0.push((key.stage, t.clone()));
            }
        }
        Ok(())
    }
}

fn initial_shares() {
    for variant in [Variant::Paper, Variant::Manifam] {
        for task in [
            Box::new(ellipsoids16()) as Box<dyn KnownAnswer>,
            Box::new(regions12()),
            Box::new(ring6()),
        ] {
            for seed in 1..=3 {
                let p = PipelineParams {
                    variant,
                    m_set: vec![3],
                    k_set: vec![3],
                    n_showcase: 0,
                    ..PipelineParams::default()
                };
                let mut hooks = Collect(Vec::new());
                let res = run(
                    task.space(),
                    task.as_ref(),
                    &p,
                    seed,
                    task.name(),
                    &mut hooks,
                )
                .unwrap();
                for stage in [0u64, 1] {
                    let rows: Vec<&Vec<f64>> = hooks
                        .0
                        .iter()
                        .filter(|(s, _)| *s == stage)
                        .map(|(_, t)| t)
                        .collect();
                    let m = nalgebra::DMatrix::from_fn(rows.len(), task.space().dim(), |i, j| {
                        rows[i][j]
                    });
                    let h = mode_histogram(task.as_ref(), &m);
                    println!(
                        "{:?} {} seed {seed} stage {stage}: {} successes, shares {:?}",
                        variant,
                        task.name(),
                        rows.len(),
                        h.iter()
                            .map(|v| (v * 1000.0).round() / 1000.0)
                            .collect::<Vec<_>>()
                    );
                }
                println!(
                    "   step-1 evaluations {}",
                    res.stages[0].evaluations + res.stages[1].evaluations
                );
            }
        }
    }
}

/// 1 − total-variation distance between the model's mode shares (among its in-region samples)
/// and the true volume shares, and the number of modes receiving ≥ 2 % of all samples.
fn coverage(task: &dyn KnownAnswer, family: &manifam::family::Family) -> (f64, usize) {
    let pts = family.sample(4000, None, &mut from_seed(99)).unwrap();
    let h = mode_histogram(task, &pts);
    let inside: f64 = h[..task.n_modes()].iter().sum();
    let tv: f64 = task
        .mode_shares()
        .iter()
        .zip(&h)
        .map(|(p, q)| (p - q / inside.max(1e-12)).abs())
        .sum::<f64>()
        / 2.0;
    (
        1.0 - tv,
        h[..task.n_modes()].iter().filter(|&&v| v >= 0.02).count(),
    )
}

/// Downsampler and Σ_lost reading, compared on the test tasks (docs/method.md).
fn compare_choices() {
    use manifam::stats::Downsampler;
    println!("| task | seed | downsampler | kept | pick (std) m,k | coverage (std) | modes (std) | pick (variance) m,k | coverage (variance) | modes (variance) |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for task in [
        Box::new(ellipsoids16()) as Box<dyn KnownAnswer>,
        Box::new(regions12()),
        Box::new(ring6()),
    ] {
        for seed in 1..=3u64 {
            for ds in [Downsampler::FarthestPoint, Downsampler::MaxStd] {
                let p = PipelineParams {
                    downsampler: Some(ds),
                    search: manifam::pipeline::SearchPlan::Grid,
                    k_set: vec![5, 7, 9],
                    n_showcase: 0,
                    ..PipelineParams::default()
                };
                let res = run(
                    task.space(),
                    task.as_ref(),
                    &p,
                    seed,
                    task.name(),
                    &mut manifam::pipeline::NoHooks,
                )
                .unwrap();
                let kept: Vec<&manifam::pipeline::Candidate> = res
                    .candidates
                    .iter()
                    .filter(|c| c.discarded.is_none())
                    .collect();
                let pick = |f: &dyn Fn(&manifam::pipeline::Candidate) -> f64| {
                    kept.iter().copied().min_by(|a, b| f(a).total_cmp(&f(b)))
                };
                let a = pick(&|c| c.squared_distance_std.unwrap());
                let b = pick(&|c| c.squared_distance_variance.unwrap());
                let cell = |c: Option<&manifam::pipeline::Candidate>| match c {
                    Some(c) => {
                        let (cov, modes) = coverage(task.as_ref(), &c.family);
                        format!("{},{} | {cov:.3} | {modes}/{}", c.m, c.k, task.n_modes())
                    }
                    None => "none | – | 0".into(),
                };
                println!(
                    "| {} | {seed} | {ds:?} | {}/{} | {} | {} |",
                    task.name(),
                    kept.len(),
                    res.candidates.len(),
                    cell(a),
                    cell(b)
                );
            }
        }
    }
}

/// Every candidate of a default run on the 3-mode tasks: (m, k), r, success rate, SS, and the
/// share of 5 000 fresh samples per true mode (last entry: outside every mode); `*` marks the pick.
fn candidate_modes() {
    let seeds: Vec<u64> = std::env::var("MANIFAM_SEEDS")
        .ok()
        .map(|s| s.split(',').map(|v| v.parse().unwrap()).collect())
        .unwrap_or(vec![1, 2, 3]);
    for task in [
        Box::new(ellipsoids16()) as Box<dyn KnownAnswer>,
        Box::new(regions12()),
    ] {
        for &seed in &seeds {
            let p = PipelineParams::default();
            struct Groups;
            impl manifam::pipeline::RunHooks for Groups {
                fn event(&mut self, e: &manifam::pipeline::Event) {
                    if let manifam::pipeline::Event::Message(m) = e {
                        if m.contains("segment") || m.contains("separating") {
                            println!("   > {m}");
                        }
                    }
                }
            }
            let res = run(
                task.space(),
                task.as_ref(),
                &p,
                seed,
                task.name(),
                &mut Groups,
            )
            .unwrap();
            println!(
                "{} seed {seed}: {} evaluations",
                task.name(),
                res.evaluations
            );
            for (i, c) in res.candidates.iter().enumerate() {
                let pts = c.family.sample(5000, None, &mut from_seed(12345)).unwrap();
                let h: Vec<f64> = mode_histogram(task.as_ref(), &pts)
                    .iter()
                    .map(|v| (v * 1000.0).round() / 10.0)
                    .collect();
                let mark = if res.best == Some(i) { "*" } else { " " };
                println!(
                    "  {mark} m = {:2}, k = {}, r = {:.3}, rate {:.3}, SS {:>10}, shares % {h:?}{}",
                    c.m,
                    c.k,
                    c.r,
                    c.success_rate,
                    c.squared_distance.map_or("-".into(), |v| format!("{v:.0}")),
                    c.discarded
                        .as_deref()
                        .map_or(String::new(), |d| format!(" discarded: {d}"))
                );
            }
        }
    }
}

/// Single-linkage groups of points drawn uniformly from each task's success region, in Ω
/// normalised by its bounds (all coordinates, then the first four only) and in whitened PCA
/// coordinates: for each group, its rows by true mode.
fn single_linkage_of_regions() {
    use manifam::stats::Pca;
    for task in [
        Box::new(ellipsoids16()) as Box<dyn KnownAnswer>,
        Box::new(regions12()),
        Box::new(ring6()),
    ] {
        let pts = task.sample_region(3000, &mut from_seed(1));
        let d = task.space().dim();
        let unit: Vec<f64> = pts
            .row_iter()
            .flat_map(|r| task.space().to_unit(&r.iter().copied().collect::<Vec<_>>()))
            .collect();
        let norm = nalgebra::DMatrix::from_row_slice(pts.nrows(), d, &unit);
        let pca = Pca::fit(&pts).unwrap();
        // The four constrained coordinates of the ellipsoid tasks alone (where their gaps are).
        let constrained = norm.columns(0, 4).into_owned();
        let mut spaces = vec![
            ("omega".to_string(), norm),
            ("omega dims 0-3".to_string(), constrained),
        ];
        for m in [3, 5, 9, 13].into_iter().filter(|&m| m <= d) {
            let mut z = pca.project(&pts, m);
            for (j, mut col) in z.column_iter_mut().enumerate() {
                col /= pca.explained_variance[j].sqrt();
            }
            spaces.push((format!("white m={m}"), z));
        }
        for (name, x) in spaces {
            let t = Instant::now();
            let labels = single_linkage(&x);
            let g = labels.iter().max().unwrap() + 1;
            let mut table = vec![vec![0usize; task.n_modes()]; g];
            for (i, &l) in labels.iter().enumerate() {
                let row: Vec<f64> = pts.row(i).iter().copied().collect();
                table[l][task.true_mode(&row).unwrap()] += 1;
            }
            println!(
                "{} {name}: {g} groups {table:?} ({:.2} s)",
                task.name(),
                t.elapsed().as_secs_f64()
            );
        }
    }
}

/// Models built with the true modes as groups (separating directions first, grouped EM start),
/// from points drawn uniformly from each success region: the share of each mode and of failures
/// among 5 000 samples, for m = 2 … d. Isolates the basis and the start from step 1.
fn true_group_models() {
    use manifam::stats::cluster::{grouped_start, separating_directions};
    use manifam::stats::{GmmParams, Pca};
    for task in [
        Box::new(ellipsoids16()) as Box<dyn KnownAnswer>,
        Box::new(regions12()),
    ] {
        let pts = task.sample_region(1500, &mut from_seed(1));
        let labels: Vec<usize> = (0..pts.nrows())
            .map(|i| {
                task.true_mode(&pts.row(i).iter().copied().collect::<Vec<_>>())
                    .unwrap()
            })
            .collect();
        let dirs = separating_directions(&pts, &labels, 0.0);
        let pca = Pca::fit_leading(&pts, &dirs).unwrap();
        for m in [2, 3, 5, 7, 9, 11]
            .into_iter()
            .filter(|&m| m <= task.space().dim())
        {
            let z = pca.project(&pts, m);
            let p = GmmParams::new(7);
            let init = grouped_start(&z, &labels, 7, &p, &mut from_seed(2)).unwrap();
            let g = GmmParams { init, ..p }.fit(&z, &mut from_seed(3)).unwrap();
            let (s, _) = g.sample(5000, 1.0, &mut from_seed(4));
            let h = mode_histogram(task.as_ref(), &pca.lift(&s));
            println!(
                "{} m {m}: dirs {} shares {:?}",
                task.name(),
                dirs.nrows(),
                h.iter()
                    .map(|v| (v * 1000.0).round() / 10.0)
                    .collect::<Vec<_>>()
            );
        }
    }
}

/// Single-linkage groups: the minimum spanning tree cut at 3 × the 90th percentile of its edge
/// lengths, groups below max(5, 0.5 % of n) rows joined to the group of their nearest row.
fn single_linkage(data: &nalgebra::DMatrix<f64>) -> Vec<usize> {
    use manifam::stats::cluster::{canonical, minimum_spanning_tree, UnionFind};
    let n = data.nrows();
    let edges = minimum_spanning_tree(data);
    let mut lengths: Vec<f64> = edges.iter().map(|e| e.2).collect();
    lengths.sort_by(f64::total_cmp);
    let q = ((0.9 * lengths.len() as f64).ceil() as usize).clamp(1, lengths.len()) - 1;
    let mut sets = UnionFind::new(n);
    for &(a, b, len) in &edges {
        if len <= 3.0 * lengths[q] {
            sets.union(a, b);
        }
    }
    let labels = canonical(&sets.roots());
    let min = 5usize.max((0.005 * n as f64).ceil() as usize);
    let size = |g: usize| labels.iter().filter(|&&l| l == g).count();
    let keep: Vec<bool> = (0..n).map(|g| g == 0 || size(g) >= min).collect();
    let dist2 = |i: usize, j: usize| (data.row(i) - data.row(j)).norm_squared();
    let joined: Vec<usize> = (0..n)
        .map(|i| {
            if keep[labels[i]] {
                return labels[i];
            }
            let j = (0..n)
                .filter(|&j| keep[labels[j]])
                .min_by(|&a, &b| dist2(i, a).total_cmp(&dist2(i, b)))
                .expect("group 0 is kept");
            labels[j]
        })
        .collect();
    canonical(&joined)
}

fn main() {
    let which = std::env::args().nth(1);
    let all: [(&str, fn()); 6] = [
        ("explore", explore),
        ("initial_shares", initial_shares),
        ("compare_choices", compare_choices),
        ("candidate_modes", candidate_modes),
        ("single_linkage_of_regions", single_linkage_of_regions),
        ("true_group_models", true_group_models),
    ];
    let mut ran = false;
    for (name, f) in all {
        if which.as_deref().is_none_or(|w| w == name) {
            println!("== {name}");
            f();
            ran = true;
        }
    }
    if !ran {
        let names: Vec<&str> = all.iter().map(|(n, _)| *n).collect();
        eprintln!("unknown measurement: choose one of {}", names.join(", "));
        std::process::exit(2);
    }
}
