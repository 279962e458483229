//! Vertex and face normals.
//!
//! Based on: Sun et al. 2001, eq. 1 (SPEC §1) — the vertex normal is the
//! normalised sum of the unit normals of its faces, each weighted by the interior
//! angle of that face at the vertex (Thürmer & Wüthrich 1998).
//!
//! Degenerate (zero-area) faces contribute nothing; a vertex with no usable face gets
//! a zero normal and is counted in [`NormalReport`], never NaN.
//!
//! Parallel and deterministic: corner contributions are computed per face in
//! parallel, then each vertex sums its corners in ascending corner order through the
//! vertex→corner table ([`VertexFaces`]), so every thread count gives the same bytes.

use rayon::prelude::*;

use super::topology::VertexFaces;
use crate::math::DVec3;

/// What the normal computation had to report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NormalReport {
    /// vertices used by no face
    pub isolated: usize,
    /// vertices used only by degenerate faces (zero normal)
    pub zero: usize,
}

const GRAIN: usize = 4096;

#[inline]
fn p(v: &[[f32; 3]], i: u32) -> DVec3 {
    let a = v[i as usize];
    DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64)
}

/// Unit face normals `#F × 3` (zero for degenerate faces).
pub fn face_normals(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<[f32; 3]> {
    faces
        .par_iter()
        .with_min_len(GRAIN)
        .map(|f| {
            let (a, b, c) = (p(vertices, f[0]), p(vertices, f[1]), p(vertices, f[2]));
            let n = (b - a).cross(c - a);
            let l = n.length();
            if l > 0.0 && l.is_finite() {
                let n = n / l;
                [n.x as f32, n.y as f32, n.z as f32]
            } else {
                [0.0; 3]
            }
        })
        .collect()
}

/// Angle-weighted contribution of each face corner, `3·#F` entries (corner `3f+k`).
fn corner_contributions(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<[f64; 3]> {
    let mut out = vec![[0.0f64; 3]; faces.len() * 3];
    out.par_chunks_mut(3)
        .with_min_len(GRAIN)
        .zip(faces.par_iter())
        .for_each(|(dst, f)| {
            let q = [p(vertices, f[0]), p(vertices, f[1]), p(vertices, f[2])];
            let n = (q[1] - q[0]).cross(q[2] - q[0]);
            let l = n.length();
            if !(l > 0.0 && l.is_finite()) {
                return;
            }
            let n = n / l;
            // |e1 × e2| is twice the area at every corner: l; the angles sum to π, so
            // the third is what the first two leave (one atan2 fewer)
            let angle = |k: usize| l.atan2((q[(k + 1) % 3] - q[k]).dot(q[(k + 2) % 3] - q[k]));
            let (a0, a1) = (angle(0), angle(1));
            for (k, a) in [a0, a1, (std::f64::consts::PI - a0 - a1).max(0.0)]
                .into_iter()
                .enumerate()
            {
                let w = n * a;
                dst[k] = [w.x, w.y, w.z];
            }
        });
    out
}

/// Angle-weighted unit vertex normals `#V × 3` and what had to be reported.
pub fn vertex_normals(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> (Vec<[f32; 3]>, NormalReport) {
    let mut out = vec![[0.0f32; 3]; vertices.len()];
    let vf = VertexFaces::new(vertices.len(), faces);
    let rep = vertex_normals_into(vertices, faces, &vf, &mut out);
    (out, rep)
}

/// As [`vertex_normals`], with a prebuilt vertex→corner table and a caller-owned
/// output buffer `#V × 3` (the per-frame path: no allocation but the corner buffer).
pub fn vertex_normals_into(
    vertices: &[[f32; 3]],
    faces: &[[u32; 3]],
    vf: &VertexFaces,
    out: &mut [[f32; 3]],
) -> NormalReport {
    assert_eq!(
        out.len(),
        vertices.len(),
        "normal buffer has the wrong length"
    );
    let corners = corner_contributions(vertices, faces);
    let flags: (usize, usize) = out
        .par_iter_mut()
        .with_min_len(GRAIN)
        .enumerate()
        .map(|(v, dst)| {
            let cs = vf.corners(v);
            if cs.is_empty() {
                *dst = [0.0; 3];
                return (1, 0);
            }
            let mut s = DVec3::ZERO;
            for &c in cs {
                let w = corners[c as usize];
                s += DVec3::new(w[0], w[1], w[2]);
            }
            let l = s.length();
            if l > 0.0 && l.is_finite() {
                let n = s / l;
                *dst = [n.x as f32, n.y as f32, n.z as f32];
                (0, 0)
            } else {
                *dst = [0.0; 3];
                (0, 1)
            }
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    NormalReport {
        isolated: flags.0,
        zero: flags.1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corner_weights_are_the_interior_angles() {
        // the third angle is π minus the other two: the same as its own atan2
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut r = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f32 / (1u64 << 53) as f32 - 0.5
        };
        let v: Vec<[f32; 3]> = (0..300).map(|_| [r(), r(), r()]).collect();
        let f: Vec<[u32; 3]> = (0..100).map(|i| [3 * i, 3 * i + 1, 3 * i + 2]).collect();
        let c = corner_contributions(&v, &f);
        for (fi, t) in f.iter().enumerate() {
            let q = t.map(|i| p(&v, i));
            for k in 0..3 {
                let (e1, e2) = (q[(k + 1) % 3] - q[k], q[(k + 2) % 3] - q[k]);
                let angle = e1.cross(e2).length().atan2(e1.dot(e2));
                let w = DVec3::from_array(c[3 * fi + k]).length();
                assert!(
                    (w - angle).abs() < 1e-12,
                    "face {fi} corner {k}: {w} vs {angle}"
                );
            }
        }
    }

    #[test]
    fn cube_corner_normal_is_the_diagonal() {
        // unit cube, 12 outward triangles
        let v: Vec<[f32; 3]> = (0..8)
            .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
            .collect();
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
        let (n, rep) = vertex_normals(&v, &f);
        assert_eq!(rep, NormalReport::default());
        let s = 1.0 / 3f32.sqrt();
        for (i, ni) in n.iter().enumerate() {
            let expect = [
                if i & 1 == 1 { s } else { -s },
                if i & 2 == 2 { s } else { -s },
                if i & 4 == 4 { s } else { -s },
            ];
            for k in 0..3 {
                assert!((ni[k] - expect[k]).abs() < 1e-6, "vertex {i}: {ni:?}");
            }
        }
    }

    #[test]
    fn isolated_and_degenerate_are_reported_not_nan() {
        let v = vec![[0., 0., 0.], [1., 0., 0.], [2., 0., 0.], [5., 5., 5.]];
        let (n, rep) = vertex_normals(&v, &[[0, 1, 2]]);
        assert_eq!(
            rep,
            NormalReport {
                isolated: 1,
                zero: 3
            }
        );
        assert!(n.iter().all(|x| x.iter().all(|c| *c == 0.0)));
    }

    #[test]
    fn thread_count_does_not_change_bytes() {
        let n = 300usize;
        let mut v = Vec::new();
        let mut f = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (i as f32 / n as f32, j as f32 / n as f32);
                v.push([x, y, (x * 7.0).sin() * (y * 5.0).cos() * 0.1]);
            }
        }
        for i in 0..n - 1 {
            for j in 0..n - 1 {
                let a = (i * n + j) as u32;
                f.push([a, a + n as u32, a + 1]);
                f.push([a + 1, a + n as u32, a + n as u32 + 1]);
            }
        }
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let many = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap();
        let a = one.install(|| vertex_normals(&v, &f).0);
        let b = many.install(|| vertex_normals(&v, &f).0);
        assert_eq!(a, b);
    }
}
