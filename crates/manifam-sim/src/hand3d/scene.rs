//! The paper's 3-D scene (§4.2, Figure 4): three foam fingers hanging from the underside of a
//! roof-shaped palm, nine tendons (three per finger at 120°), a long thin cuboid on a platform
//! between the fingertips.
//!
//! # Layout (world frame: z up, the palm's ridge along x)
//! The palm is a roof, two faces meeting at a ridge along x. Each finger stands perpendicular
//! to the underside of its face, so it hangs down and leans towards the centre line by the roof
//! slope α. Fingers 0 and 1 sit on the +y face at x = ∓s, finger 2 on the −y face at x = 0,
//! opposite the gap between them (a thumb against two fingers). The cuboid lies on the platform
//! z = 0 along x, centred under the ridge; at rest every fingertip's surface is `rest_gap` from
//! the cuboid's side, so holding still touches nothing.
//!
//! # Control
//! θ ∈ ℝ⁹: θ₃ᵢ₊ₖ is the final shortening of tendon k of finger i (m). Tendon 0 of each finger
//! faces the cuboid, tendons 1 and 2 sit at +120° and +240° from it in the finger's section.
//! Each shortening is ramped linearly from 0 to θ over `ramp_time` (the paper's
//! a_t = l + (t/T)θ), then held for `hold_time`.
//!
//! # Outcome
//! The cuboid's rotation from its start, R = R_T R₀⁻¹, as an angle and a unit axis â (the
//! rotation vector's direction, so a counter-clockwise turn seen from above has â ≈ +ẑ).

use super::finger::{Finger, FingerSpec};
use super::tendon::{Tendon, TendonSpec};
use super::world::{ContactParams, Cuboid, FingerUnit, Plane, World};
use crate::{Result, SimError};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use std::cell::RefCell;
use std::f64::consts::PI;

thread_local! {
    /// The last rollout's world on this thread: the next one reuses its row buffers (about
    /// 6.6 MB in the scene, which a clone would allocate and copy), see [`World::reset_from`].
    static SCRATCH: RefCell<Option<World>> = const { RefCell::new(None) };
}

/// Tendons per finger.
pub const TENDONS_PER_FINGER: usize = 3;
/// Fingers of the hand.
pub const FINGERS: usize = 3;
/// Dimension of θ.
pub const THETA_DIM: usize = FINGERS * TENDONS_PER_FINGER;
/// Cuboid speed below which the scene may be at rest (m/s): 0.1 mm/s.
pub const REST_SPEED: f64 = 1e-4;
/// Cuboid turning rate below which the scene may be at rest (rad/s): 0.06°/s.
pub const REST_TURN: f64 = 1e-3;
/// Finger joint rate (rad/s, and m/s for the slides) below which the scene may be at rest:
/// 0.01 rad/s moves a fingertip by under 1 mm/s.
pub const REST_JOINT_RATE: f64 = 1e-2;
/// Time the scene must stay at rest to end a rollout (s): 20 ms, about half the fingers'
/// first period (46 ms), so a finger still ringing, which passes through rest for a moment,
/// does not end it.
pub const REST_TIME: f64 = 0.02;

