//! A planar soft finger as a pseudo-rigid-body chain: N rigid links joined by torsional springs,
//! in joint coordinates, stepped with linearly implicit (backward) Euler.
//!
//! # Model
//! A beam of length L and bending stiffness EI is cut into N pieces of length ℓ = L/N with one
//! torsional spring k = EI/ℓ at the middle of each piece ("midpoint joints"): a rigid stub of ℓ/2
//! fixed to the base, N − 1 links of length ℓ and a last half link of ℓ/2. For a small tip load
//! P this chain deflects PL³/3EI · (1 − 1/4N²), so it converges to Euler–Bernoulli as 1/N²
//! (the pseudo-rigid-body idea; MuJoCo's cable plugin uses the same k = EI/ℓ).
//!
//! With joint angles q, mass matrix M(q), Coriolis/centrifugal and gravity load c(q, q̇),
//! stiffness K = diag(k), Kelvin–Voigt damping D = τ_v K and constraint impulses Jᵀλ, one step is
//!
//! (M + hD + h²K) q̇⁺ = M q̇ + h (−K (q − q₀) − c(q, q̇)) + Jᵀλ,   q⁺ = q + h q̇⁺,
//!
//! the linearly implicit Euler step (Baraff–Witkin 1998): the stiff springs are implicit, so the
//! step h is limited by accuracy, never by the ~kHz link modes; c(q, q̇) comes from recursive
//! Newton–Euler in O(N).
//!
//! # O(N) factor
//! M(q) of a planar chain is semiseparable: with suffix sums S0_m, S1_m, S2_m of the link masses,
//! mass moments and inertias (links k ≥ m, positions from the base), M_ij = u_m · g_k for
//! m = max(i, j), k = min(i, j), where u_m = (S2_m − o_m·S1_m, S0_m o_m − S1_m) and
//! g_k = (1, o_k) ∈ ℝ³. A = M + hD + h²K adds a diagonal, and its Cholesky factor keeps the
//! structure, L_ik = u_i · w_k for i > k (w_k = (g_k − P_k u_k)/L_kk, P_k = Σ_{j<k} w_j w_jᵀ),
//! so factoring A, multiplying by M and each solve with A cost O(N) instead of O(N³) and O(N²).
//! A is factored once per step and reused for every constraint row.

use nalgebra::Vector2;

/// 2-D cross product a × b (the z component).
#[inline]
pub(crate) fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

#[inline]
fn dir(phi: f64) -> Vector2<f64> {
    Vector2::new(phi.cos(), phi.sin())
}

/// Physical description of one finger.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainSpec {
    /// Base point (m), where the finger leaves the palm.
    pub base: [f64; 2],
    /// Direction of the undeformed finger (rad, 0 = +x, π/2 = up).
    pub base_angle: f64,
    /// Length L (m) from the base to the tip point (the centre of the rounded tip).
    pub length: f64,
    /// Number of joints N.
    pub segments: usize,
    /// Bending stiffness EI (N·m²).
    pub ei: f64,
    /// Mass per unit length ρA (kg/m).
    pub linear_density: f64,
    /// Finger thickness (m), used for the link moment of inertia.
    pub thickness: f64,
    /// Kelvin–Voigt retardation time τ_v (s): joint damping = τ_v · k.
    pub damping_time: f64,
    /// Rest curvature κ₀ (rad/m, counter-clockwise positive): each rest angle is q₀ = κ₀ ℓ.
    pub rest_curvature: f64,
}

