//! Small dense linear algebra and SO(3) helpers shared by the 3-D finger and its solver.

use nalgebra::{Matrix3, Matrix4, Vector3};

/// The cross-product matrix \[v\]× with \[v\]× u = v × u.
#[inline]
pub fn skew(v: Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Inverse of the left Jacobian of SO(3) at the rotation vector φ: for R = exp(\[φ\]×) and
/// Ṙ Rᵀ = \[w\]×, the rotation vector moves as φ̇ = J_l⁻¹(φ) w.
pub fn left_jacobian_inv(phi: Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let s = skew(phi);
    // Coefficient of [φ]×²: 1/θ² − (1 + cos θ)/(2θ sin θ), which tends to 1/12 as θ → 0.
    let c = if t2 < 1e-8 {
        1.0 / 12.0 + t2 / 720.0
    } else {
        let t = t2.sqrt();
        1.0 / t2 - (1.0 + t.cos()) / (2.0 * t * t.sin())
    };
    Matrix3::identity() - 0.5 * s + c * s * s
}

/// Inverse of a symmetric positive definite 4 × 4 matrix by its Cholesky factor L: A⁻¹ =
/// L⁻ᵀ L⁻¹, unrolled (the articulated-body recursion inverts one such block per joint and step).
/// Only the lower triangle of `a` is read. The diagonal floor only guards against round-off.
#[inline]
pub fn spd_inverse4(a: &Matrix4<f64>) -> Matrix4<f64> {
    let mut l = [[0.0f64; 4]; 4];
    for i in 0..4 {
        for j in 0..=i {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = if i == j {
                s.max(1e-300).sqrt()
            } else {
                s / l[j][j]
            };
        }
    }
    // M = L⁻¹ (lower triangular) by forward substitution.
    let mut m = [[0.0f64; 4]; 4];
    for j in 0..4 {
        m[j][j] = 1.0 / l[j][j];
        for i in j + 1..4 {
            let mut s = 0.0;
            for k in j..i {
                s -= l[i][k] * m[k][j];
            }
            m[i][j] = s / l[i][i];
        }
    }
    // A⁻¹ = Mᵀ M, symmetric.
    let mut out = Matrix4::zeros();
    for i in 0..4 {
        for j in 0..=i {
            let mut s = 0.0;
            for k in i..4 {
                s += m[k][i] * m[k][j];
            }
            out[(i, j)] = s;
            out[(j, i)] = s;
        }
    }
    out
}

/// A 6 × 4 block stored by columns (nalgebra's layout): `m[c][r]` is row r of column c.
pub type Cols6x4 = [[f64; 6]; 4];
/// A 6 × 6 block stored by columns: `m[c][r]`.
pub type Cols6x6 = [[f64; 6]; 6];

/// y = S x for a 6 × 4 block S.
#[inline]
pub fn mul_6x4(s: &Cols6x4, x: &[f64; 4]) -> [f64; 6] {
    let mut y = [0.0; 6];
    for c in 0..4 {
        for r in 0..6 {
            y[r] += s[c][r] * x[c];
        }
    }
    y
}

/// y = Sᵀ v for a 6 × 4 block S.
#[inline]
pub fn mul_6x4_t(s: &Cols6x4, v: &[f64; 6]) -> [f64; 4] {
    let mut y = [0.0; 4];
    for c in 0..4 {
        let mut t = 0.0;
        for r in 0..6 {
            t += s[c][r] * v[r];
        }
        y[c] = t;
    }
    y
}

/// One joint of the articulated-body factorisation. From the articulated inertia I^A
/// (symmetric) and the joint's motion subspace S: U = I^A S, D = Sᵀ U + diag(armature);
/// returns (U D⁻¹, D⁻¹) and overwrites I^A with I^A − U D⁻¹ Uᵀ, what the joint passes on to its
/// parent. Plain loops over fixed arrays, which the compiler unrolls (the generic matrix
/// products cost about three times as many instructions); the carry is formed on its lower
/// triangle and mirrored, since it is symmetric.
#[inline]
pub fn articulated_joint(
    ia: &mut Cols6x6,
    s: &Cols6x4,
    armature: &[f64; 4],
) -> (Cols6x4, [[f64; 4]; 4]) {
    let mut u = [[0.0; 6]; 4];
    for c in 0..4 {
        for k in 0..6 {
            let sk = s[c][k];
            for r in 0..6 {
                u[c][r] += ia[k][r] * sk;
            }
        }
    }
    let mut d = Matrix4::zeros();
    for a in 0..4 {
        for b in 0..=a {
            let mut t = 0.0;
            for r in 0..6 {
                t += s[a][r] * u[b][r];
            }
            d[(a, b)] = t;
        }
        d[(a, a)] += armature[a];
    }
    let dinv = spd_inverse4(&d).data.0;
    let mut ud = [[0.0; 6]; 4];
    for c in 0..4 {
        for b in 0..4 {
            let w = dinv[c][b];
            for r in 0..6 {
                ud[c][r] += u[b][r] * w;
            }
        }
    }
    for k in 0..6 {
        for r in k..6 {
            let mut t = 0.0;
            for c in 0..4 {
                t += ud[c][r] * u[c][k];
            }
            let v = ia[k][r] - t;
            ia[k][r] = v;
            ia[r][k] = v;
        }
    }
    (ud, dinv)
}

/// In-place Cholesky factor L (lower triangle, row-major) of a symmetric positive definite n × n
/// matrix; the reciprocals of L's diagonal go to `inv_diag`. Row-oriented (Banachiewicz), so
/// every inner product runs over contiguous row prefixes.
pub fn cholesky_in_place(a: &mut [f64], n: usize, inv_diag: &mut [f64]) {
    for i in 0..n {
        let (done, rest) = a.split_at_mut(i * n);
        let row_i = &mut rest[..n];
        for j in 0..i {
            let row_j = &done[j * n..j * n + j];
            let s: f64 = row_i[..j].iter().zip(row_j).map(|(x, y)| x * y).sum();
            row_i[j] = (row_i[j] - s) * inv_diag[j];
        }
        let s: f64 = row_i[..i].iter().map(|x| x * x).sum();
        // A = M + hD + h²K is positive definite; the floor only guards against round-off.
        let d = (row_i[i] - s).max(1e-300).sqrt();
        row_i[i] = d;
        inv_diag[i] = 1.0 / d;
    }
}

/// Solves L Lᵀ x = b in place with a factor from [`cholesky_in_place`].
pub fn cholesky_solve(l: &[f64], inv_diag: &[f64], n: usize, x: &mut [f64]) {
    let x = &mut x[..n];
    for i in 0..n {
        let row = &l[i * n..i * n + i];
        let (done, rest) = x.split_at_mut(i);
        let s: f64 = row.iter().zip(done.iter()).map(|(a, y)| a * y).sum();
        rest[0] = (rest[0] - s) * inv_diag[i];
    }
    for i in (0..n).rev() {
        x[i] *= inv_diag[i];
        let xi = x[i];
        let row = &l[i * n..i * n + i];
        for (xj, a) in x[..i].iter_mut().zip(row) {
            *xj -= a * xi;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn cholesky_solves_a_spd_system() {
        let n = 5;
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = 1.0 / (1.0 + (i + j) as f64) + if i == j { 1.0 } else { 0.0 };
            }
        }
        let b: Vec<f64> = (0..n).map(|i| i as f64 - 1.5).collect();
        let orig = a.clone();
        let mut inv = vec![0.0; n];
        cholesky_in_place(&mut a, n, &mut inv);
        let mut x = b.clone();
        cholesky_solve(&a, &inv, n, &mut x);
        for i in 0..n {
            let r: f64 = (0..n).map(|j| orig[i * n + j] * x[j]).sum();
            assert!((r - b[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn spd_inverse4_inverts() {
        let b = Matrix4::new(
            2.0, 0.3, -0.1, 0.5, 0.1, 1.5, 0.2, -0.3, 0.0, 0.4, 3.0, 0.2, -0.2, 0.1, 0.3, 1.1,
        );
        let a = b * b.transpose() + Matrix4::identity() * 0.1;
        let inv = spd_inverse4(&a);
        assert!((a * inv - Matrix4::identity()).norm() < 1e-12);
        assert!((inv - inv.transpose()).norm() == 0.0);
    }

    #[test]
    fn left_jacobian_inverse_matches_finite_differences() {
        let phi = Vector3::new(0.3, -0.7, 0.5);
        let r = UnitQuaternion::from_scaled_axis(phi);
        let w = Vector3::new(0.2, 0.1, -0.4);
        let eps = 1e-6;
        let r2 = UnitQuaternion::from_scaled_axis(w * eps) * r;
        let dphi = (r2.scaled_axis() - phi) / eps;
        let pred = left_jacobian_inv(phi) * w;
        assert!((dphi - pred).norm() < 1e-5, "{dphi} vs {pred}");
    }
}
