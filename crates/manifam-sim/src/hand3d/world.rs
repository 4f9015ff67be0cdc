//! The 3-D contact world: fingers with their tendons, one rigid cuboid, a platform plane and the
//! palm's planes, with Coulomb friction, solved together by projected Gauss–Seidel.
//!
//! # Rows
//! Every interaction is one row with Jacobian J (relative velocity Ċ = J v) and an impulse λ per
//! step. Soft rows are implicitly stepped spring–dampers on their error C (as in the 2-D hand and
//! [`super::rig`]): Ċ⁺ + (β/h) C + γ λ = 0, γ = 1/(h(c + hk)), β = hk/(c + hk).
//! - tendon: C = slack of the line, λ ≥ 0 (see [`super::rig`]);
//! - contact normal, λ ≥ 0: a finger capsule against the cuboid (exact segment–box signed
//!   distance, minimised along the capsule's centre segment), or a vertex of the cuboid against
//!   the platform (the exact support polygon of a rigid box, see [`super::platform`]), a
//!   finger capsule against another finger's (exact segment–segment distance), or a finger
//!   capsule against a palm plane (only links clear of the palm at rest: the root is glued); a pair
//!   still apart may close its gap within the step (speculative), no more;
//! - friction: two tangent rows per contact, the pair projected onto the Coulomb disc
//!   |λ_t| ≤ μ λ_n after each update (isotropic 3-D friction, no pyramid bias); the platform's
//!   patch has a third, torsional row, the triple projected onto the ball ‖λ‖ ≤ μ Σλ_n of its
//!   vertices' normal impulses (the ellipsoidal limit surface of [`super::platform`]).
//!
//! Fixed sweep count, fixed row order, warm start from the last step's impulses by contact slot:
//! a rollout is bitwise reproducible.

use super::finger::Finger;
use super::platform::{torsion_radius, vertex, VERTICES};
use super::tendon::Tendon;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

const NONE: usize = usize::MAX;

/// What a finger contact row acts on: a finger part, (finger, link), against the cuboid, a palm
/// plane, or another finger part (`None` for a fixed stub).
#[derive(Debug, Clone, Copy)]
enum Parts {
    Cuboid(usize, usize),
    Palm(usize, usize),
    Pair(Option<(usize, usize)>, Option<(usize, usize)>),
}

/// A plane through `point` with unit normal `normal` pointing out of the solid (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// A point of the plane (m).
    pub point: Vector3<f64>,
    /// Unit outward normal.
    pub normal: Vector3<f64>,
}

/// Closest points of segments p1–q1 and p2–q2: parameters (s, t) in [0, 1] (Ericson,
/// Real-Time Collision Detection, §5.1.9).
pub fn closest_segment_segment(
    p1: Vector3<f64>,
    q1: Vector3<f64>,
    p2: Vector3<f64>,
    q2: Vector3<f64>,
) -> (f64, f64) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let eps = 1e-18;
    if a <= eps && e <= eps {
        return (0.0, 0.0);
    }
    if a <= eps {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(&r);
    if e <= eps {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(&d2);
    let denom = a * e - b * b;
    let mut s = if denom > eps {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// A rigid cuboid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cuboid {
    /// Centre of mass (m).
    pub pos: Vector3<f64>,
    /// Orientation (body to world).
    pub rot: UnitQuaternion<f64>,
    /// Velocity of the centre (m/s).
    pub vel: Vector3<f64>,
    /// Angular velocity (rad/s, world frame).
    pub omega: Vector3<f64>,
    /// Mass (kg).
    pub mass: f64,
    /// Half extents along the body axes (m).
    pub half: Vector3<f64>,
}

impl Cuboid {
    /// Principal moments of inertia of a solid cuboid (kg·m², body axes).
    pub fn inertia_body(&self) -> Vector3<f64> {
        let h2 = self.half.component_mul(&self.half);
        Vector3::new(h2.y + h2.z, h2.x + h2.z, h2.x + h2.y) * (self.mass / 3.0)
    }

    fn inv_inertia_world(&self) -> Matrix3<f64> {
        let r = self.rot.to_rotation_matrix().into_inner();
        let i = self.inertia_body();
        r * Matrix3::from_diagonal(&Vector3::new(1.0 / i.x, 1.0 / i.y, 1.0 / i.z)) * r.transpose()
    }

    /// Signed distance from p to the cuboid's surface (m, negative inside), the outward normal
    /// there, and the surface point closest to p.
    pub fn signed_distance(&self, p: Vector3<f64>) -> (f64, Vector3<f64>, Vector3<f64>) {
        let q = self.rot.inverse_transform_vector(&(p - self.pos));
        let d = q.abs() - self.half;
        let out = d.map(|x| x.max(0.0));
        let (sd, n_local) = if out.norm_squared() > 0.0 {
            let len = out.norm();
            (len, out.component_mul(&q.map(f64::signum)) / len)
        } else {
            // Inside: the nearest face.
            let a = if d.x >= d.y && d.x >= d.z {
                0
            } else if d.y >= d.z {
                1
            } else {
                2
            };
            let mut n = Vector3::zeros();
            n[a] = q[a].signum();
            (d[a], n)
        };
        let n = self.rot.transform_vector(&n_local);
        (sd, n, p - n * sd)
    }

    /// The signed distance alone (m), the same value as [`Cuboid::signed_distance`]'s first:
    /// the closest-point search and the far-capsule test need no normal.
    pub fn distance(&self, p: Vector3<f64>) -> f64 {
        let q = self.rot.inverse_transform_vector(&(p - self.pos));
        let d = q.abs() - self.half;
        let out = d.map(|x| x.max(0.0));
        if out.norm_squared() > 0.0 {
            out.norm()
        } else {
            // Inside: the nearest face, the largest component.
            d.x.max(d.y).max(d.z)
        }
    }

    /// Kinetic energy (J).
    pub fn kinetic_energy(&self) -> f64 {
        let wl = self.rot.inverse_transform_vector(&self.omega);
        0.5 * self.mass * self.vel.norm_squared()
            + 0.5 * wl.component_mul(&self.inertia_body()).dot(&wl)
    }
}

/// The point of segment a–b that minimises the signed distance to `c`, by golden-section search
/// (the signed distance to a convex set is convex along a line, so the search is exact to its
/// bracket, 1e-9 of the segment after 44 fixed iterations). Returns (t, signed distance).
pub fn segment_box_closest(c: &Cuboid, a: Vector3<f64>, b: Vector3<f64>) -> (f64, f64) {
    let f = |t: f64| c.distance(a + (b - a) * t);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (0.0, 1.0);
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..44 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = f(x2);
        }
    }
    let mut best = (0.5 * (lo + hi), f(0.5 * (lo + hi)));
    for t in [0.0, 1.0] {
        let v = f(t);
        if v < best.1 {
            best = (t, v);
        }
    }
    best
}

