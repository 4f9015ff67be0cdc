//! The planar soft three-finger hand rotating a rod (Sun, King and Pollard 2021, §4.1, Figure 4
//! top), with every physical parameter in [`HandParams`].
//!
//! # Scene
//! A palm along y = 0 carries three foam fingers pointing up: left (driven) at x = −s, middle
//! (passive, shorter) at x = 0, right (driven) at x = +s. A slender rigid rod (a box, the paper's
//! slender cuboid) lies
//! horizontally between the two side fingers, resting on the middle fingertip, its ends pinched by
//! the side fingers: the stable three-finger grasp the action starts from. Gravity is −y.
//!
//! Each finger is a [`chain::Chain`] of N rigid capsule links with torsional springs k = EI/ℓ,
//! stepped implicitly; every link (not just the tip) touches the rod through soft, frictional
//! contact rows (see [`world`]). Finger–finger contact is detected, not resolved: it ends the
//! rollout as a failure.
//!
//! # Controller (the paper's, §4.1)
//! θ = [p_l1, p_l2, p_l3, p_l4, p_r1, p_r2, p_r3, p_r4] ∈ ℝ¹⁶ (each p a point (x, y) in metres,
//! hand frame). For τ = t / T_action ∈ [0, 1] the tip targets are the cubic Béziers
//!
//! u_f(τ) = (1 − τ)³ p_f1 + 3(1 − τ)² τ p_f2 + 3(1 − τ) τ² p_f3 + τ³ p_f4,  f ∈ {l, r},
//!
//! then u_f = p_f4 for a hold of T_hold. Before τ = 0 an approach of T_approach moves each target
//! from the grasp's commanded target to p_f1 with a quintic ease ([`ease`]), since a servo cannot
//! jump. Tips follow their targets through a saturating spring–damper drive, so a finger blocked
//! by the rod stays blocked.
//!
//! # Observed state
//! s_t = [x_l, y_l, x_r, y_r, x_obj, y_obj, vx_obj, vy_obj, β_obj] (m, m/s, rad; β relative to
//! the rod's angle when the action starts, counter-clockwise positive), recorded every step.

pub mod chain;
pub mod geom;
pub mod world;

use crate::error::{Result, SimError};
use chain::{Chain, ChainSpec};
use manifam::Outcome;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use world::{Contact, Drive, Rod, World};

/// Outcome labels of a hand rollout.
pub mod labels {
    /// All criteria met.
    pub const SUCCESS: &str = "success";
    /// Rollout finished with all three fingers on the rod; success then depends on the angle.
    pub const HELD: &str = "held";
    /// The rod touched the palm or left the hand.
    pub const DROPPED: &str = "dropped";
    /// The rod is held but its final angle is outside the task's range.
    pub const ANGLE_OUT_OF_RANGE: &str = "angle_out_of_range";
    /// At the end, not all three fingers touch the rod.
    pub const LOST_CONTACT: &str = "lost_contact";
    /// Two fingers touched each other.
    pub const FINGER_COLLISION: &str = "finger_collision";
    /// The simulation produced non-finite or unphysical values.
    pub const UNSTABLE: &str = "unstable";
}