/// Every physical and numerical parameter of the 3-D scene, SI units. Defaults and their reasons
/// are in [`SceneParams::default`] and `docs/hand3d.md`.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneParams {
    /// Finger length L (m). Default 0.08: the reference finger (`hand3d::reference`).
    pub finger_length: f64,
    /// Finger radius R (m). Default 0.010: a 20 mm foam cylinder.
    pub finger_radius: f64,
    /// Young's modulus of the foam E (Pa). Default 0.15 MPa (polyurethane foam, 0.05–0.2 MPa).
    pub young: f64,
    /// Poisson ratio of the foam. Default 0.3 (open-cell polyurethane, 0.25–0.35).
    pub poisson: f64,
    /// Foam density (kg/m³). Default 60 (dense polyurethane foam, 30–60).
    pub finger_density: f64,
    /// Kelvin–Voigt retardation time of the foam (s). Default 2 ms (loss factor 0.2–0.3 at the
    /// first mode).
    pub damping_time: f64,
    /// Joints per finger N. Default [`super::PRODUCTION_SEGMENTS`].
    pub segments: usize,
    /// Tendon offset from the finger axis (m). Default 9 mm: a line 1 mm under the surface.
    pub tendon_offset: f64,
    /// Axial stiffness of a tendon line E_t A_t (N). Default 10 kN (0.4 mm braided UHMWPE).
    pub line_ea: f64,
    /// Retardation time of the line (s). Default 1 ms (polymer fibre).
    pub line_damping_time: f64,
    /// Roof slope α (rad): each finger's lean from vertical towards the centre line. Default
    /// 15°: the bases sit 2 × 43 mm apart across the ridge, room for the palm between the
    /// roots, while the tips close to the cuboid's sides; a lean this small keeps each finger
    /// hanging nearly along gravity.
    pub roof_slope: f64,
    /// Distance s along x of fingers 0 and 1 from the centre (m). Default 0.030: the cuboid's
    /// quarter points, leaving a 40 mm gap between the two finger surfaces and a 30 mm lever
    /// about the cuboid's centre.
    pub finger_spread: f64,
    /// Gap between each fingertip's surface and the cuboid's side at rest (m). Default 2 mm: a
    /// hand placed around an object without touching it.
    pub rest_gap: f64,
    /// Height of each fingertip point (the tip section's centre) above the platform at rest (m).
    /// Default 0.012: the tip's rounded end clears the platform by 2 mm and the tip touches
    /// the cuboid's side in its upper half.
    pub tip_height: f64,
    /// Cuboid length along x (m). Default 0.120: a long thin object, wider than the two-finger
    /// side of the hand (2s + 2R = 80 mm) so both fingers can reach it.
    pub cuboid_length: f64,
    /// Cuboid width along y (m). Default 0.024: a flat stick lying on its wide face.
    pub cuboid_width: f64,
    /// Cuboid height along z (m). Default 0.016: the fingertips (radius 10 mm, tip point at
    /// 12 mm) then meet its side rather than its top edge. A 20 × 20 mm section was tried
    /// first: most pushes rolled it about its long axis (a square bar tips at 45°).
    pub cuboid_height: f64,
    /// Cuboid mass (kg). Default 0.030: 120 × 24 × 16 mm of wood at ≈ 650 kg/m³.
    pub cuboid_mass: f64,
    /// Normal stiffness of a foam-finger contact (N/m). Default 2000: Hertz-like foam
    /// indentation, about E·2R (1.5 kN/m) with the textile skin stiffening it.
    pub finger_contact_stiffness: f64,
    /// Normal damping of a foam-finger contact (N·s/m). Default 2: 1 ms of the stiffness, the
    /// foam's retardation scale.
    pub finger_contact_damping: f64,
    /// Friction of the fingers' textile skin on the cuboid. Default 0.8 (fabric on wood
    /// 0.6–1.0).
    pub finger_friction: f64,
    /// Friction of foam on foam and foam on the palm. Default 1.0 (foam on foam ≈ 1).
    pub self_friction: f64,
    /// Friction of the cuboid on the platform. Default 0.4 (wood on wood, 0.25–0.5).
    pub platform_friction: f64,
    /// Normal stiffness of the platform under one vertex of the cuboid (N/m). Default 2e4:
    /// rigid-on-rigid, stiff enough that the cuboid resting on its four bottom vertices sinks
    /// 3.7 µm under its weight. The contact is one patch (`hand3d::platform`).
    pub platform_stiffness: f64,
    /// Normal damping of the platform under one vertex of the cuboid (N·s/m). Default 5.
    pub platform_damping: f64,
    /// Gap below which a contact row is made (m). Default 1 mm.
    pub contact_margin: f64,
    /// Time over which the tendons are shortened to θ (s). Default 0.6: 20 mm of line in 0.6 s
    /// is 33 mm/s, a hobby-servo spool; slow against the finger's first mode (22 Hz).
    pub ramp_time: f64,
    /// Time θ is held after the ramp before the cuboid is judged (s). Default 0.3: the fingers'
    /// vibration decays in τ ≈ 2/(τ_v ω₁²) ≈ 50 ms and a sliding cuboid stops within
    /// v/(μg) < 0.1 s.
    pub hold_time: f64,
    /// Time step h (s). Default 2 ms: the largest step the task's convergence check passes
    /// with a margin (over its 300 θ, halving h flips 5.0 % of the successes at 2 ms, 6.3 % at
    /// 2.5 ms and 9.5 % at 3 ms against a limit of 10 %; `docs/hand3d.md`, "Cost").
    pub dt: f64,
    /// Largest number of Gauss–Seidel sweeps per step. Default 12.
    pub sweeps: usize,
    /// The sweeps of a step stop once no row's residual changes by more than this in a sweep
    /// (m/s). Default 1e-6 m/s: a position error of h · 1e-6 = 1 nm per step. 0 runs every
    /// sweep.
    pub solver_tolerance: f64,
    /// Whether a rollout ends once the scene is at rest after the ramp (see
    /// [`Hand3d::rollout`]). Default true.
    pub stop_at_rest: bool,
    /// Time the cuboid settles on the platform before the action starts (s). Default 0.05.
    pub settle_time: f64,
    /// Gravity (m/s², along −z). Default 9.81.
    pub gravity: f64,
}

