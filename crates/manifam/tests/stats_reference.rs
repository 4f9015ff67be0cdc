//! EM against scikit-learn's `GaussianMixture(covariance_type="full")`.
//!
//! Reference values: `tests/fixtures/gmm_sklearn.json`, produced once by `scripts/gmm_reference.py`
//! (the file records the scikit-learn and NumPy versions; 1.9.1 and 2.4.6 when committed).
//!
//! - From identical initial parameters (`GmmInit::Given` ⇔ `weights_init`/`means_init`/
//!   `precisions_init`) the two implementations take the same EM path: same number of iterations,
//!   same convergence flag, parameters equal to 1e-7 and mean log-likelihood to 1e-9 (relative).
//! - From scikit-learn's default k-means initialisation, with as many restarts as its `n_init`, our
//!   k-means++ start (a different random stream) reaches at least its final mean log-likelihood,
//!   less 1e-4 (a tenth of the default tolerance); when both find the same optimum, both results
//!   polished by EM at a tight tolerance agree to 1e-5 up to component order.
//! - Over 20 single-start fits, our k-means++ start finds scikit-learn's best optimum about as
//!   often as scikit-learn's own start does (recorded for random_state 0..19).

use approx::assert_relative_eq;
use manifam::stats::{Gmm, GmmInit, GmmParams};
use nalgebra::DMatrix;
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Deserialize)]
struct Fixture {
    generator: String,
    scikit_learn: String,
    numpy: String,
    datasets: BTreeMap<String, Vec<Vec<f64>>>,
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Params {
    weights: Vec<f64>,
    means: Vec<Vec<f64>>,
    covariances: Vec<Vec<Vec<f64>>>,
}

#[derive(Deserialize)]
struct SkResult {
    #[serde(flatten)]
    params: Params,
    n_iter: usize,
    converged: bool,
    score: f64,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    data: String,
    k: usize,
    tol: f64,
    max_iter: usize,
    reg_covar: f64,
    n_init: usize,
    init: Option<Params>,
    result: SkResult,
    #[serde(default)]
    single_init_scores: Vec<f64>,
}

fn fixture() -> Fixture {
    let text = include_str!("fixtures/gmm_sklearn.json");
    serde_json::from_str(text).expect("fixture parses")
}

fn matrix(rows: &[Vec<f64>]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

fn params(case: &Case) -> GmmParams {
    let init = match &case.init {
        None => GmmInit::KMeansPlusPlus,
        Some(p) => GmmInit::Given {
            weights: p.weights.clone(),
            means: p.means.clone(),
            covariances: p.covariances.iter().map(|c| matrix(c)).collect(),
        },
    };
    GmmParams {
        k: case.k,
        max_iter: case.max_iter,
        tol: case.tol,
        reg_covar: case.reg_covar,
        n_init: case.n_init,
        init,
    }
}

/// Asserts that component `ours[perm[i]]` equals scikit-learn's component i.
fn assert_params(fit: &Gmm, sk: &Params, perm: &[usize], tol: f64, name: &str) {
    for (i, &j) in perm.iter().enumerate() {
        let g = &fit.components()[j];
        assert_relative_eq!(fit.weights()[j], sk.weights[i], epsilon = tol);
        for (a, b) in g.mean().iter().zip(&sk.means[i]) {
            assert!(
                (a - b).abs() <= tol,
                "{name}: component {i} mean {a} vs scikit-learn {b}"
            );
        }
        let cov = matrix(&sk.covariances[i]);
        assert!(
            (g.cov() - &cov).amax() <= tol,
            "{name}: component {i} covariance differs by {}",
            (g.cov() - &cov).amax()
        );
    }
}

/// The permutation taking scikit-learn's components to ours by nearest mean (must be a bijection).
fn permutation(fit: &Gmm, sk: &Params) -> Option<Vec<usize>> {
    let perm: Vec<usize> = sk
        .means
        .iter()
        .map(|m| {
            (0..fit.k())
                .min_by(|&a, &b| {
                    let d = |j: usize| {
                        fit.components()[j]
                            .mean()
                            .iter()
                            .zip(m)
                            .map(|(x, y)| (x - y).powi(2))
                            .sum::<f64>()
                    };
                    d(a).total_cmp(&d(b))
                })
                .unwrap()
        })
        .collect();
    let mut sorted = perm.clone();
    sorted.sort();
    sorted.dedup();
    (sorted.len() == perm.len()).then_some(perm)
}

/// The fixture names the script that wrote it and the versions this file's docs cite, and it
/// holds what that script writes: its cases in order, each on the data set the script gives
/// it, every data set of the size the script draws.
#[test]
fn fixture_records_its_origin() {
    let f = fixture();
    assert_eq!(f.generator, "scripts/gmm_reference.py");
    assert_eq!(
        (f.scikit_learn.as_str(), f.numpy.as_str()),
        ("1.9.1", "2.4.6")
    );
    let script = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(&f.generator),
    )
    .expect("the generator is in the repository");
    let quoted = |s: &str| s.split('"').nth(1).unwrap().to_string();
    let script_cases: Vec<(String, String)> = script
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with("given_case(") || l.starts_with("default_case("))
        .map(|l| {
            let mut parts = l.split(", ");
            (quoted(parts.next().unwrap()), quoted(parts.next().unwrap()))
        })
        .collect();
    let fixture_cases: Vec<(String, String)> = f
        .cases
        .iter()
        .map(|c| (c.name.clone(), c.data.clone()))
        .collect();
    assert_eq!(fixture_cases, script_cases);
    for (name, rows) in &f.datasets {
        // `x3 = mixture_data(rng, 800, rng.normal(scale=4.0, size=(4, 3)), …)`
        let line = script
            .lines()
            .find(|l| l.trim().starts_with(&format!("{name} = mixture_data(")))
            .unwrap_or_else(|| panic!("the script draws no data set {name}"));
        let n: usize = line.split(", ").nth(1).unwrap().parse().unwrap();
        let d: usize = line
            .split("size=(")
            .nth(1)
            .unwrap()
            .split(')')
            .next()
            .unwrap()
            .split(", ")
            .nth(1)
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(rows.len(), n, "{name}: rows");
        assert!(rows.iter().all(|r| r.len() == d), "{name}: columns");
    }
}

