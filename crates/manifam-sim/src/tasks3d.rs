//! The twisting tasks of §4.2 on the 3-D hand: turn the cuboid counter-clockwise (seen from
//! above) by 18–36° (`rotate3d`, the paper's range) or 18–54° (`rotate3d-wide`, as wide as the
//! 2-D task A, so difficulty can be compared).
//!
//! # Success
//! With the cuboid's rotation from its start written as an angle and a unit axis â (the
//! direction of the rotation vector of R_T R₀⁻¹), a rollout succeeds iff the angle lies in the
//! task's range and ‖â − ẑ‖ < 0.2: the paper's "rotates about an axis with magnitude difference
//! from vertical less than 0.2", read for the unit axis (0.2 is a tilt of 11.5°). The paper's
//! vertical is its y axis; here z is up.
//!
//! # Ω
//! θ ∈ [0, 20 mm]⁹, the final shortening of each tendon. 0 is the rest length (a motor that
//! never pays out line); 20 mm is the shortening at which one tendon against its two held
//! antagonists bends a free finger by 2Δ/(3r) ≈ 85°, about as far as a foam finger is bent in
//! use. How far the successes sit from the bounds is measured by `examples/omega3d.rs` (see
//! `docs/hand3d.md`, "Ω").

use crate::hand3d::scene::{Hand3d, Rollout3d, SceneParams, THETA_DIM};
use crate::{Result, SimError};
use manifam::{Evaluator, Outcome, ParamSpace, Task};
use nalgebra::Vector3;
use std::sync::Arc;

/// Largest tendon shortening in Ω (m).
pub const MAX_SHORTENING: f64 = 0.020;
/// Largest accepted ‖â − ẑ‖ of the unit rotation axis.
pub const AXIS_TOLERANCE: f64 = 0.2;

/// Successes of `rotate3d` among 2000 uniform θ in Ω (seed 1, `examples/omega3d.rs`), in mm
/// and rounded to 0.1 mm: θ near the successful region, from which the convergence checks
/// (`tests/hand3d_task_convergence.rs`, `examples/convergence3d.rs`) build sets that hold
/// successes (a uniform sample succeeds about 0.5 % of the time).
pub const SAMPLE_SUCCESSES_MM: [[f64; 9]; 11] = [
    [15.1, 7.5, 10.2, 5.5, 19.1, 11.2, 20.0, 5.6, 8.3],
    [7.4, 0.1, 3.2, 6.9, 18.0, 17.6, 14.8, 9.8, 1.3],
    [8.6, 0.8, 3.2, 19.9, 9.4, 17.4, 13.0, 8.7, 7.1],
    [16.6, 6.8, 10.1, 2.6, 15.9, 4.1, 18.9, 1.1, 9.3],
    [19.7, 16.3, 8.6, 1.7, 17.9, 5.0, 16.0, 1.5, 1.0],
    [3.6, 2.1, 2.9, 18.4, 12.6, 0.6, 14.4, 6.5, 1.7],
    [13.1, 4.7, 13.2, 0.0, 13.6, 13.1, 16.7, 2.8, 1.4],
    [15.6, 0.4, 12.6, 5.5, 18.0, 13.7, 14.6, 8.2, 0.4],
    [12.7, 3.1, 0.4, 2.6, 4.4, 19.4, 14.7, 0.2, 9.1],
    [16.3, 2.4, 2.3, 9.2, 19.2, 4.1, 14.0, 2.8, 2.6],
    [16.4, 5.8, 6.5, 4.3, 13.3, 1.9, 19.8, 10.4, 6.0],
];

/// The θ set of the task's convergence check (m): the sample successes
/// ([`SAMPLE_SUCCESSES_MM`]) in turn, the first pass as they are and every later one nudged
/// uniformly by up to ±1 mm per tendon (a generator seeded with `seed`), clamped to Ω; `n` θ
/// in all. It holds successes to flip and θ near the region's edge.
pub fn convergence_thetas(n: usize, seed: u64) -> Vec<Vec<f64>> {
    use rand::Rng as _;
    let mut rng = manifam::rng::from_seed(seed);
    let centres = SAMPLE_SUCCESSES_MM.len();
    (0..n)
        .map(|i| {
            SAMPLE_SUCCESSES_MM[i % centres]
                .iter()
                .map(|x| {
                    let nudge = if i < centres {
                        0.0
                    } else {
                        rng.random_range(-1.0..1.0)
                    };
                    ((x + nudge) * 1e-3).clamp(0.0, MAX_SHORTENING)
                })
                .collect()
        })
        .collect()
}

