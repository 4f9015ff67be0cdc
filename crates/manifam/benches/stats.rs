//! Benchmarks of the statistics: GMM fit (k = 7) and PCA on 20,000 × 13 points, and both
//! downsamplers choosing 2,000 of 30,000 × 16 points.
//!
//! `cargo bench -p manifam --bench stats`. The GMM/PCA data are a seeded 7-component mixture,
//! unless `MANIFAM_BENCH_STATS_DATA` names a text file (first line `n d`, then one sample per
//! line) — `scripts/bench_stats_vs_sklearn.py` writes one and times scikit-learn on the same file.

use manifam::stats::{Downsampler, Gaussian, Gmm, GmmInit, GmmParams, Pca};
use nalgebra::{DMatrix, DVector};
use rand::Rng as _;
use std::sync::OnceLock;

const K: usize = 7;

fn main() {
    divan::main();
    print_iterations();
}

/// A 7-component mixture in 13 dimensions with random means and rotated covariances.
fn synthetic(n: usize, d: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = manifam::rng::from_seed(seed);
    let comps: Vec<Gaussian> = (0..K)
        .map(|_| {
            let mean = DVector::from_fn(d, |_, _| rng.random_range(-6.0..6.0));
            let a = DMatrix::from_fn(d, d, |_, _| rng.random_range(-1.0..1.0));
            let cov = &a * a.transpose() + DMatrix::identity(d, d) * 0.1;
            Gaussian::new(mean, cov).unwrap()
        })
        .collect();
    let gmm = Gmm::new(vec![1.0 / K as f64; K], comps).unwrap();
    gmm.sample(n, 1.0, &mut rng).0
}

fn read(path: &str) -> DMatrix<f64> {
    let text = std::fs::read_to_string(path).expect("readable benchmark data");
    let mut lines = text.lines();
    let head: Vec<usize> = lines
        .next()
        .unwrap()
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let (n, d) = (head[0], head[1]);
    let values: Vec<f64> = lines
        .flat_map(|l| l.split_whitespace().map(|v| v.parse::<f64>().unwrap()))
        .collect();
    assert_eq!(
        values.len(),
        n * d,
        "benchmark data: expected {n} × {d} values"
    );
    DMatrix::from_row_slice(n, d, &values)
}

/// The 20,000 × 13 GMM/PCA data, built once outside the timed closures.
fn data() -> &'static DMatrix<f64> {
    static DATA: OnceLock<DMatrix<f64>> = OnceLock::new();
    DATA.get_or_init(|| match std::env::var("MANIFAM_BENCH_STATS_DATA") {
        Ok(path) => read(&path),
        Err(_) => synthetic(20_000, 13, 1),
    })
}

/// A deterministic start both implementations can build: equal weights, means at rows
/// i·n/k, every covariance the covariance of all the data.
fn given_start(data: &DMatrix<f64>) -> GmmInit {
    let n = data.nrows();
    let cov = Gaussian::fit(data, 0.0).unwrap().cov().clone();
    GmmInit::Given {
        weights: vec![1.0 / K as f64; K],
        means: (0..K)
            .map(|i| data.row(i * n / K).iter().copied().collect())
            .collect(),
        covariances: vec![cov; K],
    }
}

/// EM iteration counts of the timed fits, printed after the run so timings can be read per iteration.
static ITERS: std::sync::Mutex<Vec<(&'static str, usize)>> = std::sync::Mutex::new(Vec::new());

fn report(name: &'static str, g: &Gmm) {
    ITERS.lock().unwrap().push((name, g.n_iter));
}

fn print_iterations() {
    let all = ITERS.lock().unwrap();
    for name in ["gmm_fit_kmeans", "gmm_fit_given"] {
        let mut v: Vec<usize> = all
            .iter()
            .filter(|(n, _)| *n == name)
            .map(|&(_, i)| i)
            .collect();
        if v.is_empty() {
            continue;
        }
        v.sort();
        eprintln!(
            "{name}: n_iter = {} (median of {} fits, range {}..={})",
            v[v.len() / 2],
            v.len(),
            v[0],
            v[v.len() - 1]
        );
    }
}

#[divan::bench(
    name = "gmm_fit_kmeans_20000x13_k7",
    sample_count = 10,
    sample_size = 1
)]
fn gmm_fit_kmeans(b: divan::Bencher) {
    let x = data();
    let params = GmmParams::new(K);
    let mut seed = 0;
    b.bench_local(|| {
        seed += 1;
        let g = params.fit(x, &mut manifam::rng::from_seed(seed)).unwrap();
        report("gmm_fit_kmeans", &g);
        g
    });
}

#[divan::bench(name = "gmm_fit_given_20000x13_k7", sample_count = 10, sample_size = 1)]
fn gmm_fit_given(b: divan::Bencher) {
    let x = data();
    let params = GmmParams {
        init: given_start(x),
        ..GmmParams::new(K)
    };
    b.bench_local(|| {
        let g = params.fit(x, &mut manifam::rng::from_seed(0)).unwrap();
        report("gmm_fit_given", &g);
        g
    });
}

#[divan::bench(name = "gmm_log_density_20000x13_k7", sample_count = 20)]
fn gmm_log_density(b: divan::Bencher) {
    let x = data();
    let g = GmmParams::new(K)
        .fit(x, &mut manifam::rng::from_seed(1))
        .unwrap();
    b.bench_local(|| g.log_density_rows(x));
}

#[divan::bench(name = "pca_fit_20000x13", sample_count = 20)]
fn pca_fit(b: divan::Bencher) {
    let x = data();
    b.bench_local(|| Pca::fit(x).unwrap());
}

fn downsample_data() -> &'static DMatrix<f64> {
    static DATA: OnceLock<DMatrix<f64>> = OnceLock::new();
    DATA.get_or_init(|| synthetic(30_000, 16, 2))
}

#[divan::bench(
    name = "downsample_max_std_30000x16_to_2000",
    sample_count = 5,
    sample_size = 1
)]
fn downsample_max_std(b: divan::Bencher) {
    let x = downsample_data();
    b.bench_local(|| Downsampler::MaxStd.select(x, 2000));
}

#[divan::bench(
    name = "downsample_farthest_point_30000x16_to_2000",
    sample_count = 5,
    sample_size = 1
)]
fn downsample_farthest_point(b: divan::Bencher) {
    let x = downsample_data();
    b.bench_local(|| Downsampler::FarthestPoint.select(x, 2000));
}
