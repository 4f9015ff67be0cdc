//! Rollout pictures of one strategy: a filmstrip of a successful rollout (Figure 5 of the paper)
//! and an animation overlaying several sampled rollouts (the paper's supplementary videos).
//!
//! Only the built-in simulated hands (`manifam_sim::tasks`, `manifam_sim::tasks3d`) can replay θ; every other task (test
//! functions, external evaluators) gets the reason instead, which the report prints beside the
//! strategy's scatter. Rollouts are replayed in parallel, one θ each, so the pictures do not depend
//! on the thread count. The 3-D hand's animation shows the successful rollout itself (two views
//! side by side) instead of an overlay: several 3-D scenes drawn over each other are unreadable.

use anyhow::{Context, Result};
use manifam::Task as _;
use manifam_sim::tasks::{rotate2d, Rotate2d};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Pictures of one strategy, or why there are none.
#[derive(Debug, Clone, PartialEq)]
pub enum RolloutMedia {
    /// Files written in the caller's directory.
    Pictures {
        /// PNG filmstrip of the successful rollout.
        filmstrip: PathBuf,
        /// Animated GIF overlaying the sampled rollouts (2-D hand) or of the successful rollout
        /// (3-D hand).
        overlay: PathBuf,
        /// The animation's caption when it is not the default overlay of sampled rollouts.
        overlay_caption: Option<String>,
    },
    /// Why there are no pictures.
    Unavailable(String),
}

/// Frames in a filmstrip.
const FILMSTRIP_FRAMES: usize = 6;

/// The simulated task called `simulator` on the run's hand (`hand`, the configuration's
/// `[hand]`), when there is one.
fn simulated_task(
    simulator: Option<&str>,
    hand: Option<&serde_json::Map<String, serde_json::Value>>,
) -> Result<Option<Rotate2d>> {
    let Some(name) = simulator else {
        return Ok(None);
    };
    rotate2d(name, hand).with_context(|| format!("building the run's hand for {name}"))
}

/// Draws the rollout pictures of one strategy into `dir` as `<stem>-filmstrip.png` and
/// `<stem>-overlay.gif`. `simulator` is the built-in evaluator the run used (`None` for external
/// evaluators), `hand` its `[hand]` table, `success` a successful θ of the strategy, `sampled`
/// several fresh θ of it.
pub fn rollout_media(
    simulator: Option<&str>,
    hand: Option<&serde_json::Map<String, serde_json::Value>>,
    success: Option<&[f64]>,
    sampled: &[Vec<f64>],
    dir: &Path,
    stem: &str,
) -> Result<RolloutMedia> {
    if let Some(task) = simulator.and_then(|name| {
        manifam_sim::tasks3d::Rotate3d::paper_tasks(manifam_sim::tasks3d::default_hand3d())
            .into_iter()
            .find(|t| t.name() == name)
    }) {
        return rollout_media3d(&task, success, dir, stem);
    }
    let Some(task) = simulated_task(simulator, hand)? else {
        let what = match simulator {
            Some(name) => format!("the evaluator “{name}” is not a simulated hand"),
            None => "the run used an external evaluator".to_string(),
        };
        return Ok(RolloutMedia::Unavailable(format!(
            "{what}, so its rollouts cannot be replayed here; the scatter shows where the strategy's fresh samples lie instead"
        )));
    };
    let Some(success) = success else {
        return Ok(RolloutMedia::Unavailable("none of this strategy's fresh samples succeeded, so there is no successful rollout to show".into()));
    };
    let dim = task.space().dim();
    if success.len() != dim || sampled.iter().any(|t| t.len() != dim) {
        return Ok(RolloutMedia::Unavailable(format!(
            "θ does not have the {dim} values of “{}”, so it cannot be replayed",
            task.name()
        )));
    }
    let record = |theta: &[f64]| {
        task.record(theta)
            .1
            .trajectory
            .context("the simulator returned no recorded trajectory")
    };
    let filmstrip = dir.join(format!("{stem}-filmstrip.png"));
    let overlay = dir.join(format!("{stem}-overlay.gif"));
    manifam_sim::render::filmstrip_png(&record(success)?, &filmstrip, FILMSTRIP_FRAMES)?;
    let trajectories = sampled
        .par_iter()
        .map(|t| record(t))
        .collect::<Result<Vec<_>>>()?;
    if trajectories.is_empty() {
        return Ok(RolloutMedia::Unavailable(
            "the strategy has no fresh samples to animate".into(),
        ));
    }
    manifam_sim::render::overlay_gif(&trajectories, &overlay)?;
    Ok(RolloutMedia::Pictures {
        filmstrip,
        overlay,
        overlay_caption: None,
    })
}

/// The 3-D hand's pictures: a filmstrip and an animation of the successful rollout.
fn rollout_media3d(
    task: &manifam_sim::tasks3d::Rotate3d,
    success: Option<&[f64]>,
    dir: &Path,
    stem: &str,
) -> Result<RolloutMedia> {
    let Some(success) = success else {
        return Ok(RolloutMedia::Unavailable("none of this strategy's fresh samples succeeded, so there is no successful rollout to show".into()));
    };
    let dim = task.space().dim();
    if success.len() != dim {
        return Ok(RolloutMedia::Unavailable(format!(
            "θ does not have the {dim} values of “{}”, so it cannot be replayed",
            task.name()
        )));
    }
    let hand = task.hand();
    let (o, r) = task.record(success, Some(manifam_sim::render3d::record_every(hand)));
    let summary = manifam_sim::tasks3d::summary(&o, &r);
    let filmstrip = dir.join(format!("{stem}-filmstrip.png"));
    let overlay = dir.join(format!("{stem}-animation.gif"));
    manifam_sim::render3d::render(hand, &r.frames, &summary, &filmstrip)?;
    manifam_sim::render3d::render(hand, &r.frames, &summary, &overlay)?;
    Ok(RolloutMedia::Pictures {
        filmstrip,
        overlay,
        overlay_caption: Some(
            "The same rollout animated: top view left, oblique view right.".into(),
        ),
    })
}