/// Every physical and numerical parameter of the 2-D hand scene, SI units.
///
/// Defaults describe a hand of polyurethane-foam fingers (E ≈ 0.05–0.2 MPa, ρ ≈ 30–60 kg/m³)
/// with a textile skin, holding a 69.9 × 8 × 8 mm acrylic box; see `docs/hand2d.md` for the reasons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandParams {
    /// Distance s from the middle finger's base to each side finger's base (m). Default 0.050.
    pub finger_spacing: f64,
    /// Natural inward curl of each side finger, tip angle relative to base (rad). Default 0.35.
    pub side_finger_curl: f64,
    /// Length of the two driven side fingers, base to tip centre (m). Default 0.115: the curled
    /// tips rest 113 mm above the palm (87 mm at 90 mm length), so a rod wedged under a tip tilts
    /// well past 18° instead of stopping near it (see `docs/hand2d.md`, "Why these values").
    pub side_finger_length: f64,
    /// Length of the passive middle finger (m). Default 0.052.
    pub middle_finger_length: f64,
    /// Finger thickness in the plane, = 2 × capsule radius (m). Default 0.014.
    pub finger_thickness: f64,
    /// Finger depth out of the plane (m), for EI and mass. Default 0.020.
    pub finger_depth: f64,
    /// Young's modulus of the foam (Pa). Default 1.5e5.
    pub foam_modulus: f64,
    /// Density of the foam finger with its skin (kg/m³). Default 60.
    pub foam_density: f64,
    /// Kelvin–Voigt retardation time of the foam (s): joint damping = τ_v k. Default 0.02.
    pub foam_damping_time: f64,
    /// Joints per finger N. Default 16: at N = 8 doubling N flipped a third of the successes;
    /// from 16 it moves the median final angle by under 0.5° (`docs/hand2d.md`, "Convergence").
    pub segments: usize,
    /// Rod (a slender box) length, end face to end face (m). Default 0.0699: the paper gives no
    /// size, and the box must span the grasp, 1 mm clear of each curled side finger at its height,
    /// so that the pinch closes the gaps ([`HandParams::with_fitted_rod`]).
    pub rod_length: f64,
    /// Rod width (m), in the plane and out of it (a square section). Default 0.008: a pen's
    /// thickness, the paper's example of a thin elongated object.
    pub rod_width: f64,
    /// Rod mass (kg). Default 0.00532: acrylic (1190 kg/m³) of 69.9 × 8 × 8 mm.
    pub rod_mass: f64,
    /// Finger–rod and finger–palm Coulomb friction μ (dimensionless). Default 0.75: the middle of
    /// the 0.5–1.0 range of textile skins on smooth plastics (`docs/hand2d.md`); it was 1.2, above
    /// that range.
    pub friction: f64,
    /// Kelvin–Voigt retardation time of the foam's contacts (s): each contact's damping is this
    /// times its stiffness, so it is independent of the links as the stiffness is. Default
    /// 0.002. The foam's loss tangent is taken as about 1 at every frequency, what
    /// `foam_damping_time` (20 ms) gives at the fingers' 8.6 Hz mode; the contacts ring at
    /// ≈ 320 rad/s (the rod on a fingertip) to ≈ 1650 rad/s (the rod along a finger), where 2 ms
    /// gives ωτ = 0.6–3.3 (20 ms would give 6–33).
    pub contact_damping_time: f64,
    /// Gap below which contact rows are created (m). Default 0.001.
    pub contact_margin: f64,
    /// Gap up to which a finger counts as touching the rod at the end (m). Default 0.001.
    pub touch_tolerance: f64,
    /// Fingertip drive stiffness (N/m). Default 150.
    pub drive_stiffness: f64,
    /// Fingertip drive damping (N·s/m). Default 3.0.
    pub drive_damping: f64,
    /// Largest drive force per axis (N). Default 0.8.
    pub drive_max_force: f64,
    /// How far inside the rod ends the side tips are first aimed, to pinch it (m). Default 0.004.
    pub pinch_depth: f64,
    /// Gravitational acceleration (m/s²), acting along −y. Default 9.81.
    pub gravity: f64,
    /// Time step h (s). Default 0.001: halving 2 ms flipped 16% of the successes at N = 16
    /// (`docs/hand2d.md`, "Convergence").
    pub time_step: f64,
    /// Gauss–Seidel sweeps per step. Default 16: with the box at 8, doubling N flipped 14% of the
    /// successes and doubling the sweeps 4%; at 16 both flip 6% (`docs/hand2d.md`, "Convergence").
    pub solver_sweeps: usize,
    /// Time for the grasp to settle before the action (s). Default 0.4.
    pub settle_time: f64,
    /// Duration of the approach T_approach (s): before the Bézier starts, each tip target moves
    /// smoothly (a quintic ease, zero velocity and acceleration at both ends) from the settled
    /// tip to p_f1, instead of jumping there. Default 0.3.
    pub approach_time: f64,
    /// Duration of the Bézier action T_action (s). Default 1.0.
    pub action_time: f64,
    /// Hold at the final targets after the action T_hold (s). Default 0.5.
    pub hold_time: f64,
    /// Steps between recorded drawing frames. Default 20 (20 ms).
    pub frame_interval: usize,
}

impl Default for HandParams {
    fn default() -> Self {
        HandParams {
            finger_spacing: 0.050,
            side_finger_curl: 0.35,
            side_finger_length: 0.115,
            middle_finger_length: 0.052,
            finger_thickness: 0.014,
            finger_depth: 0.020,
            foam_modulus: 1.5e5,
            foam_density: 60.0,
            foam_damping_time: 0.02,
            segments: 16,
            rod_length: 0.0699,
            rod_width: 0.008,
            rod_mass: 0.00532,
            friction: 0.75,
            contact_damping_time: 0.002,
            contact_margin: 0.001,
            touch_tolerance: 0.001,
            drive_stiffness: 150.0,
            drive_damping: 3.0,
            drive_max_force: 0.8,
            pinch_depth: 0.004,
            gravity: 9.81,
            time_step: 0.001,
            solver_sweeps: 16,
            settle_time: 0.4,
            approach_time: 0.3,
            action_time: 1.0,
            hold_time: 0.5,
            frame_interval: 20,
        }
    }
}