/// Contact material and solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactParams {
    /// Normal stiffness of a finger–cuboid contact (N/m).
    pub finger_stiffness: f64,
    /// Normal damping of a finger–cuboid contact (N·s/m).
    pub finger_damping: f64,
    /// Coulomb friction between foam fingers and the cuboid.
    pub finger_friction: f64,
    /// Normal stiffness of the platform at one vertex of the cuboid (N/m).
    pub platform_stiffness: f64,
    /// Normal damping of the platform at one vertex of the cuboid (N·s/m).
    pub platform_damping: f64,
    /// Coulomb friction between the cuboid and the platform.
    pub platform_friction: f64,
    /// Coulomb friction of a finger against another finger or the palm (the normal stiffness
    /// and damping are the finger–cuboid ones: the foam is the compliant side of all three).
    pub self_friction: f64,
    /// Gap below which a contact row is made (m).
    pub margin: f64,
}

#[derive(Debug, Clone)]
struct Row {
    finger: usize,
    jf: Vec<f64>,
    wf: Vec<f64>,
    /// Length of the prefix of `jf` that may be non-zero: a point on link k moves with the
    /// joints 0 … k only, so the row's velocity needs only their 4(k + 1) rates.
    jlen: usize,
    /// A second finger part, for finger–finger contacts.
    finger2: usize,
    jf2: Vec<f64>,
    wf2: Vec<f64>,
    jlen2: usize,
    body: bool,
    jb: [f64; 6],
    wb: [f64; 6],
    bias: f64,
    gamma: f64,
    inv_m: f64,
    /// J A⁻¹ Jᵀ + γ = 1/inv_m: a change Δλ of the impulse changes the row's residual by
    /// Δλ · diag (m/s), the unit of the sweeps' stopping test.
    diag: f64,
    lambda: f64,
    /// For the first tangent row of a friction group: the first of its normal rows and μ;
    /// NONE for other rows.
    normal_row: usize,
    /// For the first tangent row of a friction group: how many consecutive normal rows from
    /// `normal_row` bound it (1 for a point contact, the touching vertices for the platform).
    normals: usize,
    /// For the first tangent row of a friction group: its rows (2, a pair of tangents, or 3
    /// with the platform patch's torsion row).
    group: usize,
    mu: f64,
    /// Later row of a friction group (skipped in the sweep, solved with the first).
    second: bool,
    slot: usize,
}

/// One finger with its tendons, as held by the world.
#[derive(Debug, Clone)]
pub struct FingerUnit {
    /// The finger.
    pub finger: Finger,
    /// Its tendons.
    pub tendons: Vec<Tendon>,
    /// Radius of its capsules (m).
    pub radius: f64,
}

/// Fingers, a cuboid, a platform plane z = `platform_height` and gravity.
#[derive(Debug, Clone)]
pub struct World {
    /// The fingers and their tendons.
    pub fingers: Vec<FingerUnit>,
    /// The cuboid.
    pub cuboid: Cuboid,
    /// Height of the platform plane (m); its normal is +z.
    pub platform_height: Option<f64>,
    /// Gravity (m/s²).
    pub gravity: Vector3<f64>,
    /// Contact material.
    pub contact: ContactParams,
    /// Time step h (s).
    pub h: f64,
    /// Largest number of Gauss–Seidel sweeps per step.
    pub sweeps: usize,
    /// The sweeps of a step stop early once no row's residual changed by more than this in a
    /// whole sweep (m/s for contact and tendon rows); 0 (the default of [`World::new`]) runs
    /// every sweep. The test depends only on the state, so rollouts stay bitwise reproducible.
    pub tolerance: f64,
    /// Sweeps run since the world was built (for measuring the stopping test).
    pub sweeps_run: u64,
    /// Time (s).
    pub time: f64,
    /// The palm's planes (set with [`World::set_palm`]).
    pub palm: Vec<Plane>,
    palm_ok: Vec<Vec<bool>>,
    rows: Vec<Row>,
    n_rows: usize,
    cache: Vec<f64>,
    slot_base: Vec<usize>,
    pair_base: Vec<usize>,
    /// The cuboid's world inverse inertia for the rows of the current step.
    inv_inertia: Matrix3<f64>,
    /// Per finger: a box (min, max corner) around its capsules, grown by radius and margin.
    bounds: Vec<(Vector3<f64>, Vector3<f64>)>,
}