/// The state and scratch buffers of one finger chain. All buffers are allocated in
/// [`Chain::new`]; stepping allocates nothing.
#[derive(Debug, Clone)]
pub struct Chain {
    pub(crate) spec: ChainSpec,
    pub(crate) n: usize,
    pub(crate) base: Vector2<f64>,
    pub(crate) len: Vec<f64>,
    pub(crate) mass: Vec<f64>,
    pub(crate) inertia: Vec<f64>,
    pub(crate) k: f64,
    /// Joint angles q (rad).
    pub q: Vec<f64>,
    /// Joint velocities q̇ (rad/s).
    pub v: Vec<f64>,
    /// Rest angles q₀ (rad).
    pub q0: Vec<f64>,
    /// External force on the tip point (N), constant in direction (a dead load).
    pub tip_force: Vector2<f64>,
    /// External moment on the last link (N·m, counter-clockwise positive).
    pub tip_moment: f64,
    /// Joint positions o₀ … o_{N−1} and the tip o_N (m), valid after [`Chain::kinematics`].
    pub(crate) o: Vec<Vector2<f64>>,
    pub(crate) com: Vec<Vector2<f64>>,
    pub(crate) phi: Vec<f64>,
    pub(crate) omega: Vec<f64>,
    /// Semiseparable generators of M (see the module doc): u_m, g_k, and the factor's w_k.
    u: Vec<[f64; 3]>,
    g: Vec<[f64; 3]>,
    w: Vec<[f64; 3]>,
    inv_diag: Vec<f64>,
    rhs: Vec<f64>,
    s0: Vec<f64>,
    s1: Vec<Vector2<f64>>,
    s2: Vec<f64>,
    acc: Vec<Vector2<f64>>,
}

impl Chain {
    /// A chain at rest in its natural shape (straight when `rest_curvature` is 0).
    pub fn new(spec: ChainSpec) -> Self {
        let n = spec.segments;
        assert!(n >= 2, "a chain needs at least 2 segments");
        let ell = spec.length / n as f64;
        let len: Vec<f64> = (0..n)
            .map(|i| if i + 1 == n { 0.5 * ell } else { ell })
            .collect();
        let mass: Vec<f64> = len.iter().map(|l| spec.linear_density * l).collect();
        let inertia: Vec<f64> = len
            .iter()
            .zip(&mass)
            .map(|(l, m)| m * (l * l + spec.thickness * spec.thickness) / 12.0)
            .collect();
        let mut c = Chain {
            spec,
            n,
            base: Vector2::new(spec.base[0], spec.base[1]),
            len,
            mass,
            inertia,
            k: spec.ei / ell,
            q: vec![spec.rest_curvature * ell; n],
            v: vec![0.0; n],
            q0: vec![spec.rest_curvature * ell; n],
            tip_force: Vector2::zeros(),
            tip_moment: 0.0,
            o: vec![Vector2::zeros(); n + 1],
            com: vec![Vector2::zeros(); n],
            phi: vec![0.0; n],
            omega: vec![0.0; n],
            u: vec![[0.0; 3]; n],
            g: vec![[0.0; 3]; n],
            w: vec![[0.0; 3]; n],
            inv_diag: vec![0.0; n],
            rhs: vec![0.0; n],
            s0: vec![0.0; n + 1],
            s1: vec![Vector2::zeros(); n + 1],
            s2: vec![0.0; n + 1],
            acc: vec![Vector2::zeros(); n + 1],
        };
        c.kinematics();
        c
    }

