//! The planar contact world: soft finger chains, one rigid rod (a box), a palm plane, and a
//! projected Gauss–Seidel solver for contacts, Coulomb friction and fingertip drives.
//!
//! # Constraint rows
//! Every interaction is one row with Jacobian J (relative velocity Ċ = J v), solved for an
//! impulse λ per step. Soft rows follow the implicit spring–damper of stiffness k and damping c
//! (Catto's "soft constraints", the same idea as MuJoCo's soft constraints and ODE's ERP/CFM):
//!
//! Ċ⁺ + (β/h) C + γ λ = 0,  γ = 1 / (h (c + h k)),  β = h k / (c + h k),
//!
//! so a row is exactly an implicitly stepped spring–damper acting on the constraint error C.
//! - contact normal (a finger's link piece vs the rod, a box, or the palm), λ ≥ 0: the foam as a
//!   Winkler foundation, force k_A·A(δ) with A the overlap area at depth δ ([`Contact`]),
//!   linearised about the step's depth into a spring of stiffness k_A·A′ with C = −A/A′; while
//!   the gap is still open the row is speculative (Ċ⁺ ≥ −C/h, no force);
//! - friction: tangent velocity → 0, |λ_t| ≤ μ λ_n (Coulomb cone, which is a box in 2-D);
//! - drive: the tip point tracks its target u(t) per axis, |λ| ≤ F_max h (a saturating servo).
//!
//! Each row's response W = A⁻¹ Jᵀ uses the finger's factored implicit matrix A = M + hD + h²K
//! (see [`super::chain`]), so springs, contacts and drives are consistent within one step. The
//! solver runs a fixed number of sweeps in a fixed row order (alternating direction), warm-started from the last step's
//! impulses, so a rollout is bitwise reproducible.

use super::chain::{cross, Chain};
use super::geom::{closest_segment_segment, slice_overlaps, Rect};
use nalgebra::{Vector2, Vector3};

/// Largest number of joints per finger the solver's fixed-size rows hold.
pub const MAX_SEGMENTS: usize = 48;
const NONE: usize = usize::MAX;

/// The rigid object: a slender box (a cuboid whose section in the plane is a rectangle), its
/// centre, angle, velocities, mass properties and shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rod {
    /// Centre of mass (m).
    pub pos: Vector2<f64>,
    /// Angle β of the long axis from +x (rad, counter-clockwise positive, not wrapped).
    pub angle: f64,
    /// Velocity of the centre (m/s).
    pub vel: Vector2<f64>,
    /// Angular velocity (rad/s).
    pub omega: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Moment of inertia about the centre (kg·m²).
    pub inertia: f64,
    /// Half length along the long axis, centre to end face (m).
    pub half_length: f64,
    /// Half width across the long axis, centre to side face (m).
    pub half_width: f64,
}

impl Rod {
    /// The box's rectangle in the plane.
    pub fn rect(&self) -> Rect {
        Rect::new(self.pos, self.angle, self.half_length, self.half_width)
    }
    /// Distance from the centre to a corner (m).
    pub fn bounding_radius(&self) -> f64 {
        self.half_length.hypot(self.half_width)
    }
    /// Kinetic energy (J).
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.mass * self.vel.norm_squared() + 0.5 * self.inertia * self.omega * self.omega
    }
}

/// A fingertip servo: the tip is pulled to `target` by a saturating spring–damper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Target point u(t) (m).
    pub target: Vector2<f64>,
    /// Target velocity u̇(t) (m/s), so the damper acts on the tracking error only.
    pub target_vel: Vector2<f64>,
    /// Stiffness (N/m).
    pub stiffness: f64,
    /// Damping (N·s/m).
    pub damping: f64,
    /// Largest force per axis (N).
    pub max_force: f64,
}

/// Contact material of a world: foam contacts as a Winkler foundation.
///
/// The normal force of a contact is the foam's pressure integrated over the overlap of the two
/// bodies: F = k_A · A, with A the area (m²) in the plane over which the rigid body (rod or
/// palm) overlaps a finger piece, and k_A (N/m²) the foundation's stiffness per unit overlap
/// area. It is a property of the materials, so a finger touches the rod as stiffly whatever its
/// number of links: each link's row carries the part of the overlap that lies on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Foundation stiffness of a finger against the rod, per unit overlap area (N/m²).
    pub rod_stiffness: f64,
    /// Foundation stiffness of a finger against the palm, per unit overlap area (N/m²).
    pub palm_stiffness: f64,
    /// Kelvin–Voigt retardation time of the contact (s): each row's damping is this times its
    /// stiffness.
    pub damping_time: f64,
    /// Coulomb friction coefficient μ between fingers and rod (and palm).
    pub friction: f64,
    /// Gap below which a contact row is created (m).
    pub margin: f64,
}