/// Outcome labels of the 3-D tasks.
pub mod labels {
    /// Angle in range about a near-vertical axis.
    pub const SUCCESS: &str = "success";
    /// The cuboid turned about a near-vertical axis, by an angle outside the range.
    pub const ANGLE_OUT_OF_RANGE: &str = "angle_out_of_range";
    /// The cuboid's rotation axis is more than the tolerance from vertical (it rolled or
    /// tipped, or turned clockwise).
    pub const AXIS_TILTED: &str = "axis_tilted";
    /// The simulation produced non-finite values.
    pub const UNSTABLE: &str = "unstable";
}

/// Labels a rollout for an angle range (degrees).
pub fn outcome(r: &Rollout3d, range_deg: (f64, f64)) -> Outcome {
    if !r.finite {
        return Outcome::failure(labels::UNSTABLE);
    }
    let score = Some(-(r.angle_deg - 0.5 * (range_deg.0 + range_deg.1)).abs());
    let in_range = r.angle_deg >= range_deg.0 && r.angle_deg <= range_deg.1;
    let upright = axis_error(r) < AXIS_TOLERANCE;
    let label = match (in_range, upright) {
        (true, true) => labels::SUCCESS,
        (_, false) if r.angle_deg >= range_deg.0 => labels::AXIS_TILTED,
        _ => labels::ANGLE_OUT_OF_RANGE,
    };
    Outcome {
        success: in_range && upright,
        score,
        label: Some(label.into()),
    }
}

/// ‖â − ẑ‖ for the rollout's unit rotation axis.
pub fn axis_error(r: &Rollout3d) -> f64 {
    (r.axis - Vector3::z()).norm()
}

/// A one-line account of a rollout for pictures: the label, the final angle and the axis
/// error, e.g. `success: 29.8°, ‖â − ẑ‖ = 0.00`.
pub fn summary(o: &Outcome, r: &Rollout3d) -> String {
    format!(
        "{}: {:.1}°, ‖â − ẑ‖ = {:.2}",
        o.label
            .as_deref()
            .unwrap_or(if o.success { "success" } else { "failure" }),
        r.angle_deg,
        axis_error(r)
    )
}

/// A twisting task on the 3-D hand.
#[derive(Clone)]
pub struct Rotate3d {
    name: String,
    description: String,
    space: ParamSpace,
    hand: Arc<Hand3d>,
    range_deg: (f64, f64),
}

/// Ω = [0, 20 mm]⁹ with names `f{i}t{k}` (finger i, tendon k; tendon 0 faces the cuboid).
pub fn omega() -> ParamSpace {
    let names = (0..THETA_DIM)
        .map(|j| format!("f{}t{}", j / 3, j % 3))
        .collect();
    ParamSpace::new(
        vec![0.0; THETA_DIM],
        vec![MAX_SHORTENING; THETA_DIM],
        Some(names),
    )
    .expect("Ω is valid by construction")
}

impl Rotate3d {
    /// A task accepting counter-clockwise turns in `range_deg` (degrees).
    pub fn new(name: &str, hand: Arc<Hand3d>, range_deg: (f64, f64)) -> Result<Self> {
        if !(range_deg.0.is_finite() && range_deg.1.is_finite() && range_deg.0 < range_deg.1) {
            return Err(SimError::InvalidParam {
                field: "range_deg",
                message: format!("{range_deg:?} must be an increasing pair of finite angles"),
            });
        }
        Ok(Rotate3d {
            name: name.to_string(),
            description: format!(
                "3-D tendon hand: twist the cuboid {}–{}° counter-clockwise about a near-vertical axis (‖â − ẑ‖ < {AXIS_TOLERANCE})",
                range_deg.0, range_deg.1
            ),
            space: omega(),
            hand,
            range_deg,
        })
    }

    /// `rotate3d` (18–36°, the paper's) and `rotate3d-wide` (18–54°) on one shared hand.
    pub fn paper_tasks(hand: Arc<Hand3d>) -> Vec<Rotate3d> {
        [("rotate3d", (18.0, 36.0)), ("rotate3d-wide", (18.0, 54.0))]
            .into_iter()
            .map(|(n, r)| Rotate3d::new(n, hand.clone(), r).expect("paper ranges are valid"))
            .collect()
    }

    /// The hand this task runs on.
    pub fn hand(&self) -> &Hand3d {
        &self.hand
    }

    /// Accepted angle range (degrees).
    pub fn range_deg(&self) -> (f64, f64) {
        self.range_deg
    }

    /// Runs θ and draws it by the extension of `path` (`.png` a filmstrip, `.gif` an
    /// animation; see [`crate::render3d::render`]), the caption ending with [`summary`].
    /// Returns the outcome.
    pub fn render(&self, theta: &[f64], path: &std::path::Path) -> Result<Outcome> {
        let (o, r) = self.record(theta, Some(crate::render3d::record_every(&self.hand)));
        crate::render3d::render(&self.hand, &r.frames, &summary(&o, &r), path)?;
        Ok(o)
    }

