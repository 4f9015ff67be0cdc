//! How often 40 000 stratified θ (four Latin hypercubes of 10 000, or one scrambled Sobol
//! sequence) fall in each mode of `balls8`, `basins8` and `annulus10`: mean and standard
//! deviation of the hit count over 200 designs, and how many designs missed the mode entirely.
//!
//! `cargo run -p manifam --release --example stratified_hits`
use manifam::space::latin_hypercube;
use manifam::testfns::builtin_known;
use rand::Rng as _;
fn main() {
    let tasks = builtin_known();
    for name in ["balls8", "basins8", "annulus10"] {
        let task = tasks.iter().find(|t| t.name() == name).unwrap();
        let d = task.space().dim();
        let nm = task.n_modes();
        for design in ["lhs", "sobol"] {
            let mut miss = vec![0usize; nm];
            let mut sumsq = vec![0.0; nm];
            let mut sum = vec![0.0; nm];
            let seeds = 200;
            for seed in 0..seeds {
                let mut rng = manifam::rng::from_seed(seed);
                let scramble: u32 = rng.random();
                let mut counts = vec![0usize; nm];
                for b in 0..4 {
                    let u: Vec<Vec<f64>> = match design {
                        "lhs" => latin_hypercube(10_000, d, &mut rng),
                        _ => (b * 10_000..(b + 1) * 10_000)
                            .map(|i| {
                                (0..d)
                                    .map(|j| {
                                        sobol_burley::sample(i as u32, j as u32, scramble) as f64
                                    })
                                    .collect()
                            })
                            .collect(),
                    };
                    for x in &u {
                        let t = task.space().from_unit(x);
                        if let Some(m) = task.true_mode(&t) {
                            counts[m] += 1;
                        }
                    }
                }
                for m in 0..nm {
                    if counts[m] == 0 {
                        miss[m] += 1;
                    }
                    sum[m] += counts[m] as f64;
                    sumsq[m] += (counts[m] * counts[m]) as f64;
                }
            }
            let n = seeds as f64;
            let stats: Vec<String> = (0..nm)
                .map(|m| {
                    let mu = sum[m] / n;
                    format!(
                        "mean {:.1} sd {:.2} miss {}",
                        mu,
                        (sumsq[m] / n - mu * mu).sqrt(),
                        miss[m]
                    )
                })
                .collect();
            println!("{name} {design}: {}", stats.join(" | "));
        }
    }
}
