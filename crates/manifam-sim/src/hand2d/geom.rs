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
}
