//! The pipeline on test tasks with known answers: every mode found, the success target met,
//! bit-identical results whatever the thread count, replay without evaluating, and the failure
//! paths (no success, an unreachable target, θ outside Ω, a panicking evaluator).

use manifam::evaluator::labels;
use manifam::pipeline::{
    run, Event, NoHooks, PipelineParams, RunHooks, RunResult, Stage, StreamKey, Variant,
};
use manifam::rng::from_seed;
use manifam::testfns::{ellipsoids16, mode_histogram, noisy_ring6, regions12, ring6, KnownAnswer};
use manifam::{Error, Evaluator, Outcome, ParamSpace, Task};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};

fn run_task(task: &dyn KnownAnswer, params: &PipelineParams, seed: u64) -> RunResult {
    run(task.space(), task, params, seed, task.name(), &mut NoHooks).unwrap()
}

/// Fresh samples from the winner: every true mode gets ≥ 1 % of them (the coverage criterion's
/// bar; `regions12`'s 4 % mode gets 1.9 % since a fifth of the step-1 successes is held out of
/// the fits), and they succeed at
/// c_succ_rate within ε_succ (plus three binomial standard errors of the check itself; above the
/// band only when r is already at r_max).
fn assert_covers_every_mode(task: &dyn KnownAnswer, params: &PipelineParams, res: &RunResult) {
    let best = res.require_best(params).unwrap();
    let n = 5_000;
    let pts = best.family.sample(n, None, &mut from_seed(12345)).unwrap();
    let hist = mode_histogram(task, &pts);
    for m in 0..task.n_modes() {
        assert!(
            hist[m] >= 0.01,
            "{}: mode {m} gets {:.4} of the samples (m = {}, k = {}): {hist:?}",
            task.name(),
            hist[m],
            best.m,
            best.k
        );
    }
    let rows: Vec<Vec<f64>> = (0..n)
        .map(|i| pts.row(i).iter().copied().collect())
        .collect();
    let rate = rows
        .iter()
        .filter(|t| task.space().contains(t) && task.evaluate(t).success)
        .count() as f64
        / n as f64;
    let (c, eps) = (params.c_succ_rate, params.eps_succ);
    let slack = 3.0 * (c * (1.0 - c) / n as f64).sqrt();
    assert!(
        rate >= c - eps - slack,
        "{}: fresh success rate {rate:.4} below {c} − {eps}",
        task.name()
    );
    assert!(
        rate <= c + eps + slack || best.r >= params.r_max,
        "{}: fresh success rate {rate:.4} above {c} + {eps} at r = {}",
        task.name(),
        best.r
    );
}

#[test]
fn default_finds_every_mode_of_ellipsoids16() {
    let task = ellipsoids16();
    let params = PipelineParams::default();
    let res = run_task(&task, &params, 1);
    assert_covers_every_mode(&task, &params, &res);
}

#[test]
fn default_finds_every_region_of_regions12() {
    let task = regions12();
    let params = PipelineParams::default();
    let res = run_task(&task, &params, 2);
    assert_covers_every_mode(&task, &params, &res);
}

/// Three well-separated boxes in d = 5 holding 73 / 24 / 3 % of the success volume: far enough
/// apart that single linkage in Ω sees three groups.
struct Boxes;
impl Boxes {
    const BOXES: [[(f64, f64); 2]; 3] = [
        [(0.05, 0.41), (0.05, 0.45)],
        [(0.60, 0.72), (0.05, 0.45)],
        [(0.60, 0.66), (0.80, 0.90)],
    ];
    fn mode(theta: &[f64]) -> Option<usize> {
        if theta[2..].iter().any(|v| (v - 0.5).abs() > 0.2) {
            return None;
        }
        Self::BOXES.iter().position(|b| {
            b.iter()
                .zip(theta)
                .all(|(&(lo, hi), &v)| v >= lo && v <= hi)
        })
    }
}
impl Evaluator for Boxes {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        if Self::mode(theta).is_some() {
            Outcome::success()
        } else {
            Outcome::failure("missed")
        }
    }
}

