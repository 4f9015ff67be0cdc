//! The pipeline's public steps: driven by hand they give what `run` gives, a candidate depends
//! only on step 1's result (not on the candidates built before it), and the executor refuses
//! parameters checked for another space.

use manifam::pipeline::{
    self, Executor, NoHooks, PipelineParams, RunHooks, RunResult, SearchPlan, Stage, StreamKey,
};
use manifam::testfns::ring6;
use manifam::{Error, Evaluator, Outcome, Task};

/// Records the key of every batch evaluated.
#[derive(Default)]
struct Keys(Vec<StreamKey>);
impl RunHooks for Keys {
    fn record(&mut self, key: &StreamKey, _: &[Vec<f64>], _: &[Outcome]) -> manifam::Result<()> {
        self.0.push(*key);
        Ok(())
    }
}

/// A grid of two k (and the quick plan's m) so that the plan has several candidates.
fn grid() -> PipelineParams {
    PipelineParams {
        search: SearchPlan::Grid,
        k_set: vec![3, 5],
        ..PipelineParams::quick()
    }
}

/// Debug text, which prints every float so that it reads back bit for bit (and NaN as NaN, which
/// `==` would call different).
fn text(v: &impl std::fmt::Debug) -> String {
    format!("{v:?}")
}

/// Everything but wall time.
fn assert_same(a: &RunResult, b: &RunResult) {
    assert_eq!(a.candidates.len(), b.candidates.len());
    for (x, y) in a.candidates.iter().zip(&b.candidates) {
        assert!(
            text(x) == text(y),
            "candidate m = {}, k = {} differs",
            x.m,
            x.k
        );
    }
    assert_eq!(a.best, b.best);
    assert_eq!((a.evaluations, a.successes), (b.evaluations, b.successes));
    assert_eq!(a.test_set, b.test_set);
    assert_eq!(a.initial_successes, b.initial_successes);
    let counts = |r: &RunResult| -> Vec<(u64, u64)> {
        r.stages
            .iter()
            .map(|s| (s.evaluations, s.successes))
            .collect()
    };
    assert_eq!(counts(a), counts(b));
}

#[test]
fn steps_by_hand_give_what_run_gives() {
    let task = ring6();
    let raw = grid();
    let mut keys_run = Keys::default();
    let by_run = pipeline::run(task.space(), &task, &raw, 5, task.name(), &mut keys_run).unwrap();
    assert!(
        by_run.candidates.len() >= 2,
        "the plan builds several candidates"
    );

    let params = raw.check(task.space().dim()).unwrap();
    let mut keys = Keys::default();
    let mut exec = Executor::new(task.space(), &task, &params, 5, task.name(), &mut keys).unwrap();
    let initial = pipeline::collect(&mut exec).unwrap();
    let groups = pipeline::find_groups(&mut exec, &initial).unwrap();
    let mut candidates = Vec::new();
    for m in pipeline::plan_m_values(&exec, groups.as_ref()) {
        for k in params.k_values() {
            let c = pipeline::build_candidate(&mut exec, &initial, groups.as_ref(), m, k).unwrap();
            candidates.extend(c);
        }
    }
    let mut selected = pipeline::select(&mut exec, &initial, candidates);
    pipeline::showcase(&mut exec, &selected).unwrap();
    let volume = pipeline::volume::estimate_selected(&mut exec, &initial, &mut selected).unwrap();
    let mut by_hand = exec.finish(&initial, selected);
    by_hand.volume = volume;
    assert_same(&by_run, &by_hand);
    assert_eq!(keys_run.0, keys.0, "the same batches in the same order");
}

#[test]
fn a_candidate_depends_only_on_step_one() {
    let task = ring6();
    let params = grid().check(task.space().dim()).unwrap();
    let full = pipeline::run(task.space(), &task, &params, 9, task.name(), &mut NoHooks).unwrap();
    let last = full.candidates.last().expect("a candidate");

    // The last candidate of the plan alone, right after step 1.
    let mut hooks = NoHooks;
    let mut exec = Executor::new(task.space(), &task, &params, 9, task.name(), &mut hooks).unwrap();
    let initial = pipeline::collect(&mut exec).unwrap();
    let groups = pipeline::find_groups(&mut exec, &initial).unwrap();
    let alone = pipeline::build_candidate(&mut exec, &initial, groups.as_ref(), last.m, last.k)
        .unwrap()
        .expect("fitted");
    // Scores come from selection, which this candidate has not been through.
    assert!(
        text(&alone.family.gmm) == text(&last.family.gmm),
        "family differs"
    );
    assert!(text(alone.model()) == text(last.model()), "model differs");
    assert_eq!((alone.r, alone.success_rate), (last.r, last.success_rate));
    assert_eq!(alone.evaluations, last.evaluations);
}

