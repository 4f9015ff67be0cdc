//! The success-volume estimate (stage `volume`) against test tasks whose volume is known exactly:
//! its 95 % interval holds the truth, it sees a part of the region the model misses, it is
//! recorded and replayed like every batch, and its parameters are checked.

use manifam::family::Family;
use manifam::pipeline::volume::{estimate_volume, proposal, Part};
use manifam::pipeline::{
    run, NoHooks, PipelineParams, RunHooks, Stage, StreamKey, VolumeMethod, VolumeParams,
};
use manifam::rng::from_seed;
use manifam::stats::GmmParams;
use manifam::testfns::{balls8, basins8, mode_histogram, ring6, KnownAnswer};
use manifam::{Error, Outcome, Task};
use nalgebra::{DMatrix, DVector};
use std::collections::BTreeMap;

/// A family in Ω's coordinates (identity PCA) fitted to exact samples of the region; with
/// `only_mode`, to the samples of that mode alone (a model that misses the others).
fn family_of(task: &dyn KnownAnswer, k: usize, only_mode: Option<usize>, seed: u64) -> Family {
    let mut rng = from_seed(seed);
    let all = task.sample_region(4_000, &mut rng);
    let d = task.space().dim();
    let rows: Vec<usize> = (0..all.nrows())
        .filter(|&i| {
            let theta: Vec<f64> = all.row(i).iter().copied().collect();
            only_mode.is_none_or(|m| task.true_mode(&theta) == Some(m))
        })
        .collect();
    let data = DMatrix::from_fn(rows.len(), d, |i, j| all[(rows[i], j)]);
    let gmm = GmmParams::new(k).fit(&data, &mut rng).unwrap();
    Family {
        names: task.space().names().to_vec(),
        lower: task.space().lower().to_vec(),
        upper: task.space().upper().to_vec(),
        pca_mean: DVector::zeros(d),
        pca_components: DMatrix::identity(d, d),
        explained_variance: DVector::from_element(d, 0.01),
        gmm,
        variance_scale: 0.5,
        success_rate: None,
        squared_distance: None,
        seed,
        task: task.name().into(),
        strategies: Vec::new(),
        volume: None,
    }
}

/// The default parameters with the fitted parts on (`fitted_share = 0.4`) and `evaluations`.
fn params(evaluations: usize) -> VolumeParams {
    VolumeParams {
        evaluations,
        fitted_share: 0.4,
        ..VolumeParams::default()
    }
}

/// The covering method (widened model, uniform share and a part uniform on a covering of the
/// successes; no fitted parts) with `evaluations`.
fn covering_params(evaluations: usize) -> VolumeParams {
    VolumeParams {
        evaluations,
        method: VolumeMethod::Covering,
        ..VolumeParams::default()
    }
}

/// Stand-ins for step 1's successes: exact uniform samples of the region.
fn region_samples(task: &dyn KnownAnswer, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let m = task.sample_region(n, &mut from_seed(seed));
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// On three tasks and ten seeds each, the 95 % interval holds the exact volume at least eight
/// times in ten, it is narrow enough to tell designs apart (half-width under 25 %), and the
/// errors in units of the reported standard error, z = (V̂ − V) / SE, have a mean square near 1
/// over the 30 estimates: an interval narrowed (or widened) by hand fails. Checked for the
/// mixture with fitted parts and for the covering method.
#[test]
fn the_interval_covers_the_exact_volume() {
    for (name, p) in [
        ("mixture", params(10_000)),
        ("covering", covering_params(10_000)),
    ] {
        interval_covers_the_exact_volume(name, &p);
    }
}

fn interval_covers_the_exact_volume(name: &str, p: &VolumeParams) {
    let tasks: Vec<Box<dyn KnownAnswer>> =
        vec![Box::new(ring6()), Box::new(balls8()), Box::new(basins8())];
    let mut z_squares = Vec::new();
    for task in &tasks {
        let family = family_of(task.as_ref(), 5, None, 3);
        let successes = region_samples(task.as_ref(), 1_000, 7);
        let truth = task.success_volume_fraction();
        let mut covered = 0;
        for seed in 1..=10 {
            let v =
                estimate_volume(task.space(), task.as_ref(), &family, &successes, p, seed).unwrap();
            assert_eq!(v.evaluations, 10_000);
            assert!(v.low <= v.fraction && v.fraction <= v.high, "{v:?}");
            assert!(
                v.relative_half_width() < 0.25,
                "{name}, {} seed {seed}: half-width {:.3} of the estimate",
                task.name(),
                v.relative_half_width()
            );
            if v.low <= truth && truth <= v.high {
                covered += 1;
            }
            let se = (v.high - v.fraction) / 1.959_963_984_540_054;
            z_squares.push(((v.fraction - truth) / se).powi(2));
        }
        assert!(
            covered >= 8,
            "{name}, {}: the interval held the truth {truth} in {covered} of 10 seeds",
            task.name()
        );
    }
    let mean = z_squares.iter().sum::<f64>() / z_squares.len() as f64;
    assert!(
        (0.3..2.0).contains(&mean),
        "{name}: mean squared standardised error {mean:.2} over {} estimates, 1 expected",
        z_squares.len()
    );
}

/// On a flat-topped region (`ring6`: an annulus times a slab and a box) the part uniform on a
/// covering of the successes narrows the interval against the widened model alone, on the same
/// model, successes and budget.
#[test]
fn the_covering_narrows_the_interval_on_a_flat_region() {
    let task = ring6();
    let family = family_of(&task, 5, None, 3);
    let successes = region_samples(&task, 1_000, 7);
    let mixture = VolumeParams {
        evaluations: 10_000,
        ..VolumeParams::default()
    };
    let (mut with, mut without) = (0.0, 0.0);
    for seed in 1..=4 {
        let sp = task.space();
        with += estimate_volume(
            sp,
            &task,
            &family,
            &successes,
            &covering_params(10_000),
            seed,
        )
        .unwrap()
        .relative_half_width();
        without += estimate_volume(sp, &task, &family, &successes, &mixture, seed)
            .unwrap()
            .relative_half_width();
    }
    assert!(
        with < 0.8 * without,
        "mean half-width {:.3} with the covering, {:.3} without",
        with / 4.0,
        without / 4.0
    );
}

/// The covering method gives the same estimate bit for bit on one thread or four (its
/// geometric measurement runs in chunks with their own streams).
#[test]
fn the_covering_estimate_is_the_same_on_any_thread_count() {
    let task = balls8();
    let family = family_of(&task, 3, None, 2);
    let successes = region_samples(&task, 600, 9);
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                estimate_volume(
                    task.space(),
                    &task,
                    &family,
                    &successes,
                    &covering_params(2_000),
                    5,
                )
                .unwrap()
            })
    };
    let one = on(1);
    assert_eq!(one, on(4));
    assert!(one.fraction > 0.0);
}