fn box_shares(params: &PipelineParams, seed: u64) -> ([usize; 3], usize, usize) {
    let space = ParamSpace::unit(5).unwrap();
    let res = run(&space, &Boxes, params, seed, "boxes", &mut NoHooks).unwrap();
    let best = res.require_best(params).unwrap();
    let pts = best
        .family
        .sample(5_000, None, &mut from_seed(12345))
        .unwrap();
    let mut hist = [0usize; 3];
    for i in 0..pts.nrows() {
        let row: Vec<f64> = pts.row(i).iter().copied().collect();
        if let Some(m) = Boxes::mode(&row) {
            hist[m] += 1;
        }
    }
    (hist, best.m, best.k)
}

/// At full dimension every box gets at least 1 % of the samples (the coverage criterion). The
/// 3 % box gets 1.7 % (86 of 5 000; 2.7 % with the paper's 1 000 step-1 successes): the chains'
/// steps are sized on the pooled cells, so fewer of them succeed in the narrow box, and the
/// longer step 1 of 2 000 successes (every second chain state) leaves the stratified successes
/// a smaller part of the fit (docs/method.md, "Covering the region").
#[test]
fn a_full_dimension_model_gives_a_small_separate_box_its_share() {
    let params = PipelineParams {
        m_set: vec![5],
        ..PipelineParams::default()
    };
    let (hist, m, k) = box_shares(&params, 1);
    for (b, &h) in hist.iter().enumerate() {
        assert!(
            h >= 50,
            "box {b} gets {h} of 5000 samples (m = {m}, k = {k}): {hist:?}"
        );
    }
}

/// With the default plan: the segment test separates the boxes, so every model keeps the
/// directions between them (m ≥ 2) and the 3 % box keeps at least 1 % of the samples (see
/// above).
#[test]
fn default_gives_a_small_separate_box_its_share() {
    let (hist, m, k) = box_shares(&PipelineParams::default(), 1);
    for (b, &h) in hist.iter().enumerate() {
        assert!(
            h >= 50,
            "box {b} gets {h} of 5000 samples (m = {m}, k = {k}): {hist:?}"
        );
    }
}

#[test]
fn default_covers_the_whole_ring() {
    let task = ring6();
    let params = PipelineParams::default();
    // Seed 0 once left one centre of the ring without triangles, and that fake group cost every
    // candidate its target (SINGLE_LINKS in pipeline/groups.rs).
    for seed in [0, 3] {
        let res = run_task(&task, &params, seed);
        assert_covers_every_mode(&task, &params, &res);
    }
}

#[test]
fn paper_variant_runs_end_to_end() {
    let task = ring6();
    // The quick plan's paper models reach about 0.91 on ring6 (seed 4), short of 0.97.
    let params = PipelineParams {
        variant: Variant::Paper,
        c_succ_rate: 0.9,
        ..PipelineParams::quick()
    };
    let res = run_task(&task, &params, 4);
    assert_eq!(
        res.candidates.len(),
        2,
        "quick plan for d = 6: two m values at one k"
    );
    assert!(res.initial_successes >= params.n_initial());
    for c in &res.candidates {
        assert!(c.m <= 6 && c.k == 5);
        assert!(c.evaluations > 0 && c.refine_iterations >= 1);
    }
    // Only kept candidates are scored, and the winner is the kept one of least SS.
    for c in &res.candidates {
        assert_eq!(c.squared_distance.is_some(), c.discarded.is_none(), "{c:?}");
    }
    let best = res
        .require_best(&params)
        .expect("the paper variant reaches the target");
    let least = res
        .candidates
        .iter()
        .filter_map(|c| c.squared_distance)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(best.squared_distance, Some(least));
    // The paper's algorithm has no segment test.
    let segment = res
        .stages
        .iter()
        .find(|s| s.stage == Stage::SegmentTest)
        .unwrap();
    assert_eq!(segment.evaluations, 0);
}

