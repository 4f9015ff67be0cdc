//! A small synthetic finished run, for the report's tests without running the pipeline (test
//! support: not part of the binary).
//!
//! Ω = [−1, 1]⁴. θ succeeds when (θ₀, θ₁) lies within 0.3 of (−0.4, −0.35) or within 0.22 of
//! (0.5, 0.45) and |θ₂| < 0.9: two disconnected modes, like the two strategies of Figure 3's slice.
//! The "winning" family is written by hand (m = 2 on the first two axes, k = 2, one Gaussian per
//! mode) and the run's samples are drawn from it, so the report's pictures have a known shape.
//! Names are deliberately hostile: the task, a parameter and a failure label contain markup.

use anyhow::{Context, Result};
use manifam::family::Family;
use manifam::rng::{stream, Rng, StreamKey};
use manifam::stats::{Gaussian, Gmm};
use manifam_cli::report::input::{BestSummary, CandidateSummary, Discarded, StageSummary, Summary};
use nalgebra::{DMatrix, DVector};
use rand::Rng as _;
use std::path::Path;

/// The synthetic task's name.
pub const TASK: &str = "two-modes <b>&</b> \"co\"";
/// A parameter name full of markup characters (dimension 1).
pub const HOSTILE_NAME: &str = "reach&\"'<>";
/// A failure label that would run script if it were not escaped.
pub const HOSTILE_LABEL: &str = "<script>alert(1)</script>";
/// A failure label that needs CSV quoting.
pub const QUOTED_LABEL: &str = "missed, \"far\"";
/// Parameter names of the synthetic task.
pub const NAMES: [&str; 4] = ["spread", HOSTILE_NAME, "lift", "twist"];

const MODES: [([f64; 2], f64); 2] = [([-0.4, -0.35], 0.3), ([0.5, 0.45], 0.22)];
const R: f64 = 0.6;

/// The synthetic evaluator: success, label and score (distance to the nearer mode's edge).
pub fn evaluate(theta: &[f64]) -> (bool, Option<f64>, Option<&'static str>) {
    let edge = MODES
        .iter()
        .map(|(c, radius)| ((theta[0] - c[0]).powi(2) + (theta[1] - c[1]).powi(2)).sqrt() - radius)
        .fold(f64::INFINITY, f64::min);
    if theta[2].abs() >= 0.9 {
        (false, Some(edge.max(0.0)), Some(HOSTILE_LABEL))
    } else if edge <= 0.0 {
        (true, Some(0.0), None)
    } else if edge < 0.25 {
        (false, Some(edge), Some("near miss"))
    } else {
        (false, Some(edge), Some(QUOTED_LABEL))
    }
}

/// The hand-written winning family (m = 2, k = 2, r = 0.6).
pub fn family(seed: u64) -> Result<Family> {
    let cov_a = DMatrix::from_row_slice(2, 2, &[0.022, 0.008, 0.008, 0.016]);
    let cov_b = DMatrix::from_row_slice(2, 2, &[0.010, -0.003, -0.003, 0.009]);
    let gmm = Gmm::new(
        vec![0.62, 0.38],
        vec![
            Gaussian::new(DVector::from_column_slice(&MODES[0].0), cov_a)?,
            Gaussian::new(DVector::from_column_slice(&MODES[1].0), cov_b)?,
        ],
    )?;
    let mut components = DMatrix::zeros(2, 4);
    components[(0, 0)] = 1.0;
    components[(1, 1)] = 1.0;
    Ok(Family {
        names: NAMES.iter().map(|s| s.to_string()).collect(),
        lower: vec![-1.0; 4],
        upper: vec![1.0; 4],
        pca_mean: DVector::from_column_slice(&[0.0, 0.0, 0.1, -0.2]),
        pca_components: components,
        explained_variance: DVector::from_column_slice(&[0.3, 0.2]),
        gmm,
        variance_scale: R,
        success_rate: Some(0.9),
        squared_distance: Some(12.5),
        seed,
        task: TASK.to_string(),
        strategies: Vec::new(),
        volume: None,
    })
}

