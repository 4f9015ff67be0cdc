//! EM kernels. The data stay n × d column-major as the caller gave them, so each dimension's
//! values are contiguous and every inner loop runs over points (it vectorises for any small d).
//! Points are cut into fixed chunks of [`CHUNK`]; chunks run in parallel and every sum over
//! points is a sum of per-chunk partial sums taken in chunk order, so results do not depend on
//! the thread count.

use crate::stats::mvn::{cholesky_lower, Gaussian, LN_2PI};
use crate::stats::{dot, sum, vectorised};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// Points per chunk: 13 dimensions × 256 points × 8 bytes stay within a 32 KiB L1 cache.
pub(super) const CHUNK: usize = 256;

/// The E-step's result for one chunk of points.
pub(super) struct EChunk {
    /// Responsibilities, component-major: r_j(x_p) at `resp[j * len + p]`.
    pub resp: Vec<f64>,
    /// ln p(x_p).
    pub norm: Vec<f64>,
}

/// Per component: L⁻¹ (lower, row-major), L⁻¹μ and ln w − ½ d ln 2π − ½ ln det Σ.
struct Prepared {
    linv: Vec<f64>,
    shift: Vec<f64>,
    constant: f64,
}

fn prepare(weights: &[f64], comps: &[Gaussian]) -> Vec<Prepared> {
    comps
        .iter()
        .zip(weights)
        .map(|(g, &w)| {
            let d = g.dim();
            let linv = g
                .chol()
                .solve_lower_triangular(&DMatrix::identity(d, d))
                .expect("a Cholesky factor has a positive diagonal");
            let shift = (&linv * g.mean()).iter().copied().collect();
            let constant = w.ln() - 0.5 * d as f64 * LN_2PI - g.half_log_det();
            Prepared {
                linv: linv.transpose().as_slice().to_vec(),
                shift,
                constant,
            }
        })
        .collect()
}

fn n_chunks(n: usize) -> usize {
    n.div_ceil(CHUNK)
}

/// The slice of dimension `j` for the chunk starting at point `s`.
#[inline(always)]
fn dim(x: &DMatrix<f64>, j: usize, s: usize, len: usize) -> &[f64] {
    let n = x.nrows();
    &x.as_slice()[j * n + s..j * n + s + len]
}

/// ln wᵢ + ln N(x_p; μᵢ, Σᵢ) into `out[i * len + p]`, with y = L⁻¹x − L⁻¹μ
/// (scikit-learn's form) computed row by row of L⁻¹.
#[inline(always)]
fn chunk_log_prob(x: &DMatrix<f64>, s: usize, len: usize, prep: &[Prepared], out: &mut [f64]) {
    let d = x.ncols();
    let mut y = vec![0.0; len];
    let mut q = vec![0.0; len];
    for (i, p) in prep.iter().enumerate() {
        q.fill(0.0);
        for r in 0..d {
            y.fill(-p.shift[r]);
            for c in 0..=r {
                let a = p.linv[r * d + c];
                for (yv, &xv) in y.iter_mut().zip(dim(x, c, s, len)) {
                    *yv += a * xv;
                }
            }
            for (qv, &yv) in q.iter_mut().zip(&y) {
                *qv += yv * yv;
            }
        }
        for (o, &qv) in out[i * len..(i + 1) * len].iter_mut().zip(&q) {
            *o = p.constant - 0.5 * qv;
        }
    }
}

/// Responsibilities and ln p(x) for every point, by log-sum-exp over components.
pub(super) fn e_step(x: &DMatrix<f64>, weights: &[f64], comps: &[Gaussian]) -> Vec<EChunk> {
    let n = x.nrows();
    let k = comps.len();
    let prep = prepare(weights, comps);
    (0..n_chunks(n))
        .into_par_iter()
        .map(|ci| {
            let s = ci * CHUNK;
            let len = CHUNK.min(n - s);
            let mut resp = vec![0.0; k * len];
            vectorised(
                #[inline(always)]
                || chunk_log_prob(x, s, len, &prep, &mut resp),
            );
            let mut norm = vec![f64::NEG_INFINITY; len];
            for i in 0..k {
                for (m, &v) in norm.iter_mut().zip(&resp[i * len..(i + 1) * len]) {
                    *m = m.max(v);
                }
            }
            let mut sum = vec![0.0; len];
            for i in 0..k {
                for ((r, &m), sv) in resp[i * len..(i + 1) * len]
                    .iter_mut()
                    .zip(&norm)
                    .zip(sum.iter_mut())
                {
                    // A point infinitely far from every component: share it evenly.
                    *r = if m == f64::NEG_INFINITY {
                        1.0
                    } else {
                        (*r - m).exp()
                    };
                    *sv += *r;
                }
            }
            for i in 0..k {
                for (r, &sv) in resp[i * len..(i + 1) * len].iter_mut().zip(&sum) {
                    *r /= sv;
                }
            }
            for (m, &sv) in norm.iter_mut().zip(&sum) {
                if *m != f64::NEG_INFINITY {
                    *m += sv.ln();
                }
            }
            EChunk { resp, norm }
        })
        .collect()
}

/// Mean of ln p(x) over all points, summed chunk by chunk in order.
pub(super) fn mean_log_likelihood(chunks: &[EChunk]) -> f64 {
    let n: usize = chunks.iter().map(|c| c.norm.len()).sum();
    chunks.iter().map(|c| sum(&c.norm)).sum::<f64>() / n as f64
}