/// At the first k = 1 every m misses (one Gaussian over a ring has its mean in the hole), so the
/// line search over k runs at the m that came closest, and k = 7 reaches the target there.
#[test]
fn when_no_m_reaches_the_target_the_line_over_k_runs_at_the_closest() {
    let params = PipelineParams {
        variant: Variant::Paper,
        k_set: vec![1, 7],
        k_first: Some(1),
        ..PipelineParams::default()
    };
    let res = run_task(&ring6(), &params, 5);
    let k1 = params.first_k();
    let first_line: Vec<_> = res.candidates.iter().filter(|c| c.k == k1).collect();
    assert!(first_line.len() > 1, "the first line tries several m");
    assert!(
        first_line.iter().all(|c| c.discarded.is_some()),
        "some m passes at k = {k1}"
    );
    let closest = first_line
        .iter()
        .max_by(|a, b| a.success_rate.total_cmp(&b.success_rate))
        .unwrap();
    let others: Vec<_> = res.candidates.iter().filter(|c| c.k != k1).collect();
    assert!(
        !others.is_empty() && others.iter().all(|c| c.m == closest.m),
        "the k line runs at m = {}",
        closest.m
    );
    let best = res.best_candidate().expect("another k reaches the target");
    assert_ne!(best.k, k1);
}

/// The validation batches of every candidate, as the evaluator saw them: (m, k) → iteration →
/// (θ, success) in batch order.
#[derive(Default)]
struct Validations(BTreeMap<(u64, u64), BTreeMap<u64, Batch>>);
type Batch = Vec<(Vec<f64>, bool)>;
impl RunHooks for Validations {
    fn record(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[Outcome],
    ) -> manifam::Result<()> {
        if key.stage == Stage::Validate as u64 {
            let batch = self
                .0
                .entry((key.m, key.k))
                .or_default()
                .entry(key.iteration)
                .or_default();
            batch.extend(
                thetas
                    .iter()
                    .cloned()
                    .zip(outcomes.iter().map(|o| o.success)),
            );
        }
        Ok(())
    }
}

/// Each strategy's counts are the validation batch its candidate hands out (the one whose rate
/// is the candidate's success rate; the default validates up to three scales) split by
/// `Family::strategy_of`, recounted here from what the evaluator was asked.
#[test]
fn every_validated_family_counts_its_strategies_samples() {
    let task = ring6();
    let params = PipelineParams::default();
    let mut seen = Validations::default();
    let res = run(task.space(), &task, &params, 0, task.name(), &mut seen).unwrap();
    let validated: Vec<_> = res
        .candidates
        .iter()
        .filter(|c| !c.family.strategies.is_empty())
        .collect();
    assert!(!validated.is_empty(), "some candidate reached validation");
    for c in validated {
        let f = &c.family;
        let counted: Vec<(usize, usize)> = f
            .strategies
            .iter()
            .map(|t| (t.samples, t.successes))
            .collect();
        let batches = &seen.0[&(c.m as u64, c.k as u64)];
        let handed_out: Vec<&Batch> = batches
            .values()
            .filter(|b| {
                let successes = b.iter().filter(|(_, ok)| *ok).count();
                (successes as f64 / b.len() as f64 - c.success_rate).abs() < 1e-12
            })
            .collect();
        assert!(
            !handed_out.is_empty(),
            "m = {}, k = {}: no validation has the candidate's rate {}",
            c.m,
            c.k,
            c.success_rate
        );
        let recounts: Vec<Vec<(usize, usize)>> = handed_out
            .iter()
            .map(|batch| {
                assert_eq!(batch.len(), params.n_validate);
                let mut expected = vec![(0usize, 0usize); f.k()];
                for (theta, success) in batch.iter() {
                    let e = &mut expected[f.strategy_of(theta)];
                    e.0 += 1;
                    e.1 += usize::from(*success);
                }
                expected
            })
            .collect();
        assert!(
            recounts.contains(&counted),
            "m = {}, k = {}: counted {counted:?}, recounted {recounts:?}",
            c.m,
            c.k
        );
    }
}

fn run_json(res: &RunResult) -> Vec<String> {
    let mut out: Vec<String> = res.candidates.iter().map(|c| c.family.to_json()).collect();
    out.push(format!(
        "{:?}",
        res.test_set.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    ));
    out.push(format!(
        "{:?} {} {}",
        res.best, res.evaluations, res.successes
    ));
    out
}

#[test]
fn same_seed_is_bit_identical_with_one_or_two_threads() {
    let task = ellipsoids16();
    let params = PipelineParams::quick();
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run_task(&task, &params, 7))
    };
    let (a, b) = (on(1), on(2));
    assert!(!a.candidates.is_empty());
    assert_eq!(run_json(&a), run_json(&b));
}

