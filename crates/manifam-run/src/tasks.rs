//! The built-in tasks: the core's test functions with known answers and the soft-hand simulators.

use crate::error::bad_input;
use anyhow::Result;
use manifam::pipeline::{PipelineParams, SearchPlan, VolumeParams};
use manifam::Task;

/// Every built-in task, test functions first, in a fixed order.
pub fn builtin_tasks() -> Vec<Box<dyn Task>> {
    let mut tasks = manifam::testfns::builtin_tasks();
    tasks.extend(manifam_sim::tasks::builtin_tasks());
    tasks
}

/// The 3-D hand's tasks, whose runs use [`rotate3d_pipeline`].
pub const HAND3D_TASKS: [&str; 2] = ["rotate3d", "rotate3d-wide"];

/// The pipeline defaults of built-in task `name` (quick or full): the 3-D hand's tasks have
/// their own ([`rotate3d_pipeline`]); every other task (and an external one, `""`) uses
/// [`PipelineParams::default`] or [`PipelineParams::quick`].
pub fn pipeline_defaults(name: &str, quick: bool) -> PipelineParams {
    if HAND3D_TASKS.contains(&name) {
        rotate3d_pipeline(quick)
    } else if quick {
        PipelineParams::quick()
    } else {
        PipelineParams::default()
    }
}

/// The paper's 3-D plan (§4.2, Table 2's last rows) at the 3-D hand's speed.
///
/// - Target 90 % (`c_succ_rate` 0.90, ε 0.02): the paper's 3-D target.
/// - Plan: (m, k) = (3, 5), (5, 5), then k = 3 at the better m, a line search with
///   `k_first` = 5 over M = {3, 5}, K = {3, 5}: Table 2's three 3-D rows when m = 5 wins, as in
///   the paper.
/// - Stages of 100 samples (`n_refine`, `n_probe`), as the paper's 3-D Figure 3 column; a
///   validation of 500 θ measures a candidate's success rate to ±1.3 % (one standard error at
///   90 %), so that 90 % ± 2 % can be told.
/// - Step 1: 4 000 stratified θ in two rounds of 2 000 (the default variant always runs a
///   second round; about 36 successes at the 0.9 % of Ω that succeeds), more rounds up to
///   12 000 until 30 successes are known (a mode holding 10 % of the successes is then missed
///   with probability e⁻³ ≈ 5 %) or while a round finds successes in new regions, then the
///   relaxed stage until 300 successes (the paper collected 1 170 in 4 h of SOFA); 30
///   segment-test centres (about 800 θ).
/// - No volume estimate (20 000 θ would be longer than the rest of the run; set
///   `[pipeline.volume] evaluations` to ask for one).
///
/// About 12 000 evaluations in all: at ≈ 13 rollouts/s per core, under 10 minutes on 2 cores.
/// Quick: the same plan with about a third of the samples (two stratified rounds of 1 500).
pub fn rotate3d_pipeline(quick: bool) -> PipelineParams {
    let full = PipelineParams {
        c_succ_rate: 0.90,
        eps_succ: 0.02,
        search: SearchPlan::Line,
        m_set: vec![3, 5],
        k_set: vec![3, 5],
        k_first: Some(5),
        n_stratified: 2_000,
        min_stratified: 4_000,
        max_stratified: 12_000,
        min_stratified_successes: 30,
        n_initial: Some(300),
        // Every 2nd chain state, as this plan's evaluation count was set with (the general
        // default's every 3rd was measured on the test tasks' budget, not the hand's speed).
        chain_thinning: 2,
        n_sample: 300,
        max_initial_evaluations: 20_000,
        group_centres: 30,
        n_sub: 300,
        max_fit_points: 1_000,
        n_refine: 100,
        max_refine_iterations: Some(3),
        n_probe: 100,
        max_probes: 6,
        n_validate: 500,
        max_validations: 2,
        n_test: 300,
        n_showcase: 100,
        batch_size: 100,
        volume: VolumeParams {
            evaluations: 0,
            ..VolumeParams::default()
        },
        ..PipelineParams::default()
    };
    if !quick {
        return full;
    }
    PipelineParams {
        n_stratified: 1_500,
        min_stratified: 1_500,
        max_stratified: 4_000,
        min_stratified_successes: 10,
        n_initial: Some(100),
        n_sample: 100,
        max_initial_evaluations: 6_000,
        group_centres: 10,
        n_sub: 100,
        max_fit_points: 300,
        max_refine_iterations: Some(2),
        max_probes: 4,
        n_validate: 200,
        max_validations: 1,
        n_test: 100,
        n_showcase: 50,
        ..full
    }
}

