//! The rotation tasks of §4.1: rotate the rod counter-clockwise into a range of angles
//! (A: 18–54°, B: 36–72°, C: 72–108°), with all three fingers on the rod at the end and no
//! finger–finger contact during the action.
//!
//! Ω is a box of tip target positions: the left tip's first three control points range over
//! [`Workspace::left`], its end point over [`Workspace::left_end`], the right tip's over their
//! mirror images. It covers where each tip can act on the rod: from beside its own finger's base
//! across to beyond the middle of the hand (the end point to the edge of the tip's reach), from
//! low in the palm to above its own straight length (a finger cannot reach an unreachable target:
//! it bends towards it with its drive saturated).

use crate::hand2d::{Hand2d, HandParams, Rollout};
use crate::{Result, SimError};
use manifam::{Evaluator, Outcome, ParamSpace, Task};
use std::sync::Arc;

/// The tip-target box of the left tip (m); the right tip's is its mirror image about x = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    /// [x_min, x_max, y_min, y_max] of the left tip's control points p_l1, p_l2, p_l3 (m).
    pub left: [f64; 4],
    /// [x_min, x_max, y_min, y_max] of the left tip's end point p_l4 (m).
    pub left_end: [f64; 4],
}

impl Workspace {
    /// The default workspace for a hand: x from 0.4 L outside the left base to 0.45 s past the
    /// centre line; y from the palm to 1.1 L (s finger spacing, L side finger length). The end
    /// point's x reaches further, to −s + L, the edge of the tip's reach (its finger laid flat
    /// towards the other side): with x_max = 0.45 s task A's successes crowded that bound (17% of
    /// them in its outer 2.5%, docs/hand2d.md "Does Ω hold the successes?").
    pub fn for_hand(p: &HandParams) -> Self {
        let (s, l) = (p.finger_spacing, p.side_finger_length);
        let left = [-s - 0.4 * l, 0.45 * s, 0.0, 1.1 * l];
        Workspace {
            left,
            left_end: [left[0], -s + l, left[2], left[3]],
        }
    }

    /// The same box for all four control points.
    pub fn uniform(left: [f64; 4]) -> Self {
        Workspace {
            left,
            left_end: left,
        }
    }

    /// Ω as a [`ParamSpace`] with names `pl1x, pl1y, …, pr4y`.
    pub fn space(&self) -> ParamSpace {
        let mut lo = Vec::with_capacity(16);
        let mut hi = Vec::with_capacity(16);
        let mut names = Vec::with_capacity(16);
        for (side, mirror) in [("l", false), ("r", true)] {
            for k in 1..=4 {
                let [x0, x1, y0, y1] = if k == 4 { self.left_end } else { self.left };
                if mirror {
                    lo.extend([-x1, y0]);
                    hi.extend([-x0, y1]);
                } else {
                    lo.extend([x0, y0]);
                    hi.extend([x1, y1]);
                }
                names.push(format!("p{side}{k}x"));
                names.push(format!("p{side}{k}y"));
            }
        }
        ParamSpace::new(lo, hi, Some(names)).expect("the workspace box is valid by construction")
    }
}

/// A rotation task on the 2-D hand.
#[derive(Clone)]
pub struct Rotate2d {
    name: String,
    description: String,
    space: ParamSpace,
    hand: Arc<Hand2d>,
    range_deg: (f64, f64),
}

impl Rotate2d {
    /// A task accepting final angles in `range_deg` (degrees, counter-clockwise).
    pub fn new(name: &str, hand: Arc<Hand2d>, range_deg: (f64, f64)) -> Result<Self> {
        let ws = Workspace::for_hand(hand.params());
        Rotate2d::with_workspace(name, hand, range_deg, ws)
    }

    /// A task with a custom tip-target box Ω.
    pub fn with_workspace(
        name: &str,
        hand: Arc<Hand2d>,
        range_deg: (f64, f64),
        workspace: Workspace,
    ) -> Result<Self> {
        for b in [workspace.left, workspace.left_end] {
            let [x0, x1, y0, y1] = b;
            if !(x0 < x1 && y0 < y1 && b.iter().all(|v| v.is_finite())) {
                return Err(SimError::InvalidParam {
                    field: "workspace",
                    message: format!("{b:?} must be [x_min, x_max, y_min, y_max] with min < max"),
                });
            }
        }
        if !(range_deg.0.is_finite() && range_deg.1.is_finite() && range_deg.0 < range_deg.1) {
            return Err(SimError::InvalidParam {
                field: "range_deg",
                message: format!("{range_deg:?} must be an increasing pair of finite angles"),
            });
        }
        let space = workspace.space();
        Ok(Rotate2d {
            name: name.to_string(),
            description: format!(
                "2-D soft hand: rotate the rod {}–{}° counter-clockwise, all three fingers on it at the end, no finger collision",
                range_deg.0, range_deg.1
            ),
            space,
            hand,
            range_deg,
        })
    }