    /// Runs θ and returns the outcome with the rollout (frames every `record` steps if given).
    pub fn record(&self, theta: &[f64], record: Option<usize>) -> (Outcome, Rollout3d) {
        let r = self.hand.rollout(theta, record);
        (outcome(&r, self.range_deg), r)
    }
}

impl Evaluator for Rotate3d {
    fn evaluate(&self, theta: &[f64]) -> Outcome {
        if theta.len() != THETA_DIM || theta.iter().any(|x| !x.is_finite()) {
            return Outcome::failure(manifam::evaluator::labels::EVALUATOR_ERROR);
        }
        if !self.space.contains(theta) {
            return Outcome::failure(manifam::evaluator::labels::OUT_OF_BOUNDS);
        }
        outcome(&self.hand.rollout(theta, None), self.range_deg)
    }
}

impl Task for Rotate3d {
    fn name(&self) -> &str {
        &self.name
    }
    fn description(&self) -> &str {
        &self.description
    }
    fn space(&self) -> &ParamSpace {
        &self.space
    }
    /// θ₀ and θ₃: the inward tendons of the two fingers on the same side, whose difference
    /// decides which way the cuboid turns.
    fn slice_dims(&self) -> (usize, usize) {
        (0, 3)
    }
}

/// The default 3-D hand, settled once per process and shared.
pub fn default_hand3d() -> Arc<Hand3d> {
    static HAND: std::sync::OnceLock<Arc<Hand3d>> = std::sync::OnceLock::new();
    HAND.get_or_init(|| {
        Arc::new(Hand3d::new(SceneParams::default()).expect("the default 3-D scene builds"))
    })
    .clone()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hand3d::world::Cuboid;
    use nalgebra::UnitQuaternion;

    fn rollout(angle_deg: f64, axis: Vector3<f64>) -> Rollout3d {
        Rollout3d {
            angle_deg,
            axis,
            finite: true,
            steps: 1,
            sweeps: 1,
            cuboid: Cuboid {
                pos: Vector3::zeros(),
                rot: UnitQuaternion::identity(),
                vel: Vector3::zeros(),
                omega: Vector3::zeros(),
                mass: 1.0,
                half: Vector3::repeat(1.0),
            },
            frames: Vec::new(),
        }
    }

    #[test]
    fn success_needs_the_angle_in_range_and_the_axis_near_vertical() {
        let up = Vector3::z();
        assert!(outcome(&rollout(30.0, up), (18.0, 36.0)).success);
        assert!(!outcome(&rollout(40.0, up), (18.0, 36.0)).success);
        assert!(outcome(&rollout(40.0, up), (18.0, 54.0)).success);
        // 0.2 of the unit axis is an 11.5° tilt: 11° passes, 12° fails.
        let tilt = |deg: f64| {
            let a = deg.to_radians();
            Vector3::new(a.sin(), 0.0, a.cos())
        };
        assert!(outcome(&rollout(30.0, tilt(11.0)), (18.0, 36.0)).success);
        let o = outcome(&rollout(30.0, tilt(12.0)), (18.0, 36.0));
        assert_eq!(o.label.as_deref(), Some(labels::AXIS_TILTED));
        // A clockwise turn has â = −ẑ.
        assert!(!outcome(&rollout(30.0, -up), (18.0, 36.0)).success);
        let small = outcome(&rollout(2.0, -up), (18.0, 36.0));
        assert_eq!(small.label.as_deref(), Some(labels::ANGLE_OUT_OF_RANGE));
        assert_eq!(small.score, Some(-25.0));
        let mut bad = rollout(30.0, up);
        bad.finite = false;
        assert_eq!(
            outcome(&bad, (18.0, 36.0)).label.as_deref(),
            Some(labels::UNSTABLE)
        );
    }

    #[test]
    fn tasks_have_nine_named_dimensions_and_reject_bad_theta() {
        let tasks = Rotate3d::paper_tasks(default_hand3d());
        assert_eq!(tasks[0].name(), "rotate3d");
        assert_eq!(tasks[1].range_deg(), (18.0, 54.0));
        let s = tasks[0].space();
        assert_eq!(s.dim(), 9);
        assert_eq!(s.names()[3], "f1t0");
        assert_eq!(
            tasks[0].evaluate(&[0.021; 9]).label.as_deref(),
            Some(manifam::evaluator::labels::OUT_OF_BOUNDS)
        );
        assert_eq!(
            tasks[0].evaluate(&[0.0; 4]).label.as_deref(),
            Some(manifam::evaluator::labels::EVALUATOR_ERROR)
        );
        assert!(Rotate3d::new("x", default_hand3d(), (20.0, 10.0)).is_err());
    }
}