/// Tangent basis of a contact normal, deterministic.
fn tangents(n: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if n.x.abs() < 0.6 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let t1 = n.cross(&a).normalize();
    (t1, n.cross(&t1))
}

impl World {
    /// A world from its parts (no palm planes; see [`World::set_palm`]); allocates every
    /// buffer the steps use.
    pub fn new(
        fingers: Vec<FingerUnit>,
        cuboid: Cuboid,
        platform_height: Option<f64>,
        gravity: Vector3<f64>,
        contact: ContactParams,
        h: f64,
        sweeps: usize,
    ) -> Self {
        let mut w = World {
            fingers,
            cuboid,
            platform_height,
            palm: Vec::new(),
            palm_ok: Vec::new(),
            gravity,
            contact,
            h,
            sweeps,
            tolerance: 0.0,
            sweeps_run: 0,
            time: 0.0,
            inv_inertia: Matrix3::zeros(),
            bounds: Vec::new(),
            rows: Vec::new(),
            n_rows: 0,
            cache: Vec::new(),
            slot_base: Vec::new(),
            pair_base: Vec::new(),
        };
        w.layout();
        w
    }

    /// Makes this world a copy of `other`'s state, keeping its own row buffers when the two
    /// have the same layout (a clone otherwise). Every step rebuilds the rows before reading
    /// them, so only the state matters: the bodies, the palm, the settings and the warm-start
    /// impulses. Stepping the result gives the same bits as stepping a clone of `other`; until
    /// its first step it holds no rows.
    pub fn reset_from(&mut self, other: &World) {
        let width = |w: &World| w.rows.first().map(|r| r.jf.len());
        if self.rows.len() != other.rows.len() || width(self) != width(other) {
            *self = other.clone();
            return;
        }
        self.fingers.clone_from(&other.fingers);
        self.cuboid = other.cuboid;
        self.platform_height = other.platform_height;
        self.gravity = other.gravity;
        self.contact = other.contact;
        self.h = other.h;
        self.sweeps = other.sweeps;
        self.tolerance = other.tolerance;
        self.sweeps_run = other.sweeps_run;
        self.time = other.time;
        self.palm.clone_from(&other.palm);
        self.palm_ok.clone_from(&other.palm_ok);
        self.n_rows = 0;
        self.cache.copy_from_slice(&other.cache);
        self.slot_base.clone_from(&other.slot_base);
        self.pair_base.clone_from(&other.pair_base);
        self.inv_inertia = other.inv_inertia;
        self.bounds.clone_from(&other.bounds);
    }

    /// Sets the palm's planes. A link touches a plane only if its capsule is clear of it in the
    /// current (rest) shape: the finger's root is glued into the palm.
    pub fn set_palm(&mut self, planes: Vec<Plane>) {
        self.palm = planes;
        self.palm_ok = self
            .fingers
            .iter()
            .map(|u| {
                let mut ok = Vec::new();
                for i in 0..=u.finger.segments() {
                    let (a, b) = u.finger.capsule(i);
                    for pl in &self.palm {
                        let gap = (a - pl.point)
                            .dot(&pl.normal)
                            .min((b - pl.point).dot(&pl.normal))
                            - u.radius;
                        ok.push(i > 0 && gap > self.contact.margin);
                    }
                }
                ok
            })
            .collect();
        self.layout();
    }

    /// Warm-start slots: per finger, one per tendon, 3 per capsule against the cuboid and 3 per
    /// capsule and palm plane; 3 per capsule pair of every finger pair; one per vertex of the
    /// cuboid against the platform and 3 for the platform patch's friction.
    fn layout(&mut self) {
        let np = self.palm.len();
        let mut total = 0;
        let mut max_dof = 0;
        self.slot_base.clear();
        for u in &self.fingers {
            self.slot_base.push(total);
            total += u.tendons.len() + 3 * (u.finger.segments() + 1) * (1 + np);
            max_dof = max_dof.max(u.finger.dof());
        }
        self.pair_base.clear();
        let nf = self.fingers.len();
        for a in 0..nf {
            for b in a + 1..nf {
                self.pair_base.push(total);
                total += 3
                    * (self.fingers[a].finger.segments() + 1)
                    * (self.fingers[b].finger.segments() + 1);
            }
        }
        self.slot_base.push(total);
        total += VERTICES + 3;
        let row = Row {
            finger: NONE,
            jf: vec![0.0; max_dof],
            wf: vec![0.0; max_dof],
            jlen: 0,
            finger2: NONE,
            jf2: vec![0.0; max_dof],
            wf2: vec![0.0; max_dof],
            jlen2: 0,
            body: false,
            jb: [0.0; 6],
            wb: [0.0; 6],
            bias: 0.0,
            gamma: 0.0,
            inv_m: 0.0,
            diag: 0.0,
            lambda: 0.0,
            normal_row: NONE,
            normals: 1,
            group: 2,
            mu: 0.0,
            second: false,
            slot: 0,
        };
        self.bounds = Vec::with_capacity(self.fingers.len());
        // Every slot can hold at most one row.
        self.rows = vec![row; total];
        self.cache = vec![0.0; total];
    }

