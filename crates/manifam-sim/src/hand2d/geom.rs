//! Closed-form planar geometry: closest points between segments (capsule centre lines).

use nalgebra::Vector2;

/// Closest points between segments [p1, q1] and [p2, q2]: returns (s, t, c1, c2) with
/// c1 = p1 + s (q1 − p1), c2 = p2 + t (q2 − p2), s, t ∈ [0, 1] (Ericson, *Real-Time Collision
/// Detection*, §5.1.9).
pub fn closest_segment_segment(
    p1: Vector2<f64>,
    q1: Vector2<f64>,
    p2: Vector2<f64>,
    q2: Vector2<f64>,
) -> (f64, f64, Vector2<f64>, Vector2<f64>) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    const EPS: f64 = 1e-18;
    let (s, t);
    if a <= EPS && e <= EPS {
        return (0.0, 0.0, p1, p2);
    }
    if a <= EPS {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > EPS * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    (s, t, p1 + d1 * s, p2 + d2 * t)
}

/// Squared distance from point p to segment [a, b].
pub fn point_segment_dist2(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.dot(&ab).max(1e-300)).clamp(0.0, 1.0);
    (a + ab * t - p).norm_squared()
}

/// Interval of u on the line c + u·n (n a unit vector) inside the capsule of centre segment
/// [a, b] and radius r, or `None` (see [`Capsule::line_interval`]).
pub fn line_capsule_interval(
    c: Vector2<f64>,
    n: Vector2<f64>,
    a: Vector2<f64>,
    b: Vector2<f64>,
    r: f64,
) -> Option<(f64, f64)> {
    Capsule::new(a, b, r).line_interval(c, n)
}

/// A capsule in its own frame: centre, axis e, normal e⊥, half length and radius, so that many
/// lines can be cut with it cheaply.
#[derive(Debug, Clone, Copy)]
pub struct Capsule {
    mid: Vector2<f64>,
    e: Vector2<f64>,
    ep: Vector2<f64>,
    half: f64,
    r: f64,
}

impl Capsule {
    /// The capsule of centre segment [a, b] and radius r.
    pub fn new(a: Vector2<f64>, b: Vector2<f64>, r: f64) -> Self {
        let half = 0.5 * (b - a).norm();
        let e = if half > 1e-15 {
            (b - a) / (2.0 * half)
        } else {
            Vector2::x()
        };
        Capsule {
            mid: 0.5 * (a + b),
            e,
            ep: Vector2::new(-e.y, e.x),
            half,
            r,
        }
    }