    /// Number of joints N.
    pub fn segments(&self) -> usize {
        self.n
    }
    /// The specification the chain was built from.
    pub fn spec(&self) -> &ChainSpec {
        &self.spec
    }
    /// Joint stiffness k = EI/ℓ (N·m/rad).
    pub fn joint_stiffness(&self) -> f64 {
        self.k
    }
    /// The tip point (m).
    pub fn tip(&self) -> Vector2<f64> {
        self.o[self.n]
    }
    /// Absolute angle of the last link (rad).
    pub fn tip_angle(&self) -> f64 {
        self.phi[self.n - 1]
    }
    /// End of the fixed stub, i.e. the first joint (m).
    pub fn stub_end(&self) -> Vector2<f64> {
        self.o[0]
    }
    /// Base point (m).
    pub fn base(&self) -> Vector2<f64> {
        self.base
    }
    /// Joint positions and tip, base first: the finger's centre line as a polyline.
    pub fn polyline(&self) -> impl Iterator<Item = Vector2<f64>> + '_ {
        std::iter::once(self.base).chain(self.o.iter().copied())
    }

    /// Updates joint positions, link centres and absolute angles from q.
    pub fn kinematics(&mut self) {
        let mut phi = self.spec.base_angle;
        let mut om = 0.0;
        self.o[0] = self.base + dir(phi) * (0.5 * self.spec.length / self.n as f64);
        for i in 0..self.n {
            phi += self.q[i];
            om += self.v[i];
            self.phi[i] = phi;
            self.omega[i] = om;
            let d = dir(phi);
            self.com[i] = self.o[i] + d * (0.5 * self.len[i]);
            self.o[i + 1] = self.o[i] + d * self.len[i];
        }
    }

    /// Elastic energy ½ Σ k (q − q₀)² (J).
    pub fn elastic_energy(&self) -> f64 {
        self.q
            .iter()
            .zip(&self.q0)
            .map(|(q, q0)| 0.5 * self.k * (q - q0) * (q - q0))
            .sum()
    }

    /// Kinetic energy ½ Σ m|ċ|² + I φ̇² (J), valid after [`Chain::kinematics`].
    pub fn kinetic_energy(&self) -> f64 {
        let mut e = 0.0;
        let mut vo = Vector2::zeros();
        for i in 0..self.n {
            let w = self.omega[i];
            let r = self.com[i] - self.o[i];
            let vc = vo + Vector2::new(-r.y, r.x) * w;
            e += 0.5 * self.mass[i] * vc.norm_squared() + 0.5 * self.inertia[i] * w * w;
            let rl = self.o[i + 1] - self.o[i];
            vo += Vector2::new(-rl.y, rl.x) * w;
        }
        e
    }

    /// Gravitational potential energy Σ −m g·c (J).
    pub fn potential_energy(&self, g: Vector2<f64>) -> f64 {
        self.com
            .iter()
            .zip(&self.mass)
            .map(|(c, m)| -m * g.dot(c))
            .sum()
    }

    /// Builds A = M + hD + h²K, factors it, and replaces q̇ by the free velocity
    /// A⁻¹ (M q̇ + h(−K(q − q₀) − c(q, q̇))). Call after [`Chain::kinematics`].
    pub(crate) fn prepare(&mut self, h: f64, g: Vector2<f64>) {
        let n = self.n;
        // Suffix sums over links k ≥ m of m_k, m_k c_k, m_k |c_k|² + I_k.
        self.s0[n] = 0.0;
        self.s1[n] = Vector2::zeros();
        self.s2[n] = 0.0;
        for k in (0..n).rev() {
            let m = self.mass[k];
            let c = self.com[k] - self.base;
            self.s0[k] = self.s0[k + 1] + m;
            self.s1[k] = self.s1[k + 1] + c * m;
            self.s2[k] = self.s2[k + 1] + m * c.norm_squared() + self.inertia[k];
        }
        // M_ij = u_m · g_k, m = max(i, j), k = min(i, j).
        for i in 0..n {
            let oi = self.o[i] - self.base;
            let (s0, s1) = (self.s0[i], self.s1[i]);
            self.u[i] = [self.s2[i] - oi.dot(&s1), s0 * oi.x - s1.x, s0 * oi.y - s1.y];
            self.g[i] = [1.0, oi.x, oi.y];
        }
        // rhs = M q̇ = u_i · Σ_{j≤i} g_j q̇_j + g_i · Σ_{j>i} u_j q̇_j.
        let mut acc = [0.0; 3];
        for i in 0..n {
            axpy(&mut acc, self.v[i], &self.g[i]);
            self.rhs[i] = dot3(&self.u[i], &acc);
        }
        let mut acc = [0.0; 3];
        for i in (0..n).rev() {
            self.rhs[i] += dot3(&self.g[i], &acc);
            axpy(&mut acc, self.v[i], &self.u[i]);
        }
        // Recursive Newton–Euler with q̈ = 0 and base acceleration −g: c(q, q̇) + gravity load.
        self.acc[0] = -g;
        for i in 0..n {
            let w2 = self.omega[i] * self.omega[i];
            self.acc[i + 1] = self.acc[i] - (self.o[i + 1] - self.o[i]) * w2;
        }
        let mut f_child = Vector2::zeros();
        let mut tau_child = 0.0;
        for i in (0..n).rev() {
            let w2 = self.omega[i] * self.omega[i];
            let rc = self.com[i] - self.o[i];
            let ac = self.acc[i] - rc * w2;
            let fi = ac * self.mass[i];
            let tau = cross(rc, fi) + cross(self.o[i + 1] - self.o[i], f_child) + tau_child;
            f_child += fi;
            tau_child = tau;
            let load = cross(self.o[n] - self.o[i], self.tip_force) + self.tip_moment;
            self.rhs[i] += h * (load - tau - self.k * (self.q[i] - self.q0[i]));
        }
        let dk = h * self.spec.damping_time * self.k + h * h * self.k;
        // Cholesky of A = M + dk·I on the generators: L_jj² = A_jj − u_jᵀ P_j u_j.
        let mut pm = [[0.0; 3]; 3];
        for j in 0..n {
            let uj = self.u[j];
            let pu = [dot3(&pm[0], &uj), dot3(&pm[1], &uj), dot3(&pm[2], &uj)];
            let ajj = dot3(&uj, &self.g[j]) + dk;
            // A is positive definite; the floor only guards against round-off.
            let d = (ajj - dot3(&uj, &pu)).max(1e-300).sqrt();
            let inv = 1.0 / d;
            self.inv_diag[j] = inv;
            let gj = self.g[j];
            let wj = [
                (gj[0] - pu[0]) * inv,
                (gj[1] - pu[1]) * inv,
                (gj[2] - pu[2]) * inv,
            ];
            self.w[j] = wj;
            for (r, row) in pm.iter_mut().enumerate() {
                axpy(row, wj[r], &wj);
            }
        }
        let mut v = std::mem::take(&mut self.v);
        v.copy_from_slice(&self.rhs);
        self.solve(&mut v);
        self.v = v;
    }

    /// Solves A x = b in place with the factor from the last [`Chain::prepare`].
    pub(crate) fn solve(&self, x: &mut [f64]) {
        let n = self.n;
        let x = &mut x[..n];
        // Forward, L y = b: y_i = (b_i − u_i · Σ_{k<i} w_k y_k) / L_ii.
        let mut z = [0.0; 3];
        for (i, xi) in x.iter_mut().enumerate() {
            let y = (*xi - dot3(&self.u[i], &z)) * self.inv_diag[i];
            *xi = y;
            axpy(&mut z, y, &self.w[i]);
        }
        // Backward, Lᵀ x = y: x_i = (y_i − w_i · Σ_{k>i} u_k x_k) / L_ii.
        let mut z = [0.0; 3];
        for i in (0..n).rev() {
            let xi = (x[i] - dot3(&self.w[i], &z)) * self.inv_diag[i];
            x[i] = xi;
            axpy(&mut z, xi, &self.u[i]);
        }
    }

    /// Row Jacobian of n·ṗ for a point p fixed to link `link`: J_j = (p − o_j) × n for j ≤ link.
    pub(crate) fn point_jacobian(
        &self,
        link: usize,
        p: Vector2<f64>,
        nrm: Vector2<f64>,
        out: &mut [f64],
    ) {
        for (j, o) in out[..self.n].iter_mut().enumerate() {
            *o = if j <= link {
                cross(p - self.o[j], nrm)
            } else {
                0.0
            };
        }
    }

    /// Advances q with the end-of-step velocity.
    pub(crate) fn integrate(&mut self, h: f64) {
        for i in 0..self.n {
            self.q[i] += h * self.v[i];
        }
        self.kinematics();
    }

    /// Largest joint speed (rad/s), for instability checks.
    pub(crate) fn max_speed(&self) -> f64 {
        self.v.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
    }
}

#[inline]
fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// y += a·x.
#[inline]
fn axpy(y: &mut [f64; 3], a: f64, x: &[f64; 3]) {
    y[0] += a * x[0];
    y[1] += a * x[1];
    y[2] += a * x[2];
}