#[test]
fn same_start_same_em_path_as_scikit_learn() {
    let f = fixture();
    let mut checked = 0;
    for case in f.cases.iter().filter(|c| c.init.is_some()) {
        let data = matrix(&f.datasets[&case.data]);
        let fit = params(case)
            .fit(&data, &mut manifam::rng::from_seed(0))
            .unwrap();
        assert_eq!(fit.n_iter, case.result.n_iter, "{}: iterations", case.name);
        assert_eq!(
            fit.converged, case.result.converged,
            "{}: convergence",
            case.name
        );
        assert_relative_eq!(
            fit.mean_log_likelihood,
            case.result.score,
            max_relative = 1e-9
        );
        // A given start keeps the component order.
        let identity: Vec<usize> = (0..case.k).collect();
        assert_params(&fit, &case.result.params, &identity, 1e-7, &case.name);
        checked += 1;
    }
    assert_eq!(checked, 3);
}

#[test]
fn default_start_reaches_scikit_learns_likelihood() {
    let f = fixture();
    let mut checked = 0;
    for case in f.cases.iter().filter(|c| c.init.is_none()) {
        let data = matrix(&f.datasets[&case.data]);
        let fit = params(case)
            .fit(&data, &mut manifam::rng::from_seed(2021))
            .unwrap();
        let sk = case.result.score;
        assert!(
            fit.mean_log_likelihood >= sk - 1e-4,
            "{}: mean log-likelihood {} below scikit-learn's {sk}",
            case.name,
            fit.mean_log_likelihood
        );
        if (fit.mean_log_likelihood - sk).abs() < 1e-4 {
            // The same optimum, reached to within the stopping rule: polishing both results with
            // a tight tolerance (our EM follows scikit-learn's path, see above) meets one point.
            let polish =
                |weights: Vec<f64>, means: Vec<Vec<f64>>, covariances: Vec<DMatrix<f64>>| {
                    let init = GmmInit::Given {
                        weights,
                        means,
                        covariances,
                    };
                    GmmParams {
                        tol: 1e-12,
                        max_iter: 10_000,
                        n_init: 1,
                        init,
                        ..params(case)
                    }
                    .fit(&data, &mut manifam::rng::from_seed(0))
                    .unwrap()
                };
            let ours = polish(
                fit.weights().iter().copied().collect(),
                fit.components()
                    .iter()
                    .map(|g| g.mean().iter().copied().collect())
                    .collect(),
                fit.components().iter().map(|g| g.cov().clone()).collect(),
            );
            let r = &case.result.params;
            let theirs = polish(
                r.weights.clone(),
                r.means.clone(),
                r.covariances.iter().map(|c| matrix(c)).collect(),
            );
            let theirs = Params {
                weights: theirs.weights().iter().copied().collect(),
                means: theirs
                    .components()
                    .iter()
                    .map(|g| g.mean().iter().copied().collect())
                    .collect(),
                covariances: theirs
                    .components()
                    .iter()
                    .map(|g| {
                        g.cov()
                            .row_iter()
                            .map(|row| row.iter().copied().collect())
                            .collect()
                    })
                    .collect(),
            };
            let perm = permutation(&ours, &theirs).expect("components pair up one to one");
            assert_params(&ours, &theirs, &perm, 1e-5, &case.name);
        }
        checked += 1;
    }
    assert_eq!(checked, 3);
}

#[test]
fn one_start_finds_the_optimum_as_often_as_scikit_learn() {
    let f = fixture();
    for case in f.cases.iter().filter(|c| c.init.is_none()) {
        let data = matrix(&f.datasets[&case.data]);
        let best = case.result.score;
        let p = GmmParams {
            n_init: 1,
            ..params(case)
        };
        let runs = case.single_init_scores.len();
        assert_eq!(runs, 20);
        let ours = (0..runs as u64)
            .filter(|&s| {
                p.fit(&data, &mut manifam::rng::from_seed(s))
                    .unwrap()
                    .mean_log_likelihood
                    >= best - 1e-4
            })
            .count();
        let theirs = case
            .single_init_scores
            .iter()
            .filter(|&&s| s >= best - 1e-4)
            .count();
        // Counts out of 20 at a success rate near 0.8 have a standard deviation near 1.8 each, so
        // a shortfall of more than 6 would signal a worse initialisation, not chance.
        assert!(
            ours + 6 >= theirs,
            "{}: {ours}/20 single starts reach the optimum, scikit-learn {theirs}/20",
            case.name
        );
    }
}
