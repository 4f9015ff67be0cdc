//! The geometry of the cuboid's contact with the platform, modelled as one patch.
//!
//! A rigid box on a rigid plane touches it on a face, an edge or a vertex: the support polygon is
//! the convex hull of the box's vertices on the plane, so a normal row at each vertex near the
//! plane gives it exactly (how the load spreads over a rigid face is statically indeterminate;
//! the soft rows spread it as four springs would). Friction is one triple for the whole patch:
//! two tangent rows at its centre of pressure and a torsion row about the plane's normal,
//! bounded together by the ellipsoidal limit surface ‖(f₁, f₂, τ/e)‖ ≤ μN (Howe and Cutkosky,
//! 1996, "Practical force-motion models for sliding manipulation"), N the sum of the vertices'
//! normal forces. e is the patch's torsion radius under uniform pressure, the mean distance ⟨r⟩
//! of its points from the centre, so a pure slide is braked by μN and a pure spin by μN⟨r⟩, both
//! exactly; a combined slide and spin lies on the ellipsoid, an approximation of the exact limit
//! surface of a uniformly pressed rectangle.

use nalgebra::Vector3;

/// Vertices of a cuboid.
pub const VERTICES: usize = 8;

/// Vertex `v` of a cuboid with half extents `half`, in body coordinates: bit k of v is the sign
/// of its coordinate along axis k (set: +).
pub fn vertex(half: Vector3<f64>, v: usize) -> Vector3<f64> {
    Vector3::from_fn(|k, _| if v >> k & 1 == 1 { half[k] } else { -half[k] })
}

/// Mean distance from the centre over a 2a × 2b rectangle (m):
/// ∫₀ᵃ∫₀ᵇ √(x² + y²) dy dx / ab = [2ab·d + a³ ln((b + d)/a) + b³ ln((a + d)/b)] / 6ab,
/// d = √(a² + b²).
pub fn mean_radius(a: f64, b: f64) -> f64 {
    let d = a.hypot(b);
    (2.0 * a * b * d + a.powi(3) * ((b + d) / a).ln() + b.powi(3) * ((a + d) / b).ln())
        / (6.0 * a * b)
}

/// Torsion radius e (m) of the patch on which the cuboid rests, from the vertices that touch:
/// three or four of one face rest on that face (its rectangle's ⟨r⟩), two of one edge on that
/// edge (a uniform line of length 2h: ⟨r⟩ = h/2), one on a point (0: no torsional friction).
pub fn torsion_radius(half: Vector3<f64>, touching: &[usize]) -> f64 {
    let first = match touching.first() {
        Some(&v) => v,
        None => return 0.0,
    };
    // Axes along which every touching vertex has the same sign (no allocation: this runs in
    // every step).
    let shared = |k: usize| touching.iter().all(|&v| (v ^ first) >> k & 1 == 0);
    let axes = [shared(0), shared(1), shared(2)];
    let count = axes.iter().filter(|&&s| s).count();
    match (touching.len(), count) {
        (3 | 4, 1) => {
            let k = axes.iter().position(|&s| s).unwrap_or(0);
            mean_radius(half[(k + 1) % 3], half[(k + 2) % 3])
        }
        (2, 2) => {
            let k = axes.iter().position(|&s| !s).unwrap_or(0);
            0.5 * half[k]
        }
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ⟨r⟩ of a rectangle against a fine midpoint sum of √(x² + y²).
    #[test]
    fn mean_radius_is_the_rectangles_mean_distance() {
        let (a, b) = (0.06, 0.012);
        let n = 600;
        let mut s = 0.0;
        for i in 0..n {
            for j in 0..n {
                let x = a * (i as f64 + 0.5) / n as f64;
                let y = b * (j as f64 + 0.5) / n as f64;
                s += x.hypot(y);
            }
        }
        let numeric = s / (n * n) as f64;
        assert!((mean_radius(a, b) - numeric).abs() < 1e-6 * numeric);
        // A square of side 2: ⟨r⟩ = (√2 + ln(1 + √2))/3.
        let sq = (2f64.sqrt() + (1.0 + 2f64.sqrt()).ln()) / 3.0;
        assert!((mean_radius(1.0, 1.0) - sq).abs() < 1e-12);
    }

    #[test]
    fn the_patch_is_the_face_edge_or_point_the_vertices_span() {
        let half = Vector3::new(0.06, 0.012, 0.008);
        // Bottom face: the four vertices with bit 2 clear.
        let face = torsion_radius(half, &[0, 1, 2, 3]);
        assert!((face - mean_radius(0.06, 0.012)).abs() < 1e-15);
        assert!((torsion_radius(half, &[0, 1, 3]) - face).abs() < 1e-15);
        // A side face (y = +h): vertices with bit 1 set.
        let side = torsion_radius(half, &[2, 3, 6, 7]);
        assert!((side - mean_radius(0.008, 0.06)).abs() < 1e-15);
        // The long bottom edge at y = −h: vertices 0 and 1 differ along x.
        assert!((torsion_radius(half, &[0, 1]) - 0.03).abs() < 1e-15);
        assert!((torsion_radius(half, &[0, 2]) - 0.006).abs() < 1e-15);
        assert_eq!(torsion_radius(half, &[5]), 0.0);
        assert_eq!(torsion_radius(half, &[]), 0.0);
        // Opposite vertices share no face or edge.
        assert_eq!(torsion_radius(half, &[0, 7]), 0.0);
        assert_eq!(vertex(half, 6), Vector3::new(-0.06, 0.012, 0.008));
    }
}