/// Depth (m) a speculative row lets a closing pair reach within one step: far below the foam's
/// indentations (µm to mm), far above round-off.
const SLOP: f64 = 1e-7;

/// Smallest depth step (m) of the difference that gives a contact's tangent stiffness.
const DEPTH_STEP: f64 = 1e-8;

#[derive(Clone)]
struct Row {
    finger: usize,
    nf: usize,
    jf: [f64; MAX_SEGMENTS],
    wf: [f64; MAX_SEGMENTS],
    rod: bool,
    jr: [f64; 3],
    wr: [f64; 3],
    bias: f64,
    gamma: f64,
    inv_m: f64,
    lo: f64,
    hi: f64,
    lambda: f64,
    normal_row: usize,
    slot: usize,
    /// Where a contact normal row's force acts (m), for drawing.
    point: Vector2<f64>,
}

impl Row {
    fn empty() -> Self {
        Row {
            finger: NONE,
            nf: 0,
            jf: [0.0; MAX_SEGMENTS],
            wf: [0.0; MAX_SEGMENTS],
            rod: false,
            jr: [0.0; 3],
            wr: [0.0; 3],
            bias: 0.0,
            gamma: 0.0,
            inv_m: 0.0,
            lo: 0.0,
            hi: 0.0,
            lambda: 0.0,
            normal_row: NONE,
            slot: 0,
            point: Vector2::zeros(),
        }
    }
}

/// One contact point found in the last step, for drawing and inspection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactPoint {
    /// Finger index.
    pub finger: usize,
    /// Where the contact force acts (m): the centroid of the overlap, or the finger surface's
    /// closest point while the contact is still open.
    pub point: Vector2<f64>,
    /// Normal impulse of the last step divided by h: the mean normal force (N).
    pub force: f64,
    /// Whether the contact is with the rod (else with the palm).
    pub with_rod: bool,
}

/// A planar world: fingers, their optional drives, a rod, gravity and an optional palm plane.
#[derive(Clone)]
pub struct World {
    /// The finger chains.
    pub fingers: Vec<Chain>,
    /// Finger radii (m), one per finger: each link is a capsule of this radius.
    pub radii: Vec<f64>,
    /// Drives, one per finger (`None` for a passive finger).
    pub drives: Vec<Option<Drive>>,
    /// The rod.
    pub rod: Rod,
    /// Gravity (m/s²).
    pub gravity: Vector2<f64>,
    /// Height of the palm plane y = palm (m), or `None` for no palm.
    pub palm: Option<f64>,
    /// Contact material.
    pub contact: Contact,
    /// Time step h (s).
    pub h: f64,
    /// Gauss–Seidel sweeps per step.
    pub sweeps: usize,
    /// Time (s).
    pub time: f64,
    rows: Vec<Row>,
    n_rows: usize,
    cache: Vec<f64>,
    slot_base: Vec<usize>,
}

// Warm-start slots per finger: 6 per piece (normal and tangent of each half of the rod contact,
// palm normal, palm tangent) for the stub and N links, then 2 for the drive.
const PIECE_SLOTS: usize = 6;
fn slots_for(n: usize) -> usize {
    PIECE_SLOTS * (n + 1) + 2
}