    fn soft(&self, k: f64, c: f64) -> (f64, f64) {
        let d = c + self.h * k;
        (1.0 / (self.h * d), self.h * k / d)
    }

    fn push_row(&mut self, slot: usize) -> usize {
        let i = self.n_rows;
        self.n_rows += 1;
        let r = &mut self.rows[i];
        r.finger = NONE;
        r.finger2 = NONE;
        r.jlen = 0;
        r.jlen2 = 0;
        r.body = false;
        r.bias = 0.0;
        r.gamma = 0.0;
        r.normal_row = NONE;
        r.normals = 1;
        r.group = 2;
        r.second = false;
        r.mu = 0.0;
        r.slot = slot;
        i
    }

    fn set_finger_part(
        &mut self,
        ri: usize,
        f: usize,
        link: usize,
        p: Vector3<f64>,
        n: Vector3<f64>,
    ) {
        let fin = &self.fingers[f].finger;
        let d = fin.dof();
        let row = &mut self.rows[ri];
        let (slot, jf, wf, jlen) = if row.finger == NONE {
            (&mut row.finger, &mut row.jf, &mut row.wf, &mut row.jlen)
        } else {
            (&mut row.finger2, &mut row.jf2, &mut row.wf2, &mut row.jlen2)
        };
        *slot = f;
        *jlen = 4 * (link + 1);
        fin.point_jacobian(link, p, n, &mut jf[..d]);
        wf[..d].copy_from_slice(&jf[..d]);
        fin.solve_sparse(&mut wf[..d], link + 1);
    }

    /// Body part for a force +λ n on the cuboid at p (row velocity n·v_body(p) · sign).
    fn set_body_part(&mut self, ri: usize, p: Vector3<f64>, n: Vector3<f64>, sign: f64) {
        let c = self.cuboid;
        let inv_i = self.inv_inertia;
        let ang = (p - c.pos).cross(&n) * sign;
        let lin = n * sign;
        let wa = inv_i * ang;
        let row = &mut self.rows[ri];
        row.body = true;
        row.jb = [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z];
        row.wb = [
            lin.x / c.mass,
            lin.y / c.mass,
            lin.z / c.mass,
            wa.x,
            wa.y,
            wa.z,
        ];
    }

    fn finish_row(&mut self, ri: usize) {
        let row = &mut self.rows[ri];
        let d = if row.finger == NONE { 0 } else { row.jlen };
        let mut jw: f64 = row.jf[..d]
            .iter()
            .zip(&row.wf[..d])
            .map(|(a, b)| a * b)
            .sum();
        if row.finger2 != NONE {
            let d2 = row.jlen2;
            jw += row.jf2[..d2]
                .iter()
                .zip(&row.wf2[..d2])
                .map(|(a, b)| a * b)
                .sum::<f64>();
        }
        if row.body {
            jw += row.jb.iter().zip(&row.wb).map(|(a, b)| a * b).sum::<f64>();
        }
        row.diag = jw + row.gamma;
        row.inv_m = 1.0 / row.diag;
    }

    fn set_normal(&mut self, ri: usize, gap: f64, (gamma, beta): (f64, f64)) {
        let h = self.h;
        let row = &mut self.rows[ri];
        if gap > 0.0 {
            row.bias = gap / h;
        } else {
            row.bias = beta * gap / h;
            row.gamma = gamma;
        }
    }

    /// A contact with normal `n` at `p`: a normal row and two tangent rows. On the cuboid
    /// (`Parts::Cuboid`) the force pushes it along −n.
    fn add_contact(
        &mut self,
        parts: Parts,
        p: Vector3<f64>,
        n: Vector3<f64>,
        gap: f64,
        (soft, mu): ((f64, f64), f64),
        slot: usize,
    ) {
        let (t1, t2) = tangents(n);
        let mut first = NONE;
        for (k, dir) in [n, t1, t2].into_iter().enumerate() {
            let ri = self.push_row(slot + k);
            match parts {
                Parts::Cuboid(f, link) => {
                    self.set_finger_part(ri, f, link, p, dir);
                    self.set_body_part(ri, p, dir, -1.0);
                }
                Parts::Palm(f, link) => self.set_finger_part(ri, f, link, p, dir),
                Parts::Pair(a, b) => {
                    // Normal from b to a: a is pushed along +n, b along −n.
                    if let Some((f, link)) = a {
                        self.set_finger_part(ri, f, link, p, dir);
                    }
                    if let Some((f, link)) = b {
                        self.set_finger_part(ri, f, link, p, -dir);
                    }
                }
            }
            if k == 0 {
                first = ri;
                self.set_normal(ri, gap, soft);
            } else if k == 1 {
                self.rows[ri].normal_row = first;
                self.rows[ri].mu = mu;
            } else {
                self.rows[ri].second = true;
            }
            self.finish_row(ri);
        }
    }

