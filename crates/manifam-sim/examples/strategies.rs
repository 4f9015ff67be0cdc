//! What the default variant's per-strategy variance search does with each Gaussian of every
//! candidate on a rotation task: its probes (r: success rate, from the run log), whether it was
//! kept, split or pruned, where its centre lies in the θ[6]–θ[7] slice (docs/hand2d.md's
//! regions: 0 conventional, 1 top right, 2 far left, 3 elsewhere), whether the centre itself
//! and small boxes around it (±0.5 % and ±2 % of Ω's widths, 40 θ each) succeed, and the regions
//! of its first probe's samples. The centre is the mean of its last probe's samples.
//!
//! `cargo run --release -p manifam-sim --example strategies -- a SEED CACHE`
//!
//! CACHE is a JSON Lines file of evaluated batches (created if missing): a second run replays
//! every batch whose key and θ are unchanged, so only what a change of the method touches is
//! simulated again.
#![allow(clippy::type_complexity)]

use manifam::evaluator::Outcome;
use manifam::pipeline::{run, Event, PipelineParams, RunHooks, StreamKey};
use manifam::{Evaluator, Task};
use manifam_sim::hand2d::Hand2d;
use std::collections::BTreeMap;
use std::io::Write;
use std::sync::Arc;

mod common;

fn region(theta: &[f64]) -> usize {
    let (x, y) = (theta[6], theta[7]);
    if x > -0.030 && y < 0.065 {
        0
    } else if x > 0.012 && y > 0.090 {
        1
    } else if x < -0.060 {
        2
    } else {
        3
    }
}

fn hash(thetas: &[Vec<f64>]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for t in thetas {
        for v in t {
            h ^= v.to_bits();
            h = h.wrapping_mul(0x100000001b3);
        }
    }
    h
}