impl World {
    /// A world from its parts; allocates every buffer the steps use.
    // Every part is required and independent; a builder would only rename the arguments.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        fingers: Vec<Chain>,
        radii: Vec<f64>,
        drives: Vec<Option<Drive>>,
        rod: Rod,
        gravity: Vector2<f64>,
        palm: Option<f64>,
        contact: Contact,
        h: f64,
        sweeps: usize,
    ) -> Self {
        assert_eq!(fingers.len(), radii.len(), "one radius per finger");
        assert_eq!(fingers.len(), drives.len(), "one drive slot per finger");
        assert!(
            fingers.iter().all(|f| f.segments() <= MAX_SEGMENTS),
            "at most {MAX_SEGMENTS} segments per finger"
        );
        let mut slot_base = Vec::with_capacity(fingers.len());
        let mut total = 0;
        for f in &fingers {
            slot_base.push(total);
            total += slots_for(f.segments());
        }
        let max_rows = total;
        World {
            fingers,
            radii,
            drives,
            rod,
            gravity,
            palm,
            contact,
            h,
            sweeps,
            time: 0.0,
            rows: vec![Row::empty(); max_rows],
            n_rows: 0,
            cache: vec![0.0; total],
            slot_base,
        }
    }

    fn soft(&self, k: f64, c: f64) -> (f64, f64) {
        let h = self.h;
        let d = c + h * k;
        (1.0 / (h * d), h * k / d)
    }

    /// The soft row of a foam contact of stiffness `k_a` (N/m²) at depth δ with overlap `area`,
    /// and `deeper` at δ + ε: the force k_A·A linearised about δ, F(δ + Δ) ≈ k_A (A + A′Δ), as a
    /// spring of stiffness k_t = k_A·A′ on the offset error −A/A′ (the depth at which the
    /// linearised force vanishes, relative to now), damped by the contact's τ·k_t.
    /// Returns the row's (γ, β) and that offset error.
    fn foam_row(
        &self,
        k_a: f64,
        area: f64,
        deeper: f64,
        eps: f64,
        depth: f64,
    ) -> ((f64, f64), f64) {
        let slope = (deeper - area) / eps;
        // A′ ≥ A/δ for every overlap that grows at least linearly; the secant guards round-off.
        let slope = slope.max(area / depth.max(1e-12));
        let k = k_a * slope;
        (self.soft(k, self.contact.damping_time * k), -area / slope)
    }

    fn push_row(&mut self) -> usize {
        let i = self.n_rows;
        self.n_rows += 1;
        let r = &mut self.rows[i];
        r.finger = NONE;
        r.nf = 0;
        r.rod = false;
        r.gamma = 0.0;
        r.bias = 0.0;
        r.normal_row = NONE;
        i
    }

    /// Fills the finger part of row `ri` for a point on link `link` (NONE = fixed stub).
    fn set_finger_part(
        &mut self,
        ri: usize,
        f: usize,
        link: usize,
        p: Vector2<f64>,
        dirn: Vector2<f64>,
        sign: f64,
    ) {
        let row = &mut self.rows[ri];
        row.finger = f;
        let chain = &self.fingers[f];
        if link == NONE {
            row.nf = 0;
            return;
        }
        let n = chain.segments();
        row.nf = n;
        chain.point_jacobian(link, p, dirn, &mut row.jf[..n]);
        for j in 0..n {
            row.jf[j] *= sign;
        }
        row.wf[..n].copy_from_slice(&row.jf[..n]);
        chain.solve(&mut row.wf[..n]);
    }

    fn set_rod_part(&mut self, ri: usize, p: Vector2<f64>, dirn: Vector2<f64>) {
        let rod = self.rod;
        let row = &mut self.rows[ri];
        row.rod = true;
        row.jr = [dirn.x, dirn.y, cross(p - rod.pos, dirn)];
        row.wr = [
            row.jr[0] / rod.mass,
            row.jr[1] / rod.mass,
            row.jr[2] / rod.inertia,
        ];
    }

    /// Makes row `ri` a one-sided non-penetration row for a contact with signed gap `gap`: a
    /// separated pair may close the gap within one step; a penetrating one is pushed out softly.
    fn set_contact_normal(
        &mut self,
        ri: usize,
        gap: f64,
        (gamma_c, beta_c): (f64, f64),
        slot: usize,
    ) {
        let h = self.h;
        let row = &mut self.rows[ri];
        if gap > 0.0 {
            // Closing the gap is free; the step may end up to SLOP inside, where the foam's soft
            // row takes over. Without it round-off can leave the pair at a gap of +1e-19 m, held
            // there rigidly by this row step after step.
            row.bias = (gap + SLOP) / h;
        } else {
            row.bias = beta_c * gap / h;
            row.gamma = gamma_c;
        }
        row.lo = 0.0;
        row.hi = f64::INFINITY;
        row.slot = slot;
    }

    /// Makes row `ri` the Coulomb friction row of the normal row `normal_row`.
    fn set_friction(&mut self, ri: usize, normal_row: usize, slot: usize) {
        let row = &mut self.rows[ri];
        row.normal_row = normal_row;
        row.slot = slot;
    }

    fn finish_row(&mut self, ri: usize) {
        let row = &mut self.rows[ri];
        let mut jw = 0.0;
        for j in 0..row.nf {
            jw += row.jf[j] * row.wf[j];
        }
        if row.rod {
            jw += row.jr[0] * row.wr[0] + row.jr[1] * row.wr[1] + row.jr[2] * row.wr[2];
        }
        row.inv_m = 1.0 / (jw + row.gamma);
    }

    /// The pieces of finger f as capsule centre segments: the stub (link NONE), then links 0..N.
    fn piece(&self, f: usize, i: usize) -> (Vector2<f64>, Vector2<f64>, usize) {
        let c = &self.fingers[f];
        if i == 0 {
            (c.base(), c.o[0], NONE)
        } else {
            (c.o[i - 1], c.o[i], i - 1)
        }
    }

    /// The slice turns (α₀, α₁) of piece i of finger f at its two ends: half the bend of the
    /// joint there (none at the base and at the tip), see [`slice_overlap`].
    fn piece_bend(&self, f: usize, i: usize) -> (f64, f64) {
        let c = &self.fingers[f];
        let n = c.segments();
        let a0 = if i == 0 { 0.0 } else { -0.5 * c.q[i - 1] };
        let a1 = if i < n { 0.5 * c.q[i] } else { 0.0 };
        (a0, a1)
    }

    fn build_rows(&mut self) {
        self.n_rows = 0;
        let h = self.h;
        let rect = self.rod.rect();
        let corners = rect.corners();
        let (rlo0, rhi0) = corners[1..]
            .iter()
            .fold((corners[0], corners[0]), |(lo, hi), c| {
                (lo.inf(c), hi.sup(c))
            });
        for f in 0..self.fingers.len() {
            let sb = self.slot_base[f];
            let n = self.fingers[f].segments();
            if let Some(d) = self.drives[f] {
                let (gamma, beta) = self.soft(d.stiffness, d.damping);
                let tip = self.fingers[f].tip();
                for (axis, e) in [Vector2::x(), Vector2::y()].into_iter().enumerate() {
                    let ri = self.push_row();
                    self.set_finger_part(ri, f, n - 1, tip, e, 1.0);
                    let row = &mut self.rows[ri];
                    row.gamma = gamma;
                    row.bias = beta * (tip - d.target).dot(&e) / h - d.target_vel.dot(&e);
                    row.lo = -d.max_force * h;
                    row.hi = d.max_force * h;
                    row.slot = sb + PIECE_SLOTS * (n + 1) + axis;
                    self.finish_row(ri);
                }
            }
            let rf = self.radii[f];
            // Broadphase: the finger lies within L + r_f of its base, the box within its
            // bounding radius of its centre.
            let reach = self.fingers[f].spec().length
                + rf
                + self.rod.bounding_radius()
                + self.contact.margin;
            let base = self.fingers[f].base();
            if (base - self.rod.pos).norm_squared() <= reach * reach {
                let pad = rf + self.contact.margin;
                let (rlo, rhi) = (rlo0.add_scalar(-pad), rhi0.add_scalar(pad));
                for i in 0..=n {
                    let (p, q, link) = self.piece(f, i);
                    let (plo, phi) = (p.inf(&q), p.sup(&q));
                    if plo.x > rhi.x || plo.y > rhi.y || phi.x < rlo.x || phi.y < rlo.y {
                        continue;
                    }
                    // The piece's centre segment against the box: its faces and its corners.
                    let (dist, nrm, c1) = rect.segment_distance(p, q);
                    let gap = dist - rf;
                    if gap > self.contact.margin {
                        continue;
                    }
                    let tan = Vector2::new(-nrm.y, nrm.x);
                    let slot = sb + PIECE_SLOTS * i;
                    // Up to two rows per piece, one per half of its overlap along the piece: a
                    // piece lying on a face then carries it at two points, so tilting the box
                    // against it meets an implicit moment, not one acting a step late.
                    let mut normals = [None; 2];
                    if gap > 0.0 {
                        // Speculative: the closest points may meet within the step, no force.
                        normals[0] = Some((c1 + nrm * rf, gap, (0.0, 0.0)));
                    } else {
                        // Overlapping: the foam's force F = k_A·A(δ) acts at the overlap's
                        // centroid, linearised about this step's depth δ = −gap (Newton: F + k_t Δδ,
                        // with k_t = k_A dA/dδ by a difference over the rod moved by ε into the
                        // finger). Only the joints' round ends overlapping (no area) is no force.
                        let eps = DEPTH_STEP.max(-gap * 1e-3);
                        let halves = self.rod_overlap_halves(f, i, &rect, -nrm * eps);
                        for (k, [(area, at), (deeper, _)]) in halves.into_iter().enumerate() {
                            normals[k] = (area > 0.0).then(|| {
                                let (soft, offset) = self.foam_row(
                                    self.contact.rod_stiffness,
                                    area,
                                    deeper,
                                    eps,
                                    -gap,
                                );
                                (at, offset, soft)
                            });
                        }
                    }
                    for (k, normal) in normals.into_iter().enumerate() {
                        let Some((at, offset, soft)) = normal else {
                            continue;
                        };
                        let slot = slot + 2 * k;
                        let ni = self.push_row();
                        self.set_finger_part(ni, f, link, at, nrm, -1.0);
                        self.set_rod_part(ni, at, nrm);
                        self.set_contact_normal(ni, offset, soft, slot);
                        self.rows[ni].point = at;
                        self.finish_row(ni);
                        let ti = self.push_row();
                        self.set_finger_part(ti, f, link, at, tan, -1.0);
                        self.set_rod_part(ti, at, tan);
                        self.set_friction(ti, ni, slot + 1);
                        self.finish_row(ti);
                    }
                }
            }
            if let Some(py) = self.palm {
                // Every moving piece (link 0 on; the stub is fixed) against the half plane y < py.
                for i in 1..=n {
                    let (p, q, link) = self.piece(f, i);
                    // The piece's band lies above its capsule's lowest point.
                    let low = if p.y <= q.y { p } else { q };
                    let gap = low.y - rf - py;
                    if gap > self.contact.margin {
                        continue;
                    }
                    let slot = sb + PIECE_SLOTS * i + 4;
                    let normal = if gap > 0.0 {
                        Some((low - Vector2::new(0.0, rf), gap, (0.0, 0.0)))
                    } else {
                        let eps = DEPTH_STEP.max(-gap * 1e-3);
                        let [(area, at), (deeper, _)] = self.palm_overlaps(f, i, [py, py + eps]);
                        (area > 0.0).then(|| {
                            let (soft, offset) =
                                self.foam_row(self.contact.palm_stiffness, area, deeper, eps, -gap);
                            (at, offset, soft)
                        })
                    };
                    if let Some((at, offset, soft)) = normal {
                        // Relative velocity palm − finger along +y.
                        let ni = self.push_row();
                        self.set_finger_part(ni, f, link, at, Vector2::y(), 1.0);
                        self.set_contact_normal(ni, offset, soft, slot);
                        self.rows[ni].point = at;
                        self.finish_row(ni);
                        let ti = self.push_row();
                        self.set_finger_part(ti, f, link, at, Vector2::x(), 1.0);
                        self.set_friction(ti, ni, slot + 1);
                        self.finish_row(ti);
                    }
                }
            }
        }
    }

    /// Overlaps (area, centroid) of piece i of finger f with the box `rect` moved by each of `shifts`
    /// (m², m), on one set of slices.
    fn rod_overlaps<const K: usize>(
        &self,
        f: usize,
        i: usize,
        rect: &Rect,
        shifts: [Vector2<f64>; K],
    ) -> [(f64, Vector2<f64>); K] {
        let (p, q, _) = self.piece(f, i);
        let rf = self.radii[f];
        let bend = self.piece_bend(f, i);
        // Turned slices reach w·|α| further along the piece than square ones.
        let pad = rf * bend.0.abs().max(bend.1.abs());
        let rods = shifts.map(|d| rect.shifted(d));
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in &rods {
            if let Some((l, h)) = r.slice_range(p, q, rf) {
                (lo, hi) = (lo.min(l), hi.max(h));
            }
        }
        if lo > hi {
            return [(0.0, Vector2::zeros()); K];
        }
        slice_overlaps(
            p,
            q,
            rf,
            i == self.fingers[f].segments(),
            bend,
            (lo - pad, hi + pad),
            |c, nn, _| rods.map(|rod| rod.line_interval(c, nn)),
        )
    }

    /// [`World::rod_overlaps`] at the box's pose and moved by `shift`, split into the two halves
    /// of the quadrature's range along the piece: [[(A, centroid) now, (A, centroid) moved]; 2],
    /// the near half first. The halves share the slices (Fejér's nodes are symmetric, four in
    /// each), so they sum to the whole overlap exactly and an even overlap splits evenly.
    fn rod_overlap_halves(
        &self,
        f: usize,
        i: usize,
        rect: &Rect,
        shift: Vector2<f64>,
    ) -> [[(f64, Vector2<f64>); 2]; 2] {
        let (p, q, _) = self.piece(f, i);
        let rf = self.radii[f];
        let bend = self.piece_bend(f, i);
        let pad = rf * bend.0.abs().max(bend.1.abs());
        let rods = [*rect, rect.shifted(shift)];
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in &rods {
            if let Some((l, h)) = r.slice_range(p, q, rf) {
                (lo, hi) = (lo.min(l), hi.max(h));
            }
        }
        if lo > hi {
            return [[(0.0, Vector2::zeros()); 2]; 2];
        }
        let (lo, hi) = (lo - pad, hi + pad);
        // The quadrature runs over [lo, hi] clipped to the piece; split at its middle.
        let len = (q - p).norm();
        let s_end = if i == self.fingers[f].segments() {
            len + rf
        } else {
            len
        };
        let mid = 0.5 * (lo.max(0.0) + hi.min(s_end));
        let t = if len > 1e-15 {
            (q - p) / len
        } else {
            Vector2::x()
        };
        let [a0, a1, b0, b1] = slice_overlaps(
            p,
            q,
            rf,
            i == self.fingers[f].segments(),
            bend,
            (lo, hi),
            |c, nn, _| {
                let near = t.dot(&(c - p)) < mid;
                let [x, y] = rods.map(|rod| rod.line_interval(c, nn));
                if near {
                    [x, y, None, None]
                } else {
                    [None, None, x, y]
                }
            },
        );
        [[a0, a1], [b0, b1]]
    }

    /// Overlaps (area, centroid) of piece i of finger f (with the fingertip's cap on the last
    /// piece) with the palm as the half plane y < py, for each py of `pys` (m², m).
    fn palm_overlaps<const K: usize>(
        &self,
        f: usize,
        i: usize,
        pys: [f64; K],
    ) -> [(f64, Vector2<f64>); K] {
        let (p, q, _) = self.piece(f, i);
        // u with c.y + u·n.y ≤ py on the slice c + u·n, within [−w, w].
        let below = |c: Vector2<f64>, n: Vector2<f64>, w: f64, py: f64| -> Option<(f64, f64)> {
            if n.y.abs() < 1e-15 {
                return (c.y <= py).then_some((-w, w));
            }
            let u = (py - c.y) / n.y;
            if n.y > 0.0 {
                Some((-w, u))
            } else {
                Some((u, w))
            }
        };
        let rf = self.radii[f];
        slice_overlaps(
            p,
            q,
            rf,
            i == self.fingers[f].segments(),
            self.piece_bend(f, i),
            (0.0, (q - p).norm() + rf),
            |c, n, w| pys.map(|py| below(c, n, w, py)),
        )
    }

    /// Energy stored in the foam of the contacts (J): for each overlap, k_A ∫ A dδ over the
    /// depth, withdrawing the rod along the contact normal or lifting the finger off the palm
    /// (the work the contact force F = k_A·A does as the overlap opens).
    pub fn contact_energy(&self) -> f64 {
        // Midpoint rule in depth, all depths on one set of slices; A(δ) is continuous, so 64
        // nodes leave ~1e-4 of the energy.
        const NODES: usize = 64;
        let mid = |k: usize| (k as f64 + 0.5) / NODES as f64;
        let rect = self.rod.rect();
        let mut e = 0.0;
        for f in 0..self.fingers.len() {
            let rf = self.radii[f];
            for i in 0..=self.fingers[f].segments() {
                let (p, q, _) = self.piece(f, i);
                let (dist, nrm, _) = rect.segment_distance(p, q);
                let depth = rf - dist;
                if depth > 0.0 {
                    let bend = self.piece_bend(f, i);
                    let reach = depth + rf * bend.0.abs().max(bend.1.abs());
                    let shifts = std::array::from_fn::<_, NODES, _>(|k| nrm * (mid(k) * reach));
                    let areas = self.rod_overlaps(f, i, &rect, shifts);
                    let sum: f64 = areas.iter().map(|a| a.0).sum();
                    e += self.contact.rod_stiffness * sum * reach / NODES as f64;
                }
                if let (Some(py), true) = (self.palm, i > 0) {
                    let depth = py - (p.y.min(q.y) - rf);
                    if depth > 0.0 {
                        let pys = std::array::from_fn::<_, NODES, _>(|k| py - mid(k) * depth);
                        let areas = self.palm_overlaps(f, i, pys);
                        let sum: f64 = areas.iter().map(|a| a.0).sum();
                        e += self.contact.palm_stiffness * sum * depth / NODES as f64;
                    }
                }
            }
        }
        e
    }

    #[inline]
    fn apply(&mut self, ri: usize, dl: f64) {
        let row = &self.rows[ri];
        if row.finger != NONE && row.nf > 0 {
            let v = &mut self.fingers[row.finger].v;
            for (vj, w) in v.iter_mut().zip(&row.wf[..row.nf]) {
                *vj += w * dl;
            }
        }
        if row.rod {
            self.rod.vel.x += row.wr[0] * dl;
            self.rod.vel.y += row.wr[1] * dl;
            self.rod.omega += row.wr[2] * dl;
        }
    }

    #[inline]
    fn row_velocity(&self, ri: usize) -> f64 {
        let row = &self.rows[ri];
        let mut s = 0.0;
        if row.finger != NONE && row.nf > 0 {
            let v = &self.fingers[row.finger].v;
            s = row.jf[..row.nf].iter().zip(v).map(|(j, v)| j * v).sum();
        }
        if row.rod {
            s += row.jr[0] * self.rod.vel.x
                + row.jr[1] * self.rod.vel.y
                + row.jr[2] * self.rod.omega;
        }
        s
    }

    /// Advances the world by one step h.
    pub fn step(&mut self) {
        let h = self.h;
        let g = self.gravity;
        for c in &mut self.fingers {
            c.prepare(h, g);
        }
        self.rod.vel += g * h;
        self.build_rows();
        // Warm start with last step's impulses (zero for new contacts).
        for ri in 0..self.n_rows {
            let slot = self.rows[ri].slot;
            let l = self.cache[slot];
            self.cache[slot] = 0.0;
            self.rows[ri].lambda = 0.0;
            if l != 0.0 {
                let (lo, hi) = self.bounds(ri);
                let l = l.clamp(lo, hi);
                self.rows[ri].lambda = l;
                self.apply(ri, l);
            }
        }
        // Sweeps alternate direction (symmetric Gauss–Seidel), so no finger is always solved
        // first: the mirrored scene gives the mirrored answer up to round-off.
        for sweep in 0..self.sweeps {
            for k in 0..self.n_rows {
                let ri = if sweep % 2 == 0 {
                    k
                } else {
                    self.n_rows - 1 - k
                };
                let (lo, hi) = self.bounds(ri);
                let row = &self.rows[ri];
                let old = row.lambda;
                // A friction row whose contact carries no load can only stay at zero.
                if lo == 0.0 && hi == 0.0 && old == 0.0 {
                    continue;
                }
                let vel = self.row_velocity(ri);
                let row = &self.rows[ri];
                let new = (old - (vel + row.bias + row.gamma * old) * row.inv_m).clamp(lo, hi);
                self.rows[ri].lambda = new;
                self.apply(ri, new - old);
            }
        }
        for ri in 0..self.n_rows {
            let r = &self.rows[ri];
            self.cache[r.slot] = r.lambda;
        }
        for c in &mut self.fingers {
            c.integrate(h);
        }
        self.rod.pos += self.rod.vel * h;
        self.rod.angle += self.rod.omega * h;
        self.time += h;
    }

    #[inline]
    fn bounds(&self, ri: usize) -> (f64, f64) {
        let row = &self.rows[ri];
        if row.normal_row != NONE {
            let m = self.contact.friction * self.rows[row.normal_row].lambda;
            (-m, m)
        } else {
            (row.lo, row.hi)
        }
    }

    /// Constraint rows (drives, contact normals, friction) solved in the last step.
    pub fn active_rows(&self) -> usize {
        self.n_rows
    }

    /// Contacts of the last step with their mean normal forces (allocates; for drawing).
    pub fn contact_points(&self) -> Vec<ContactPoint> {
        let mut out = Vec::new();
        for ri in 0..self.n_rows {
            let r = &self.rows[ri];
            if r.normal_row == NONE && r.lo == 0.0 && r.hi == f64::INFINITY && r.lambda > 0.0 {
                let f = r.finger;
                let with_rod = r.rod;
                let point = r.point;
                out.push(ContactPoint {
                    finger: f,
                    point,
                    force: r.lambda / self.h,
                    with_rod,
                });
            }
        }
        out
    }

    /// Smallest gap (m) between finger f and the rod (negative when overlapping).
    pub fn finger_rod_gap(&self, f: usize) -> f64 {
        let rect = self.rod.rect();
        let mut best = f64::INFINITY;
        for i in 0..=self.fingers[f].segments() {
            let (p, q, _) = self.piece(f, i);
            best = best.min(rect.segment_distance(p, q).0);
        }
        best - self.radii[f]
    }

    /// Whether fingers a and b touch (their capsules overlap or are closer than `tol`).
    pub fn fingers_touch(&self, a: usize, b: usize, tol: f64) -> bool {
        let (fa, fb) = (&self.fingers[a], &self.fingers[b]);
        let reach = self.radii[a] + self.radii[b] + tol;
        // Broadphase on axis-aligned boxes of the centre lines.
        let bbox = |c: &Chain| {
            let mut lo = c.base();
            let mut hi = c.base();
            for p in c.o.iter() {
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
            (lo, hi)
        };
        let (la, ha) = bbox(fa);
        let (lb, hb) = bbox(fb);
        if la.x > hb.x + reach || lb.x > ha.x + reach || la.y > hb.y + reach || lb.y > ha.y + reach
        {
            return false;
        }
        let r2 = reach * reach;
        // Narrow phase only for pairs of pieces whose boxes, grown by the reach, meet: fingers
        // meet near a few pieces, and the pairs are (N + 1)².
        let near = |p: Vector2<f64>, q: Vector2<f64>, lo: Vector2<f64>, hi: Vector2<f64>| {
            p.x.min(q.x) <= hi.x + reach
                && lo.x <= p.x.max(q.x) + reach
                && p.y.min(q.y) <= hi.y + reach
                && lo.y <= p.y.max(q.y) + reach
        };
        for i in 0..=fa.segments() {
            let (p, q, _) = self.piece(a, i);
            if !near(p, q, lb, hb) {
                continue;
            }
            let (plo, phi) = (p.inf(&q), p.sup(&q));
            for j in 0..=fb.segments() {
                let (s, t, _) = self.piece(b, j);
                if !near(s, t, plo, phi) {
                    continue;
                }
                let (_, _, c1, c2) = closest_segment_segment(p, q, s, t);
                if (c2 - c1).norm_squared() < r2 {
                    return true;
                }
            }
        }
        false
    }

    /// Whether the rod touches the palm plane: its lowest corner reaches it.
    pub fn rod_on_palm(&self) -> bool {
        match self.palm {
            Some(py) => self.rod.rect().corners().iter().any(|c| c.y <= py),
            None => false,
        }
    }

    /// Total mechanical energy (J): kinetic, elastic and gravitational, fingers and rod, and the
    /// foam's energy in the contacts ([`World::contact_energy`]). The drives' springs are not
    /// included: a drive is an external actuator.
    pub fn energy(&self) -> f64 {
        let mut e = self.rod.kinetic_energy() - self.rod.mass * self.gravity.dot(&self.rod.pos)
            + self.contact_energy();
        for c in &self.fingers {
            e += c.kinetic_energy() + c.elastic_energy() + c.potential_energy(self.gravity);
        }
        e
    }

    /// Whether every state variable is finite and speeds are physical (< 1e3 rad/s, 50 m/s).
    pub fn is_sane(&self) -> bool {
        let rod_ok = self.rod.pos.iter().all(|x| x.is_finite())
            && self.rod.angle.is_finite()
            && self.rod.vel.norm() < 50.0
            && self.rod.omega.abs() < 1e3;
        rod_ok
            && self
                .fingers
                .iter()
                .all(|c| c.max_speed() < 1e3 && c.q.iter().all(|q| q.is_finite()))
    }

    /// Generalised rod momentum [p_x, p_y, L_z about the origin] (for tests).
    pub fn rod_momentum(&self) -> Vector3<f64> {
        let p = self.rod.vel * self.rod.mass;
        Vector3::new(
            p.x,
            p.y,
            self.rod.inertia * self.rod.omega + cross(self.rod.pos, p),
        )
    }
}
