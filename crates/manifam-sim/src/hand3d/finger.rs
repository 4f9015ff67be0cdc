//! A soft 3-D finger as a discrete Kirchhoff rod in joint coordinates: N rigid cylindrical links,
//! each joint a ball joint followed by an axial slide, stepped with linearly implicit Euler.
//!
//! # Model
//! A solid cylinder of length L, radius R, Young's modulus E and Poisson ratio ν is cut into N
//! pieces of length ℓ = L/N, with one joint at the middle of each piece (the midpoint-joint chain
//! of [`crate::hand2d::chain`]): a rigid stub of ℓ/2 fixed to the base, N − 1 links of length ℓ
//! and a last half link of ℓ/2 ending at the tip. Joint i holds
//! - a relative rotation Rᵢ = exp(\[φᵢ\]×) of link i against its parent, with the rotation vector
//!   φᵢ (the log map of q₀⁻¹q, as MuJoCo's cable; the rest shape is straight, q₀ = 1) in the
//!   parent's frame, whose z axis is the rod axis;
//! - a slide sᵢ, the stretch of piece i, split about the joint as the piece is: half along the
//!   parent's axis up to the pivot, half along link i's axis after it. (All on one side would
//!   shift every pivot by sᵢ/2 and bend the polygon off the arc by 0.24 % under a common-mode
//!   tendon pull, an error that does not shrink with N.)
//!
//! Its elastic energy is ½ φᵢᵀ diag(EI, EI, GJ) φᵢ / ℓ + ½ EA sᵢ² / ℓ, the Kirchhoff rod energy
//! of the piece at constant curvature φᵢ/ℓ and strain sᵢ/ℓ (I = πR⁴/4, J = 2I, G = E/2(1 + ν)).
//! The slide matters: three tendons pulled together shorten the finger, which an inextensible
//! rod could only resist by locking.
//!
//! # Step
//! Generalised velocities u = (wᵢ, ṡᵢ) per joint, wᵢ the angular velocity of link i relative to
//! its parent in the parent's frame (Ṙᵢ = \[wᵢ\]× Rᵢ). With mass matrix M(q) (composite rigid
//! bodies, O(N²)), bias c(q, u) (recursive Newton–Euler with gravity, O(N)), elastic force
//! Q_e = −(J_l⁻ᵀ K φ, K_a s) (J_l the left Jacobian of SO(3)), Kelvin–Voigt damping D = τ_v K and
//! constraint impulses Jᵀλ:
//!
//! (M + hD + h²K) u⁺ = M u + h (Q_e + Q_ext − c) + Jᵀλ,  Rᵢ⁺ = exp(h \[wᵢ⁺\]×) Rᵢ,  sᵢ⁺ = sᵢ + h ṡᵢ⁺.
//!
//! A = M + hD + h²K is factored once per step and reused for every constraint row. Since D and
//! K are diagonal in joint space they enter as joint "armature", so the factorisation and each
//! solve are Featherstone's articulated-body recursion in O(N), with spatial quantities in the
//! world frame about the base point (no frame changes between links). The right-hand side needs
//! no product with M: since M = A − (hD + h²K), the free velocity is
//! u + A⁻¹ (h (Q_e + Q_ext − c) − (hD + h²K) u). Every buffer is allocated in [`Finger::new`], so stepping
//! allocates nothing.

use super::linalg::{
    articulated_joint, left_jacobian_inv, mul_6x4, mul_6x4_t, skew, Cols6x4, Cols6x6,
};
use nalgebra::{Matrix3, Matrix6x4, UnitQuaternion, Vector3};
#[cfg(test)]
use nalgebra::{Matrix6, Vector4, Vector6};

/// Unknowns per joint: three rotation rates and one slide rate.
pub const DOF_PER_JOINT: usize = 4;