/// Records every batch, or replays them.
#[derive(Default)]
struct Store {
    batches: BTreeMap<StreamKey, (Vec<Vec<f64>>, Vec<Outcome>)>,
    replaying: bool,
    replayed: usize,
}

impl RunHooks for Store {
    fn replay(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
    ) -> manifam::Result<Option<Vec<Outcome>>> {
        if !self.replaying {
            return Ok(None);
        }
        let (stored, outcomes) = self.batches.get(key).expect("every batch was recorded");
        assert_eq!(stored, thetas, "a replayed batch must hold the same θ");
        self.replayed += 1;
        Ok(Some(outcomes.clone()))
    }
    fn record(
        &mut self,
        key: &StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[Outcome],
    ) -> manifam::Result<()> {
        assert!(
            self.batches
                .insert(*key, (thetas.to_vec(), outcomes.to_vec()))
                .is_none(),
            "batch key used twice: {key:?}"
        );
        Ok(())
    }
}

struct MustNotRun(AtomicU64);
impl Evaluator for MustNotRun {
    fn evaluate(&self, _theta: &[f64]) -> Outcome {
        self.0.fetch_add(1, Ordering::Relaxed);
        panic!("the evaluator must not be called when every batch is replayed");
    }
}

#[test]
fn replay_reproduces_the_run_without_evaluating() {
    let task = ring6();
    let params = PipelineParams::quick();
    let mut store = Store::default();
    let first = run(task.space(), &task, &params, 9, task.name(), &mut store).unwrap();
    store.replaying = true;
    let never = MustNotRun(AtomicU64::new(0));
    let second = run(task.space(), &never, &params, 9, task.name(), &mut store).unwrap();
    assert_eq!(never.0.load(Ordering::Relaxed), 0);
    assert_eq!(store.replayed, store.batches.len());
    assert_eq!(run_json(&first), run_json(&second));
}

struct NeverSucceeds;
impl Evaluator for NeverSucceeds {
    fn evaluate(&self, _theta: &[f64]) -> Outcome {
        Outcome::failure("dropped")
    }
}

#[test]
fn no_success_is_an_error_that_says_what_to_change() {
    let space = ParamSpace::unit(3).unwrap();
    let params = PipelineParams {
        n_stratified: 500,
        max_stratified: 1_000,
        ..PipelineParams::quick()
    };
    let e = run(&space, &NeverSucceeds, &params, 1, "never", &mut NoHooks).unwrap_err();
    assert!(matches!(e, Error::TooFewSuccesses { found: 0, .. }), "{e}");
    let text = e.to_string();
    assert!(
        text.contains("no successful sample in 1000") && text.contains("max_stratified"),
        "{text}"
    );
}

#[test]
fn an_unreachable_target_gives_no_best_and_a_clear_error() {
    let task = noisy_ring6();
    let params = PipelineParams::quick();
    let mut events = Vec::new();
    struct Log<'a>(&'a mut Vec<Event>);
    impl RunHooks for Log<'_> {
        fn event(&mut self, e: &Event) {
            self.0.push(e.clone());
        }
    }
    let res = run(
        task.space(),
        &task,
        &params,
        5,
        task.name(),
        &mut Log(&mut events),
    )
    .unwrap();
    assert_eq!(res.best, None);
    assert!(!res.candidates.is_empty() && res.candidates.iter().all(|c| c.discarded.is_some()));
    let seen = res.best_rate_seen();
    assert!(seen > 0.5 && seen < 0.93, "best rate {seen}");
    let text = res.require_best(&params).unwrap_err().to_string();
    assert!(
        text.contains(&format!("{seen:.3}")) && text.contains("c_succ_rate"),
        "{text}"
    );
    let discarded = events
        .iter()
        .filter(|e| {
            matches!(
                e,
                Event::CandidateFinished {
                    discarded: Some(_),
                    ..
                }
            )
        })
        .count();
    assert_eq!(discarded, res.candidates.len());
}