type K = (u64, u64, u64, u64, u64);
struct Hooks {
    cache: BTreeMap<(K, u64), Vec<Outcome>>,
    out: std::fs::File,
    vs: BTreeMap<(u64, u64, u64), Vec<(Vec<f64>, bool)>>,
    msgs: Vec<String>,
}
fn k(key: &StreamKey) -> K {
    (key.stage, key.m, key.k, key.iteration, key.batch)
}
impl RunHooks for Hooks {
    fn replay(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
    ) -> manifam::Result<Option<Vec<Outcome>>> {
        Ok(self.cache.get(&(k(key), hash(thetas))).cloned())
    }
    fn record(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[Outcome],
    ) -> manifam::Result<()> {
        let line = serde_json::json!({"k": k(key), "h": hash(thetas), "o": outcomes});
        writeln!(self.out, "{line}").unwrap();
        self.note(key, thetas, outcomes);
        Ok(())
    }
    fn event(&mut self, e: &Event) {
        if let Event::Message(m) = e {
            self.msgs.push(m.clone());
        }
    }
}
impl Hooks {
    fn note(&mut self, key: &StreamKey, thetas: &[Vec<f64>], outcomes: &[Outcome]) {
        if key.stage == 3 {
            let e = self.vs.entry((key.m, key.k, key.iteration)).or_default();
            e.extend(
                thetas
                    .iter()
                    .cloned()
                    .zip(outcomes.iter().map(|o| o.success)),
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let letter = args[1].clone();
    let seed: u64 = args[2].parse().unwrap();
    let path = &args[3];
    let mut cache = BTreeMap::new();
    if let Ok(text) = std::fs::read_to_string(path) {
        for l in text.lines() {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let kk: K = serde_json::from_value(v["k"].clone()).unwrap();
            let h: u64 = serde_json::from_value(v["h"].clone()).unwrap();
            let o: Vec<Outcome> = serde_json::from_value(v["o"].clone()).unwrap();
            cache.insert((kk, h), o);
        }
    }
    let out = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .unwrap();
    let hand = Arc::new(Hand2d::new(common::hand_params_from_env()).expect("hand settles"));
    let task = common::paper_task(hand, &letter);
    let mut hooks = Hooks {
        cache,
        out,
        vs: BTreeMap::new(),
        msgs: Vec::new(),
    };
    // Replayed batches are not recorded: note them too.
    struct Wrap<'a>(&'a mut Hooks);
    impl RunHooks for Wrap<'_> {
        fn replay(
            &mut self,
            key: &StreamKey,
            thetas: &[Vec<f64>],
        ) -> manifam::Result<Option<Vec<Outcome>>> {
            let r = self.0.replay(key, thetas)?;
            if let Some(o) = &r {
                self.0.note(key, thetas, o);
            }
            Ok(r)
        }
        fn record(
            &mut self,
            key: &StreamKey,
            thetas: &[Vec<f64>],
            outcomes: &[Outcome],
        ) -> manifam::Result<()> {
            self.0.record(key, thetas, outcomes)
        }
        fn event(&mut self, e: &Event) {
            self.0.event(e)
        }
    }
    let params = PipelineParams::default();
    let res = run(
        task.space(),
        &task,
        &params,
        seed,
        task.name(),
        &mut Wrap(&mut hooks),
    )
    .unwrap();
    for m in &hooks.msgs {
        println!("{m}");
    }
    let widths = task.space().widths();
    for c in &res.candidates {
        println!(
            "candidate m={} k={} r={:.3} rate={:.3} ll={:?} kept {}",
            c.m,
            c.k,
            c.r,
            c.success_rate,
            c.log_likelihood,
            c.family.gmm.k()
        );
        // Parse the strategy log of this candidate.
        let Some(log) = hooks
            .msgs
            .iter()
            .find(|m| m.starts_with(&format!("per-strategy scales of m = {}, k = {} ", c.m, c.k)))
        else {
            continue;
        };
        // (is a half, probes, kept)
        let hist: Vec<(bool, Vec<(f64, f64)>, bool)> = log
            .lines()
            .skip(1)
            .map(|l| {
                let half = l.trim_start().starts_with("half");
                let body = if l.contains("(weight") {
                    l.split("): ").nth(1).unwrap()
                } else {
                    l.split_once(": ").unwrap().1
                };
                let (probes, end) = body.rsplit_once("; ").unwrap();
                let ps = probes
                    .split(", ")
                    .map(|p| {
                        let (a, b) = p.split_once(": ").unwrap();
                        (a.parse().unwrap(), b.parse().unwrap())
                    })
                    .collect();
                (half, ps, end.starts_with("kept"))
            })
            .collect();
        let kk = hist.len();
        let mut per_strat: Vec<Vec<Vec<(Vec<f64>, bool)>>> = vec![vec![]; kk];
        for pass in [false, true] {
            let ids: Vec<usize> = (0..kk).filter(|&i| hist[i].0 == pass).collect();
            let rounds = ids.iter().map(|&i| hist[i].1.len()).max().unwrap_or(0);
            for t in 0..rounds {
                let live: Vec<usize> = ids
                    .iter()
                    .copied()
                    .filter(|&i| hist[i].1.len() > t)
                    .collect();
                let per = (400 / live.len()).max(40);
                let it = if pass { 8 + t } else { t } as u64;
                let batch = &hooks.vs[&(c.m as u64, c.k as u64, it)];
                for (slot, &s) in live.iter().enumerate() {
                    per_strat[s].push(batch[slot * per..(slot + 1) * per].to_vec());
                }
            }
        }
        for s in 0..kk {
            let last = per_strat[s].last().unwrap();
            let d = last[0].0.len();
            let centre: Vec<f64> = (0..d)
                .map(|j| last.iter().map(|x| x.0[j]).sum::<f64>() / last.len() as f64)
                .collect();
            let first = &per_strat[s][0];
            let mut reg = [0usize; 4];
            let mut reg_ok = [0usize; 4];
            for (t, ok) in first {
                reg[region(t)] += 1;
                if *ok {
                    reg_ok[region(t)] += 1;
                }
            }
            let at_centre = task.evaluate(&centre).success;
            // small isotropic ball around the estimated centre, 0.5 % and 2 % of widths
            let mut rng = manifam::rng::from_seed(7 + s as u64);
            let mut ball = |f: f64| {
                use rand::Rng as _;
                let pts: Vec<Vec<f64>> = (0..40)
                    .map(|_| {
                        centre
                            .iter()
                            .zip(&widths)
                            .map(|(c, w)| c + f * w * (2.0 * rng.random::<f64>() - 1.0))
                            .collect()
                    })
                    .collect();
                pts.iter()
                    .filter(|p| task.space().contains(p) && task.evaluate(p).success)
                    .count() as f64
                    / 40.0
            };
            let (b1, b2) = (ball(0.005), ball(0.02));
            let what = if hist[s].0 { "half " } else { "" };
            let end = if hist[s].2 { "kept" } else { "PRUNED" };
            println!("  strategy {s}: {what}{end} probes {:?}; centre region {} (pl4 = {:.3}, {:.3}), centre succeeds {at_centre}, ball 0.5%: {b1:.2}, 2%: {b2:.2}; r=1 samples by region {:?} ok {:?}",
                hist[s].1, region(&centre), centre[6], centre[7], reg, reg_ok);
        }
    }
    println!("best {:?} evaluations {}", res.best, res.evaluations);
}