    /// Interval of u on the line c + u·n (n a unit vector) inside the capsule, or `None`. The
    /// capsule is convex, so the set is one interval: the union of the line's intervals in the
    /// capsule's rectangle and its two end discs.
    pub fn line_interval(&self, c: Vector2<f64>, n: Vector2<f64>) -> Option<(f64, f64)> {
        let (half, r) = (self.half, self.r);
        let (xi0, dxi) = (self.e.dot(&(c - self.mid)), self.e.dot(&n));
        let (eta0, deta) = (self.ep.dot(&(c - self.mid)), self.ep.dot(&n));
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        // Rectangle |ξ| ≤ half, |η| ≤ r.
        let slab = |x0: f64, d: f64, bound: f64| -> Option<(f64, f64)> {
            if d.abs() < 1e-15 {
                (x0.abs() <= bound).then_some((f64::NEG_INFINITY, f64::INFINITY))
            } else {
                let (u1, u2) = ((-bound - x0) / d, (bound - x0) / d);
                Some((u1.min(u2), u1.max(u2)))
            }
        };
        if let (Some((a1, b1)), Some((a2, b2))) = (slab(xi0, dxi, half), slab(eta0, deta, r)) {
            let (l, h) = (a1.max(a2), b1.min(b2));
            if l <= h {
                lo = lo.min(l);
                hi = hi.max(h);
            }
        }
        // End discs at ξ = ±half: |(ξ ∓ half, η)| ≤ r, a quadratic in u (|n| = 1).
        for cx in [-half, half] {
            let x = xi0 - cx;
            let bq = x * dxi + eta0 * deta;
            let disc = bq * bq - (x * x + eta0 * eta0 - r * r);
            if disc >= 0.0 {
                let s = disc.sqrt();
                lo = lo.min(-bq - s);
                hi = hi.max(-bq + s);
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

/// Quadrature nodes of [`slice_overlap`] across one finger piece.
pub const SLICE_NODES: usize = 8;

/// Fejér's first rule on [−1, 1]: nodes x_k = cos θ_k, θ_k = π (k + ½)/n, and weights
/// (2/n) (1 − 2 Σ_{j=1}^{n/2} cos(2jθ_k)/(4j² − 1)), computed once.
fn fejer_rule() -> &'static [(f64, f64); SLICE_NODES] {
    static RULE: std::sync::OnceLock<[(f64, f64); SLICE_NODES]> = std::sync::OnceLock::new();
    RULE.get_or_init(|| {
        let n = SLICE_NODES as f64;
        std::array::from_fn(|k| {
            let th = std::f64::consts::PI * (k as f64 + 0.5) / n;
            let sum: f64 = (1..=SLICE_NODES / 2)
                .map(|j| {
                    let j = j as f64;
                    (2.0 * j * th).cos() / (4.0 * j * j - 1.0)
                })
                .sum();
            (th.cos(), 2.0 / n * (1.0 - 2.0 * sum))
        })
    })
}

/// Where a finger piece overlaps another body, measured as slices across the piece.
///
/// The piece is the band of half thickness w around its centre segment [p, q], plus, when `cap`
/// is set, the half disc of radius w beyond q (a fingertip). The slices turn with the finger:
/// the slice at arc length s is the line c(s) + u·n(s), u ∈ [−w, w], whose normal n(s) is the
/// piece's normal turned by α(s), linear from α₀ at p to α₁ at q (each half the bend of the
/// joint there), so that the slices of neighbouring pieces meet along the joints' bisectors and
/// the pieces tile the finger with neither gaps nor overlaps at its bends; the area element is
/// (cos α − u α′) ds du. `chord(c, n, w)` gives the interval of u on a slice inside the other
/// body, or `None`. Slices run over [s0, s1] (arc length from p; beyond |q − p| is the cap) and
/// are summed by Fejér's first rule on [`SLICE_NODES`] Chebyshev nodes: exact for overlaps whose
/// chord is a polynomial in s of degree < 8 (a flat or tilted contact), and within 6·10⁻⁴ for
/// the lens-shaped overlaps of round ends (chord ∝ √ of the distance from the ends), where the
/// midpoint rule in the nodes' angle is 6·10⁻³ off for flat ones.
///
/// Returns (area, centroid) of the overlap (m², m); area 0 when nothing overlaps.
// The piece, its bends and the quadrature are independent inputs.
#[allow(clippy::too_many_arguments)]
pub fn slice_overlap(
    p: Vector2<f64>,
    q: Vector2<f64>,
    w: f64,
    cap: bool,
    bend: (f64, f64),
    range: (f64, f64),
    chord: impl Fn(Vector2<f64>, Vector2<f64>, f64) -> Option<(f64, f64)>,
) -> (f64, Vector2<f64>) {
    let [one] = slice_overlaps(p, q, w, cap, bend, range, |c, n, wk| [chord(c, n, wk)]);
    one
}

/// [`slice_overlap`] for K bodies at once (`chords` gives each one's interval on a slice), on the
/// same slices: the overlaps of a body at two depths, for a force and its derivative, cost one
/// pass over the piece.
// The piece, its bends and the quadrature are independent inputs.
#[allow(clippy::too_many_arguments)]
pub fn slice_overlaps<const K: usize>(
    p: Vector2<f64>,
    q: Vector2<f64>,
    w: f64,
    cap: bool,
    (alpha0, alpha1): (f64, f64),
    (s0, s1): (f64, f64),
    chords: impl Fn(Vector2<f64>, Vector2<f64>, f64) -> [Option<(f64, f64)>; K],
) -> [(f64, Vector2<f64>); K] {
    let mut out = [(0.0, Vector2::zeros()); K];
    let len = (q - p).norm();
    let t = if len > 1e-15 {
        (q - p) / len
    } else {
        Vector2::x()
    };
    let n0 = Vector2::new(-t.y, t.x);
    let s_end = if cap { len + w } else { len };
    let (s0, s1) = (s0.max(0.0), s1.min(s_end));
    if s1 <= s0 {
        return out;
    }
    let dalpha = if len > 1e-15 {
        (alpha1 - alpha0) / len
    } else {
        0.0
    };
    let (mid, half) = (0.5 * (s0 + s1), 0.5 * (s1 - s0));
    let mut area = [0.0; K];
    let mut moment = [Vector2::zeros(); K];
    for &(x, fejer) in fejer_rule() {
        let s = mid + half * x;
        let (wk, alpha, da) = if s <= len {
            (w, alpha0 + dalpha * s, dalpha)
        } else {
            ((w * w - (s - len) * (s - len)).max(0.0).sqrt(), alpha1, 0.0)
        };
        let (sa, ca) = if alpha == 0.0 {
            (0.0, 1.0)
        } else {
            alpha.sin_cos()
        };
        let n = Vector2::new(ca * n0.x - sa * n0.y, sa * n0.x + ca * n0.y);
        let c = p + t * s;
        for (k, ch) in chords(c, n, wk).into_iter().enumerate() {
            if let Some((lo, hi)) = ch {
                let (lo, hi) = (lo.max(-wk), hi.min(wk));
                if hi > lo {
                    // ∫ (cos α − u α′) du over [lo, hi].
                    let weight = fejer * ((hi - lo) * ca - 0.5 * da * (hi * hi - lo * lo));
                    area[k] += weight;
                    moment[k] += weight * (c + n * (0.5 * (lo + hi)));
                }
            }
        }
    }
    for k in 0..K {
        if area[k] > 0.0 {
            out[k] = (area[k] * half, moment[k] / area[k]);
        }
    }
    out
}

/// The range of arc length s along the piece [p, q] (from p) over which slices across it, of
/// half thickness w, can meet the capsule [a, b] of radius r: the capsule's extent along the
/// piece within the band |u| ≤ w + r around its centre line. A tight bound, so that the
/// quadrature of [`slice_overlap`] spends its nodes on the overlap.
pub fn capsule_slice_range(
    p: Vector2<f64>,
    q: Vector2<f64>,
    w: f64,
    a: Vector2<f64>,
    b: Vector2<f64>,
    r: f64,
) -> Option<(f64, f64)> {
    let len = (q - p).norm();
    let t = if len > 1e-15 {
        (q - p) / len
    } else {
        Vector2::x()
    };
    let n = Vector2::new(-t.y, t.x);
    let (sa, ua) = (t.dot(&(a - p)), n.dot(&(a - p)));
    let (sb, ub) = (t.dot(&(b - p)), n.dot(&(b - p)));
    // Clip the capsule's centre segment to the band |u| ≤ w + r (Liang–Barsky).
    let band = w + r;
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    let du = ub - ua;
    if du.abs() < 1e-15 {
        if ua.abs() > band {
            return None;
        }
    } else {
        let (x1, x2) = ((-band - ua) / du, (band - ua) / du);
        t0 = t0.max(x1.min(x2));
        t1 = t1.min(x1.max(x2));
        if t0 > t1 {
            return None;
        }
    }
    // Candidates for the extreme s: the clipped ends and the crossings of |u| = w.
    let at = |x: f64| (sa + x * (sb - sa), ua + x * du);
    let mut cands = [at(t0), at(t1), at(t0), at(t0)];
    if du.abs() >= 1e-15 {
        for (k, uw) in [-w, w].into_iter().enumerate() {
            let x = (uw - ua) / du;
            if x > t0 && x < t1 {
                cands[2 + k] = at(x);
            }
        }
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (s, u) in cands {
        let out = (u.abs() - w).max(0.0);
        let hw = (r * r - out * out).max(0.0).sqrt();
        lo = lo.min(s - hw);
        hi = hi.max(s + hw);
    }
    Some((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn crossing_and_parallel_segments() {
        let v = Vector2::new;
        let (_, _, c1, c2) =
            closest_segment_segment(v(-1.0, 0.0), v(1.0, 0.0), v(0.0, -1.0), v(0.0, 1.0));
        assert_relative_eq!((c1 - c2).norm(), 0.0, epsilon = 1e-12);
        let (_, _, c1, c2) =
            closest_segment_segment(v(0.0, 0.0), v(1.0, 0.0), v(2.0, 1.0), v(3.0, 1.0));
        assert_relative_eq!((c1 - c2).norm(), 2f64.sqrt(), epsilon = 1e-12);
        let (_, _, c1, c2) =
            closest_segment_segment(v(0.0, 0.0), v(2.0, 0.0), v(1.0, 0.5), v(3.0, 0.5));
        assert_relative_eq!((c1 - c2).norm(), 0.5, epsilon = 1e-12);
        assert_relative_eq!(
            point_segment_dist2(v(0.5, 2.0), v(0.0, 0.0), v(1.0, 0.0)),
            4.0,
            epsilon = 1e-12
        );
    }

    #[test]
    fn line_meets_a_capsule_in_its_rectangle_and_its_end_discs() {
        let v = Vector2::new;
        let (a, b) = (v(-1.0, 0.0), v(1.0, 0.0));
        // A vertical line through the rectangle: |u| ≤ r.
        let (lo, hi) = line_capsule_interval(v(0.3, 2.0), v(0.0, -1.0), a, b, 0.5).unwrap();
        assert_relative_eq!(lo, 1.5, epsilon = 1e-12);
        assert_relative_eq!(hi, 2.5, epsilon = 1e-12);
        // Through an end disc, 0.3 beyond its centre: half chord √(0.25 − 0.09) = 0.4.
        let (lo, hi) = line_capsule_interval(v(1.3, 0.0), v(0.0, 1.0), a, b, 0.5).unwrap();
        assert_relative_eq!(lo, -0.4, epsilon = 1e-12);
        assert_relative_eq!(hi, 0.4, epsilon = 1e-12);
        // Along the axis: the whole capsule, caps included.
        let (lo, hi) = line_capsule_interval(v(0.0, 0.0), v(1.0, 0.0), a, b, 0.5).unwrap();
        assert_relative_eq!(hi - lo, 3.0, epsilon = 1e-12);
        assert!(line_capsule_interval(v(1.6, 0.0), v(0.0, 1.0), a, b, 0.5).is_none());
    }

    /// Area of a disc of radius r cut off by a line at depth d: r² acos(1 − d/r) − (r − d)√(2rd − d²).
    fn segment_area(r: f64, d: f64) -> f64 {
        r * r * (1.0 - d / r).acos() - (r - d) * (2.0 * r * d - d * d).sqrt()
    }

    #[test]
    fn slice_overlap_measures_flat_and_round_contacts() {
        let v = Vector2::new;
        let (w, r) = (0.007, 0.004);
        // A rod lying along a piece 2 cm long, sunk 0.5 mm into it: area = length × 0.5 mm.
        let (p, q) = (v(0.0, 0.0), v(0.02, 0.0));
        let (a, b) = (v(0.005, w + r - 0.0005), v(0.012, w + r - 0.0005));
        let range = capsule_slice_range(p, q, w, a, b, r).unwrap();
        let chord = |c, n, _| line_capsule_interval(c, n, a, b, r);
        let (area, centroid) = slice_overlap(p, q, w, false, (0.0, 0.0), range, chord);
        // The centre segment (7 mm) plus the two round ends' segments of depth 0.5 mm.
        // The chord's kinks where the round ends meet the flat part cost the rule 0.3%.
        let exact = 0.007 * 0.0005 + segment_area(r, 0.0005);
        assert_relative_eq!(area, exact, max_relative = 5e-3);
        assert_relative_eq!(centroid.x, 0.0085, epsilon = 1e-5);
        // A fingertip's cap pressed 0.3 mm into a flat rod side: the disc segment of the cap.
        let (a, b) = (
            v(0.02 + w + r - 0.0003, -0.03),
            v(0.02 + w + r - 0.0003, 0.03),
        );
        let range = capsule_slice_range(p, q, w, a, b, r).unwrap();
        let chord = |c, n, _| line_capsule_interval(c, n, a, b, r);
        let (area, _) = slice_overlap(p, q, w, true, (0.0, 0.0), range, chord);
        assert_relative_eq!(area, segment_area(w, 0.0003), max_relative = 1e-3);
        // Without the cap the piece ends at q and does not reach the rod.
        let (area, _) = slice_overlap(p, q, w, false, (0.0, 0.0), range, chord);
        assert_eq!(area, 0.0);
    }

    #[test]
    fn turned_slices_tile_a_bent_finger_with_its_joint_wedge() {
        // Two pieces of length L meeting at a joint bent by b (counter-clockwise): the outer half
        // of the band (u ≤ 0) is w·(centre line) plus the joint's wedge w²b/2, split between the
        // pieces; the inner half loses as much.
        let v = Vector2::new;
        let (w, l, b) = (0.007, 0.014, 0.3_f64);
        let (p0, p1, p2) = (v(-l, 0.0), v(0.0, 0.0), v(l * b.cos(), l * b.sin()));
        let outer = |_, _, w: f64| Some((-w, 0.0));
        let inner = |_, _, w: f64| Some((0.0, w));
        let half = |chord: &dyn Fn(Vector2<f64>, Vector2<f64>, f64) -> Option<(f64, f64)>| {
            slice_overlap(p0, p1, w, false, (0.0, 0.5 * b), (0.0, l), chord).0
                + slice_overlap(p1, p2, w, false, (-0.5 * b, 0.0), (0.0, l), chord).0
        };
        let cosine = 2.0 * w * (2.0 * l / b) * (0.5 * b).sin();
        assert_relative_eq!(half(&outer), cosine + 0.5 * w * w * b, max_relative = 1e-9);
        assert_relative_eq!(half(&inner), cosine - 0.5 * w * w * b, max_relative = 1e-9);
    }
}