#[test]
fn parameters_checked_for_another_dimension_are_refused() {
    let task = ring6();
    let params = PipelineParams::quick()
        .check(task.space().dim() + 1)
        .unwrap();
    let mut hooks = NoHooks;
    let e = Executor::new(task.space(), &task, &params, 1, task.name(), &mut hooks).err();
    assert!(matches!(e, Some(Error::Invalid { .. })), "{e:?}");
    let bad = PipelineParams {
        n_test: 0,
        ..PipelineParams::quick()
    };
    assert!(matches!(bad.check(6), Err(Error::Invalid { .. })));
}

/// Step 1 keeps every `chain_thinning`-th state each relaxed chain moves to: with 1 every
/// success of the relaxed stage, with 2 half of them (less at most one per chain, whose last
/// odd move is not kept), so the stage walks twice as many moves for the successes it keeps.
#[test]
fn step_one_keeps_every_kth_chain_state() {
    let task = ring6();
    let step_one = |thinning: usize| {
        let params = PipelineParams {
            chain_thinning: thinning,
            ..PipelineParams::quick()
        }
        .check(task.space().dim())
        .unwrap();
        let mut hooks = NoHooks;
        let mut exec =
            Executor::new(task.space(), &task, &params, 4, task.name(), &mut hooks).unwrap();
        let initial = pipeline::collect(&mut exec).unwrap();
        let successes = |stage: Stage| {
            exec.stages()
                .iter()
                .find(|s| s.stage == stage)
                .map_or(0, |s| s.successes as usize)
        };
        let moves = successes(Stage::Relaxed);
        let kept = initial.len() - successes(Stage::Stratified);
        for theta in &initial.successes {
            assert!(task.evaluate(theta).success, "a kept θ fails");
        }
        (moves, kept, params.n_sample / 4)
    };
    let (moves, kept, _) = step_one(1);
    assert!(moves > 0, "the quick settings need relaxed chains on ring6");
    assert_eq!(kept, moves, "thinning 1 keeps every move");
    let (moves, kept, chains) = step_one(2);
    assert!(
        2 * kept <= moves && 2 * kept + chains >= moves,
        "thinning 2 keeps {kept} of {moves} moves ({chains} chains)"
    );
}

/// The exploration rules of the stratified stage stop at `max_explore_stratified`: with a
/// success count that ring6's quick rounds never reach, the stage spends exactly the cap (or
/// `max_stratified`, when that is lower).
#[test]
fn stratified_exploration_stops_at_its_cap() {
    let task = ring6();
    let stratified = |explore: usize| {
        let params = PipelineParams {
            min_stratified_successes: 1_000_000,
            max_explore_stratified: explore,
            ..PipelineParams::quick()
        }
        .check(task.space().dim())
        .unwrap();
        let mut hooks = NoHooks;
        let mut exec =
            Executor::new(task.space(), &task, &params, 4, task.name(), &mut hooks).unwrap();
        pipeline::collect(&mut exec).unwrap();
        let spent = exec
            .stages()
            .iter()
            .find(|s| s.stage == Stage::Stratified)
            .map_or(0, |s| s.evaluations);
        (
            spent,
            params.n_stratified as u64,
            params.max_stratified as u64,
        )
    };
    let (spent, round, max) = stratified(4_000);
    assert_eq!(spent, 4_000, "the cap stops the rounds ({round} θ each)");
    assert!(max > 4_000, "the quick settings must allow more rounds");
    let (spent, _, max) = stratified(1_000_000);
    assert_eq!(
        spent, max,
        "without the cap the count rule runs to max_stratified"
    );
}

/// Refinement's last model is handed out without its own draws for `manifam` (no later fit
/// would see them), and with them for `paper`, as Algorithm 1 loops: the refine stage spends
/// n_refine per iteration but the last for `manifam`, per iteration for `paper`.
#[test]
fn manifam_refinement_does_not_evaluate_its_last_draws() {
    let task = ring6();
    for base in [PipelineParams::quick(), {
        let mut p = PipelineParams::quick();
        p.variant = pipeline::Variant::Paper;
        p
    }] {
        let paper = base.variant == pipeline::Variant::Paper;
        let params = PipelineParams {
            c_succ_rate: 0.9,
            ..base
        };
        let res =
            pipeline::run(task.space(), &task, &params, 3, task.name(), &mut NoHooks).unwrap();
        let spent = res
            .stages
            .iter()
            .find(|s| s.stage == Stage::Refine)
            .map_or(0, |s| s.evaluations);
        let draws: usize = res
            .candidates
            .iter()
            .map(|c| c.refine_iterations - usize::from(!paper))
            .sum();
        assert!(
            res.candidates.iter().any(|c| c.refine_iterations > 1),
            "the check needs a candidate with two refinement fits"
        );
        assert_eq!(
            spent,
            (draws * params.n_refine) as u64,
            "paper = {paper}: refine evaluations"
        );
    }
}