impl Default for SceneParams {
    fn default() -> Self {
        SceneParams {
            finger_length: super::reference::LENGTH,
            finger_radius: super::reference::RADIUS,
            young: super::reference::YOUNG,
            poisson: super::reference::POISSON,
            finger_density: super::reference::DENSITY,
            damping_time: super::reference::DAMPING_TIME,
            segments: super::PRODUCTION_SEGMENTS,
            tendon_offset: super::reference::TENDON_OFFSET,
            line_ea: super::reference::LINE_EA,
            line_damping_time: 1e-3,
            roof_slope: 15f64.to_radians(),
            finger_spread: 0.030,
            rest_gap: 0.002,
            tip_height: 0.012,
            cuboid_length: 0.120,
            cuboid_width: 0.024,
            cuboid_height: 0.016,
            cuboid_mass: 0.030,
            finger_contact_stiffness: 2000.0,
            finger_contact_damping: 2.0,
            finger_friction: 0.8,
            self_friction: 1.0,
            platform_friction: 0.4,
            platform_stiffness: 2.0e4,
            platform_damping: 5.0,
            contact_margin: 0.001,
            ramp_time: 0.6,
            hold_time: 0.3,
            dt: 2e-3,
            sweeps: 12,
            solver_tolerance: 1e-6,
            stop_at_rest: true,
            settle_time: 0.05,
            gravity: 9.81,
        }
    }
}

impl SceneParams {
    /// The three refinements a convergence check compares these settings against, by name:
    /// half the time step ("h/2"), twice the links ("2N") and twice the solver sweeps ("2
    /// sweeps"). The sweep count is a cap under a stopping tolerance, so doubling the sweeps
    /// doubles the cap and tightens the tolerance tenfold.
    pub fn refinements(&self) -> [(&'static str, SceneParams); 3] {
        [
            (
                "h/2",
                SceneParams {
                    dt: self.dt / 2.0,
                    ..self.clone()
                },
            ),
            (
                "2N",
                SceneParams {
                    segments: 2 * self.segments,
                    ..self.clone()
                },
            ),
            (
                "2 sweeps",
                SceneParams {
                    sweeps: 2 * self.sweeps,
                    solver_tolerance: self.solver_tolerance / 10.0,
                    ..self.clone()
                },
            ),
        ]
    }
}

/// What became of one rollout.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout3d {
    /// Rotation angle of the cuboid from its start (degrees, in [0, 180]).
    pub angle_deg: f64,
    /// Unit rotation axis â (world frame); +ẑ for a counter-clockwise turn seen from above.
    pub axis: Vector3<f64>,
    /// Whether every value stayed finite.
    pub finite: bool,
    /// Steps taken.
    pub steps: usize,
    /// Gauss–Seidel sweeps run over all steps.
    pub sweeps: u64,
    /// The cuboid at the end.
    pub cuboid: Cuboid,
    /// Frames every `record` steps, when asked for.
    pub frames: Vec<Frame>,
}

/// One recorded instant of a rollout, for drawing.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Time (s).
    pub time: f64,
    /// Each finger's centre line, base to tip (m).
    pub fingers: Vec<Vec<Vector3<f64>>>,
    /// Each tendon's eyelets, finger by finger (m).
    pub tendons: Vec<Vec<Vector3<f64>>>,
    /// The cuboid.
    pub cuboid: Cuboid,
}

/// The 3-D hand scene, settled once and cloned for every rollout.
#[derive(Debug, Clone)]
pub struct Hand3d {
    params: SceneParams,
    settled: World,
}