/// With the parts fitted to the region's samples the interval is narrower than with the widened
/// model alone (`fitted_share = 0`), on the same model and budget.
#[test]
fn fitting_to_the_successes_narrows_the_interval() {
    let task = balls8();
    let family = family_of(&task, 5, None, 3);
    let successes = region_samples(&task, 1_000, 7);
    let (mut with, mut without) = (0.0, 0.0);
    for seed in 1..=4 {
        let v = estimate_volume(
            task.space(),
            &task,
            &family,
            &successes,
            &params(10_000),
            seed,
        )
        .unwrap();
        with += v.relative_half_width();
        let off = VolumeParams {
            fitted_share: 0.0,
            ..params(10_000)
        };
        let v = estimate_volume(task.space(), &task, &family, &successes, &off, seed).unwrap();
        without += v.relative_half_width();
    }
    assert!(
        with < 0.9 * without,
        "mean half-width {:.3} with the fitted parts, {:.3} without",
        with / 4.0,
        without / 4.0
    );
}

/// A model of one of `balls8`'s three balls: the uniform share still finds the other two, so
/// the estimate is not the one ball's volume, and over seeds it averages to the whole region.
#[test]
fn a_missed_mode_is_still_counted() {
    let task = balls8();
    let family = family_of(&task, 3, Some(0), 5);
    let pts = family.sample(2_000, None, &mut from_seed(1)).unwrap();
    assert!(
        mode_histogram(&task, &pts)[1] < 0.01,
        "the model was meant to miss mode 1"
    );
    let truth = task.success_volume_fraction();
    let one_ball = truth * task.mode_shares()[0];
    let mut sum = 0.0;
    let seeds = 8;
    for seed in 1..=seeds {
        let v = estimate_volume(task.space(), &task, &family, &[], &params(20_000), seed).unwrap();
        sum += v.fraction;
        assert!(
            v.high > one_ball,
            "seed {seed}: {v:?} sees only the modelled ball"
        );
    }
    let mean = sum / seeds as f64;
    assert!(
        (mean - truth).abs() < 0.25 * truth,
        "mean estimate {mean} over {seeds} seeds, exact volume {truth}"
    );
}

/// The proposal allocates the uniform share exactly, gives the fitted parts theirs, and its
/// density integrates the uniform part to α: q(θ) ≥ α / |Ω| at every θ of Ω.
#[test]
fn the_proposal_is_defensive() {
    let task = ring6();
    let family = family_of(&task, 3, None, 1);
    let p = params(1_000);
    let successes = region_samples(&task, 1_000, 7);
    let q = proposal(task.space(), &family, &successes, &p).unwrap();
    assert_eq!(q.n(), 1_000);
    assert!(matches!(q.parts()[0], Part::Uniform));
    assert_eq!(q.counts()[0], 300);
    assert_eq!(q.uniform_draws(), 300);
    let widened = q
        .parts()
        .iter()
        .filter(|p| matches!(p, Part::Gaussian(_)))
        .count();
    assert!(widened >= 3 * p.scales.len(), "{widened} Gaussians");
    // The widened model's parts come first, then those fitted to the successes (largest
    // remainders move at most one draw per part).
    let fitted: usize = q.counts()[1 + 3 * p.scales.len()..].iter().sum();
    let slack = q.parts().len();
    assert!(
        fitted.abs_diff(400) <= slack,
        "{fitted} fitted draws, 400 expected"
    );
    let floor = (p.uniform_share / task.space().volume()).ln();
    let mut rng = from_seed(2);
    for j in 0..q.n() {
        let theta = q.draw(j, &mut rng);
        if task.space().contains(&theta) {
            assert!(q.log_density(&theta) >= floor - 1e-12);
            assert!(q.weight(&theta, true) <= 1.0 / p.uniform_share + 1e-9);
        }
    }
}