/// Physical description of one finger, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerSpec {
    /// Base point (m): the centre of the finger's root section, where it leaves the palm.
    pub base: Vector3<f64>,
    /// Orientation of the base frame: its z axis is the undeformed finger's axis, its x axis the
    /// reference direction of the section (tendon angles are measured from it).
    pub base_rotation: UnitQuaternion<f64>,
    /// Length L (m) from the base to the tip point (the centre of the tip section).
    pub length: f64,
    /// Radius R of the circular section (m).
    pub radius: f64,
    /// Number of joints N.
    pub segments: usize,
    /// Young's modulus E (Pa).
    pub young: f64,
    /// Poisson ratio ν.
    pub poisson: f64,
    /// Density ρ (kg/m³).
    pub density: f64,
    /// Kelvin–Voigt retardation time τ_v (s): joint damping = τ_v · joint stiffness.
    pub damping_time: f64,
}

impl FingerSpec {
    /// Section area A = πR² (m²).
    pub fn area(&self) -> f64 {
        std::f64::consts::PI * self.radius * self.radius
    }
    /// Bending stiffness EI = EπR⁴/4 (N·m²).
    pub fn ei(&self) -> f64 {
        self.young * std::f64::consts::PI * self.radius.powi(4) / 4.0
    }
    /// Torsional stiffness GJ = E/(2(1 + ν)) · πR⁴/2 (N·m²).
    pub fn gj(&self) -> f64 {
        self.young / (2.0 * (1.0 + self.poisson)) * std::f64::consts::PI * self.radius.powi(4) / 2.0
    }
    /// Axial stiffness EA (N).
    pub fn ea(&self) -> f64 {
        self.young * self.area()
    }
}

/// The state and scratch buffers of one finger.
#[derive(Debug, Clone)]
pub struct Finger {
    spec: FingerSpec,
    n: usize,
    ell: f64,
    base_rot: Matrix3<f64>,
    len: Vec<f64>,
    mass: Vec<f64>,
    /// Principal inertia of each link about its centre: (transverse, transverse, axial) (kg·m²).
    inertia: Vec<Vector3<f64>>,
    /// Joint stiffnesses (EI/ℓ, EI/ℓ, GJ/ℓ, EA/ℓ).
    k: [f64; 4],
    /// Relative rotation of each link against its parent.
    pub rel: Vec<UnitQuaternion<f64>>,
    /// Axial slide of each joint (m).
    pub slide: Vec<f64>,
    /// Generalised velocities, 4 per joint: (wₓ, w_y, w_z) (rad/s, parent frame), ṡ (m/s).
    pub u: Vec<f64>,
    /// External force on the tip point (N), constant in direction (a dead load).
    pub tip_force: Vector3<f64>,
    /// External moment on the last link (N·m, world frame, dead).
    pub tip_moment: Vector3<f64>,
    /// External generalised force (one entry per unknown), e.g. tendon tension under force
    /// control; added to the step's load and left unchanged.
    pub load: Vec<f64>,
    // Kinematics, valid after `kinematics`: parent frame of each joint (world), link frames,
    // rotation vectors, ends of the rigid parts o₀ … o_N (o₀ the stub's end, o_N the tip), pivots
    // Pᵢ = oᵢ + (sᵢ/2) d_{i−1}, link starts Pᵢ + (sᵢ/2) dᵢ, slide directions mᵢ = (d_{i−1} + dᵢ)/2,
    // centres, angular velocities.
    pub(crate) parent: Vec<Matrix3<f64>>,
    pub(crate) frame: Vec<Matrix3<f64>>,
    pub(crate) phi: Vec<Vector3<f64>>,
    /// J_l⁻ᵀ(φᵢ) of each joint, the map from the rotation vector's gradient to the joint's
    /// generalised force (shared by the elastic force and every tendon's Jacobian).
    pub(crate) jlt: Vec<Matrix3<f64>>,
    pub(crate) o: Vec<Vector3<f64>>,
    pub(crate) pivot: Vec<Vector3<f64>>,
    pub(crate) sdir: Vec<Vector3<f64>>,
    vpivot: Vec<Vector3<f64>>,
    pub(crate) start: Vec<Vector3<f64>>,
    pub(crate) com: Vec<Vector3<f64>>,
    omega: Vec<Vector3<f64>>,
    vcom: Vec<Vector3<f64>>,
    alpha: Vec<Vector3<f64>>,
    acom: Vec<Vector3<f64>>,
    rhs: Vec<f64>,
    /// Motion subspace of each joint (6 × 4, world frame about the base point).
    motion: Vec<Matrix6x4<f64>>,
    /// Spatial inertia of each link about the base point.
    spatial: Vec<Cols6x6>,
    /// Articulated-body factor: Uᵢ Dᵢ⁻¹ and Dᵢ⁻¹, with Uᵢ = I^Aᵢ Sᵢ and Dᵢ = Sᵢᵀ Uᵢ + armature
    /// (by columns).
    aba_ud: Vec<Cols6x4>,
    aba_dinv: Vec<[[f64; 4]; 4]>,
}

