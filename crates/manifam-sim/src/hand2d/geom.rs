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

/// A rectangle in the plane (the slender box's section): centre, axis e, normal e⊥, half length
/// along e and half width along e⊥.
#[derive(Debug, Clone, Copy)]
pub struct Rect {
    mid: Vector2<f64>,
    e: Vector2<f64>,
    ep: Vector2<f64>,
    half: f64,
    hw: f64,
}

impl Rect {
    /// The rectangle of centre `mid`, long axis at `angle` from +x, half length `half` and half
    /// width `hw`.
    pub fn new(mid: Vector2<f64>, angle: f64, half: f64, hw: f64) -> Self {
        let (s, c) = angle.sin_cos();
        Rect {
            mid,
            e: Vector2::new(c, s),
            ep: Vector2::new(-s, c),
            half,
            hw,
        }
    }

    /// The same rectangle moved by d.
    pub fn shifted(&self, d: Vector2<f64>) -> Self {
        Rect {
            mid: self.mid + d,
            ..*self
        }
    }

    /// Corners, counter-clockwise from the (−e, −e⊥) one.
    pub fn corners(&self) -> [Vector2<f64>; 4] {
        let (a, b) = (self.e * self.half, self.ep * self.hw);
        [
            self.mid - a - b,
            self.mid + a - b,
            self.mid + a + b,
            self.mid - a + b,
        ]
    }

    /// Whether point p lies inside (or on) the rectangle.
    pub fn contains(&self, p: Vector2<f64>) -> bool {
        let d = p - self.mid;
        self.e.dot(&d).abs() <= self.half && self.ep.dot(&d).abs() <= self.hw
    }

    /// Interval of u on the line c + u·n (n a unit vector) inside the rectangle, or `None`: the
    /// intersection of the line's intervals in the two slabs |ξ| ≤ half, |η| ≤ hw.
    pub fn line_interval(&self, c: Vector2<f64>, n: Vector2<f64>) -> Option<(f64, f64)> {
        let d = c - self.mid;
        let slab = |x0: f64, dx: f64, bound: f64| -> Option<(f64, f64)> {
            if dx.abs() < 1e-15 {
                (x0.abs() <= bound).then_some((f64::NEG_INFINITY, f64::INFINITY))
            } else {
                let (u1, u2) = ((-bound - x0) / dx, (bound - x0) / dx);
                Some((u1.min(u2), u1.max(u2)))
            }
        };
        let (a1, b1) = slab(self.e.dot(&d), self.e.dot(&n), self.half)?;
        let (a2, b2) = slab(self.ep.dot(&d), self.ep.dot(&n), self.hw)?;
        let (lo, hi) = (a1.max(a2), b1.min(b2));
        (lo <= hi).then_some((lo, hi))
    }

    /// Signed distance from the segment [p, q] to the rectangle, with the unit normal n pointing
    /// from the segment towards the rectangle and the segment's point nearest to it. Apart, it is
    /// the closest-point distance over the rectangle's four edges (so a segment facing a side
    /// gets that side's normal, one facing a corner the direction to the corner); crossing, it
    /// is minus the smallest overlap along the separating axes (the rectangle's two and the
    /// segment's normal), the depth by which the segment must move along n to come free.
    pub fn segment_distance(
        &self,
        p: Vector2<f64>,
        q: Vector2<f64>,
    ) -> (f64, Vector2<f64>, Vector2<f64>) {
        let c = self.corners();
        let mut best = (f64::INFINITY, Vector2::zeros(), p);
        for k in 0..4 {
            let (_, _, c1, c2) = closest_segment_segment(p, q, c[k], c[(k + 1) % 4]);
            let d2 = (c2 - c1).norm_squared();
            if d2 < best.0 {
                best = (d2, c2 - c1, c1);
            }
        }
        let (d2, dvec, at) = best;
        let crossing = self.contains(p) || self.contains(q) || d2 <= 1e-30;
        if !crossing {
            let d = d2.sqrt();
            return (d, dvec / d, at);
        }
        // Separating axes: the overlap of the two projections on each; the least one frees them.
        let t = q - p;
        let ns = if t.norm() > 1e-15 {
            Vector2::new(-t.y, t.x) / t.norm()
        } else {
            self.ep
        };
        let (mut depth, mut nrm) = (f64::INFINITY, self.ep);
        for axis in [self.e, self.ep, ns] {
            let r = self.half * self.e.dot(&axis).abs() + self.hw * self.ep.dot(&axis).abs();
            let m = self.mid.dot(&axis);
            let (s0, s1) = (
                p.dot(&axis).min(q.dot(&axis)),
                p.dot(&axis).max(q.dot(&axis)),
            );
            // Moving the segment along −axis by (s1 − (m − r)) or along +axis by ((m + r) − s0).
            let (down, up) = (s1 - (m - r), (m + r) - s0);
            if down < depth {
                (depth, nrm) = (down, axis);
            }
            if up < depth {
                (depth, nrm) = (up, -axis);
            }
        }
        // The segment's point deepest along n.
        let at = if p.dot(&nrm) >= q.dot(&nrm) { p } else { q };
        (-depth, nrm, at)
    }