impl HandParams {
    /// The three refinements a convergence check compares these settings against, by name:
    /// half the time step ("h/2", frames kept at the same times), twice the links ("2N") and
    /// twice the solver sweeps ("2 sweeps").
    pub fn refinements(&self) -> [(&'static str, HandParams); 3] {
        [
            (
                "h/2",
                HandParams {
                    time_step: self.time_step / 2.0,
                    frame_interval: 2 * self.frame_interval,
                    ..self.clone()
                },
            ),
            (
                "2N",
                HandParams {
                    segments: 2 * self.segments,
                    ..self.clone()
                },
            ),
            (
                "2 sweeps",
                HandParams {
                    solver_sweeps: 2 * self.solver_sweeps,
                    ..self.clone()
                },
            ),
        ]
    }

    /// Checks every field; the one place parameters are validated.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("finger_spacing", self.finger_spacing),
            ("side_finger_length", self.side_finger_length),
            ("middle_finger_length", self.middle_finger_length),
            ("finger_thickness", self.finger_thickness),
            ("finger_depth", self.finger_depth),
            ("foam_modulus", self.foam_modulus),
            ("foam_density", self.foam_density),
            ("rod_length", self.rod_length),
            ("rod_width", self.rod_width),
            ("rod_mass", self.rod_mass),
            ("drive_stiffness", self.drive_stiffness),
            ("drive_max_force", self.drive_max_force),
            ("time_step", self.time_step),
            ("action_time", self.action_time),
            ("touch_tolerance", self.touch_tolerance),
            ("contact_margin", self.contact_margin),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::InvalidParam {
                    field,
                    message: format!("{v} must be a positive finite number"),
                });
            }
        }
        let non_negative = [
            ("foam_damping_time", self.foam_damping_time),
            ("friction", self.friction),
            ("drive_damping", self.drive_damping),
            ("contact_damping_time", self.contact_damping_time),
            ("pinch_depth", self.pinch_depth),
            ("side_finger_curl", self.side_finger_curl),
            ("gravity", self.gravity),
            ("settle_time", self.settle_time),
            ("approach_time", self.approach_time),
            ("hold_time", self.hold_time),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::InvalidParam {
                    field,
                    message: format!("{v} must be a finite number ≥ 0"),
                });
            }
        }
        if self.segments < 2 || self.segments > world::MAX_SEGMENTS {
            return Err(SimError::InvalidParam {
                field: "segments",
                message: format!(
                    "{} joints per finger: use 2 to {}",
                    self.segments,
                    world::MAX_SEGMENTS
                ),
            });
        }
        if self.solver_sweeps == 0 {
            return Err(SimError::InvalidParam {
                field: "solver_sweeps",
                message: "use at least 1 sweep".into(),
            });
        }
        if self.frame_interval == 0 {
            return Err(SimError::InvalidParam {
                field: "frame_interval",
                message: "use at least 1 step per frame".into(),
            });
        }
        if self.rod_length <= self.rod_width {
            return Err(SimError::InvalidParam {
                field: "rod_length",
                message: format!(
                    "{} m is not longer than the rod's width {} m",
                    self.rod_length, self.rod_width
                ),
            });
        }
        if self.middle_finger_length >= self.side_finger_length {
            return Err(SimError::InvalidParam {
                field: "middle_finger_length",
                message: "the middle finger must be shorter than the side fingers, so the rod rests on it between them".into(),
            });
        }
        if 2.0 * self.finger_spacing <= 2.0 * self.finger_thickness {
            return Err(SimError::InvalidParam {
                field: "finger_spacing",
                message: "fingers would overlap at the palm".into(),
            });
        }
        Ok(())
    }

    /// These parameters with `rod_length` refitted to the hand's geometry: 1 mm clear of each
    /// curled side finger at the rod's height, the rule the default rod follows.
    /// Use it after changing a finger's length, curl or spacing, where the old rod would overlap
    /// the fingers or leave the pinch too wide.
    pub fn with_fitted_rod(&self) -> Result<HandParams> {
        const CLEARANCE: f64 = 0.001;
        // Every field but the length being fitted must be valid.
        HandParams {
            rod_length: self.rod_width + 2.0 * CLEARANCE,
            ..self.clone()
        }
        .validate()?;
        let overlaps = |len: f64| {
            let world = unsettled_world(&HandParams {
                rod_length: len,
                ..self.clone()
            });
            [LEFT, RIGHT].iter().any(|&f| world.finger_rod_gap(f) < 0.0)
        };
        // The longest rod that fits is between its own width and the distance between the
        // side fingers' bases: bisect on "overlaps a side finger".
        let (mut fits, mut overlapping) = (self.rod_width + CLEARANCE, 2.0 * self.finger_spacing);
        if overlaps(fits) || !overlaps(overlapping) {
            return Err(SimError::InvalidParam {
                field: "rod_length",
                message: format!(
                    "no rod of width {} m fits between the side fingers above the middle finger: widen finger_spacing, reduce side_finger_curl or rod_width",
                    self.rod_width
                ),
            });
        }
        while overlapping - fits > 1e-7 {
            let mid = 0.5 * (fits + overlapping);
            if overlaps(mid) {
                overlapping = mid;
            } else {
                fits = mid;
            }
        }
        let fitted = HandParams {
            rod_length: fits - 2.0 * CLEARANCE,
            ..self.clone()
        };
        fitted.validate()?;
        Ok(fitted)
    }

    /// Bending stiffness EI = E · depth · thickness³ / 12 of a finger (N·m²).
    pub fn bending_stiffness(&self) -> f64 {
        self.foam_modulus * self.finger_depth * self.finger_thickness.powi(3) / 12.0
    }

    /// Finger capsule radius (m).
    pub fn finger_radius(&self) -> f64 {
        0.5 * self.finger_thickness
    }

    /// Foundation stiffness of a finger's foam against the rod, per unit of in-plane overlap
    /// area (N/m²): k_A = E · w / t. A Winkler foundation: the foam under the skin is a bed of
    /// independent springs, pressure E·δ/t at indentation δ, t = half the finger's thickness
    /// (the foam between the surface and the finger's mid-plane; the other half bears on the
    /// other side). Out of the plane the box is `rod_width` deep (a square section), so it presses
    /// a strip w = `rod_width` wide (narrower than the finger's depth).
    /// The force is then k_A · A with A the overlap area in the plane, whatever the number of
    /// links.
    pub fn rod_contact_stiffness(&self) -> f64 {
        let w = self.rod_width.min(self.finger_depth);
        self.foam_modulus * w / self.finger_radius()
    }

    /// Foundation stiffness of a finger against the flat palm, per unit overlap area (N/m²):
    /// E · depth / t, the palm bearing on the finger's whole depth (see
    /// [`HandParams::rod_contact_stiffness`]).
    pub fn palm_contact_stiffness(&self) -> f64 {
        self.foam_modulus * self.finger_depth / self.finger_radius()
    }

    /// The contact material of the scene: both foundation stiffnesses, the contacts' damping
    /// time, μ and the margin.
    pub fn contact(&self) -> Contact {
        Contact {
            rod_stiffness: self.rod_contact_stiffness(),
            palm_stiffness: self.palm_contact_stiffness(),
            damping_time: self.contact_damping_time,
            friction: self.friction,
            margin: self.contact_margin,
        }
    }

    fn chain_spec(&self, x: f64, length: f64, curl: f64) -> ChainSpec {
        ChainSpec {
            base: [x, 0.0],
            base_angle: std::f64::consts::FRAC_PI_2,
            length,
            segments: self.segments,
            ei: self.bending_stiffness(),
            linear_density: self.foam_density * self.finger_thickness * self.finger_depth,
            thickness: self.finger_thickness,
            damping_time: self.foam_damping_time,
            rest_curvature: curl / length,
        }
    }

    /// The three fingers as built in the scene: left (curled clockwise, towards +x), middle
    /// (straight), right (curled counter-clockwise), bases on the palm at x = −s, 0, +s.
    pub fn finger_specs(&self) -> [ChainSpec; 3] {
        let s = self.finger_spacing;
        [
            self.chain_spec(-s, self.side_finger_length, -self.side_finger_curl),
            self.chain_spec(0.0, self.middle_finger_length, 0.0),
            self.chain_spec(s, self.side_finger_length, self.side_finger_curl),
        ]
    }

    /// The rod's resting pose on the straight middle finger.
    fn initial_rod(&self) -> Rod {
        let (len, wid) = (self.rod_length, self.rod_width);
        Rod {
            pos: Vector2::new(
                0.0,
                self.middle_finger_length + self.finger_radius() + 0.5 * wid,
            ),
            angle: 0.0,
            vel: Vector2::zeros(),
            omega: 0.0,
            mass: self.rod_mass,
            // A solid box about the axis normal to the plane.
            inertia: self.rod_mass * (len * len + wid * wid) / 12.0,
            half_length: 0.5 * len,
            half_width: 0.5 * wid,
        }
    }
}

