//! Runs `rotate3d` rollouts of uniform θ on one thread, for profiling and timing, and
//! optionally compares their outcomes with a reference setting of the scene.
//!
//! `cargo run --release -p manifam-sim --example profile_rollouts3d -- [N] [SEED] [KEY=VALUE ...]`
//!
//! Keys set the scene (`dt`, `segments`, `sweeps`, `tol`, `stop` = 0/1, `hold`, `ramp`);
//! keys prefixed with
//! `ref.` set a reference scene (defaults: the scene's own) whose outcomes are compared:
//! label flips and the median and largest |Δangle|. Example: `40 1 ref.tol=0 ref.stop=0`.
//! `save=FILE` writes each θ's label, angle (degrees) and axis to FILE; `against=FILE` compares
//! the outcomes with such a file written by another build (the same N and SEED), so a change of
//! the code can be checked the way `ref.` checks a change of the settings.
use manifam_sim::hand3d::scene::{Hand3d, SceneParams};
use manifam_sim::tasks3d::Rotate3d;
use rand::Rng as _;
use std::sync::Arc;

fn set(p: &mut SceneParams, key: &str, value: &str) {
    let v: f64 = value.parse().expect("numeric value");
    match key {
        "dt" => p.dt = v,
        "segments" => p.segments = v as usize,
        "sweeps" => p.sweeps = v as usize,
        "tol" => p.solver_tolerance = v,
        "stop" => p.stop_at_rest = v != 0.0,
        "hold" => p.hold_time = v,
        "ramp" => p.ramp_time = v,
        _ => panic!("unknown key {key}"),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(40);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2021);
    let mut p = SceneParams::default();
    let mut r = SceneParams::default();
    let mut compare = false;
    let (mut save, mut against) = (None, None);
    for kv in args.iter().skip(3) {
        let (k, v) = kv.split_once('=').expect("KEY=VALUE");
        if k == "save" {
            save = Some(v.to_string());
        } else if k == "against" {
            against = Some(v.to_string());
        } else if let Some(k) = k.strip_prefix("ref.") {
            set(&mut r, k, v);
            compare = true;
        } else {
            set(&mut p, k, v);
        }
    }
    let t_build = std::time::Instant::now();
    let task = Rotate3d::new("rotate3d", Arc::new(Hand3d::new(p).unwrap()), (18.0, 36.0)).unwrap();
    let build = t_build.elapsed().as_secs_f64();
    let space = manifam::Task::space(&task).clone();
    let mut rng = manifam::rng::from_seed(seed);
    let thetas: Vec<Vec<f64>> = (0..n)
        .map(|_| space.from_unit(&(0..9).map(|_| rng.random::<f64>()).collect::<Vec<_>>()))
        .collect();
    let t0 = std::time::Instant::now();
    let mut successes = 0;
    let mut steps = 0;
    let mut sweeps = 0;
    let mut out = Vec::new();
    for t in &thetas {
        let (o, r) = task.record(t, None);
        successes += usize::from(o.success);
        steps += r.steps;
        sweeps += r.sweeps;
        out.push((o.label, r.angle_deg, r.axis));
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "scene built in {build:.3} s; {n} rollouts in {dt:.3} s: {:.1} rollouts/s, {successes} successes, {:.0} steps per rollout, {:.2} sweeps per step, {:.2} µs per step",
        n as f64 / dt,
        steps as f64 / n as f64,
        sweeps as f64 / steps as f64,
        dt * 1e6 / steps as f64
    );
    if let Some(path) = save {
        let text: String = out
            .iter()
            .map(|(l, a, x)| format!("{l:?} {a:.17e} {:.17e} {:.17e} {:.17e}\n", x.x, x.y, x.z))
            .collect();
        std::fs::write(&path, text).expect("writable save file");
    }
    if let Some(path) = against {
        let text = std::fs::read_to_string(&path).expect("readable file of outcomes");
        let theirs: Vec<(String, f64)> = text
            .lines()
            .map(|l| {
                let mut it = l.split_whitespace();
                let label = it.next().expect("a label").to_string();
                (
                    label,
                    it.next().expect("an angle").parse().expect("an angle"),
                )
            })
            .collect();
        assert_eq!(theirs.len(), n, "{path} holds another number of θ");
        let mut flips = 0;
        let mut d = Vec::new();
        let mut same = 0;
        for ((label, angle, _), (l2, a2)) in out.iter().zip(&theirs) {
            flips += usize::from(format!("{label:?}") != *l2);
            same += usize::from(angle.to_bits() == a2.to_bits());
            d.push((angle - a2).abs());
        }
        d.sort_by(f64::total_cmp);
        println!(
            "against {path}: {flips} label changes of {n}; {same} angles bit-identical; |Δangle| median {:.6}°, 90 % {:.6}°, max {:.6}°",
            d[n / 2],
            d[(9 * n) / 10],
            d[n - 1]
        );
    }
    if compare {
        let rt =
            Rotate3d::new("rotate3d", Arc::new(Hand3d::new(r).unwrap()), (18.0, 36.0)).unwrap();
        let mut flips = 0;
        let mut d = Vec::new();
        let mut rs = 0;
        for (t, (label, angle, _)) in thetas.iter().zip(&out) {
            let (o, r) = rt.record(t, None);
            rs += usize::from(o.success);
            flips += usize::from(o.label != *label);
            d.push((r.angle_deg - angle).abs());
        }
        d.sort_by(f64::total_cmp);
        println!(
            "reference: {rs} successes; {flips} label changes of {n}; |Δangle| median {:.4}°, 90 % {:.4}°, max {:.4}°",
            d[n / 2],
            d[(9 * n) / 10],
            d[n - 1]
        );
    }
}