    fn build_rows(&mut self) {
        self.n_rows = 0;
        let h = self.h;
        let cp = self.contact;
        self.inv_inertia = self.cuboid.inv_inertia_world();
        self.bounds.clear();
        for u in &self.fingers {
            let grow = Vector3::repeat(u.radius + 0.5 * cp.margin);
            let (mut lo, mut hi) = (u.finger.base(), u.finger.base());
            for i in 0..=u.finger.segments() {
                let (a, b) = u.finger.capsule(i);
                lo = lo.inf(&a).inf(&b);
                hi = hi.sup(&a).sup(&b);
            }
            self.bounds.push((lo - grow, hi + grow));
        }
        for f in 0..self.fingers.len() {
            let base = self.slot_base[f];
            for k in 0..self.fingers[f].tendons.len() {
                let ri = self.push_row(base + k);
                let unit = &self.fingers[f];
                let t = &unit.tendons[k];
                let d = unit.finger.dof();
                let slack = t.rest_length - t.shortening - t.length(&unit.finger);
                let (kt, ct) = (t.stiffness(), t.spec.line_damping);
                let row = &mut self.rows[ri];
                row.finger = f;
                row.jlen = d;
                t.jacobian(&unit.finger, &mut row.jf[..d]);
                row.jf[..d].iter_mut().for_each(|x| *x = -*x);
                row.wf[..d].copy_from_slice(&row.jf[..d]);
                unit.finger.solve(&mut row.wf[..d]);
                if slack > 0.0 {
                    row.bias = slack / h;
                } else {
                    let den = ct + h * kt;
                    row.bias = kt / den * slack;
                    row.gamma = 1.0 / (h * den);
                }
                self.finish_row(ri);
            }
            let soft = self.soft(cp.finger_stiffness, cp.finger_damping);
            let n_t = self.fingers[f].tendons.len();
            for i in 0..=self.fingers[f].finger.segments() {
                let (a, b) = self.fingers[f].finger.capsule(i);
                // Reject far capsules with one distance: the signed distance is 1-Lipschitz,
                // so along the segment it is at least its value at the middle less half the
                // length (exact, the search below would find no contact either).
                let bound = self.cuboid.distance(0.5 * (a + b)) - 0.5 * (b - a).norm();
                // The stub (i = 0) is fixed to the palm; the cuboid never reaches it.
                if i == 0 || bound - self.fingers[f].radius > cp.margin {
                    continue;
                }
                let (t, sd) = segment_box_closest(&self.cuboid, a, b);
                let gap = sd - self.fingers[f].radius;
                if gap > cp.margin {
                    continue;
                }
                let c = a + (b - a) * t;
                let (_, n, _) = self.cuboid.signed_distance(c);
                let p = c - n * self.fingers[f].radius;
                self.add_contact(
                    Parts::Cuboid(f, i - 1),
                    p,
                    n,
                    gap,
                    (soft, cp.finger_friction),
                    base + n_t + 3 * i,
                );
            }
        }
        // Palm planes.
        let soft = self.soft(cp.finger_stiffness, cp.finger_damping);
        let np = self.palm.len();
        for f in 0..self.fingers.len() {
            let base = self.slot_base[f]
                + self.fingers[f].tendons.len()
                + 3 * (self.fingers[f].finger.segments() + 1);
            for i in 1..=self.fingers[f].finger.segments() {
                for k in 0..np {
                    if !self.palm_ok[f][i * np + k] {
                        continue;
                    }
                    let pl = self.palm[k];
                    let (a, b) = self.fingers[f].finger.capsule(i);
                    let (da, db) = (
                        (a - pl.point).dot(&pl.normal),
                        (b - pl.point).dot(&pl.normal),
                    );
                    let (c, d) = if da <= db { (a, da) } else { (b, db) };
                    let r = self.fingers[f].radius;
                    let gap = d - r;
                    if gap < cp.margin {
                        self.add_contact(
                            Parts::Palm(f, i - 1),
                            c - pl.normal * r,
                            pl.normal,
                            gap,
                            (soft, cp.self_friction),
                            base + 3 * (i * np + k),
                        );
                    }
                }
            }
        }
        // Finger pairs: capsule against capsule, stubs included (they are fixed).
        let nf = self.fingers.len();
        let mut pair = 0;
        for fa in 0..nf {
            for fb in fa + 1..nf {
                let base = self.pair_base[pair];
                pair += 1;
                // Boxes around the two fingers first: a pair of fingers apart skips every
                // capsule pair (exact: each capsule lies inside its finger's box).
                let ((la, ha), (lb, hb)) = (self.bounds[fa], self.bounds[fb]);
                if (0..3).any(|k| la[k] > hb[k] || lb[k] > ha[k]) {
                    continue;
                }
                let (na, nb) = (
                    self.fingers[fa].finger.segments(),
                    self.fingers[fb].finger.segments(),
                );
                let (ra, rb) = (self.fingers[fa].radius, self.fingers[fb].radius);
                for i in 0..=na {
                    let (a0, a1) = self.fingers[fa].finger.capsule(i);
                    for j in 0..=nb {
                        if i == 0 && j == 0 {
                            continue;
                        }
                        let (b0, b1) = self.fingers[fb].finger.capsule(j);
                        // Bounding spheres first: most pairs are far apart.
                        let (ca, cb) = ((a0 + a1) * 0.5, (b0 + b1) * 0.5);
                        let reach = 0.5 * ((a1 - a0).norm() + (b1 - b0).norm()) + ra + rb;
                        if (ca - cb).norm() > reach + cp.margin {
                            continue;
                        }
                        let (s_, t_) = closest_segment_segment(a0, a1, b0, b1);
                        let (pa, pb) = (a0 + (a1 - a0) * s_, b0 + (b1 - b0) * t_);
                        let dvec = pa - pb;
                        let dist = dvec.norm();
                        let gap = dist - ra - rb;
                        if gap >= cp.margin || dist < 1e-12 {
                            continue;
                        }
                        let n = dvec / dist;
                        let p = pb + n * (rb + 0.5 * gap);
                        let part_a = (i > 0).then(|| (fa, i - 1));
                        let part_b = (j > 0).then(|| (fb, j - 1));
                        self.add_contact(
                            Parts::Pair(part_a, part_b),
                            p,
                            n,
                            gap,
                            (soft, cp.self_friction),
                            base + 3 * (i * (nb + 1) + j),
                        );
                    }
                }
            }
        }
        if let Some(z0) = self.platform_height {
            self.build_platform_rows(z0);
        }
    }