/// One-hot responsibilities from hard labels, in the E-step's chunk layout.
pub(super) fn hard_chunks(labels: &[usize], k: usize) -> Vec<EChunk> {
    labels
        .chunks(CHUNK)
        .map(|ls| {
            let len = ls.len();
            let mut resp = vec![0.0; k * len];
            for (p, &l) in ls.iter().enumerate() {
                resp[l * len + p] = 1.0;
            }
            EChunk {
                resp,
                norm: vec![0.0; len],
            }
        })
        .collect()
}

/// Adds the chunks' partial sums in chunk order (so the total does not depend on threads).
fn sum_chunks(partial: &[Vec<f64>], len: usize) -> Vec<f64> {
    let mut tot = vec![0.0; len];
    for p in partial {
        for (t, v) in tot.iter_mut().zip(p) {
            *t += v;
        }
    }
    tot
}

/// M-step pass 1: Σ r and Σ r x per component, as k rows of (Σ r, Σ r x₁, …, Σ r x_d).
fn weighted_sums(x: &DMatrix<f64>, chunks: &[EChunk], k: usize) -> Vec<f64> {
    let d = x.ncols();
    let partial: Vec<Vec<f64>> = chunks
        .par_iter()
        .enumerate()
        .map(|(ci, ch)| {
            let (s, len) = (ci * CHUNK, ch.norm.len());
            let mut acc = vec![0.0; k * (d + 1)];
            vectorised(
                #[inline(always)]
                || {
                    for i in 0..k {
                        let r = &ch.resp[i * len..(i + 1) * len];
                        acc[i * (d + 1)] = sum(r);
                        for j in 0..d {
                            acc[i * (d + 1) + 1 + j] = dot(r, dim(x, j, s, len));
                        }
                    }
                },
            );
            acc
        })
        .collect();
    sum_chunks(&partial, k * (d + 1))
}

/// M-step pass 2: Σ r (x − μ)(x − μ)ᵀ per component, the lower triangles row by row.
fn scatter_lower(x: &DMatrix<f64>, chunks: &[EChunk], means: &[Vec<f64>]) -> Vec<f64> {
    let (d, k) = (x.ncols(), means.len());
    let tri = d * (d + 1) / 2;
    let partial: Vec<Vec<f64>> = chunks
        .par_iter()
        .enumerate()
        .map(|(ci, ch)| {
            let (s, len) = (ci * CHUNK, ch.norm.len());
            let mut acc = vec![0.0; k * tri];
            let mut c = vec![0.0; d * len];
            let mut w = vec![0.0; d * len];
            vectorised(
                #[inline(always)]
                || {
                    for i in 0..k {
                        let r = &ch.resp[i * len..(i + 1) * len];
                        for j in 0..d {
                            let mu = means[i][j];
                            let (cj, wj) = (
                                &mut c[j * len..(j + 1) * len],
                                &mut w[j * len..(j + 1) * len],
                            );
                            for (((cv, wv), &xv), &rv) in cj
                                .iter_mut()
                                .zip(wj.iter_mut())
                                .zip(dim(x, j, s, len))
                                .zip(r)
                            {
                                *cv = xv - mu;
                                *wv = rv * *cv;
                            }
                        }
                        let mut t = 0;
                        for a in 0..d {
                            let wa = &w[a * len..(a + 1) * len];
                            for b in 0..=a {
                                let cb = &c[b * len..(b + 1) * len];
                                acc[i * tri + t] = dot(wa, cb);
                                t += 1;
                            }
                        }
                    }
                },
            );
            acc
        })
        .collect();
    sum_chunks(&partial, k * tri)
}

/// The d × d covariance from a lower triangle of scatter sums (row by row) over the weight `nk`,
/// with `reg` on the diagonal.
fn covariance_from_lower(lower: &[f64], d: usize, nk: f64, reg: f64) -> DMatrix<f64> {
    let mut cov = DMatrix::zeros(d, d);
    let mut t = 0;
    for a in 0..d {
        for b in 0..=a {
            let v = lower[t] / nk;
            cov[(a, b)] = v;
            cov[(b, a)] = v;
            t += 1;
        }
        cov[(a, a)] += reg;
    }
    cov
}

/// The M-step (scikit-learn's `_estimate_gaussian_parameters` for full covariances);
/// `Err(i)` names a component whose covariance is not positive definite.
pub(super) fn m_step(
    x: &DMatrix<f64>,
    chunks: &[EChunk],
    reg: f64,
) -> Result<(Vec<f64>, Vec<Gaussian>), usize> {
    let d = x.ncols();
    let k = chunks[0].resp.len() / chunks[0].norm.len();
    let tot = weighted_sums(x, chunks, k);
    // scikit-learn adds 10ε so that an emptied component divides by a positive number.
    let nk: Vec<f64> = (0..k)
        .map(|i| tot[i * (d + 1)] + 10.0 * f64::EPSILON)
        .collect();
    let means: Vec<Vec<f64>> = (0..k)
        .map(|i| (0..d).map(|j| tot[i * (d + 1) + 1 + j] / nk[i]).collect())
        .collect();
    let tri = d * (d + 1) / 2;
    let tot = scatter_lower(x, chunks, &means);
    let total: f64 = nk.iter().sum();
    let mut comps = Vec::with_capacity(k);
    for i in 0..k {
        let cov = covariance_from_lower(&tot[i * tri..(i + 1) * tri], d, nk[i], reg);
        let chol = cholesky_lower(&cov).ok_or(i)?;
        comps.push(Gaussian::from_parts(
            DVector::from_vec(means[i].clone()),
            cov,
            chol,
        ));
    }
    Ok((nk.iter().map(|v| v / total).collect(), comps))
}
