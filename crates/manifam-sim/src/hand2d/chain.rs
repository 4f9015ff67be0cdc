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
//! step h is limited by accuracy, never by the ~kHz link modes. M(q) is built in O(N²) from
//! suffix sums of link masses and moments; c(q, q̇) by recursive Newton–Euler in O(N).
//! `A = M + hD + h²K` is factored (Cholesky) once per step and reused for every constraint row.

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
    a: Vec<f64>,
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
            a: vec![0.0; n * n],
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
        // M_ij = S2_m − (o_i + o_j)·S1_m + (o_i·o_j) S0_m with m = max(i, j).
        for i in 0..n {
            let oi = self.o[i] - self.base;
            for j in 0..=i {
                let oj = self.o[j] - self.base;
                let mij = self.s2[i] - (oi + oj).dot(&self.s1[i]) + oi.dot(&oj) * self.s0[i];
                self.a[i * n + j] = mij;
                self.a[j * n + i] = mij;
            }
        }
        // rhs = M q̇ (before adding hD + h²K to the diagonal).
        for i in 0..n {
            let row = &self.a[i * n..(i + 1) * n];
            self.rhs[i] = row.iter().zip(&self.v).map(|(a, v)| a * v).sum();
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
        for i in 0..n {
            self.a[i * n + i] += dk;
        }
        cholesky_in_place(&mut self.a, n);
        for i in 0..n {
            self.inv_diag[i] = 1.0 / self.a[i * n + i];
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
        // Forward: L y = b, row-wise dot products over contiguous rows of L.
        for i in 0..n {
            let row = &self.a[i * n..i * n + i + 1];
            let (done, rest) = x.split_at_mut(i);
            let s: f64 = row[..i].iter().zip(done.iter()).map(|(l, y)| l * y).sum();
            rest[0] = (rest[0] - s) * self.inv_diag[i];
        }
        // Backward: Lᵀ x = y, column-oriented so each update reads one contiguous row of L.
        for i in (0..n).rev() {
            x[i] *= self.inv_diag[i];
            let xi = x[i];
            let row = &self.a[i * n..i * n + i];
            for (xj, l) in x[..i].iter_mut().zip(row) {
                *xj -= l * xi;
            }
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

/// In-place Cholesky factor (lower triangle) of a symmetric positive definite n × n matrix.
fn cholesky_in_place(a: &mut [f64], n: usize) {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        // A = M + hD + h²K is positive definite; the floor only guards against round-off.
        let d = d.max(1e-300).sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
}