/// The built-in task called `name`, or a [`crate::error::BadInput`] listing the names.
pub fn find(name: &str) -> Result<Box<dyn Task>> {
    let tasks = builtin_tasks();
    let names: Vec<String> = tasks.iter().map(|t| t.name().to_string()).collect();
    tasks.into_iter().find(|t| t.name() == name).ok_or_else(|| {
        bad_input(format!(
            "no built-in task {name:?}: choose one of {} (`manifam tasks` describes them), or give a config file ending in .toml",
            names.join(", ")
        ))
    })
}

/// The built-in task called `name` on the hand of a `[hand]` table (`None`: as [`find`]). Only
/// the 2-D hand tasks take a hand; a bad key or value is a [`crate::error::BadInput`].
pub fn find_with_hand(
    name: &str,
    hand: Option<&serde_json::Map<String, serde_json::Value>>,
) -> Result<Box<dyn Task>> {
    let Some(hand) = hand else {
        return find(name);
    };
    let task = find(name)?;
    match manifam_sim::tasks::rotate2d(name, Some(hand)) {
        Ok(Some(t)) => Ok(Box::new(t)),
        Ok(None) => Err(bad_input(format!(
            "config section [hand]: task {:?} does not run on the 2-D hand; [hand] applies to rotate2d-a, rotate2d-b and rotate2d-c",
            task.name()
        ))),
        Err(e) => Err(bad_input(format!("config section [hand]: {e}"))),
    }
}

/// One line per task: name, dimension, what succeeds.
pub fn listing() -> String {
    let tasks = builtin_tasks();
    let width = tasks.iter().map(|t| t.name().len()).max().unwrap_or(4);
    let mut out = String::new();
    for t in &tasks {
        out.push_str(&format!(
            "{:width$}  d={:<3} {}\n",
            t.name(),
            t.space().dim(),
            t.description()
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotate3d_runs_the_papers_3d_plan_at_90_percent() {
        let d = find("rotate3d").unwrap().space().dim();
        for quick in [false, true] {
            let p = rotate3d_pipeline(quick);
            p.validate(d).unwrap();
            assert_eq!((p.c_succ_rate, p.eps_succ), (0.90, 0.02), "quick {quick}");
            // Table 2's 3-D rows: (3, 5) and (5, 5) on the line over m, then k = 3 at the best m.
            assert_eq!(p.search, SearchPlan::Line);
            assert_eq!(p.m_values(d), [3, 5]);
            assert_eq!(p.k_values(), [3, 5]);
            assert_eq!(p.first_k(), 5);
            // Stages of 100 samples, as the paper's 3-D column of Figure 3.
            assert_eq!((p.n_refine, p.n_probe), (100, 100));
            assert_eq!(p.volume.evaluations, 0);
        }
        let (full, quick) = (rotate3d_pipeline(false), rotate3d_pipeline(true));
        let budgets = |p: &PipelineParams| {
            [
                p.n_stratified as u64,
                p.max_stratified as u64,
                p.n_initial() as u64,
                p.max_initial_evaluations,
                p.n_validate as u64,
                p.n_test as u64,
            ]
        };
        for (f, q) in budgets(&full).into_iter().zip(budgets(&quick)) {
            assert!(q < f, "quick spends less: {q} against {f}");
        }
    }
}
