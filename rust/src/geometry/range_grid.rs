//! Triangulation of a structured range image (a `rows × cols` grid of optional
//! samples, as Stanford's `range_grid` PLY element and laser-stripe sensors give).
//!
//! Based on: SPEC §4 "Triangulation" (Sun et al. 2001 §3.1) — neighbouring samples
//! are connected only when closer than `max_edge_factor` × the sampling resolution, so
//! patches never bridge holes or occlusions; Turk & Levoy 1994 (zippering) for the
//! grid-to-triangles step (each full cell split along its shorter diagonal).
//!
//! The sampling resolution is the median distance between horizontally and
//! vertically adjacent samples. Triangles are wound consistently over the grid and
//! the whole patch is flipped, if needed, so that its normals face `view` (the
//! direction towards the sensor, in the points' frame).

use crate::error::{Error, Result};
use crate::math::{dv, DVec3};

/// The result of [`triangulate`].
#[derive(Debug, Clone, PartialEq)]
pub struct GridTriangulation {
    /// triangles `#F × 3` into the points
    pub faces: Vec<[u32; 3]>,
    /// the estimated sampling resolution (median neighbour distance)
    pub resolution: f64,
    /// the longest edge allowed (`max_edge_factor × resolution`)
    pub max_edge: f64,
}