    /// The platform patch (`super::platform`): a normal row at each vertex of the cuboid within
    /// the margin of the plane z = `z0`, then the patch's friction group (two tangent rows at
    /// its centre of pressure, a torsion row if it has a torsion radius), bounded by the sum of
    /// the vertices' normal impulses.
    fn build_platform_rows(&mut self, z0: f64) {
        let cp = self.contact;
        let soft = self.soft(cp.platform_stiffness, cp.platform_damping);
        let base = self.slot_base[self.fingers.len()];
        let c = self.cuboid;
        let first = self.n_rows;
        let (mut active, mut touching) = ([0usize; VERTICES], [0usize; VERTICES]);
        let (mut na, mut nt) = (0, 0);
        let (mut weight, mut weighted, mut centroid) = (0.0, Vector3::zeros(), Vector3::zeros());
        for v in 0..VERTICES {
            let p = c.pos + c.rot.transform_vector(&vertex(c.half, v));
            let gap = p.z - z0;
            if gap >= cp.margin {
                continue;
            }
            let ri = self.push_row(base + v);
            self.set_body_part(ri, p, Vector3::z(), 1.0);
            self.set_normal(ri, gap, soft);
            self.finish_row(ri);
            active[na] = v;
            na += 1;
            if gap <= 0.0 {
                touching[nt] = v;
                nt += 1;
            }
            // The last step's normal impulse weighs the vertex in the centre of pressure.
            let w = self.cache[base + v].max(0.0);
            weight += w;
            weighted += p * w;
            centroid += p;
        }
        if na == 0 {
            return;
        }
        let mut centre = if weight > 0.0 {
            weighted / weight
        } else {
            centroid / na as f64
        };
        centre.z = z0;
        // The patch is what touches; vertices only within the margin stand for it otherwise.
        let e = if nt > 0 {
            torsion_radius(c.half, &touching[..nt])
        } else {
            torsion_radius(c.half, &active[..na])
        };
        let n = Vector3::z();
        let (t1, t2) = tangents(n);
        let slot = base + VERTICES;
        let ri = self.push_row(slot);
        self.set_body_part(ri, centre, t1, 1.0);
        {
            let row = &mut self.rows[ri];
            row.normal_row = first;
            row.normals = na;
            row.group = if e > 0.0 { 3 } else { 2 };
            row.mu = cp.platform_friction;
        }
        self.finish_row(ri);
        let ri = self.push_row(slot + 1);
        self.set_body_part(ri, centre, t2, 1.0);
        self.rows[ri].second = true;
        self.finish_row(ri);
        if e > 0.0 {
            // Its impulse λ is a torque impulse e·λ about the normal, so the ball ‖λ‖ ≤ μN
            // of the group bounds τ/e together with the tangential force.
            let ri = self.push_row(slot + 2);
            let ang = n * e;
            let wa = self.inv_inertia * ang;
            let row = &mut self.rows[ri];
            row.body = true;
            row.jb = [0.0, 0.0, 0.0, ang.x, ang.y, ang.z];
            row.wb = [0.0, 0.0, 0.0, wa.x, wa.y, wa.z];
            row.second = true;
            self.finish_row(ri);
        }
    }

    /// Ċ of row `ri` at the current velocities. Most rows are the platform's, on the cuboid
    /// alone (no finger part means no second one either), and take a short path inlined into
    /// the sweeps.
    #[inline(always)]
    fn row_velocity(&self, ri: usize, vb: &[f64; 6]) -> f64 {
        let row = &self.rows[ri];
        if row.finger == NONE {
            let (j, v) = (&row.jb, vb);
            return j[0] * v[0]
                + j[1] * v[1]
                + j[2] * v[2]
                + j[3] * v[3]
                + j[4] * v[4]
                + j[5] * v[5];
        }
        self.finger_row_velocity(ri, vb)
    }

