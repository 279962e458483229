//! Ray–triangle intersection.
//!
//! Based on: T. Möller and B. Trumbore, "Fast, minimum storage ray-triangle
//! intersection", J. Graphics Tools 2(1), 1997. Computed in f64; both sides of the
//! triangle are hit (callers decide about back faces from the sign of `det`).

use crate::math::DVec3;

/// A ray hit on one triangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangleHit {
    /// ray parameter: hit point = origin + t·dir
    pub t: f64,
    /// barycentric weight of the first vertex
    pub alpha: f64,
    /// barycentric weight of the second vertex
    pub beta: f64,
    /// true when the ray meets the triangle's front (counter-clockwise) side
    pub front: bool,
}

/// Intersect the ray `origin + t·dir`, `t ∈ (t_min, t_max)`, with triangle `(a,b,c)`.
#[inline]
pub fn ray_triangle(
    origin: DVec3,
    dir: DVec3,
    a: DVec3,
    b: DVec3,
    c: DVec3,
    t_min: f64,
    t_max: f64,
) -> Option<TriangleHit> {
    let e1 = b - a;
    let e2 = c - a;
    let pv = dir.cross(e2);
    let det = e1.dot(pv);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let tv = origin - a;
    let u = tv.dot(pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = dir.dot(qv) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(qv) * inv;
    if t <= t_min || t >= t_max {
        return None;
    }
    // u weights b, v weights c
    Some(TriangleHit {
        t,
        alpha: 1.0 - u - v,
        beta: u,
        front: det > 0.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hit_and_miss() {
        let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        let h = ray_triangle(DVec3::new(0.2, 0.3, 1.0), -DVec3::Z, a, b, c, 0.0, 10.0).unwrap();
        assert!((h.t - 1.0).abs() < 1e-15);
        assert!((h.alpha - 0.5).abs() < 1e-15 && (h.beta - 0.2).abs() < 1e-15);
        assert!(h.front);
        assert!(ray_triangle(DVec3::new(0.8, 0.8, 1.0), -DVec3::Z, a, b, c, 0.0, 10.0).is_none());
        assert!(ray_triangle(DVec3::new(0.2, 0.3, 1.0), -DVec3::Z, a, b, c, 0.0, 0.5).is_none());
        let back = ray_triangle(DVec3::new(0.2, 0.3, -1.0), DVec3::Z, a, b, c, 0.0, 10.0).unwrap();
        assert!(!back.front);
    }
}