fn normal(rng: &mut Rng) -> f64 {
    // Box–Muller; 1 − u keeps the logarithm finite.
    let (u, v): (f64, f64) = (rng.random(), rng.random());
    (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// θ from component i of the hand-written family at scale `scale`, by its own Cholesky factor.
fn draw(family: &Family, i: usize, scale: f64, rng: &mut Rng) -> Vec<f64> {
    let g = &family.gmm.components()[i];
    let l = nalgebra::Cholesky::new(g.cov() * scale)
        .expect("synthetic covariances are positive definite")
        .l();
    let z = g.mean() + l * DVector::from_fn(g.dim(), |_, _| normal(rng));
    let theta = &family.pca_mean + family.pca_components.transpose() * z;
    theta.iter().map(|t| t.clamp(-1.0, 1.0)).collect()
}

struct Writer {
    csv: csv::Writer<std::fs::File>,
    stages: Vec<StageSummary>,
}

impl Writer {
    fn rows(&mut self, stage: &str, m: usize, k: usize, thetas: &[Vec<f64>]) -> Result<(u64, u64)> {
        self.rows_at(stage, m, k, 0, thetas)
    }

    fn rows_at(
        &mut self,
        stage: &str,
        m: usize,
        k: usize,
        iteration: u64,
        thetas: &[Vec<f64>],
    ) -> Result<(u64, u64)> {
        let mut successes = 0;
        for (n, theta) in thetas.iter().enumerate() {
            let (ok, score, label) = evaluate(theta);
            successes += ok as u64;
            let mut record = vec![
                stage.to_string(),
                m.to_string(),
                k.to_string(),
                iteration.to_string(),
                (n / 100).to_string(),
                (n % 100).to_string(),
                ok.to_string(),
                score.map(|s| s.to_string()).unwrap_or_default(),
                label.unwrap_or("").to_string(),
            ];
            record.extend(theta.iter().map(|t| t.to_string()));
            self.csv.write_record(&record)?;
        }
        let evaluations = thetas.len() as u64;
        match self.stages.iter_mut().find(|s| s.stage == stage) {
            Some(s) => {
                s.evaluations += evaluations;
                s.successes += successes;
                s.seconds += 2e-4 * evaluations as f64;
            }
            None => self.stages.push(StageSummary {
                stage: stage.into(),
                evaluations,
                successes,
                seconds: 2e-4 * evaluations as f64,
                evaluator_seconds: None,
                store_seconds: None,
            }),
        }
        Ok((evaluations, successes))
    }
}

/// Writes `summary.json`, `model.json` and `samples.csv` of a synthetic finished run into `dir`.
/// The same seed writes the same files.
pub fn write_run(dir: &Path, seed: u64) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let fam = family(seed)?;
    let key = |stage: u64| StreamKey {
        stage,
        m: 0,
        k: 0,
        iteration: 0,
        batch: 0,
    };
    let file = std::fs::File::create(dir.join("samples.csv"))?;
    let mut w = Writer {
        csv: csv::Writer::from_writer(file),
        stages: Vec::new(),
    };
    let mut header: Vec<String> = manifam_cli::report::input::FIXED_COLUMNS
        .iter()
        .map(|s| s.to_string())
        .collect();
    header.extend(NAMES.iter().map(|s| s.to_string()));
    w.csv.write_record(&header)?;

    let mut rng = stream(seed, key(0));
    let stratified: Vec<Vec<f64>> = (0..600)
        .map(|_| (0..4).map(|_| rng.random_range(-1.0..1.0)).collect())
        .collect();
    w.rows("stratified", 0, 0, &stratified)?;
    let found: Vec<&Vec<f64>> = stratified.iter().filter(|t| evaluate(t).0).collect();
    let mut rng = stream(seed, key(1));
    let relaxed: Vec<Vec<f64>> = (0..300)
        .map(|n| {
            let base = found[n % found.len().max(1)];
            base.iter()
                .map(|b| (b + 0.15 * normal(&mut rng)).clamp(-1.0, 1.0))
                .collect()
        })
        .collect();
    w.rows("relaxed", 0, 0, &relaxed)?;

    // Three candidates: (1, 1) is discarded, (2, 2) wins, (2, 3) is kept but covers less.
    let mut candidates = Vec::new();
    for (m, k, discarded) in [
        (1, 1, Some("r fell below 0.05 before reaching 90% success")),
        (2, 2, None),
        (2, 3, None),
    ] {
        let mut rng = stream(
            seed,
            StreamKey {
                stage: 2,
                m,
                k: k as u64,
                iteration: 0,
                batch: 0,
            },
        );
        // Refinement evens out the modes: half the samples in each.
        let refine: Vec<Vec<f64>> = (0..240).map(|n| draw(&fam, n % 2, 2.0, &mut rng)).collect();
        let (e1, _) = w.rows("refine", m as usize, k, &refine)?;
        let search: Vec<Vec<f64>> = (0..100).map(|n| draw(&fam, n % 2, 1.0, &mut rng)).collect();
        let (e2, _) = w.rows("variance_search", m as usize, k, &search)?;
        let n_validate = if (m, k) == (2, 2) { 500 } else { 100 };
        // The winner's first validation, at a larger r, missed the target; the second is at R.
        let mut validation_iteration = 0;
        if (m, k) == (2, 2) {
            let wide: Vec<Vec<f64>> = (0..200)
                .map(|n| draw(&fam, n % 2, 3.0 * R, &mut rng))
                .collect();
            w.rows_at("validate", m as usize, k, 0, &wide)?;
            validation_iteration = 1;
        }
        let validate: Vec<Vec<f64>> = (0..n_validate)
            .map(|n| draw(&fam, usize::from(n % 8 >= 5), R, &mut rng))
            .collect();
        let (e3, s3) = w.rows_at("validate", m as usize, k, validation_iteration, &validate)?;
        if (m, k) == (2, 2) {
            let showcase: Vec<Vec<f64>> = (0..500)
                .map(|n| draw(&fam, usize::from(n % 8 >= 5), 1.0, &mut rng))
                .collect();
            w.rows("showcase", m as usize, k, &showcase)?;
        }
        candidates.push(CandidateSummary {
            m: m as usize,
            k,
            r: Some(if discarded.is_some() { 0.04 } else { R }),
            squared_distance: if discarded.is_some() {
                None
            } else {
                Some(if k == 2 { 12.5 } else { 17.25 })
            },
            success_rate: Some(s3 as f64 / e3 as f64),
            success_interval: None,
            discarded: discarded
                .map(|d| Discarded::Reason(d.into()))
                .unwrap_or(Discarded::Flag(false)),
            evaluations: e1 + e2 + e3,
        });
    }
    w.csv.flush()?;
    let winner = &candidates[1];
    let summary = Summary {
        task: TASK.into(),
        seed,
        best: Some(BestSummary {
            m: 2,
            k: 2,
            r: R,
            squared_distance: winner.squared_distance,
            success_rate: winner.success_rate,
            success_interval: None,
        }),
        target_met: true,
        evaluations: w.stages.iter().map(|s| s.evaluations).sum(),
        successes: w.stages.iter().map(|s| s.successes).sum(),
        seconds: w.stages.iter().map(|s| s.seconds).sum(),
        test_set_size: 0,
        candidates,
        stages: w.stages,
        evaluator_errors: None,
        volume: None,
        config: serde_json::json!({
            "task": TASK,
            "seed": seed,
            "pipeline": { "target_success_rate": 0.9, "candidates": [[1, 1], [2, 2], [2, 3]] },
            "note": HOSTILE_LABEL,
        }),
        slice_dims: Some([0, 1]),
        manifam_version: Some(env!("CARGO_PKG_VERSION").into()),
        threads: Some(1),
    };
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    fam.save(&dir.join("model.json"))?;
    Ok(())
}