    /// The three tasks of the paper on one shared hand.
    pub fn paper_tasks(hand: Arc<Hand2d>) -> Vec<Rotate2d> {
        [
            ("rotate2d-a", (18.0, 54.0)),
            ("rotate2d-b", (36.0, 72.0)),
            ("rotate2d-c", (72.0, 108.0)),
        ]
        .into_iter()
        .map(|(n, r)| Rotate2d::new(n, hand.clone(), r).expect("paper ranges are valid"))
        .collect()
    }

    /// The hand this task runs on.
    pub fn hand(&self) -> &Hand2d {
        &self.hand
    }
    /// Accepted final angle range (degrees).
    pub fn range_deg(&self) -> (f64, f64) {
        self.range_deg
    }

    /// A θ inside Ω whose eight control points all sit at the rest tip positions (clamped to Ω).
    pub fn rest_theta(space: &ParamSpace) -> Vec<f64> {
        let hand = default_hand();
        let [l, r] = hand.rest_tips();
        let mut t = Vec::with_capacity(16);
        for p in [l, r] {
            for _ in 0..4 {
                t.extend(p);
            }
        }
        t.iter()
            .enumerate()
            .map(|(i, &x)| x.clamp(space.lower()[i], space.upper()[i]))
            .collect()
    }

    /// Runs θ and returns the outcome with its recorded trajectory (labelled by this task).
    pub fn record(&self, theta: &[f64]) -> (Outcome, Rollout) {
        let mut r = self.hand.rollout(theta, true);
        let o = r.outcome(self.range_deg);
        if let Some(t) = r.trajectory.as_mut() {
            t.label = o.display_label().to_string();
        }
        (o, r)
    }
}

impl Evaluator for Rotate2d {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        if theta.len() != 16 || theta.iter().any(|x| !x.is_finite()) {
            return Outcome::failure(manifam::evaluator::labels::EVALUATOR_ERROR);
        }
        if !self.space.contains(theta) {
            return Outcome::failure(manifam::evaluator::labels::OUT_OF_BOUNDS);
        }
        self.hand.rollout(theta, false).outcome(self.range_deg)
    }
}

impl Task for Rotate2d {
    fn name(&self) -> &str {
        &self.name
    }
    fn description(&self) -> &str {
        &self.description
    }
    fn space(&self) -> &ParamSpace {
        &self.space
    }
    /// θ₆, θ₇ (0-based) = p_l4: the left tip's end point (the paper's "dimensions 7 and 8").
    fn slice_dims(&self) -> (usize, usize) {
        (6, 7)
    }
}

/// The default hand, settled once per process and shared.
pub fn default_hand() -> Arc<Hand2d> {
    static HAND: std::sync::OnceLock<Arc<Hand2d>> = std::sync::OnceLock::new();
    HAND.get_or_init(|| {
        Arc::new(Hand2d::new(HandParams::default()).expect("the default hand settles"))
    })
    .clone()
}

/// The default [`HandParams`] with the fields of `overrides` replaced (a `[hand]` table of a run
/// configuration, as JSON). A field left out keeps its default; nested tables replace only the
/// keys they give. A key that `HandParams` does not have is refused by name, and the result is
/// validated ([`HandParams::validate`]).
pub fn hand_params(overrides: &serde_json::Map<String, serde_json::Value>) -> Result<HandParams> {
    fn merge(
        into: &mut serde_json::Value,
        from: &serde_json::Map<String, serde_json::Value>,
        path: &str,
    ) -> Result<()> {
        for (k, v) in from {
            let key = format!("{path}{k}");
            let Some(slot) = into.get_mut(k) else {
                return Err(SimError::InvalidParam {
                    field: "hand",
                    message: format!(
                        "hand.{key} is not a parameter of the 2-D hand: see HandParams in docs/hand2d.md for the names"
                    ),
                });
            };
            match (slot.is_object(), v.as_object()) {
                (true, Some(inner)) => merge(slot, inner, &format!("{key}."))?,
                _ => *slot = v.clone(),
            }
        }
        Ok(())
    }
    let mut value = serde_json::to_value(HandParams::default()).expect("hand parameters serialise");
    merge(&mut value, overrides, "")?;
    let params: HandParams = serde_json::from_value(value).map_err(|e| SimError::InvalidParam {
        field: "hand",
        message: format!("[hand]: {e}"),
    })?;
    params.validate()?;
    Ok(params)
}