/// Triangulate `grid` (`rows·cols` entries, row-major; `-1` where no sample) over
/// `points` (`#P × 3`).
pub fn triangulate(
    points: &[[f32; 3]],
    grid: &[i64],
    cols: usize,
    rows: usize,
    max_edge_factor: f64,
    view: [f64; 3],
) -> Result<GridTriangulation> {
    if cols.checked_mul(rows) != Some(grid.len()) {
        return Err(Error::Shape {
            what: "range grid".into(),
            expected: format!("{rows} rows × {cols} columns = {} entries", rows * cols),
            got: format!("{} entries", grid.len()),
        });
    }
    if !(max_edge_factor > 0.0 && max_edge_factor.is_finite()) {
        return Err(Error::invalid(format!(
            "max_edge_factor must be a positive number, got {max_edge_factor}"
        )));
    }
    for (i, &g) in grid.iter().enumerate() {
        if g >= points.len() as i64 || g < -1 {
            return Err(Error::IndexOutOfRange {
                what: "range grid".into(),
                row: i,
                index: g.max(0) as u64,
                len: points.len(),
            });
        }
    }
    let at = |r: usize, c: usize| -> Option<u32> {
        let g = grid[r * cols + c];
        (g >= 0).then_some(g as u32)
    };
    let pos = |i: u32| dv(points[i as usize]);

    let mut d: Vec<f64> = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            if let Some(a) = at(r, c) {
                if c + 1 < cols {
                    if let Some(b) = at(r, c + 1) {
                        d.push((pos(a) - pos(b)).length());
                    }
                }
                if r + 1 < rows {
                    if let Some(b) = at(r + 1, c) {
                        d.push((pos(a) - pos(b)).length());
                    }
                }
            }
        }
    }
    if d.is_empty() {
        return Ok(GridTriangulation {
            faces: Vec::new(),
            resolution: 0.0,
            max_edge: 0.0,
        });
    }
    let mid = d.len() / 2;
    d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    let resolution = d[mid];
    let max_edge = max_edge_factor * resolution;
    let ok = |a: u32, b: u32| (pos(a) - pos(b)).length() <= max_edge;
    let tri_ok = |a: u32, b: u32, c: u32| ok(a, b) && ok(b, c) && ok(c, a);

    let mut faces = Vec::new();
    for r in 0..rows.saturating_sub(1) {
        for c in 0..cols.saturating_sub(1) {
            // cell corners: p00 (r,c), p01 (r,c+1), p10 (r+1,c), p11 (r+1,c+1)
            let (p00, p01, p10, p11) = (at(r, c), at(r, c + 1), at(r + 1, c), at(r + 1, c + 1));
            match (p00, p01, p10, p11) {
                (Some(a), Some(b), Some(cc), Some(dd)) => {
                    // split along the shorter diagonal
                    if (pos(a) - pos(dd)).length() <= (pos(b) - pos(cc)).length() {
                        if tri_ok(a, cc, dd) {
                            faces.push([a, cc, dd]);
                        }
                        if tri_ok(a, dd, b) {
                            faces.push([a, dd, b]);
                        }
                    } else {
                        if tri_ok(a, cc, b) {
                            faces.push([a, cc, b]);
                        }
                        if tri_ok(b, cc, dd) {
                            faces.push([b, cc, dd]);
                        }
                    }
                }
                (None, Some(b), Some(cc), Some(dd)) if tri_ok(b, cc, dd) => faces.push([b, cc, dd]),
                (Some(a), None, Some(cc), Some(dd)) if tri_ok(a, cc, dd) => faces.push([a, cc, dd]),
                (Some(a), Some(b), None, Some(dd)) if tri_ok(a, dd, b) => faces.push([a, dd, b]),
                (Some(a), Some(b), Some(cc), None) if tri_ok(a, cc, b) => faces.push([a, cc, b]),
                _ => {}
            }
        }
    }
    let view = DVec3::from(view);
    let facing: f64 = faces
        .iter()
        .map(|f| {
            let (a, b, c) = (pos(f[0]), pos(f[1]), pos(f[2]));
            (b - a).cross(c - a).dot(view)
        })
        .sum();
    if facing < 0.0 {
        for f in &mut faces {
            f.swap(1, 2);
        }
    }
    Ok(GridTriangulation {
        faces,
        resolution,
        max_edge,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(rows: usize, cols: usize) -> (Vec<[f32; 3]>, Vec<i64>) {
        let mut p = Vec::new();
        let mut g = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                g.push(p.len() as i64);
                p.push([c as f32, r as f32, 0.0]);
            }
        }
        (p, g)
    }

    #[test]
    fn full_grid_gives_two_triangles_per_cell_facing_the_view() {
        let (p, g) = plane(4, 5);
        let t = triangulate(&p, &g, 5, 4, 3.0, [0., 0., 1.]).unwrap();
        assert_eq!(t.faces.len(), 2 * 3 * 4);
        assert!((t.resolution - 1.0).abs() < 1e-12);
        for f in &t.faces {
            let (a, b, c) = (
                dv(p[f[0] as usize]),
                dv(p[f[1] as usize]),
                dv(p[f[2] as usize]),
            );
            assert!((b - a).cross(c - a).z > 0.0);
        }
        let t = triangulate(&p, &g, 5, 4, 3.0, [0., 0., -1.]).unwrap();
        let f = t.faces[0];
        let (a, b, c) = (
            dv(p[f[0] as usize]),
            dv(p[f[1] as usize]),
            dv(p[f[2] as usize]),
        );
        assert!((b - a).cross(c - a).z < 0.0);
    }

    #[test]
    fn holes_and_jumps_are_not_bridged() {
        let (mut p, mut g) = plane(3, 3);
        g[4] = -1; // centre missing
        let t = triangulate(&p, &g, 3, 3, 3.0, [0., 0., 1.]).unwrap();
        assert!(t.faces.iter().all(|f| !f.contains(&4)));
        assert_eq!(t.faces.len(), 4); // one triangle per corner cell
                                      // a depth jump: right column far away
        let (p2, g2) = plane(3, 3);
        p = p2;
        g = g2;
        for r in 0..3 {
            p[r * 3 + 2][2] = 10.0;
        }
        let t = triangulate(&p, &g, 3, 3, 3.0, [0., 0., 1.]).unwrap();
        assert!(t.faces.iter().all(|f| f.iter().all(|&v| v % 3 != 2)));
    }

    #[test]
    fn bad_grid_is_an_error() {
        let (p, g) = plane(2, 2);
        assert!(triangulate(&p, &g, 3, 2, 3.0, [0., 0., 1.]).is_err());
        assert!(triangulate(&p, &[0, 1, 2, 9], 2, 2, 3.0, [0., 0., 1.]).is_err());
    }
}
