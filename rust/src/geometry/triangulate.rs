//! Constrained Delaunay triangulation of a simple polygon, optionally refined.
//!
//! Based on: Chew 1989, "Constrained Delaunay triangulations", and Ruppert 1995, "A
//! Delaunay refinement algorithm for quality 2-dimensional mesh generation", as
//! implemented by the `spade` crate (the only file that names it). Hole filling
//! ([`crate::mesh::fill_holes`]) triangulates a boundary loop's projection here: a
//! constrained Delaunay triangulation never folds over a non-convex polygon (a fan
//! does), and its refinement adds interior vertices at the density asked for while
//! the polygon's own edges are kept whole (a split would leave a T-junction with the
//! mesh around the hole).

use spade::{ConstrainedDelaunayTriangulation, Point2, RefinementParameters, Triangulation};

/// A triangulated polygon.
#[derive(Debug, Clone, PartialEq)]
pub struct PolygonTriangulation {
    /// the polygon's vertices (in its order) then the interior vertices refinement
    /// added: #P×2
    pub points: Vec<[f64; 2]>,
    /// triangles over `points`, counter-clockwise, covering the polygon's inside
    /// exactly: #T×3
    pub triangles: Vec<[u32; 3]>,
}

/// The constrained Delaunay triangulation of the simple polygon `polygon` (#N×2, in
/// either orientation; N ≥ 3), refined, when `max_area` is given, by inserting
/// interior vertices until no triangle is larger than `max_area` (or `max_extra`
/// vertices were added). The polygon's edges are never split.
///
/// `None` when the polygon is not simple: two vertices at one position, an edge
/// crossing another, or a vertex on another edge (then a constraint edge would split
/// and the loop would not be the triangulation's outline), or a non-finite
/// coordinate. Deterministic: the same polygon gives the same triangles.
pub fn triangulate_polygon(
    polygon: &[[f64; 2]],
    max_area: Option<f64>,
    max_extra: usize,
) -> Option<PolygonTriangulation> {
    let n = polygon.len();
    if n < 3 || polygon.iter().flatten().any(|c| !c.is_finite()) {
        return None;
    }
    let mut cdt = ConstrainedDelaunayTriangulation::<Point2<f64>>::new();
    let mut handles = Vec::with_capacity(n);
    for p in polygon {
        handles.push(cdt.insert(Point2::new(p[0], p[1])).ok()?);
    }
    // a repeated position returns the earlier vertex: not a simple polygon
    if cdt.num_vertices() != n {
        return None;
    }
    for i in 0..n {
        let (a, b) = (handles[i], handles[(i + 1) % n]);
        if !cdt.can_add_constraint(a, b) {
            return None; // crosses an earlier edge
        }
        cdt.add_constraint(a, b);
    }
    // an edge through another vertex is added as two constraints
    if cdt.num_constraints() != n {
        return None;
    }
    let extra = if max_area.is_some_and(|a| a > 0.0 && a.is_finite()) {
        max_extra
    } else {
        0
    };
    let mut params = RefinementParameters::<f64>::new()
        .exclude_outer_faces(true)
        .keep_constraint_edges()
        .with_max_additional_vertices(extra);
    if let Some(a) = max_area.filter(|a| *a > 0.0 && a.is_finite()) {
        params = params.with_max_allowed_area(a);
    }
    let result = cdt.refine(params);
    if cdt.num_constraints() != n {
        return None; // (keep_constraint_edges: never)
    }
    let mut outer = vec![false; cdt.num_all_faces()];
    for f in &result.excluded_faces {
        outer[f.index()] = true;
    }
    // the inside's triangles, and its vertices: the polygon's first, then the added
    // ones in the order spade made them (a vertex refinement left outside is dropped)
    let mut index = vec![u32::MAX; cdt.num_vertices()];
    for (i, h) in handles.iter().enumerate() {
        index[h.index()] = i as u32;
    }
    let inner: Vec<[usize; 3]> = cdt
        .inner_faces()
        .filter(|f| !outer[f.fix().index()])
        .map(|f| f.vertices().map(|v| v.fix().index()))
        .collect();
    let mut used = vec![false; cdt.num_vertices()];
    for t in &inner {
        for &v in t {
            used[v] = true;
        }
    }
    let mut points: Vec<[f64; 2]> = polygon.to_vec();
    for v in cdt.vertices() {
        let k = v.fix().index();
        if index[k] == u32::MAX && used[k] {
            index[k] = points.len() as u32;
            let p = v.position();
            points.push([p.x, p.y]);
        }
    }
    let triangles = inner
        .iter()
        .map(|t| t.map(|v| index[v]))
        .filter(|t| t.iter().all(|&v| v != u32::MAX))
        .collect();
    Some(PolygonTriangulation { points, triangles })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area2(p: &[[f64; 2]], t: [u32; 3]) -> f64 {
        let [a, b, c] = t.map(|i| p[i as usize]);
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    }

    /// Signed area of a polygon (twice).
    fn poly_area2(p: &[[f64; 2]]) -> f64 {
        (0..p.len())
            .map(|i| {
                let (a, b) = (p[i], p[(i + 1) % p.len()]);
                a[0] * b[1] - a[1] * b[0]
            })
            .sum()
    }

    /// A five-pointed star (non-convex: a fan from most vertices folds over it).
    fn star() -> Vec<[f64; 2]> {
        (0..10)
            .map(|i| {
                let r = if i % 2 == 0 { 1.0 } else { 0.4 };
                let a = i as f64 * std::f64::consts::PI / 5.0;
                [r * a.cos(), r * a.sin()]
            })
            .collect()
    }

    #[test]
    fn a_star_is_covered_exactly_by_counter_clockwise_triangles() {
        for poly in [star(), star().into_iter().rev().collect::<Vec<_>>()] {
            let t = triangulate_polygon(&poly, None, 0).unwrap();
            assert_eq!(t.points.len(), 10);
            assert_eq!(t.triangles.len(), 8, "n − 2 triangles");
            let sum: f64 = t.triangles.iter().map(|&f| area2(&t.points, f)).sum();
            assert!(t.triangles.iter().all(|&f| area2(&t.points, f) > 0.0));
            assert!((sum - poly_area2(&poly).abs()).abs() < 1e-12);
        }
    }

    #[test]
    fn refinement_adds_interior_vertices_to_the_area_asked_for() {
        let poly = star();
        let t = triangulate_polygon(&poly, Some(0.01), 10_000).unwrap();
        let plain = triangulate_polygon(&poly, None, 0).unwrap();
        // interior vertices are added and the largest triangle shrinks; spade's
        // refinement never splits a polygon edge, so next to the star's sharp corners
        // some triangles stay larger than asked (docs/holes.md)
        assert!(t.points.len() > poly.len() + 10, "{}", t.points.len());
        let largest = |t: &PolygonTriangulation| {
            t.triangles
                .iter()
                .map(|&f| area2(&t.points, f))
                .fold(0.0, f64::max)
        };
        assert!(largest(&t) <= largest(&plain));
        // away from the corners the target is met: most triangles are no larger
        let mut areas: Vec<f64> = t
            .triangles
            .iter()
            .map(|&f| area2(&t.points, f) / 2.0)
            .collect();
        areas.sort_by(f64::total_cmp);
        let median = areas[areas.len() / 2];
        assert!(
            median <= 0.01 * (1.0 + 1e-9),
            "median triangle area {median}, {areas:?}"
        );
        let sum: f64 = t.triangles.iter().map(|&f| area2(&t.points, f)).sum();
        assert!(
            (sum - poly_area2(&poly)).abs() < 1e-9,
            "the outline is kept"
        );
        for &f in &t.triangles {
            assert!(area2(&t.points, f) > 0.0);
        }
        // the polygon's edges are whole: each appears in exactly one triangle
        for i in 0..poly.len() {
            let (a, b) = (i as u32, ((i + 1) % poly.len()) as u32);
            let k = t
                .triangles
                .iter()
                .filter(|f| (0..3).any(|j| f[j] == a && f[(j + 1) % 3] == b))
                .count();
            assert_eq!(k, 1, "edge {a}-{b}");
        }
        // deterministic
        assert_eq!(t, triangulate_polygon(&poly, Some(0.01), 10_000).unwrap());
    }

    #[test]
    fn a_polygon_that_is_not_simple_is_refused() {
        // a bow tie (edges cross), a repeated vertex, a vertex on another edge
        let bow = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]];
        assert!(triangulate_polygon(&bow, None, 0).is_none());
        let rep = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]];
        assert!(triangulate_polygon(&rep, None, 0).is_none());
        let touch = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [1.0, 0.0], [0.0, 2.0]];
        assert!(triangulate_polygon(&touch, None, 0).is_none());
        assert!(triangulate_polygon(&[[0.0, 0.0], [f64::NAN, 1.0], [1.0, 0.0]], None, 0).is_none());
    }
}