    #[inline(never)]
    fn finger_row_velocity(&self, ri: usize, vb: &[f64; 6]) -> f64 {
        let row = &self.rows[ri];
        let mut s = 0.0;
        if row.finger != NONE {
            let u = &self.fingers[row.finger].finger.u;
            s += row.jf[..row.jlen]
                .iter()
                .zip(u)
                .map(|(a, b)| a * b)
                .sum::<f64>();
        }
        if row.finger2 != NONE {
            let u = &self.fingers[row.finger2].finger.u;
            s += row.jf2[..row.jlen2]
                .iter()
                .zip(u)
                .map(|(a, b)| a * b)
                .sum::<f64>();
        }
        if row.body {
            s += row.jb.iter().zip(vb).map(|(a, b)| a * b).sum::<f64>();
        }
        s
    }

    /// Adds the response to a change `dl` of row `ri`'s impulse; the cuboid-only rows inline.
    #[inline(always)]
    fn apply(&mut self, ri: usize, dl: f64, vb: &mut [f64; 6]) {
        let row = &self.rows[ri];
        if row.finger == NONE {
            for (v, w) in vb.iter_mut().zip(&row.wb) {
                *v += w * dl;
            }
            return;
        }
        self.apply_finger_row(ri, dl, vb);
    }

    #[inline(never)]
    fn apply_finger_row(&mut self, ri: usize, dl: f64, vb: &mut [f64; 6]) {
        let row = &self.rows[ri];
        if row.finger != NONE {
            let u = &mut self.fingers[row.finger].finger.u;
            let d = u.len();
            for (x, w) in u.iter_mut().zip(&row.wf[..d]) {
                *x += w * dl;
            }
        }
        if row.finger2 != NONE {
            let u = &mut self.fingers[row.finger2].finger.u;
            let d = u.len();
            for (x, w) in u.iter_mut().zip(&row.wf2[..d]) {
                *x += w * dl;
            }
        }
        if row.body {
            for (v, w) in vb.iter_mut().zip(&row.wb) {
                *v += w * dl;
            }
        }
    }

    /// Advances the world by one step h.
    pub fn step(&mut self) {
        let h = self.h;
        let g = self.gravity;
        for u in &mut self.fingers {
            u.finger.prepare(h, g);
        }
        {
            let c = &mut self.cuboid;
            c.vel += g * h;
            // Gyroscopic torque, explicit.
            let r = c.rot.to_rotation_matrix().into_inner();
            let iw = r * Matrix3::from_diagonal(&c.inertia_body()) * r.transpose();
            let inv = c.inv_inertia_world();
            c.omega -= inv * c.omega.cross(&(iw * c.omega)) * h;
        }
        self.build_rows();
        // The cuboid's (v; ω) while the rows are solved, a local so that it can stay in
        // registers through the sweeps; written back after them.
        let mut vb = {
            let c = &self.cuboid;
            [c.vel.x, c.vel.y, c.vel.z, c.omega.x, c.omega.y, c.omega.z]
        };
        // Warm start from the last step's impulses (zero for new contacts); a friction pair is
        // kept inside the disc of its warm-started normal impulse.
        for ri in 0..self.n_rows {
            if self.rows[ri].second {
                continue;
            }
            let slot = self.rows[ri].slot;
            let nr = self.rows[ri].normal_row;
            if nr == NONE {
                let l = self.cache[slot].max(0.0);
                self.cache[slot] = 0.0;
                self.rows[ri].lambda = l;
                if l != 0.0 {
                    self.apply(ri, l, &mut vb);
                }
            } else {
                let g = self.rows[ri].group;
                let mut l = [0.0; 3];
                for k in 0..g {
                    l[k] = self.cache[slot + k];
                    self.cache[slot + k] = 0.0;
                }
                let lim = self.rows[ri].mu * self.normal_impulse(ri);
                let norm = l[..g].iter().map(|x| x * x).sum::<f64>().sqrt();
                let s = if norm > lim { lim / norm } else { 1.0 };
                for k in 0..g {
                    self.rows[ri + k].lambda = l[k] * s;
                }
                if norm > 0.0 {
                    for k in 0..g {
                        self.apply(ri + k, l[k] * s, &mut vb);
                    }
                }
            }
        }
        for _ in 0..self.sweeps {
            // Largest change of a row's residual in this sweep (m/s).
            let mut worst = 0.0_f64;
            self.sweeps_run += 1;
            for ri in 0..self.n_rows {
                if self.rows[ri].second {
                    continue;
                }
                let nr = self.rows[ri].normal_row;
                if nr == NONE {
                    let vel = self.row_velocity(ri, &vb);
                    let row = &self.rows[ri];
                    let old = row.lambda;
                    let new = (old - (vel + row.bias + row.gamma * old) * row.inv_m).max(0.0);
                    worst = worst.max((new - old).abs() * row.diag);
                    self.rows[ri].lambda = new;
                    if new != old {
                        self.apply(ri, new - old, &mut vb);
                    }
                } else {
                    let g = self.rows[ri].group;
                    let lim = self.rows[ri].mu * self.normal_impulse(ri);
                    let mut old = [0.0; 3];
                    for k in 0..g {
                        old[k] = self.rows[ri + k].lambda;
                    }
                    if lim == 0.0 && old.iter().all(|&x| x == 0.0) {
                        continue;
                    }
                    // One step size for the group's rows, so that a sliding contact's friction
                    // ends opposite to its slip (maximal dissipation); separate sizes would
                    // skew it towards the lighter direction (measured: 5 % less braking torque
                    // on a spinning cuboid). The smallest one keeps the update stable.
                    let mut vel = [0.0; 3];
                    let mut step = f64::INFINITY;
                    for k in 0..g {
                        vel[k] = self.row_velocity(ri + k, &vb);
                        step = step.min(self.rows[ri + k].inv_m);
                    }
                    let mut new = [0.0; 3];
                    for k in 0..g {
                        new[k] = old[k] - vel[k] * step;
                    }
                    let norm = new[..g].iter().map(|x| x * x).sum::<f64>().sqrt();
                    if norm > lim {
                        let s = lim / norm;
                        new[..g].iter_mut().for_each(|x| *x *= s);
                    }
                    for k in 0..g {
                        worst = worst.max((new[k] - old[k]).abs() * self.rows[ri + k].diag);
                        self.rows[ri + k].lambda = new[k];
                        self.apply(ri + k, new[k] - old[k], &mut vb);
                    }
                }
            }
            if worst < self.tolerance {
                break;
            }
        }
        self.cuboid.vel = Vector3::new(vb[0], vb[1], vb[2]);
        self.cuboid.omega = Vector3::new(vb[3], vb[4], vb[5]);
        for ri in 0..self.n_rows {
            let r = &self.rows[ri];
            self.cache[r.slot] = r.lambda;
        }
        for f in 0..self.fingers.len() {
            let base = self.slot_base[f];
            let unit = &mut self.fingers[f];
            for (k, t) in unit.tendons.iter_mut().enumerate() {
                t.tension = self.cache[base + k] / h;
            }
            unit.finger.integrate(h);
        }
        let c = &mut self.cuboid;
        c.pos += c.vel * h;
        c.rot = UnitQuaternion::from_scaled_axis(c.omega * h) * c.rot;
        c.rot.renormalize();
        self.time += h;
    }