/// Cubic Bézier point and derivative dB/dτ for control points p[0..4].
pub fn bezier(p: &[[f64; 2]; 4], tau: f64) -> ([f64; 2], [f64; 2]) {
    let u = 1.0 - tau;
    let b = [
        u * u * u,
        3.0 * u * u * tau,
        3.0 * u * tau * tau,
        tau * tau * tau,
    ];
    let db = [
        -3.0 * u * u,
        3.0 * u * u - 6.0 * u * tau,
        6.0 * u * tau - 3.0 * tau * tau,
        3.0 * tau * tau,
    ];
    let mut pt = [0.0; 2];
    let mut d = [0.0; 2];
    for k in 0..4 {
        for a in 0..2 {
            pt[a] += b[k] * p[k][a];
            d[a] += db[k] * p[k][a];
        }
    }
    (pt, d)
}

/// The quintic ease e(a) = 10a³ − 15a⁴ + 6a⁵ on [0, 1] and de/da: zero velocity and acceleration
/// at both ends, so the approach neither yanks the finger nor the rod.
pub fn ease(a: f64) -> (f64, f64) {
    let a = a.clamp(0.0, 1.0);
    (
        a * a * a * (10.0 + a * (-15.0 + 6.0 * a)),
        30.0 * a * a * (1.0 - a) * (1.0 - a),
    )
}

/// Splits θ ∈ ℝ¹⁶ into the left and right control points.
pub fn control_points(theta: &[f64]) -> ([[f64; 2]; 4], [[f64; 2]; 4]) {
    assert_eq!(
        theta.len(),
        16,
        "theta must hold 16 numbers: 4 control points (x, y) per driven finger"
    );
    let pts = |o: usize| std::array::from_fn(|k| [theta[o + 2 * k], theta[o + 2 * k + 1]]);
    (pts(0), pts(8))
}

/// θ mirrored about the hand's symmetry axis x = 0: the left path becomes the mirror of the right.
pub fn mirror_theta(theta: &[f64]) -> Vec<f64> {
    assert_eq!(theta.len(), 16, "theta must hold 16 numbers");
    let mut m = vec![0.0; 16];
    for k in 0..4 {
        m[2 * k] = -theta[8 + 2 * k];
        m[2 * k + 1] = theta[8 + 2 * k + 1];
        m[8 + 2 * k] = -theta[2 * k];
        m[8 + 2 * k + 1] = theta[2 * k + 1];
    }
    m
}

/// One drawing frame of a rollout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Time since the approach (the start of the action) began (s).
    pub time: f64,
    /// Centre lines of the fingers (left, middle, right), base first (m).
    pub fingers: Vec<Vec<[f64; 2]>>,
    /// Rod pose [x, y, angle] (m, m, rad absolute).
    pub rod: [f64; 3],
    /// Contact points on the finger surfaces (m).
    pub contacts: Vec<[f64; 2]>,
    /// Current tip targets [left, right] (m).
    pub targets: [[f64; 2]; 2],
}

/// A recorded rollout: the state s_t of every step and frames for drawing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// The parameters simulated.
    pub theta: Vec<f64>,
    /// Time step (s) between consecutive states.
    pub time_step: f64,
    /// s_t = [x_l, y_l, x_r, y_r, x_obj, y_obj, vx_obj, vy_obj, β_obj] after every step.
    pub states: Vec<[f64; 9]>,
    /// Drawing frames, every `frame_interval` steps and at the end.
    pub frames: Vec<Frame>,
    /// Finger capsule radius (m).
    pub finger_radius: f64,
    /// Rod (box) half length, centre to end face (m).
    pub rod_half_length: f64,
    /// Rod (box) half width, centre to side face (m).
    pub rod_half_width: f64,
    /// Duration of the Bézier action (s).
    pub action_time: f64,
    /// Why the rollout ended as it did.
    pub label: String,
}

/// Result of one rollout.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    /// The label of the end state; success is decided by a task's angle range.
    pub label: &'static str,
    /// Final rotation β_T (degrees, counter-clockwise), if the rollout reached the end.
    pub final_angle_deg: Option<f64>,
    /// Whether all three fingers touch the rod at the end.
    pub all_touching: bool,
    /// Steps simulated (fewer than planned if ended early).
    pub steps: usize,
    /// Final observed state s_T.
    pub final_state: [f64; 9],
    /// The recorded trajectory, if asked for.
    pub trajectory: Option<Trajectory>,
}