fn positive(field: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SimError::InvalidParam {
            field,
            message: format!("{v} must be a positive finite number"),
        })
    }
}

impl Hand3d {
    /// Builds the scene and lets the cuboid settle on the platform.
    pub fn new(params: SceneParams) -> Result<Self> {
        let p = &params;
        for (f, v) in [
            ("finger_length", p.finger_length),
            ("finger_radius", p.finger_radius),
            ("young", p.young),
            ("finger_density", p.finger_density),
            ("tendon_offset", p.tendon_offset),
            ("line_ea", p.line_ea),
            ("cuboid_length", p.cuboid_length),
            ("cuboid_width", p.cuboid_width),
            ("cuboid_height", p.cuboid_height),
            ("cuboid_mass", p.cuboid_mass),
            ("finger_contact_stiffness", p.finger_contact_stiffness),
            ("platform_stiffness", p.platform_stiffness),
            ("ramp_time", p.ramp_time),
            ("dt", p.dt),
        ] {
            positive(f, v)?;
        }
        if p.tendon_offset >= p.finger_radius {
            return Err(SimError::InvalidParam {
                field: "tendon_offset",
                message: format!(
                    "{} m must be inside the finger (radius {} m)",
                    p.tendon_offset, p.finger_radius
                ),
            });
        }
        if p.segments < 2 || p.sweeps == 0 {
            return Err(SimError::InvalidParam {
                field: "segments",
                message: format!(
                    "segments = {} and sweeps = {} must be at least 2 and 1",
                    p.segments, p.sweeps
                ),
            });
        }
        if !(p.roof_slope.is_finite() && p.roof_slope.abs() < 0.5 * PI) {
            return Err(SimError::InvalidParam {
                field: "roof_slope",
                message: format!(
                    "{} rad must lie strictly between −π/2 and π/2",
                    p.roof_slope
                ),
            });
        }
        let world = build_world(p);
        let mut settled = world;
        let settle = (p.settle_time / p.dt).round() as usize;
        for _ in 0..settle {
            settled.step();
        }
        settled.time = 0.0;
        Ok(Hand3d { params, settled })
    }

    /// The scene's parameters.
    pub fn params(&self) -> &SceneParams {
        &self.params
    }

    /// The settled world the rollouts start from.
    pub fn world(&self) -> &World {
        &self.settled
    }

    /// Steps of the action: ramp and hold.
    pub fn action_steps(&self) -> usize {
        ((self.params.ramp_time + self.params.hold_time) / self.params.dt).round() as usize
    }

    /// Runs θ (nine final shortenings, m) from the settled scene; records a frame every
    /// `record` steps if given.
    ///
    /// # Stopping at rest
    /// With `stop_at_rest`, the rollout ends before the hold is over once, after the ramp (so
    /// every command is constant and the scene is autonomous and dissipative), for
    /// [`REST_TIME`] the cuboid moves slower than [`REST_SPEED`] and turns
    /// slower than [`REST_TURN`] and no finger joint moves faster than [`REST_JOINT_RATE`]. A
    /// scene at rest under constant commands stays at rest, so the final state is the one
    /// the full hold would reach, up to the creep these speeds allow over the remaining hold
    /// (under 0.02° of turn in 0.3 s). What it would miss is a state that is momentarily at
    /// rest and then starts again without a change of command: a contact that is about to
    /// slip while every speed is below the thresholds for 20 ms. The measured effect on the
    /// outcome is in `docs/hand3d.md` ("Cost").
    pub fn rollout(&self, theta: &[f64], record: Option<usize>) -> Rollout3d {
        assert_eq!(theta.len(), THETA_DIM, "θ has one shortening per tendon");
        let p = &self.params;
        let mut w = match SCRATCH.with(|s| s.borrow_mut().take()) {
            Some(mut w) => {
                w.reset_from(&self.settled);
                w
            }
            None => self.settled.clone(),
        };
        let q0 = w.cuboid.rot;
        let sweeps0 = w.sweeps_run;
        let ramp = (p.ramp_time / p.dt).round().max(1.0);
        let steps = self.action_steps();
        let mut frames = Vec::new();
        let mut finite = true;
        let mut taken = 0;
        let mut at_rest = 0;
        for step in 0..steps {
            if let Some(k) = record {
                if step % k.max(1) == 0 {
                    frames.push(frame(&w));
                }
            }
            let s = ((step + 1) as f64 / ramp).min(1.0);
            for (f, unit) in w.fingers.iter_mut().enumerate() {
                for (k, t) in unit.tendons.iter_mut().enumerate() {
                    t.shortening = s * theta[TENDONS_PER_FINGER * f + k];
                }
            }
            w.step();
            let c = &w.cuboid;
            taken = step + 1;
            if !(c.pos.iter().all(|x| x.is_finite()) && c.omega.iter().all(|x| x.is_finite())) {
                finite = false;
                break;
            }
            if p.stop_at_rest && s >= 1.0 {
                let still = c.vel.norm() < REST_SPEED
                    && c.omega.norm() < REST_TURN
                    && w.fingers
                        .iter()
                        .all(|u| u.finger.max_speed() < REST_JOINT_RATE);
                at_rest = if still { at_rest + 1 } else { 0 };
                if at_rest as f64 * p.dt >= REST_TIME - 0.5 * p.dt {
                    break;
                }
            }
        }
        if record.is_some() {
            frames.push(frame(&w));
        }
        let rel = w.cuboid.rot * q0.inverse();
        let v = rel.scaled_axis();
        let angle = v.norm();
        let axis = if angle > 0.0 { v / angle } else { Vector3::z() };
        let out = Rollout3d {
            angle_deg: angle.to_degrees(),
            axis,
            finite: finite && angle.is_finite(),
            steps: taken,
            sweeps: w.sweeps_run - sweeps0,
            cuboid: w.cuboid,
            frames,
        };
        SCRATCH.with(|s| *s.borrow_mut() = Some(w));
        out
    }
}