#[derive(Default)]
struct Store {
    batches: BTreeMap<StreamKeyOrd, Vec<Outcome>>,
    evaluated: u64,
}
type StreamKeyOrd = (u64, u64, u64, u64, u64);
fn ord(k: &StreamKey) -> StreamKeyOrd {
    (k.stage, k.m, k.k, k.iteration, k.batch)
}
impl RunHooks for Store {
    fn replay(&mut self, key: &StreamKey, _: &[Vec<f64>]) -> manifam::Result<Option<Vec<Outcome>>> {
        Ok(self.batches.get(&ord(key)).cloned())
    }
    fn record(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
        out: &[Outcome],
    ) -> manifam::Result<()> {
        self.evaluated += thetas.len() as u64;
        self.batches.insert(ord(key), out.to_vec());
        Ok(())
    }
}

/// A run estimates the volume after selection, writes it into the model, spends exactly the
/// budget in stage `volume`, and a second run over the same store replays it without evaluating.
#[test]
fn a_run_records_and_replays_its_volume() {
    for method in [VolumeMethod::Mixture, VolumeMethod::Covering] {
        let mut params = PipelineParams::quick();
        params.volume.method = method;
        records_and_replays(&params);
    }
}

fn records_and_replays(params: &PipelineParams) {
    let task = ring6();
    let params = params.clone();
    let mut store = Store::default();
    let first = run(task.space(), &task, &params, 4, task.name(), &mut store).unwrap();
    let v = first
        .volume
        .expect("the quick settings estimate the volume");
    assert_eq!(v.evaluations, params.volume.evaluations as u64);
    let stage = &first.stages[Stage::Volume as usize];
    assert_eq!(stage.stage, Stage::Volume);
    assert_eq!(stage.evaluations, v.evaluations);
    assert_eq!(first.model_candidate().unwrap().family.volume, Some(v));
    assert!(store.batches.keys().any(|k| k.0 == Stage::Volume as u64));
    let evaluated = store.evaluated;
    let again = run(task.space(), &task, &params, 4, task.name(), &mut store).unwrap();
    assert_eq!(store.evaluated, evaluated, "the replay evaluated again");
    assert_eq!(again.volume, first.volume);
    let off = PipelineParams {
        volume: VolumeParams {
            evaluations: 0,
            ..VolumeParams::default()
        },
        ..PipelineParams::quick()
    };
    let none = run(task.space(), &task, &off, 4, task.name(), &mut NoHooks).unwrap();
    assert_eq!(none.volume, None);
    assert_eq!(none.stages[Stage::Volume as usize].evaluations, 0);
}

/// Every rejected value of `[pipeline.volume]` names its key.
#[test]
fn bad_volume_parameters_are_refused_by_name() {
    let d = ring6().space().dim();
    for (bad, key) in [
        (
            VolumeParams {
                uniform_share: 0.0,
                ..VolumeParams::default()
            },
            "uniform_share",
        ),
        (
            VolumeParams {
                uniform_share: 1.0,
                ..VolumeParams::default()
            },
            "uniform_share",
        ),
        (
            VolumeParams {
                fitted_share: 0.7,
                ..VolumeParams::default()
            },
            "fitted_share",
        ),
        (
            VolumeParams {
                covering_share: 0.0,
                ..VolumeParams::default()
            },
            "covering_share",
        ),
        (
            VolumeParams {
                covering_share: 0.7,
                method: VolumeMethod::Covering,
                ..VolumeParams::default()
            },
            "covering_share",
        ),
        (
            VolumeParams {
                scales: vec![],
                ..VolumeParams::default()
            },
            "scales",
        ),
        (
            VolumeParams {
                scales: vec![2.0, -1.0],
                ..VolumeParams::default()
            },
            "scales",
        ),
        (
            VolumeParams {
                evaluations: 20,
                ..VolumeParams::default()
            },
            "evaluations",
        ),
    ] {
        let p = PipelineParams {
            volume: bad,
            ..PipelineParams::default()
        };
        match p.validate(d) {
            Err(Error::Invalid { what, .. }) => assert_eq!(what, format!("pipeline.volume.{key}")),
            other => panic!("{key}: {other:?}"),
        }
    }
    let toml_like: Result<PipelineParams, _> =
        serde_json::from_str(r#"{"volume": {"evaluations": 5000, "budget": 3}}"#);
    assert!(toml_like.unwrap_err().to_string().contains("budget"));
    let method: Result<PipelineParams, _> =
        serde_json::from_str(r#"{"volume": {"method": "balls"}}"#);
    let message = method.unwrap_err().to_string();
    assert!(
        message.contains("mixture") && message.contains("covering"),
        "{message}"
    );
}