impl Rollout {
    /// The outcome for a task accepting final angles in [lo, hi] degrees.
    /// Score: minus the distance (degrees) of β_T from the range's centre.
    pub fn outcome(&self, range_deg: (f64, f64)) -> Outcome {
        match (self.label, self.final_angle_deg) {
            (labels::HELD, Some(b)) => {
                let ok = b >= range_deg.0 && b <= range_deg.1;
                let score = Some(-(b - 0.5 * (range_deg.0 + range_deg.1)).abs());
                if ok {
                    Outcome {
                        success: true,
                        score,
                        label: Some(labels::SUCCESS.into()),
                    }
                } else {
                    Outcome {
                        success: false,
                        score,
                        label: Some(labels::ANGLE_OUT_OF_RANGE.into()),
                    }
                }
            }
            (l, _) => Outcome::failure(l),
        }
    }
}

/// The scene before the grasp settles: fingers at rest, the rod on the middle tip, the side
/// tips aimed `pinch_depth` inwards.
fn unsettled_world(params: &HandParams) -> World {
    let fingers: Vec<Chain> = params.finger_specs().into_iter().map(Chain::new).collect();
    let r = params.finger_radius();
    // The side tips are first aimed `pinch_depth` inwards of their rest positions: the pinch.
    let rest_l = fingers[LEFT].tip();
    let drive = |x: f64| Drive {
        target: Vector2::new(x, rest_l.y),
        target_vel: Vector2::zeros(),
        stiffness: params.drive_stiffness,
        damping: params.drive_damping,
        max_force: params.drive_max_force,
    };
    let contact = params.contact();
    World::new(
        fingers,
        vec![r; 3],
        vec![
            Some(drive(rest_l.x + params.pinch_depth)),
            None,
            Some(drive(-rest_l.x - params.pinch_depth)),
        ],
        params.initial_rod(),
        Vector2::new(0.0, -params.gravity),
        Some(0.0),
        contact,
        params.time_step,
        params.solver_sweeps,
    )
}

/// The 2-D hand scene, settled in its initial grasp and ready for rollouts.
#[derive(Clone)]
pub struct Hand2d {
    params: HandParams,
    start: World,
    start_angle: f64,
}

const LEFT: usize = 0;
const MIDDLE: usize = 1;
const RIGHT: usize = 2;

impl Hand2d {
    /// Builds the scene and lets the grasp settle for `settle_time` (once; every rollout starts
    /// from a copy of the settled state).
    pub fn new(params: HandParams) -> Result<Self> {
        params.validate()?;
        let mut world = unsettled_world(&params);
        for f in [LEFT, RIGHT] {
            if world.finger_rod_gap(f) < 0.0 {
                return Err(SimError::InvalidParam {
                    field: "rod_length",
                    message: format!("the rod overlaps finger {f} before the grasp: shorten it, widen finger_spacing or reduce side_finger_curl"),
                });
            }
        }
        let n = (params.settle_time / params.time_step).round() as usize;
        for _ in 0..n {
            world.step();
            if !world.is_sane() || world.rod_on_palm() {
                return Err(SimError::Unsettled("the rod fell or the simulation diverged: raise friction, pinch_depth or drive_max_force".into()));
            }
        }
        if world.rod.vel.norm() > 0.01 || world.rod.omega.abs() > 0.1 {
            return Err(SimError::Unsettled(format!(
                "after {} s the rod still moves at {:.3} m/s, {:.3} rad/s: lengthen settle_time or raise damping",
                params.settle_time,
                world.rod.vel.norm(),
                world.rod.omega
            )));
        }
        for f in [LEFT, MIDDLE, RIGHT] {
            if world.finger_rod_gap(f) > params.touch_tolerance {
                return Err(SimError::Unsettled(format!(
                    "finger {f} does not touch the rod in the initial grasp"
                )));
            }
        }
        world.time = 0.0;
        let start_angle = world.rod.angle;
        Ok(Hand2d {
            params,
            start: world,
            start_angle,
        })
    }

    /// The scene's parameters.
    pub fn params(&self) -> &HandParams {
        &self.params
    }

    /// The settled initial world (fingers, rod), e.g. for drawing or custom experiments.
    pub fn initial_world(&self) -> &World {
        &self.start
    }

    /// Tip positions [left, right] in the settled grasp (m): θ that keeps all control points here
    /// holds the grasp still.
    pub fn rest_tips(&self) -> [[f64; 2]; 2] {
        let l = self.start.fingers[LEFT].tip();
        let r = self.start.fingers[RIGHT].tip();
        [[l.x, l.y], [r.x, r.y]]
    }

    fn state(&self, w: &World) -> [f64; 9] {
        let l = w.fingers[LEFT].tip();
        let r = w.fingers[RIGHT].tip();
        let rod = &w.rod;
        [
            l.x,
            l.y,
            r.x,
            r.y,
            rod.pos.x,
            rod.pos.y,
            rod.vel.x,
            rod.vel.y,
            rod.angle - self.start_angle,
        ]
    }

    fn frame(&self, w: &World, time: f64) -> Frame {
        Frame {
            time,
            fingers: w
                .fingers
                .iter()
                .map(|c| c.polyline().map(|p| [p.x, p.y]).collect())
                .collect(),
            rod: [w.rod.pos.x, w.rod.pos.y, w.rod.angle],
            contacts: w
                .contact_points()
                .iter()
                .map(|c| [c.point.x, c.point.y])
                .collect(),
            targets: [0, 2].map(|f| {
                w.drives[f]
                    .map(|d| [d.target.x, d.target.y])
                    .unwrap_or([0.0; 2])
            }),
        }
    }