impl Finger {
    /// A straight finger at rest.
    pub fn new(spec: FingerSpec) -> Self {
        let n = spec.segments;
        assert!(n >= 2, "a finger needs at least 2 segments");
        let ell = spec.length / n as f64;
        let len: Vec<f64> = (0..n)
            .map(|i| if i + 1 == n { 0.5 * ell } else { ell })
            .collect();
        let rho_a = spec.density * spec.area();
        let mass: Vec<f64> = len.iter().map(|l| rho_a * l).collect();
        let r2 = spec.radius * spec.radius;
        let inertia = len
            .iter()
            .zip(&mass)
            .map(|(l, m)| {
                let t = m * (3.0 * r2 + l * l) / 12.0;
                Vector3::new(t, t, 0.5 * m * r2)
            })
            .collect();
        let d = DOF_PER_JOINT * n;
        let mut f = Finger {
            spec,
            n,
            ell,
            base_rot: spec.base_rotation.to_rotation_matrix().into_inner(),
            len,
            mass,
            inertia,
            k: [
                spec.ei() / ell,
                spec.ei() / ell,
                spec.gj() / ell,
                spec.ea() / ell,
            ],
            rel: vec![UnitQuaternion::identity(); n],
            slide: vec![0.0; n],
            u: vec![0.0; d],
            tip_force: Vector3::zeros(),
            tip_moment: Vector3::zeros(),
            load: vec![0.0; d],
            parent: vec![Matrix3::identity(); n],
            frame: vec![Matrix3::identity(); n],
            phi: vec![Vector3::zeros(); n],
            jlt: vec![Matrix3::identity(); n],
            o: vec![Vector3::zeros(); n + 1],
            pivot: vec![Vector3::zeros(); n],
            sdir: vec![Vector3::zeros(); n],
            vpivot: vec![Vector3::zeros(); n],
            start: vec![Vector3::zeros(); n],
            com: vec![Vector3::zeros(); n],
            omega: vec![Vector3::zeros(); n],
            vcom: vec![Vector3::zeros(); n],
            alpha: vec![Vector3::zeros(); n],
            acom: vec![Vector3::zeros(); n],
            rhs: vec![0.0; d],
            motion: vec![Matrix6x4::zeros(); n],
            spatial: vec![[[0.0; 6]; 6]; n],
            aba_ud: vec![[[0.0; 6]; 4]; n],
            aba_dinv: vec![[[0.0; 4]; 4]; n],
        };
        f.kinematics();
        f
    }