/// The paper's 2-D task `name` (`rotate2d-a`, `-b` or `-c`) on the hand of `overrides`
/// ([`hand_params`]; `None`: the default hand, shared). Ω stays the default hand's (its
/// [`Workspace::for_hand`]), so that designs of the hand are compared over the same actions.
/// `Ok(None)` when `name` is not a 2-D hand task.
pub fn rotate2d(
    name: &str,
    overrides: Option<&serde_json::Map<String, serde_json::Value>>,
) -> Result<Option<Rotate2d>> {
    let Some(range) = Rotate2d::paper_tasks(default_hand())
        .into_iter()
        .find(|t| t.name() == name)
        .map(|t| t.range_deg())
    else {
        return Ok(None);
    };
    let hand = match overrides {
        None => default_hand(),
        Some(o) => Arc::new(Hand2d::new(hand_params(o)?)?),
    };
    let workspace = Workspace::for_hand(&HandParams::default());
    Ok(Some(Rotate2d::with_workspace(
        name, hand, range, workspace,
    )?))
}

/// Records one rollout of the built-in task `name` (`rotate2d-a`, `-b` or `-c`) for drawing:
/// the outcome and the trajectory, labelled by the task. For `manifam render`.
pub fn record(name: &str, theta: &[f64]) -> Result<(Outcome, crate::hand2d::Trajectory)> {
    let task = Rotate2d::paper_tasks(default_hand())
        .into_iter()
        .find(|t| t.name() == name)
        .ok_or_else(|| SimError::InvalidParam {
            field: "task",
            message: format!(
                "{name:?} is not a 2-D hand task: use rotate2d-a, rotate2d-b or rotate2d-c"
            ),
        })?;
    if theta.len() != 16 || theta.iter().any(|x| !x.is_finite()) {
        return Err(SimError::InvalidTheta(format!(
            "expected 16 finite numbers, got {} values",
            theta.len()
        )));
    }
    let (o, r) = task.record(theta);
    Ok((o, r.trajectory.expect("record asks for the trajectory")))
}

/// The built-in tasks: `rotate2d-a`, `rotate2d-b`, `rotate2d-c` on the default 2-D hand, then
/// `rotate3d` and `rotate3d-wide` on the default 3-D hand.
pub fn builtin_tasks() -> Vec<Box<dyn Task>> {
    let mut tasks: Vec<Box<dyn Task>> = Rotate2d::paper_tasks(default_hand())
        .into_iter()
        .map(|t| Box::new(t) as Box<dyn Task>)
        .collect();
    tasks.extend(
        crate::tasks3d::Rotate3d::paper_tasks(crate::tasks3d::default_hand3d())
            .into_iter()
            .map(|t| Box::new(t) as Box<dyn Task>),
    );
    tasks
}

/// Width of the band at each end of a dimension's range that [`edge_shares`] counts, as a share
/// of the range: successes spread uniformly put 2 × 2.5% = 5% of themselves in it.
pub const EDGE_BAND: f64 = 0.025;

/// Largest share of the successes Ω may hold in the outer bands of one dimension: three times
/// the 5% of a uniform spread. More says a bound cuts the successful region off.
pub const EDGE_SHARE_LIMIT: f64 = 0.15;