    /// Simulates θ: the Bézier action, then the hold. Ends early once the outcome is decided
    /// (finger collision, dropped rod, instability).
    pub fn rollout(&self, theta: &[f64], record: bool) -> Rollout {
        let p = &self.params;
        let (cl, cr) = control_points(theta);
        let mut w = self.start.clone();
        let h = p.time_step;
        let n_app = (p.approach_time / h).round() as usize;
        let n_act = (p.action_time / h).round() as usize;
        let n_total = n_app + n_act + (p.hold_time / h).round() as usize;
        // The approach starts from the grasp's commanded targets, so the command is continuous.
        let from = [LEFT, RIGHT].map(|f| w.drives[f].expect("side fingers are driven").target);
        let mut traj = record.then(|| Trajectory {
            theta: theta.to_vec(),
            time_step: h,
            states: Vec::with_capacity(n_total),
            frames: Vec::with_capacity(n_total / p.frame_interval + 2),
            finger_radius: p.finger_radius(),
            rod_half_length: w.rod.half_length,
            rod_half_width: w.rod.half_width,
            action_time: p.action_time,
            label: String::new(),
        });
        // Region the rod must stay in: above the palm, within reach of the side fingers.
        let x_max = p.finger_spacing + p.side_finger_length;
        let y_max = 1.5 * p.side_finger_length;
        let mut label = None;
        let mut steps = 0;
        for step in 0..n_total {
            let t = step as f64 * h;
            for (i, (f, cp)) in [(LEFT, &cl), (RIGHT, &cr)].into_iter().enumerate() {
                let d = w.drives[f].as_mut().expect("side fingers are driven");
                if step < n_app {
                    let (e, de) = ease(step as f64 / n_app as f64);
                    let span = Vector2::new(cp[0][0], cp[0][1]) - from[i];
                    d.target = from[i] + span * e;
                    d.target_vel = span * (de / p.approach_time);
                } else {
                    let tau = ((step - n_app) as f64 * h / p.action_time).min(1.0);
                    let (u, du) = bezier(cp, tau);
                    d.target = Vector2::new(u[0], u[1]);
                    d.target_vel = if step < n_app + n_act {
                        Vector2::new(du[0], du[1]) / p.action_time
                    } else {
                        Vector2::zeros()
                    };
                }
            }
            if let Some(tr) = traj.as_mut() {
                if step % p.frame_interval == 0 {
                    tr.frames.push(self.frame(&w, t));
                }
            }
            w.step();
            steps += 1;
            if let Some(tr) = traj.as_mut() {
                tr.states.push(self.state(&w));
            }
            if !w.is_sane() {
                label = Some(labels::UNSTABLE);
                break;
            }
            if w.rod_on_palm() || w.rod.pos.x.abs() > x_max || w.rod.pos.y > y_max {
                label = Some(labels::DROPPED);
                break;
            }
            if w.fingers_touch(LEFT, MIDDLE, 0.0)
                || w.fingers_touch(MIDDLE, RIGHT, 0.0)
                || w.fingers_touch(LEFT, RIGHT, 0.0)
            {
                label = Some(labels::FINGER_COLLISION);
                break;
            }
        }
        let final_state = self.state(&w);
        let all_touching = [LEFT, MIDDLE, RIGHT]
            .iter()
            .all(|&f| w.finger_rod_gap(f) <= p.touch_tolerance);
        let (label, final_angle_deg) = match label {
            Some(l) => (l, None),
            None if !all_touching => (labels::LOST_CONTACT, Some(final_state[8].to_degrees())),
            // Success or angle_out_of_range is decided by the task's range in `Rollout::outcome`.
            None => (labels::HELD, Some(final_state[8].to_degrees())),
        };
        if let Some(tr) = traj.as_mut() {
            tr.frames.push(self.frame(&w, steps as f64 * h));
            tr.label = label.to_string();
        }
        Rollout {
            label,
            final_angle_deg,
            all_touching,
            steps,
            final_state,
            trajectory: traj,
        }
    }
}