fn frame(w: &World) -> Frame {
    Frame {
        time: w.time,
        fingers: w
            .fingers
            .iter()
            .map(|u| u.finger.polyline().collect())
            .collect(),
        tendons: w
            .fingers
            .iter()
            .flat_map(|u| u.tendons.iter().map(|t| t.eyelets(&u.finger).collect()))
            .collect(),
        cuboid: w.cuboid,
    }
}

/// Finger i's base point and axis: fingers 0 and 1 on the +y roof face at x = ∓s, finger 2 on
/// the −y face at x = 0, each tip `rest_gap` from the cuboid's side at `tip_height`.
pub fn finger_placement(p: &SceneParams, i: usize) -> (Vector3<f64>, Vector3<f64>) {
    let (x, side) = match i {
        0 => (-p.finger_spread, 1.0),
        1 => (p.finger_spread, 1.0),
        _ => (0.0, -1.0),
    };
    let (sa, ca) = p.roof_slope.sin_cos();
    let axis = Vector3::new(0.0, -side * sa, -ca);
    let tip = Vector3::new(
        x,
        side * (0.5 * p.cuboid_width + p.finger_radius + p.rest_gap),
        p.tip_height,
    );
    (tip - axis * p.finger_length, axis)
}

fn build_world(p: &SceneParams) -> World {
    let mut units = Vec::with_capacity(FINGERS);
    let mut palm = Vec::with_capacity(3);
    for i in 0..FINGERS {
        let (base, axis) = finger_placement(p, i);
        // Base frame: z along the finger, x along the ridge; y = z × x then faces the centre
        // line for the +y fingers and away from it for finger 2.
        let y = axis.cross(&Vector3::x());
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::from_columns(&[Vector3::x(), y, axis]),
        ));
        let finger = Finger::new(FingerSpec {
            base,
            base_rotation: rot,
            length: p.finger_length,
            radius: p.finger_radius,
            segments: p.segments,
            young: p.young,
            poisson: p.poisson,
            density: p.finger_density,
            damping_time: p.damping_time,
        });
        let inward = if i < 2 { 0.5 * PI } else { -0.5 * PI };
        let tendons = (0..TENDONS_PER_FINGER)
            .map(|k| {
                let spec = TendonSpec {
                    angle: inward + 2.0 * PI * k as f64 / TENDONS_PER_FINGER as f64,
                    offset: p.tendon_offset,
                    line_ea: p.line_ea,
                    line_damping: p.line_ea / p.finger_length * p.line_damping_time,
                };
                Tendon::new(spec, &finger)
            })
            .collect();
        if i == 0 || i == 2 {
            // The roof face under which this finger hangs; its outward normal is the axis.
            palm.push(Plane {
                point: base,
                normal: axis,
            });
        }
        units.push(FingerUnit {
            finger,
            tendons,
            radius: p.finger_radius,
        });
    }
    // The platform is a plane for the fingers too.
    palm.push(Plane {
        point: Vector3::zeros(),
        normal: Vector3::z(),
    });
    let half = Vector3::new(p.cuboid_length, p.cuboid_width, p.cuboid_height) * 0.5;
    let cuboid = Cuboid {
        pos: Vector3::new(0.0, 0.0, half.z),
        rot: UnitQuaternion::identity(),
        vel: Vector3::zeros(),
        omega: Vector3::zeros(),
        mass: p.cuboid_mass,
        half,
    };
    let contact = ContactParams {
        finger_stiffness: p.finger_contact_stiffness,
        finger_damping: p.finger_contact_damping,
        finger_friction: p.finger_friction,
        platform_stiffness: p.platform_stiffness,
        platform_damping: p.platform_damping,
        platform_friction: p.platform_friction,
        self_friction: p.self_friction,
        margin: p.contact_margin,
    };
    let mut w = World::new(
        units,
        cuboid,
        Some(0.0),
        Vector3::new(0.0, 0.0, -p.gravity),
        contact,
        p.dt,
        p.sweeps,
    );
    w.tolerance = p.solver_tolerance;
    w.set_palm(palm);
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fingertips_sit_rest_gap_from_the_cuboid_and_hang_towards_it() {
        let p = SceneParams::default();
        let hand = Hand3d::new(p.clone()).unwrap();
        let w = hand.world();
        for (i, u) in w.fingers.iter().enumerate() {
            let tip = u.finger.tip();
            let (_, axis) = finger_placement(&p, i);
            assert!(axis.z < 0.0);
            let gap = tip.y.abs() - 0.5 * p.cuboid_width - p.finger_radius;
            assert!((gap - p.rest_gap).abs() < 2e-4, "finger {i}: gap {gap}");
            // The inward tendon (k = 0) sits on the side facing the cuboid.
            let eyelet = u.tendons[0].eyelets(&u.finger).last().unwrap();
            assert!(eyelet.y.abs() < tip.y.abs(), "finger {i}");
        }
        assert_eq!(w.finger_contacts(), 0);
        // The cuboid rests on the platform: its weight is carried.
        let mg = p.cuboid_mass * p.gravity;
        assert!((w.platform_force() - mg).abs() < 1e-3 * mg);
    }

    #[test]
    fn holding_still_leaves_the_cuboid_where_it_was() {
        let hand = Hand3d::new(SceneParams::default()).unwrap();
        let r = hand.rollout(&[0.0; THETA_DIM], None);
        assert!(r.finite);
        assert!(r.angle_deg < 0.01, "{}", r.angle_deg);
    }

    /// A rollout on a thread that ran another one before (reusing its world's buffers) gives
    /// the bits of one on a fresh thread (a clone of the settled world).
    #[test]
    fn a_reused_world_gives_the_bits_of_a_fresh_clone() {
        let hand = std::sync::Arc::new(Hand3d::new(SceneParams::default()).unwrap());
        let theta = [
            0.012, 0.002, 0.001, 0.004, 0.010, 0.012, 0.015, 0.003, 0.011,
        ];
        let fresh = {
            let hand = hand.clone();
            std::thread::spawn(move || hand.rollout(&theta, None))
                .join()
                .unwrap()
        };
        hand.rollout(&[0.02, 0.0, 0.0, 0.0, 0.02, 0.0, 0.02, 0.0, 0.0], None);
        let reused = hand.rollout(&theta, None);
        assert_eq!(fresh.angle_deg.to_bits(), reused.angle_deg.to_bits());
        assert_eq!(fresh.steps, reused.steps);
        assert_eq!(fresh.sweeps, reused.sweeps);
        assert_eq!(fresh.cuboid, reused.cuboid);
    }

    #[test]
    fn bad_parameters_are_named() {
        let p = SceneParams {
            tendon_offset: 0.02,
            ..SceneParams::default()
        };
        let e = Hand3d::new(p).unwrap_err().to_string();
        assert!(e.contains("tendon_offset"), "{e}");
        let p = SceneParams {
            dt: 0.0,
            ..SceneParams::default()
        };
        assert!(Hand3d::new(p).unwrap_err().to_string().contains("dt"));
    }
}