/// For each dimension of `space`, the share of `points` that lie in the outer [`EDGE_BAND`] of its
/// range on either side (0 for no points). Successes crowding a bound show as a share well above
/// the 5% a uniform spread gives.
pub fn edge_shares(space: &ParamSpace, points: &[Vec<f64>]) -> Vec<f64> {
    let (lo, hi) = (space.lower(), space.upper());
    (0..space.dim())
        .map(|d| {
            let band = EDGE_BAND * (hi[d] - lo[d]);
            let k = points
                .iter()
                .filter(|t| t[d] < lo[d] + band || t[d] > hi[d] - band)
                .count();
            k as f64 / points.len().max(1) as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `[hand]` table changes only the fields it names, refuses a key `HandParams` lacks by
    /// name, and the task on that hand keeps the default hand's Ω.
    #[test]
    fn hand_overrides_change_only_their_fields() {
        let table: serde_json::Map<String, serde_json::Value> =
            serde_json::from_str(r#"{"side_finger_length": 0.105}"#).unwrap();
        let p = hand_params(&table).unwrap();
        assert_eq!(p.side_finger_length, 0.105);
        assert_eq!(
            HandParams {
                side_finger_length: HandParams::default().side_finger_length,
                ..p
            },
            HandParams::default()
        );
        let typo: serde_json::Map<String, serde_json::Value> =
            serde_json::from_str(r#"{"side_fnger_length": 0.105}"#).unwrap();
        let e = hand_params(&typo).unwrap_err().to_string();
        assert!(e.contains("hand.side_fnger_length"), "{e}");
        let task = rotate2d("rotate2d-a", Some(&table)).unwrap().unwrap();
        assert_eq!(task.hand().params().side_finger_length, 0.105);
        assert_eq!(
            task.space(),
            &Workspace::for_hand(&HandParams::default()).space()
        );
        assert!(rotate2d("ring6", Some(&table)).unwrap().is_none());
    }

    #[test]
    fn edge_shares_count_points_in_the_outer_bands() {
        let space = ParamSpace::new(vec![0.0, 0.0], vec![1.0, 10.0], None).unwrap();
        // Dimension 0: 0.01 and 0.99 are in its bands (below 0.025, above 0.975), 0.5 and 0.03
        // not; dimension 1 (range 10): only 9.8 is in a band.
        let points = vec![
            vec![0.01, 5.0],
            vec![0.99, 9.8],
            vec![0.5, 0.3],
            vec![0.03, 5.0],
        ];
        assert_eq!(edge_shares(&space, &points), vec![0.5, 0.25]);
        assert_eq!(edge_shares(&space, &[]), vec![0.0, 0.0]);
    }

    #[test]
    fn builtin_tasks_have_the_paper_names_and_slice() {
        let tasks = builtin_tasks();
        let names: Vec<&str> = tasks.iter().map(|t| t.name()).collect();
        assert_eq!(
            names,
            [
                "rotate2d-a",
                "rotate2d-b",
                "rotate2d-c",
                "rotate3d",
                "rotate3d-wide"
            ]
        );
        for t in &tasks[..3] {
            assert_eq!(t.space().dim(), 16);
            assert_eq!(t.slice_dims(), (6, 7));
            assert_eq!(t.space().names()[6], "pl4x");
            assert_eq!(t.space().names()[7], "pl4y");
        }
    }

    #[test]
    fn omega_is_mirror_symmetric_and_contains_the_rest_grasp() {
        let space = Workspace::for_hand(&HandParams::default()).space();
        for k in (0..8).step_by(2) {
            assert_eq!(space.lower()[k], -space.upper()[8 + k]);
            assert_eq!(space.upper()[k], -space.lower()[8 + k]);
            assert_eq!(space.lower()[k + 1], space.lower()[8 + k + 1]);
            assert_eq!(space.upper()[k + 1], space.upper()[8 + k + 1]);
        }
        let rest = Rotate2d::rest_theta(&space);
        let tips = default_hand().rest_tips();
        assert_eq!(rest[6], tips[0][0]);
        assert_eq!(rest[7], tips[0][1]);
        assert!(space.contains(&rest));
    }

    #[test]
    fn out_of_bounds_and_malformed_theta_are_labelled_not_simulated() {
        let t = &builtin_tasks()[0];
        let mut theta = Rotate2d::rest_theta(t.space());
        theta[0] = 1.0;
        assert_eq!(
            t.evaluate(&theta).label.as_deref(),
            Some(manifam::evaluator::labels::OUT_OF_BOUNDS)
        );
        assert_eq!(
            t.evaluate(&[0.0; 3]).label.as_deref(),
            Some(manifam::evaluator::labels::EVALUATOR_ERROR)
        );
    }

    #[test]
    fn rejects_an_empty_angle_range_and_workspace() {
        let hand = default_hand();
        assert!(Rotate2d::new("x", hand.clone(), (30.0, 30.0)).is_err());
        assert!(Rotate2d::with_workspace(
            "x",
            hand,
            (10.0, 30.0),
            Workspace::uniform([0.0, -0.1, 0.0, 0.1])
        )
        .is_err());
        let mut end_empty = Workspace::for_hand(&HandParams::default());
        end_empty.left_end[3] = end_empty.left_end[2];
        assert!(Rotate2d::with_workspace("x", default_hand(), (10.0, 30.0), end_empty).is_err());
    }

    #[test]
    fn record_finds_tasks_by_name_and_checks_theta() {
        let theta = Rotate2d::rest_theta(builtin_tasks()[0].space());
        let (o, tr) = record("rotate2d-b", &theta).unwrap();
        assert_eq!(tr.label, o.display_label());
        assert!(!tr.states.is_empty());
        assert!(record("rotate3d", &theta).is_err());
        assert!(record("rotate2d-a", &theta[..4]).is_err());
    }

    #[test]
    fn range_decides_success_of_a_held_rod() {
        let r = crate::hand2d::Rollout {
            label: crate::hand2d::labels::HELD,
            final_angle_deg: Some(40.0),
            all_touching: true,
            steps: 1,
            final_state: [0.0; 9],
            trajectory: None,
        };
        assert!(r.outcome((18.0, 54.0)).success);
        assert!(r.outcome((36.0, 72.0)).success);
        let c = r.outcome((72.0, 108.0));
        assert!(!c.success);
        assert_eq!(c.label.as_deref(), Some("angle_out_of_range"));
        assert_eq!(c.score, Some(-50.0));
    }
}