    /// The range of arc length s along the piece [p, q] (from p) over which slices across it, of
    /// half thickness w, can meet the rectangle: the extent along the piece of the rectangle
    /// clipped to the band |u| ≤ w around the piece's centre line (Sutherland–Hodgman on its
    /// corners), so that the quadrature of [`slice_overlap`] spends its nodes on the overlap.
    pub fn slice_range(&self, p: Vector2<f64>, q: Vector2<f64>, w: f64) -> Option<(f64, f64)> {
        let len = (q - p).norm();
        let t = if len > 1e-15 {
            (q - p) / len
        } else {
            Vector2::x()
        };
        let n = Vector2::new(-t.y, t.x);
        // The polygon in (s, u) coordinates; clipping by two half planes adds at most 2 corners.
        let mut poly = [(0.0, 0.0); 8];
        for (k, c) in self.corners().into_iter().enumerate() {
            poly[k] = (t.dot(&(c - p)), n.dot(&(c - p)));
        }
        let mut len_poly = 4;
        for sign in [1.0, -1.0] {
            // Keep sign·u ≤ w.
            let mut out = [(0.0, 0.0); 8];
            let mut m = 0;
            for k in 0..len_poly {
                let (a, b) = (poly[k], poly[(k + 1) % len_poly]);
                let (ia, ib) = (sign * a.1 <= w, sign * b.1 <= w);
                if ia {
                    out[m] = a;
                    m += 1;
                }
                if ia != ib {
                    let x = (w - sign * a.1) / (sign * (b.1 - a.1));
                    out[m] = (a.0 + x * (b.0 - a.0), a.1 + x * (b.1 - a.1));
                    m += 1;
                }
            }
            poly = out;
            len_poly = m;
            if m == 0 {
                return None;
            }
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(s, _) in &poly[..len_poly] {
            lo = lo.min(s);
            hi = hi.max(s);
        }
        Some((lo, hi))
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
    }

    #[test]
    fn line_meets_a_rectangle_in_both_slabs() {
        let v = Vector2::new;
        let rect = Rect::new(v(0.0, 0.0), 0.0, 1.0, 0.5);
        // A vertical line through the rectangle: |u| ≤ half width.
        let (lo, hi) = rect.line_interval(v(0.3, 2.0), v(0.0, -1.0)).unwrap();
        assert_relative_eq!(lo, 1.5, epsilon = 1e-12);
        assert_relative_eq!(hi, 2.5, epsilon = 1e-12);
        // Along the axis: the whole length, no round ends.
        let (lo, hi) = rect.line_interval(v(0.0, 0.0), v(1.0, 0.0)).unwrap();
        assert_relative_eq!(hi - lo, 2.0, epsilon = 1e-12);
        // Past an end face nothing, where a capsule's round end would still be.
        assert!(rect.line_interval(v(1.2, 0.0), v(0.0, 1.0)).is_none());
        // A diagonal through the corner region: the slabs' intersection.
        let n = v(1.0, 1.0).normalize();
        let (lo, hi) = rect.line_interval(v(0.0, 0.0), n).unwrap();
        assert_relative_eq!(hi, 0.5 * 2f64.sqrt(), epsilon = 1e-12);
        assert_relative_eq!(lo, -0.5 * 2f64.sqrt(), epsilon = 1e-12);
    }

    #[test]
    fn segment_distance_to_a_rectangle_sees_faces_corners_and_crossings() {
        let v = Vector2::new;
        let rect = Rect::new(v(0.0, 0.0), 0.0, 1.0, 0.5);
        // Parallel to the top face, 0.3 above it: the face's normal, pointing down at the box.
        let (d, n, _) = rect.segment_distance(v(-0.5, 0.8), v(0.5, 0.8));
        assert_relative_eq!(d, 0.3, epsilon = 1e-12);
        assert_relative_eq!(n, v(0.0, -1.0), epsilon = 1e-12);
        // Beyond a corner: the direction to the corner.
        let (d, n, at) = rect.segment_distance(v(2.0, 1.5), v(3.0, 1.5));
        assert_relative_eq!(d, 2f64.sqrt(), epsilon = 1e-12);
        assert_relative_eq!(n, v(-1.0, -1.0).normalize(), epsilon = 1e-12);
        assert_relative_eq!(at, v(2.0, 1.5), epsilon = 1e-12);
        // A segment dipping 0.2 into the top face: minus the depth, along the face's normal.
        let (d, n, _) = rect.segment_distance(v(-0.5, 0.3), v(0.5, 0.3));
        assert_relative_eq!(d, -0.2, epsilon = 1e-12);
        assert_relative_eq!(n, v(0.0, -1.0), epsilon = 1e-12);
        // Across the end face from outside: frees by moving 0.1 along +x.
        let (d, n, _) = rect.segment_distance(v(0.9, -2.0), v(0.9, 2.0));
        assert_relative_eq!(d, -0.1, epsilon = 1e-12);
        assert_relative_eq!(n, v(-1.0, 0.0), epsilon = 1e-12);
    }

    #[test]
    fn slice_range_is_the_rectangle_clipped_to_the_band() {
        let v = Vector2::new;
        // A box tilted by 45° whose lower corner dips into the band |u| ≤ 0.1 of a piece along x.
        let rect = Rect::new(v(0.5, 0.0), std::f64::consts::FRAC_PI_4, 0.1, 0.1);
        let h = 0.1 * 2f64.sqrt();
        let rect = rect.shifted(v(0.0, h + 0.05));
        // The corner at (0.5, 0.05) and the edges leaving it at ±45° cross u = 0.1 at s = 0.5 ± 0.05.
        let (lo, hi) = rect.slice_range(v(0.0, 0.0), v(1.0, 0.0), 0.1).unwrap();
        assert_relative_eq!(lo, 0.45, epsilon = 1e-12);
        assert_relative_eq!(hi, 0.55, epsilon = 1e-12);
        assert!(rect
            .shifted(v(0.0, 0.1))
            .slice_range(v(0.0, 0.0), v(1.0, 0.0), 0.1)
            .is_none());
    }

    /// Area of a disc of radius r cut off by a line at depth d: r² acos(1 − d/r) − (r − d)√(2rd − d²).
    fn segment_area(r: f64, d: f64) -> f64 {
        r * r * (1.0 - d / r).acos() - (r - d) * (2.0 * r * d - d * d).sqrt()
    }

    #[test]
    fn slice_overlap_measures_flat_and_round_contacts() {
        let v = Vector2::new;
        let (w, r) = (0.007, 0.004);
        // A box lying along a piece 2 cm long, sunk 0.5 mm into it: area = length × 0.5 mm,
        // exactly (its flat face gives a constant chord over the range its end faces bound).
        let (p, q) = (v(0.0, 0.0), v(0.02, 0.0));
        let rect = Rect::new(v(0.0085, w + r - 0.0005), 0.0, 0.0035, r);
        let range = rect.slice_range(p, q, w).unwrap();
        let chord = |c, n, _| rect.line_interval(c, n);
        let (area, centroid) = slice_overlap(p, q, w, false, (0.0, 0.0), range, chord);
        assert_relative_eq!(area, 0.007 * 0.0005, max_relative = 1e-9);
        assert_relative_eq!(centroid.x, 0.0085, epsilon = 1e-9);
        // A fingertip's cap pressed 0.3 mm into a flat box side: the disc segment of the cap.
        let rect = Rect::new(
            v(0.02 + w + r - 0.0003, 0.0),
            std::f64::consts::FRAC_PI_2,
            0.03,
            r,
        );
        let range = rect.slice_range(p, q, w).unwrap();
        let chord = |c, n, _| rect.line_interval(c, n);
        let (area, _) = slice_overlap(p, q, w, true, (0.0, 0.0), range, chord);
        assert_relative_eq!(area, segment_area(w, 0.0003), max_relative = 1e-3);
        // Without the cap the piece ends at q and does not reach the box.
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