    /// Number of joints N.
    pub fn segments(&self) -> usize {
        self.n
    }
    /// Number of unknowns 4N.
    pub fn dof(&self) -> usize {
        DOF_PER_JOINT * self.n
    }
    /// The specification the finger was built from.
    pub fn spec(&self) -> &FingerSpec {
        &self.spec
    }
    /// Piece length ℓ = L/N (m).
    pub fn piece_length(&self) -> f64 {
        self.ell
    }
    /// Joint stiffnesses (EI/ℓ, EI/ℓ, GJ/ℓ in N·m/rad; EA/ℓ in N/m).
    pub fn joint_stiffness(&self) -> [f64; 4] {
        self.k
    }
    /// Total mass of the moving links (kg).
    pub fn moving_mass(&self) -> f64 {
        self.mass.iter().sum()
    }
    /// The tip point (m).
    pub fn tip(&self) -> Vector3<f64> {
        self.o[self.n]
    }
    /// World frame of the last link: its z column is the tip tangent.
    pub fn tip_frame(&self) -> Matrix3<f64> {
        self.frame[self.n - 1]
    }
    /// World frame of the base: its z column is the undeformed axis.
    pub fn base_frame(&self) -> Matrix3<f64> {
        self.base_rot
    }
    /// Base point (m).
    pub fn base(&self) -> Vector3<f64> {
        self.spec.base
    }
    /// Joint pivots P₀ … P_{N−1} (m).
    pub fn joints(&self) -> &[Vector3<f64>] {
        &self.pivot
    }
    /// World frame of link i.
    pub fn link_frame(&self, i: usize) -> Matrix3<f64> {
        self.frame[i]
    }
    /// Rotation vector φᵢ of joint i (rad, parent frame).
    pub fn joint_rotation(&self, i: usize) -> Vector3<f64> {
        self.phi[i]
    }
    /// The centre line as a polyline: base, pivots, link starts (after each slide) and the tip.
    pub fn polyline(&self) -> impl Iterator<Item = Vector3<f64>> + '_ {
        std::iter::once(self.spec.base)
            .chain((0..self.n).flat_map(move |i| [self.o[i], self.pivot[i], self.start[i]]))
            .chain(std::iter::once(self.o[self.n]))
    }
    /// Centre segment (start, end) of the capsule of piece `i`: 0 is the fixed stub, i ≥ 1 is
    /// link i − 1.
    pub fn capsule(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        if i == 0 {
            (self.spec.base, self.o[0])
        } else {
            (self.start[i - 1], self.o[i])
        }
    }

    /// Updates frames, positions and velocities of every link from the joint state.
    pub fn kinematics(&mut self) {
        let z = Vector3::z();
        let mut prev = self.base_rot;
        let mut om = Vector3::zeros();
        // Velocity of the point of the previous link at the previous pivot (zero on the base).
        let mut vp = Vector3::zeros();
        let mut p_prev = self.spec.base;
        self.o[0] = self.spec.base + prev * z * (0.5 * self.ell);
        for i in 0..self.n {
            let w = Vector3::new(self.u[4 * i], self.u[4 * i + 1], self.u[4 * i + 2]);
            let sdot = self.u[4 * i + 3];
            self.parent[i] = prev;
            let r = prev * self.rel[i].to_rotation_matrix().into_inner();
            self.frame[i] = r;
            self.phi[i] = self.rel[i].scaled_axis();
            self.jlt[i] = left_jacobian_inv(self.phi[i]).transpose();
            let d_prev = prev.column(2).into_owned();
            let d = r.column(2).into_owned();
            let half = 0.5 * self.slide[i];
            self.pivot[i] = self.o[i] + d_prev * half;
            self.sdir[i] = (d_prev + d) * 0.5;
            // Vᵢ = V_{i−1} + Ω_{i−1} × (Pᵢ − P_{i−1}) + ṡᵢ mᵢ.
            vp += om.cross(&(self.pivot[i] - p_prev)) + self.sdir[i] * sdot;
            self.vpivot[i] = vp;
            om += prev * w;
            self.omega[i] = om;
            self.start[i] = self.pivot[i] + d * half;
            self.com[i] = self.start[i] + d * (0.5 * self.len[i]);
            self.o[i + 1] = self.start[i] + d * self.len[i];
            self.vcom[i] = vp + om.cross(&(self.com[i] - self.pivot[i]));
            p_prev = self.pivot[i];
            prev = r;
        }
    }

    /// Velocity of a point fixed to link `link` (m/s), valid after [`Finger::kinematics`].
    pub fn point_velocity(&self, link: usize, p: Vector3<f64>) -> Vector3<f64> {
        self.vpivot[link] + self.omega[link].cross(&(p - self.pivot[link]))
    }

    /// Elastic energy ½ Σ φᵀ K φ + K_a s² (J).
    pub fn elastic_energy(&self) -> f64 {
        let k = self.k;
        (0..self.n)
            .map(|i| {
                let p = self.phi[i];
                let s = self.slide[i];
                0.5 * (k[0] * p.x * p.x + k[1] * p.y * p.y + k[2] * p.z * p.z + k[3] * s * s)
            })
            .sum()
    }

    /// Kinetic energy (J), valid after [`Finger::kinematics`].
    pub fn kinetic_energy(&self) -> f64 {
        (0..self.n)
            .map(|i| {
                let wl = self.frame[i].transpose() * self.omega[i];
                0.5 * self.mass[i] * self.vcom[i].norm_squared()
                    + 0.5 * wl.component_mul(&self.inertia[i]).dot(&wl)
            })
            .sum()
    }

    /// Gravitational potential energy −Σ m g·c (J).
    pub fn potential_energy(&self, g: Vector3<f64>) -> f64 {
        self.com
            .iter()
            .zip(&self.mass)
            .map(|(c, m)| -m * g.dot(c))
            .sum()
    }

    /// Motion subspace of joint j: columns (ω; v) such that a point p on a moved link moves at
    /// ω × (p − base) + v per unit rate.
    fn motion_subspace(&self, j: usize) -> Matrix6x4<f64> {
        let mut m = Matrix6x4::zeros();
        for a in 0..3 {
            let ax = self.parent[j].column(a).into_owned();
            // ω × (p − Pⱼ) = ω × (p − b) + (Pⱼ − b) × ω.
            let v = (self.pivot[j] - self.spec.base).cross(&ax);
            m.fixed_view_mut::<3, 1>(0, a).copy_from(&ax);
            m.fixed_view_mut::<3, 1>(3, a).copy_from(&v);
        }
        m.fixed_view_mut::<3, 1>(3, 3).copy_from(&self.sdir[j]);
        m
    }

    /// Spatial inertia of link i about the base point, acting on (ω; v), by columns:
    /// [[I_c − m [c]×², m [c]×], [−m [c]×, m 1]] with I_c = R diag(I) Rᵀ and c the centre of
    /// mass from the base point. Written entry by entry (the generic 3 × 3 products cost
    /// several times the arithmetic), with −[c]×² = |c|² 1 − c cᵀ.
    fn spatial_inertia(&self, i: usize) -> Cols6x6 {
        let m = self.mass[i];
        let c = self.com[i] - self.spec.base;
        let r = &self.frame[i];
        let d = &self.inertia[i];
        let c2 = c.norm_squared();
        let mut out = [[0.0; 6]; 6];
        for a in 0..3 {
            for b in 0..=a {
                let ic = r[(a, 0)] * d.x * r[(b, 0)]
                    + r[(a, 1)] * d.y * r[(b, 1)]
                    + r[(a, 2)] * d.z * r[(b, 2)];
                let sq = if a == b {
                    c2 - c[a] * c[a]
                } else {
                    -c[a] * c[b]
                };
                let v = ic + m * sq;
                out[b][a] = v;
                out[a][b] = v;
            }
        }
        // m [c]× in the upper right block (rows 0–2, columns 3–5), its transpose −m [c]× in
        // the lower left, m 1 in the lower right.
        let sc = skew(c) * m;
        for a in 0..3 {
            for b in 0..3 {
                out[3 + b][a] = sc[(a, b)];
                out[b][3 + a] = -sc[(a, b)];
            }
            out[3 + a][3 + a] = m;
        }
        out
    }

    /// out = M(q) x in O(N): link velocities from x, then momenta summed from the tip.
    /// Valid after [`Finger::prepare`] has built the motion subspaces and inertias. The step
    /// does not need it (see [`Finger::prepare`]); the test of the factorisation assembles M
    /// with it.
    #[cfg(test)]
    pub(crate) fn mass_times(&self, x: &[f64], out: &mut [f64]) {
        let mut v = Vector6::zeros();
        let mut vel6 = vec![Vector6::zeros(); self.n];
        for i in 0..self.n {
            v += self.motion[i] * Vector4::from_column_slice(&x[4 * i..4 * i + 4]);
            vel6[i] = v;
        }
        let mut f = Vector6::zeros();
        for i in (0..self.n).rev() {
            f += Matrix6::from_column_slice(self.spatial[i].as_flattened()) * vel6[i];
            let t = self.motion[i].transpose() * f;
            out[4 * i..4 * i + 4].copy_from_slice(t.as_slice());
        }
    }

    /// Builds A = M + hD + h²K (as the articulated-body factor), and replaces u by the free
    /// velocity A⁻¹ (M u + h (Q_e + Q_ext − c(q, u))). Call after [`Finger::kinematics`].
    ///
    /// Since M = A − B with the diagonal armature B = hD + h²K, the free velocity is
    /// u + A⁻¹ (h (Q_e + Q_ext − c) − B u): one solve and no product with M.
    pub(crate) fn prepare(&mut self, h: f64, g: Vector3<f64>) {
        let n = self.n;
        for i in 0..n {
            self.motion[i] = self.motion_subspace(i);
            self.spatial[i] = self.spatial_inertia(i);
        }
        let c = h * self.spec.damping_time + h * h;
        let armature = self.k.map(|k| k * c);
        for (k, (r, u)) in self.rhs.iter_mut().zip(&self.u).enumerate() {
            *r = -armature[k % 4] * u;
        }
        // Recursive Newton–Euler with zero joint accelerations and base acceleration −g gives
        // the Coriolis, centrifugal and gravity load c(q, u).
        // Aᵢ = A_{i−1} + α_{i−1} × r + Ω_{i−1} × (Ω_{i−1} × r + ½(ṡᵢ + ṡ_{i−1}) d_{i−1}) + ṡᵢ ṁᵢ
        // for the pivot point of link i (r = Pᵢ − P_{i−1}), ṁᵢ = ½(Ω_{i−1} × d_{i−1} + Ωᵢ × dᵢ).
        let mut om_prev = Vector3::zeros();
        let mut al_prev = Vector3::zeros();
        let mut a_p = -g;
        let mut p_prev = self.spec.base;
        let mut sdot_prev = 0.0;
        for i in 0..n {
            let w =
                self.parent[i] * Vector3::new(self.u[4 * i], self.u[4 * i + 1], self.u[4 * i + 2]);
            let sdot = self.u[4 * i + 3];
            let om = self.omega[i];
            let al = al_prev + om_prev.cross(&w);
            self.alpha[i] = al;
            let d_prev = self.parent[i].column(2).into_owned();
            let d = self.frame[i].column(2).into_owned();
            let r = self.pivot[i] - p_prev;
            let mdot = (om_prev.cross(&d_prev) + om.cross(&d)) * 0.5;
            a_p += al_prev.cross(&r)
                + om_prev.cross(&(om_prev.cross(&r) + d_prev * (0.5 * (sdot + sdot_prev))))
                + mdot * sdot;
            let rc = self.com[i] - self.pivot[i];
            self.acom[i] = a_p + al.cross(&rc) + om.cross(&om.cross(&rc));
            om_prev = om;
            al_prev = al;
            p_prev = self.pivot[i];
            sdot_prev = sdot;
        }
        let tip = self.o[n];
        let mut f_sub = Vector3::zeros();
        let mut n_sub = Vector3::zeros(); // about P_{i+1}
        for i in (0..n).rev() {
            let r = self.frame[i];
            let om_l = r.transpose() * self.omega[i];
            let al_l = r.transpose() * self.alpha[i];
            let ii = self.inertia[i];
            let n_i = r * (al_l.component_mul(&ii) + om_l.cross(&om_l.component_mul(&ii)));
            let f_i = self.acom[i] * self.mass[i];
            let lever = if i + 1 < n {
                self.pivot[i + 1] - self.pivot[i]
            } else {
                Vector3::zeros()
            };
            n_sub += lever.cross(&f_sub) + n_i + (self.com[i] - self.pivot[i]).cross(&f_i);
            f_sub += f_i;
            let pt = self.parent[i].transpose();
            let tau = pt * n_sub;
            let ext = pt * ((tip - self.pivot[i]).cross(&self.tip_force) + self.tip_moment);
            let el = self.jlt[i]
                * Vector3::new(
                    self.k[0] * self.phi[i].x,
                    self.k[1] * self.phi[i].y,
                    self.k[2] * self.phi[i].z,
                );
            let dvec = self.sdir[i];
            for a in 0..3 {
                self.rhs[4 * i + a] += h * (ext[a] - tau[a] - el[a] + self.load[4 * i + a]);
            }
            self.rhs[4 * i + 3] += h
                * (dvec.dot(&self.tip_force) - dvec.dot(&f_sub) - self.k[3] * self.slide[i]
                    + self.load[4 * i + 3]);
        }
        // I^A of the subtree below the current joint, the carry from its child.
        let mut ia: Cols6x6 = [[0.0; 6]; 6];
        for i in (0..n).rev() {
            let sp = &self.spatial[i];
            for (col, add) in ia.iter_mut().zip(sp) {
                for (x, y) in col.iter_mut().zip(add) {
                    *x += y;
                }
            }
            // D is symmetric positive definite (a principal block of an SPD matrix plus a
            // positive diagonal).
            let (ud, dinv) = articulated_joint(&mut ia, &self.motion[i].data.0, &armature);
            self.aba_ud[i] = ud;
            self.aba_dinv[i] = dinv;
        }
        let mut du = std::mem::take(&mut self.rhs);
        self.solve(&mut du);
        for (u, d) in self.u.iter_mut().zip(&du) {
            *u += d;
        }
        self.rhs = du;
    }

    /// Solves A x = b in place with the factor from the last [`Finger::prepare`]: the
    /// articulated-body recursion's bias pass from the tip, then its acceleration pass.
    pub(crate) fn solve(&self, x: &mut [f64]) {
        self.solve_sparse(x, self.n);
    }

    /// [`Finger::solve`] for a right-hand side that is zero past the first `joints` joints (a
    /// force on link k − 1 moves joints 0 … k − 1 only): the bias pass starts at the last
    /// non-zero joint, as the skipped joints would add exact zeros.
    pub(crate) fn solve_sparse(&self, x: &mut [f64], joints: usize) {
        // Bias pass: uᵢ = bᵢ − Sᵢᵀ p, p += Uᵢ Dᵢ⁻¹ uᵢ.
        let mut p = [0.0; 6];
        for i in (0..joints.min(self.n)).rev() {
            let xi: &mut [f64; 4] = (&mut x[4 * i..4 * i + 4]).try_into().expect("4 rates");
            let sp = mul_6x4_t(&self.motion[i].data.0, &p);
            for (b, t) in xi.iter_mut().zip(&sp) {
                *b -= t;
            }
            let q = mul_6x4(&self.aba_ud[i], xi);
            for (pk, qk) in p.iter_mut().zip(&q) {
                *pk += qk;
            }
        }
        // Acceleration pass: xᵢ = Dᵢ⁻¹ uᵢ − (Uᵢ Dᵢ⁻¹)ᵀ a (D⁻¹ is symmetric), a += Sᵢ xᵢ.
        let mut a = [0.0; 6];
        for i in 0..self.n {
            let xi: &mut [f64; 4] = (&mut x[4 * i..4 * i + 4]).try_into().expect("4 rates");
            let ua = mul_6x4_t(&self.aba_ud[i], &a);
            let dinv = &self.aba_dinv[i];
            let mut out = [0.0; 4];
            for r in 0..4 {
                let mut t = -ua[r];
                for c in 0..4 {
                    t += dinv[c][r] * xi[c];
                }
                out[r] = t;
            }
            *xi = out;
            let v = mul_6x4(&self.motion[i].data.0, xi);
            for (ak, vk) in a.iter_mut().zip(&v) {
                *ak += vk;
            }
        }
    }

    /// Row Jacobian of n·ṗ for a point p fixed to link `link`, written into `out[..4N]`.
    pub fn point_jacobian(&self, link: usize, p: Vector3<f64>, nrm: Vector3<f64>, out: &mut [f64]) {
        for j in 0..self.n {
            if j <= link {
                let t = self.parent[j].transpose() * (p - self.pivot[j]).cross(&nrm);
                out[4 * j] = t.x;
                out[4 * j + 1] = t.y;
                out[4 * j + 2] = t.z;
                out[4 * j + 3] = self.sdir[j].dot(&nrm);
            } else {
                out[4 * j..4 * j + 4].fill(0.0);
            }
        }
    }

    /// Advances the joint state with the end-of-step velocity and updates the kinematics.
    pub(crate) fn integrate(&mut self, h: f64) {
        for i in 0..self.n {
            let w = Vector3::new(self.u[4 * i], self.u[4 * i + 1], self.u[4 * i + 2]);
            let q = UnitQuaternion::from_scaled_axis(w * h) * self.rel[i];
            self.rel[i] = UnitQuaternion::new_normalize(q.into_inner());
            self.slide[i] += h * self.u[4 * i + 3];
        }
        self.kinematics();
    }

    /// One unconstrained step: external loads, gravity, springs and damping only.
    pub fn step_free(&mut self, h: f64, g: Vector3<f64>) {
        self.prepare(h, g);
        self.integrate(h);
    }

    /// Largest generalised speed, for instability checks.
    pub fn max_speed(&self) -> f64 {
        self.u.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
    }
}