    /// The normal impulse bounding the friction group that starts at row `ri`: the sum over
    /// its normal rows.
    #[inline(always)]
    fn normal_impulse(&self, ri: usize) -> f64 {
        let r = &self.rows[ri];
        if r.normals == 1 {
            return self.rows[r.normal_row].lambda;
        }
        self.rows[r.normal_row..r.normal_row + r.normals]
            .iter()
            .map(|n| n.lambda)
            .sum()
    }

    /// Sum of the normal forces of the last step's platform contacts (N).
    pub fn platform_force(&self) -> f64 {
        (0..self.n_rows)
            .filter(|&ri| {
                let r = &self.rows[ri];
                r.finger == NONE && r.body && r.normal_row == NONE && !r.second
            })
            .map(|ri| self.rows[ri].lambda / self.h)
            .sum()
    }

    /// Mean force of the last step on the cuboid from finger `f`'s contacts, or from the
    /// platform for `None` (N).
    pub fn cuboid_force(&self, f: Option<usize>) -> Vector3<f64> {
        let want = f.unwrap_or(NONE);
        (0..self.n_rows)
            .filter(|&ri| self.rows[ri].body && self.rows[ri].finger == want)
            .map(|ri| {
                let r = &self.rows[ri];
                Vector3::new(r.jb[0], r.jb[1], r.jb[2]) * (r.lambda / self.h)
            })
            .sum()
    }

    /// Number of finger–cuboid contacts in the last step.
    pub fn finger_contacts(&self) -> usize {
        (0..self.n_rows)
            .filter(|&ri| {
                let r = &self.rows[ri];
                r.finger != NONE && r.body && r.normal_row == NONE && !r.second
            })
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `distance` is the first output of `signed_distance`, bit for bit, outside the cuboid,
    /// inside it and on both sides of its faces, edges and corners.
    #[test]
    fn distance_is_the_signed_distance() {
        let c = Cuboid {
            pos: Vector3::new(0.01, -0.02, 0.008),
            rot: UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 0.9)),
            vel: Vector3::zeros(),
            omega: Vector3::zeros(),
            mass: 0.03,
            half: Vector3::new(0.06, 0.012, 0.008),
        };
        let (mut inside, mut outside) = (0, 0);
        for i in 0..2000 {
            let x = i as f64;
            let local = Vector3::new(
                0.08 * (0.37 * x).sin(),
                0.02 * (0.61 * x).cos(),
                0.015 * (1.13 * x).sin(),
            );
            let p = c.pos + c.rot.transform_vector(&local);
            let (sd, _, _) = c.signed_distance(p);
            assert_eq!(c.distance(p).to_bits(), sd.to_bits(), "at {local:?}");
            if sd < 0.0 {
                inside += 1;
            } else {
                outside += 1;
            }
        }
        assert!(
            inside > 100 && outside > 100,
            "{inside} inside, {outside} outside"
        );
    }
}
