//! Closest point on a triangle to a point, with its barycentric coordinates.
//!
//! Based on: C. Ericson, "Real-Time Collision Detection" (2005), §5.1.5 — Voronoi
//! region tests on the triangle's vertices and edges, then the face interior.

use crate::math::DVec3;

/// The closest point of a triangle to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrianglePoint {
    /// the point on the triangle
    pub point: DVec3,
    /// barycentric weight of the first vertex
    pub alpha: f64,
    /// barycentric weight of the second vertex (the third is `1 − α − β`)
    pub beta: f64,
    /// squared distance to the query point
    pub dist2: f64,
}

/// Closest point of triangle `(a, b, c)` to `p` (degenerate triangles included).
pub fn closest_point_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> TrianglePoint {
    let done = |alpha: f64, beta: f64| {
        let point = a * alpha + b * beta + c * (1.0 - alpha - beta);
        TrianglePoint {
            point,
            alpha,
            beta,
            dist2: (p - point).length_squared(),
        }
    };
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return done(1.0, 0.0);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return done(0.0, 1.0);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return done(1.0 - v, v);
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return done(0.0, 0.0);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return done(1.0 - w, 0.0);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return done(0.0, 1.0 - w);
    }
    let denom = va + vb + vc;
    if denom.abs() < f64::MIN_POSITIVE || !denom.is_finite() {
        // degenerate (collinear) triangle: best of the three edges
        let e = |x: DVec3, y: DVec3| {
            let d = y - x;
            let l = d.length_squared();
            if l > 0.0 {
                ((p - x).dot(d) / l).clamp(0.0, 1.0)
            } else {
                0.0
            }
        };
        let t_ab = e(a, b);
        let t_bc = e(b, c);
        let t_ca = e(c, a);
        let cands = [
            done(1.0 - t_ab, t_ab),
            done(0.0, 1.0 - t_bc),
            done(t_ca, 0.0),
        ];
        return *cands
            .iter()
            .min_by(|x, y| x.dist2.total_cmp(&y.dist2))
            .expect("three candidates");
    }
    let v = vb / denom;
    let w = vc / denom;
    done(1.0 - v - w, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions() {
        let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        let r = closest_point_triangle(DVec3::new(0.25, 0.25, 2.0), a, b, c);
        assert!((r.point - DVec3::new(0.25, 0.25, 0.0)).length() < 1e-15);
        assert!((r.dist2 - 4.0).abs() < 1e-12);
        assert!((r.alpha - 0.5).abs() < 1e-12 && (r.beta - 0.25).abs() < 1e-12);
        let r = closest_point_triangle(DVec3::new(-1.0, -1.0, 0.0), a, b, c);
        assert_eq!((r.alpha, r.beta), (1.0, 0.0));
        let r = closest_point_triangle(DVec3::new(1.0, 1.0, 0.0), a, b, c);
        assert!((r.point - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-15);
        let r = closest_point_triangle(DVec3::new(3.0, 0.0, 1.0), a, DVec3::X, DVec3::X * 2.0);
        assert!((r.point - DVec3::X * 2.0).length() < 1e-15);
    }
}
