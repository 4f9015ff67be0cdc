//! Does the successful region of `rotate3d` go on past Ω's upper bounds? Reads the successes
//! of a run (`samples.csv` of `manifam run rotate3d`), and for every dimension:
//!
//! 1. the share of the successes in the outer 2.5 % of its range at each end, over the run's
//!    stratified (uniform) θ alone and over all its θ (the models' samples lean on where the
//!    models are, so only the first is an unbiased edge check);
//! 2. for up to `MAX` successes lying in the 2.5 % band of that dimension next to a bound, the
//!    same θ with that one coordinate pushed past the bound to each of `EXT` (mm; above the
//!    upper bound for the upper band, below 0 for the lower one, i.e. line paid out), rolled out
//!    directly (the task refuses θ outside Ω; the hand does not): if most still succeed, the
//!    region goes on past the bound and Ω cuts it off; if they fail, the bound is not what
//!    limits them. Beside
//!    each count, the median change of the score (−|angle − the range's middle|, degrees) from
//!    the recorded one: near 0 when the pushed tendon no longer moves the cuboid.
//!
//! `cargo run --release -p manifam-sim --example omega3d_edge -- SAMPLES.csv [MAX] [EXT,...]`
//!
//! Defaults: MAX = 20, EXT = -1,-3,22,25,30 (mm). Rollouts run in parallel over θ.
use manifam::Task;
use manifam_sim::tasks3d::{default_hand3d, Rotate3d};
use rayon::prelude::*;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .expect("usage: omega3d_edge SAMPLES.csv [MAX] [EXT,...]");
    let max: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let ext: Vec<f64> = args
        .get(3)
        .map(|s| {
            s.split(',')
                .map(|x| x.parse::<f64>().expect("EXT in mm") * 1e-3)
                .collect()
        })
        .unwrap_or_else(|| vec![-0.001, -0.003, 0.022, 0.025, 0.030]);
    let task = Rotate3d::paper_tasks(default_hand3d())
        .into_iter()
        .next()
        .expect("rotate3d");
    let space = task.space().clone();
    let d = space.dim();
    let text = std::fs::read_to_string(path).expect("readable samples.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("samples.csv has no column {name}"))
    };
    let (c_stage, c_success, c_score) = (col("stage"), col("success"), col("score"));
    let c_theta: Vec<usize> = space.names().iter().map(|n| col(n)).collect();
    let mut all = Vec::new();
    let mut stratified = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f[c_success] != "true" && f[c_success] != "1" {
            continue;
        }
        let theta: Vec<f64> = c_theta.iter().map(|&c| f[c].parse().unwrap()).collect();
        let score: f64 = f[c_score].parse().expect("a success has a score");
        if f[c_stage] == "stratified" {
            stratified.push(theta.clone());
        }
        all.push((theta, score));
    }
    println!(
        "{path}: {} successes, {} of them stratified",
        all.len(),
        stratified.len()
    );
    println!(
        "dim    stratified low/high  share   all low/high  share   pushed past the bound: successes / tried (median |Δscore|) at {:?} mm",
        ext.iter().map(|x| x * 1e3).collect::<Vec<_>>()
    );
    for j in 0..d {
        let (lo, hi) = (space.lower()[j], space.upper()[j]);
        let band = 0.025 * (hi - lo);
        let count = |set: &[Vec<f64>]| {
            let low = set.iter().filter(|t| t[j] < lo + band).count();
            let high = set.iter().filter(|t| t[j] > hi - band).count();
            (low, high, (low + high) as f64 / set.len().max(1) as f64)
        };
        let (sl, sh, ss) = count(&stratified);
        let thetas: Vec<Vec<f64>> = all.iter().map(|(t, _)| t.clone()).collect();
        let (al, ah, as_) = count(&thetas);
        let pushed: Vec<String> = ext
            .iter()
            .map(|&x| {
                // A value past the upper bound moves the upper band's successes, one below the
                // lower bound (a motor paying out line) the lower band's.
                let in_band = |t: &Vec<f64>| {
                    if x > hi {
                        t[j] > hi - band
                    } else {
                        t[j] < lo + band
                    }
                };
                let edge: Vec<&(Vec<f64>, f64)> =
                    all.iter().filter(|(t, _)| in_band(t)).take(max).collect();
                let runs: Vec<(bool, f64)> = edge
                    .par_iter()
                    .map(|(t, score)| {
                        let mut t = t.clone();
                        t[j] = x;
                        let o = task.record(&t, None).0;
                        (o.success, (o.score.unwrap_or(f64::NAN) - score).abs())
                    })
                    .collect();
                let ok = runs.iter().filter(|r| r.0).count();
                let mut shifts: Vec<f64> = runs.iter().map(|r| r.1).collect();
                shifts.sort_by(f64::total_cmp);
                let median = shifts.get(shifts.len() / 2).copied().unwrap_or(f64::NAN);
                format!("{ok}/{} ({median:.2}°)", edge.len())
            })
            .collect();
        println!(
            "{:5}  {sl:10}/{sh:<5}  {:5.1} %  {al:7}/{ah:<5}  {:5.1} %   {}",
            space.names()[j],
            100.0 * ss,
            100.0 * as_,
            pushed.join("  ")
        );
    }
}