/// Builds the scene for `params` and runs one rollout. Settling the grasp costs about one
/// rollout; to run many θ build a [`Hand2d`] once and call [`Hand2d::rollout`].
pub fn rollout(params: &HandParams, theta: &[f64], record: bool) -> Result<Rollout> {
    if theta.len() != 16 || theta.iter().any(|x| !x.is_finite()) {
        return Err(SimError::InvalidTheta(format!(
            "expected 16 finite numbers, got {} values",
            theta.len()
        )));
    }
    Ok(Hand2d::new(params.clone())?.rollout(theta, record))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn rejected(p: HandParams) -> String {
        p.validate().expect_err("should be rejected").to_string()
    }

    #[test]
    fn defaults_are_valid() {
        HandParams::default().validate().unwrap();
    }

    #[test]
    fn the_default_rod_is_the_fitted_rod() {
        // The default rod was chosen by the rule `with_fitted_rod` implements.
        let fitted = HandParams::default().with_fitted_rod().unwrap();
        assert_abs_diff_eq!(
            fitted.rod_length,
            HandParams::default().rod_length,
            epsilon = 0.0005
        );
    }

    #[test]
    fn a_fitted_rod_settles_into_the_grasp_of_a_changed_hand() {
        // A shorter middle finger holds the rod lower, where the curled side fingers are further
        // apart: the fitted rod is longer, settles into the pinch, and 2.5 mm longer overlaps the fingers.
        let low = HandParams {
            middle_finger_length: 0.030,
            ..HandParams::default()
        };
        let fitted = low.with_fitted_rod().unwrap();
        assert!(
            fitted.rod_length > low.rod_length + 0.003,
            "{} m",
            fitted.rod_length
        );
        Hand2d::new(fitted.clone()).unwrap();
        let longer = HandParams {
            rod_length: fitted.rod_length + 0.0025,
            ..fitted
        };
        assert!(matches!(
            Hand2d::new(longer),
            Err(SimError::InvalidParam {
                field: "rod_length",
                ..
            })
        ));
    }

    #[test]
    fn no_rod_fits_when_its_width_fills_the_gap() {
        let closed = HandParams {
            rod_width: 0.08,
            ..HandParams::default()
        };
        let err = closed.with_fitted_rod().unwrap_err().to_string();
        assert!(
            err.contains("rod_length") && err.contains("finger_spacing"),
            "{err}"
        );
    }

    #[test]
    fn rejects_each_non_positive_physical_field() {
        let base = HandParams::default();
        let cases: Vec<(&str, HandParams)> = vec![
            (
                "finger_spacing",
                HandParams {
                    finger_spacing: 0.0,
                    ..base.clone()
                },
            ),
            (
                "side_finger_length",
                HandParams {
                    side_finger_length: -1.0,
                    ..base.clone()
                },
            ),
            (
                "middle_finger_length",
                HandParams {
                    middle_finger_length: 0.0,
                    ..base.clone()
                },
            ),
            (
                "finger_thickness",
                HandParams {
                    finger_thickness: f64::NAN,
                    ..base.clone()
                },
            ),
            (
                "finger_depth",
                HandParams {
                    finger_depth: 0.0,
                    ..base.clone()
                },
            ),
            (
                "foam_modulus",
                HandParams {
                    foam_modulus: 0.0,
                    ..base.clone()
                },
            ),
            (
                "foam_density",
                HandParams {
                    foam_density: -60.0,
                    ..base.clone()
                },
            ),
            (
                "rod_length",
                HandParams {
                    rod_length: 0.0,
                    ..base.clone()
                },
            ),
            (
                "rod_width",
                HandParams {
                    rod_width: 0.0,
                    ..base.clone()
                },
            ),
            (
                "rod_mass",
                HandParams {
                    rod_mass: 0.0,
                    ..base.clone()
                },
            ),
            (
                "drive_stiffness",
                HandParams {
                    drive_stiffness: f64::INFINITY,
                    ..base.clone()
                },
            ),
            (
                "drive_max_force",
                HandParams {
                    drive_max_force: 0.0,
                    ..base.clone()
                },
            ),
            (
                "time_step",
                HandParams {
                    time_step: 0.0,
                    ..base.clone()
                },
            ),
            (
                "action_time",
                HandParams {
                    action_time: 0.0,
                    ..base.clone()
                },
            ),
            (
                "touch_tolerance",
                HandParams {
                    touch_tolerance: 0.0,
                    ..base.clone()
                },
            ),
            (
                "contact_margin",
                HandParams {
                    contact_margin: 0.0,
                    ..base.clone()
                },
            ),
            (
                "foam_damping_time",
                HandParams {
                    foam_damping_time: -0.1,
                    ..base.clone()
                },
            ),
            (
                "friction",
                HandParams {
                    friction: -0.5,
                    ..base.clone()
                },
            ),
            (
                "contact_damping_time",
                HandParams {
                    contact_damping_time: -0.001,
                    ..base.clone()
                },
            ),
            (
                "drive_damping",
                HandParams {
                    drive_damping: -1.0,
                    ..base.clone()
                },
            ),
            (
                "pinch_depth",
                HandParams {
                    pinch_depth: -0.001,
                    ..base.clone()
                },
            ),
            (
                "side_finger_curl",
                HandParams {
                    side_finger_curl: -0.1,
                    ..base.clone()
                },
            ),
            (
                "gravity",
                HandParams {
                    gravity: -9.81,
                    ..base.clone()
                },
            ),
            (
                "settle_time",
                HandParams {
                    settle_time: -1.0,
                    ..base.clone()
                },
            ),
            (
                "hold_time",
                HandParams {
                    hold_time: f64::NAN,
                    ..base.clone()
                },
            ),
            (
                "approach_time",
                HandParams {
                    approach_time: -0.3,
                    ..base.clone()
                },
            ),
        ];
        for (field, p) in cases {
            let msg = rejected(p);
            assert!(msg.contains(field), "{field}: {msg}");
        }
    }

    #[test]
    fn rejects_bad_counts_and_geometry() {
        let base = HandParams::default();
        assert!(rejected(HandParams {
            segments: 1,
            ..base.clone()
        })
        .contains("segments"));
        assert!(rejected(HandParams {
            segments: world::MAX_SEGMENTS + 1,
            ..base.clone()
        })
        .contains("segments"));
        assert!(rejected(HandParams {
            solver_sweeps: 0,
            ..base.clone()
        })
        .contains("solver_sweeps"));
        assert!(rejected(HandParams {
            frame_interval: 0,
            ..base.clone()
        })
        .contains("frame_interval"));
        assert!(rejected(HandParams {
            rod_length: 0.007,
            ..base.clone()
        })
        .contains("rod_length"));
        assert!(rejected(HandParams {
            middle_finger_length: base.side_finger_length,
            ..base.clone()
        })
        .contains("middle_finger_length"));
        assert!(rejected(HandParams {
            finger_spacing: 0.01,
            ..base.clone()
        })
        .contains("finger_spacing"));
        // A rod longer than the gap between the side fingers is caught when the scene is built.
        let long = HandParams {
            rod_length: 0.095,
            ..base
        };
        assert!(matches!(
            Hand2d::new(long),
            Err(SimError::InvalidParam {
                field: "rod_length",
                ..
            })
        ));
    }

    #[test]
    fn bezier_interpolates_its_end_points_and_differentiates() {
        let p = [[0.0, 0.0], [1.0, 2.0], [3.0, 2.0], [4.0, 0.0]];
        assert_eq!(bezier(&p, 0.0).0, [0.0, 0.0]);
        assert_eq!(bezier(&p, 1.0).0, [4.0, 0.0]);
        let (_, d) = bezier(&p, 0.3);
        let eps = 1e-6;
        let (a, b) = (bezier(&p, 0.3 + eps).0, bezier(&p, 0.3 - eps).0);
        assert_abs_diff_eq!(d[0], (a[0] - b[0]) / (2.0 * eps), epsilon = 1e-6);
        assert_abs_diff_eq!(d[1], (a[1] - b[1]) / (2.0 * eps), epsilon = 1e-6);
    }

    #[test]
    fn approach_moves_the_targets_smoothly_from_the_grasp_to_the_first_control_points() {
        let hand = crate::tasks::default_hand();
        let p = hand.params();
        let grasp = [0, 2].map(|f| hand.initial_world().drives[f].unwrap().target);
        let theta: Vec<f64> = (0..16)
            .map(|i| {
                if i % 2 == 0 {
                    if i < 8 {
                        -0.03
                    } else {
                        0.03
                    }
                } else {
                    0.09
                }
            })
            .collect();
        let tr = hand.rollout(&theta, true).trajectory.unwrap();
        // The first command is the grasp's own target: no jump at t = 0.
        for (k, g) in grasp.iter().enumerate() {
            assert_abs_diff_eq!(tr.frames[0].targets[k][0], g.x, epsilon = 1e-12);
            assert_abs_diff_eq!(tr.frames[0].targets[k][1], g.y, epsilon = 1e-12);
        }
        // At the end of the approach the targets are p_l1 and p_r1, where the Bézier starts.
        let n_app = (p.approach_time / p.time_step).round() as usize;
        assert_eq!(
            n_app % p.frame_interval,
            0,
            "a frame falls on the approach's end"
        );
        let f = &tr.frames[n_app / p.frame_interval];
        assert_abs_diff_eq!(f.time, p.approach_time, epsilon = 1e-9);
        assert_eq!(f.targets, [[theta[0], theta[1]], [theta[8], theta[9]]]);
        // In between, each step moves a target by at most 1.875× the mean speed (the ease's peak).
        let span = (Vector2::new(theta[0], theta[1]) - grasp[0]).norm();
        let per_frame = 1.875 * span / n_app as f64 * p.frame_interval as f64;
        for w in tr.frames[..=n_app / p.frame_interval].windows(2) {
            let d = Vector2::new(
                w[1].targets[0][0] - w[0].targets[0][0],
                w[1].targets[0][1] - w[0].targets[0][1],
            )
            .norm();
            assert!(
                d <= per_frame * 1.0001,
                "target jumped {d} m in one frame (limit {per_frame})"
            );
        }
        assert_eq!(ease(0.0), (0.0, 0.0));
        assert_eq!(ease(1.0), (1.0, 0.0));
        assert_abs_diff_eq!(ease(0.5).1, 1.875, epsilon = 1e-12);
    }

    #[test]
    fn mirror_theta_is_an_involution_that_swaps_sides() {
        let t: Vec<f64> = (0..16).map(|i| i as f64 * 0.01 - 0.05).collect();
        let m = mirror_theta(&t);
        assert_eq!(m[0], -t[8]);
        assert_eq!(m[9], t[1]);
        assert_eq!(mirror_theta(&m), t);
    }

    #[test]
    fn settled_grasp_holds_still_and_records_every_step() {
        let hand = crate::tasks::default_hand();
        let [l, r] = hand.rest_tips();
        let theta: Vec<f64> = [l, l, l, l, r, r, r, r].iter().flatten().copied().collect();
        let out = hand.rollout(&theta, true);
        assert_eq!(out.label, labels::HELD);
        assert!(out.all_touching);
        assert_abs_diff_eq!(out.final_angle_deg.unwrap(), 0.0, epsilon = 0.5);
        let p = hand.params();
        let steps =
            ((p.approach_time + p.action_time + p.hold_time) / p.time_step).round() as usize;
        let tr = out.trajectory.unwrap();
        assert_eq!(tr.states.len(), steps);
        assert_eq!(out.steps, steps);
        assert!(tr.frames.len() >= steps / p.frame_interval);
        assert_eq!(tr.states.last().unwrap(), &out.final_state);
    }

    #[test]
    fn pulling_a_side_finger_away_drops_the_rod_early() {
        let hand = crate::tasks::default_hand();
        let [l, _] = hand.rest_tips();
        // The right tip swings far outwards and down: the pinch opens and the rod falls.
        let away = [0.09, 0.03];
        let theta: Vec<f64> = [l, l, l, l, away, away, away, away]
            .iter()
            .flatten()
            .copied()
            .collect();
        let out = hand.rollout(&theta, false);
        assert!(
            out.label == labels::DROPPED || out.label == labels::LOST_CONTACT,
            "{}",
            out.label
        );
        if out.label == labels::DROPPED {
            assert!(
                out.steps
                    < ((hand.params().action_time + hand.params().hold_time)
                        / hand.params().time_step) as usize
            );
        }
    }

    #[test]
    fn finger_collision_is_detected_by_capsule_distance() {
        let hand = crate::tasks::default_hand();
        let mut w = hand.initial_world().clone();
        assert!(!w.fingers_touch(LEFT, MIDDLE, 0.0));
        assert!(!w.fingers_touch(MIDDLE, RIGHT, 0.0));
        assert!(!w.fingers_touch(LEFT, RIGHT, 0.0));
        // Bend the left finger clockwise at its first joint until it lies on the middle finger.
        w.fingers[LEFT].q[0] = -1.2;
        w.fingers[LEFT].kinematics();
        assert!(w.fingers_touch(LEFT, MIDDLE, 0.0));
        assert!(w.fingers_touch(MIDDLE, LEFT, 0.0));
        assert!(!w.fingers_touch(MIDDLE, RIGHT, 0.0));
    }
}