#[cfg(test)]
mod tests {
    use super::super::linalg::{cholesky_in_place, cholesky_solve};
    use super::*;

    /// The articulated-body solve against a dense Cholesky solve of the same A = M + armature,
    /// with M assembled column by column from the O(N) product, on a bent, twisted, stretched
    /// and moving finger.
    #[test]
    fn articulated_body_solve_matches_the_dense_solve() {
        let spec = FingerSpec {
            base: Vector3::new(0.01, 0.02, -0.03),
            base_rotation: UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.5, 0.2)),
            length: 0.08,
            radius: 0.01,
            segments: 7,
            young: 0.15e6,
            poisson: 0.3,
            density: 60.0,
            damping_time: 2e-3,
        };
        let mut f = Finger::new(spec);
        for i in 0..f.n {
            let x = i as f64;
            f.rel[i] = UnitQuaternion::from_scaled_axis(Vector3::new(
                0.1 * x.sin(),
                0.2 - 0.03 * x,
                0.05 * x.cos(),
            ));
            f.slide[i] = 1e-4 * (x - 3.0);
        }
        for (k, u) in f.u.iter_mut().enumerate() {
            *u = ((k * 7919) % 13) as f64 * 0.1 - 0.6;
        }
        f.kinematics();
        let (h, d) = (1e-3, f.dof());
        f.prepare(h, Vector3::new(0.0, 0.0, -9.81));
        let mut dense = vec![0.0; d * d];
        let mut e = vec![0.0; d];
        let mut col = vec![0.0; d];
        for j in 0..d {
            e.fill(0.0);
            e[j] = 1.0;
            f.mass_times(&e, &mut col);
            for i in 0..d {
                dense[i * d + j] = col[i];
            }
        }
        for i in 0..d {
            for j in 0..i {
                let (a, b) = (dense[i * d + j], dense[j * d + i]);
                assert!(
                    (a - b).abs() <= 1e-12 * (a.abs() + b.abs() + 1e-9),
                    "M not symmetric"
                );
            }
            dense[i * d + i] += (h * spec.damping_time + h * h) * f.k[i % 4];
        }
        let mut inv = vec![0.0; d];
        cholesky_in_place(&mut dense, d, &mut inv);
        let b: Vec<f64> = (0..d).map(|k| ((k * 31) % 17) as f64 - 8.0).collect();
        let mut x_dense = b.clone();
        cholesky_solve(&dense, &inv, d, &mut x_dense);
        let mut x_aba = b.clone();
        f.solve(&mut x_aba);
        let scale = x_dense.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        for (a, b) in x_aba.iter().zip(&x_dense) {
            assert!((a - b).abs() <= 1e-9 * scale, "{a} vs {b}");
        }
        // A right-hand side that is zero past joint k: the shortened bias pass gives the
        // same bits as the full solve.
        for k in [1, 3, f.n] {
            let mut rhs = b.clone();
            rhs[4 * k..].fill(0.0);
            let (mut full, mut sparse) = (rhs.clone(), rhs);
            f.solve(&mut full);
            f.solve_sparse(&mut sparse, k);
            assert_eq!(full, sparse, "joints = {k}");
            assert!(
                k == f.n || full.iter().skip(4 * k).any(|v| *v != 0.0),
                "the response reaches past k"
            );
        }
    }
}