/// Succeeds near the lower edge of θ₀ (so Gaussians spill out of Ω); panics for θ₁ > 0.97;
/// asserts it never sees a θ outside Ω.
struct Edge(ParamSpace);
impl Evaluator for Edge {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        assert!(self.0.contains(theta), "θ outside Ω reached the evaluator");
        if theta[1] > 0.97 {
            panic!("simulated crash");
        }
        if theta[0] < 0.08 && (theta[1] - 0.5).abs() < 0.3 {
            Outcome::success()
        } else {
            Outcome::failure("missed")
        }
    }
}

#[derive(Default)]
struct Labels(BTreeMap<String, usize>, usize);
impl RunHooks for Labels {
    fn record(
        &mut self,
        _key: &StreamKey,
        thetas: &[Vec<f64>],
        outcomes: &[Outcome],
    ) -> manifam::Result<()> {
        let space = ParamSpace::unit(2).unwrap();
        for (t, o) in thetas.iter().zip(outcomes) {
            *self.0.entry(o.display_label().to_string()).or_default() += 1;
            assert_eq!(
                !space.contains(t),
                o.label.as_deref() == Some(labels::OUT_OF_BOUNDS),
                "θ = {t:?}: {o:?}"
            );
            if t[1] > 0.97 && space.contains(t) {
                assert_eq!(o.label.as_deref(), Some(labels::EVALUATOR_PANIC));
                self.1 += 1;
            }
        }
        Ok(())
    }
}

#[test]
fn out_of_bounds_and_panics_become_labelled_failures() {
    let space = ParamSpace::unit(2).unwrap();
    let ev = Edge(space.clone());
    let params = PipelineParams {
        m_set: vec![2],
        k_set: vec![2],
        n_showcase: 0,
        ..PipelineParams::quick()
    };
    let mut hooks = Labels::default();
    let prev = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let res = run(&space, &ev, &params, 3, "edge", &mut hooks);
    std::panic::set_hook(prev);
    let res = res.unwrap();
    assert!(
        hooks.0.get(labels::OUT_OF_BOUNDS).copied().unwrap_or(0) > 0,
        "{:?}",
        hooks.0
    );
    assert!(hooks.1 > 0, "no θ hit the panicking strip: {:?}", hooks.0);
    assert!(!res.candidates.is_empty());
}

#[test]
fn invalid_parameters_are_rejected_before_any_evaluation() {
    let task = ring6();
    let params = PipelineParams {
        m_set: vec![7],
        ..PipelineParams::quick()
    };
    let never = MustNotRun(AtomicU64::new(0));
    let e = run(task.space(), &never, &params, 1, "ring6", &mut NoHooks).unwrap_err();
    assert!(e.to_string().contains("pipeline.m_set"), "{e}");
}

/// Every batch of a run has its own key, also when every strategy of a candidate is pruned (a
/// noisy task whose ceiling is below the target), so a store can replay it.
#[test]
fn batch_keys_are_unique_even_when_every_strategy_is_pruned() {
    #[derive(Default)]
    struct Keys(std::collections::BTreeSet<(u64, u64, u64, u64, u64)>);
    impl RunHooks for Keys {
        fn record(
            &mut self,
            key: &StreamKey,
            _thetas: &[Vec<f64>],
            _outcomes: &[Outcome],
        ) -> manifam::Result<()> {
            let k = (key.stage, key.m, key.k, key.iteration, key.batch);
            assert!(self.0.insert(k), "batch key {key:?} used twice");
            // Batches carry the candidate's k even when pruning left its mixture fewer Gaussians.
            assert!(
                key.k == 0 || key.k == 5,
                "batch key {key:?} is not the plan's k = 5"
            );
            Ok(())
        }
    }
    let task = noisy_ring6();
    let params = PipelineParams::quick();
    let mut keys = Keys::default();
    let res = run(task.space(), &task, &params, 1, task.name(), &mut keys).unwrap();
    assert!(res.best.is_none(), "a 90 % ceiling cannot reach 0.97");
    let closest = res
        .model_candidate()
        .expect("the closest candidate is handed out");
    assert!(closest.success_rate > 0.5 && closest.success_rate < 0.93);
    let ring = ring6();
    run(
        ring.space(),
        &ring,
        &params,
        1,
        ring.name(),
        &mut Keys::default(),
    )
    .unwrap();
}
