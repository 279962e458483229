//! Based on: the generalised winding number (Jacobson, Kavan & Sorkine-Hornung 2013,
//! "Robust inside-outside segmentation using generalized winding numbers"), each
//! triangle's signed solid angle by Van Oosterom & Strackee (1983) — the inside test
//! of automatic skeleton joints (beyond the paper).
//!
//! `w(p) = Σ Ω_t(p) / 4π` over the triangles: 1 inside a closed, outward-oriented
//! surface, 0 outside, and a smooth value in between near holes, so a nearly closed
//! scan still answers sensibly (inside when `w > ½`), unlike ray parity, which a
//! single hole flips. Exact O(#F) per point, parallel over points.

use rayon::prelude::*;

use crate::math::{dv, DVec3};

/// The winding number of the triangles (`vertices`, `faces`) at each of `points`.
pub fn winding_numbers(vertices: &[[f32; 3]], faces: &[[u32; 3]], points: &[[f64; 3]]) -> Vec<f64> {
    let tris: Vec<[DVec3; 3]> = faces
        .iter()
        .map(|f| f.map(|i| dv(vertices[i as usize])))
        .collect();
    points
        .par_iter()
        .map(|p| winding_number(&tris, DVec3::from_array(*p)))
        .collect()
}

/// The winding number of `tris` at `p`.
pub fn winding_number(tris: &[[DVec3; 3]], p: DVec3) -> f64 {
    let mut sum = 0.0;
    for t in tris {
        let (a, b, c) = (t[0] - p, t[1] - p, t[2] - p);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let num = a.dot(b.cross(c));
        let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
        sum += 2.0 * num.atan2(den);
    }
    sum / (4.0 * std::f64::consts::PI)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let v: Vec<[f32; 3]> = (0..8)
            .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
            .collect();
        // outward faces
        let f = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        (v, f)
    }

    #[test]
    fn one_inside_zero_outside_and_a_half_behind_an_open_face() {
        let (v, f) = cube();
        let w = winding_numbers(&v, &f, &[[0.5, 0.5, 0.5], [2.0, 0.5, 0.5], [0.1, 0.9, 0.2]]);
        assert!((w[0] - 1.0).abs() < 1e-9, "{w:?}");
        assert!(w[1].abs() < 1e-9, "{w:?}");
        assert!((w[2] - 1.0).abs() < 1e-9, "{w:?}");
        // remove the top face pair: the centre sees 5/6 of the sphere
        let open: Vec<[u32; 3]> = f
            .iter()
            .copied()
            .filter(|t| !t.iter().all(|&i| i & 4 != 0))
            .collect();
        let w = winding_numbers(&v, &open, &[[0.5, 0.5, 0.5]]);
        assert!((w[0] - 5.0 / 6.0).abs() < 1e-9, "{w:?}");
    }
}
