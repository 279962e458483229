//! Stripes → patch: the consecutive stripes of one sweep stitched into a triangle
//! patch with per-vertex confidence.
//!
//! Based on: SPEC §4 "Triangulation" (Sun et al. 2001 §3.1) — neighbouring points are
//! connected only when closer than `max_edge_factor` (3) × the sampling resolution,
//! so patches never bridge holes or occlusions; stripes do not lie on a grid, so two
//! consecutive profiles are joined by the greedy shortest-diagonal ladder of contour
//! stitching (Fuchs, Kedem & Uselton 1977; Christiansen & Sederberg 1978), which
//! needs only the order of the points along each stripe. Confidence is the cosine
//! between the patch normal and the direction to the sensor (Turk & Levoy 1994).
//!
//! The sampling resolution is the larger of the median spacing along stripes and the
//! median distance from a point to the nearest point of the next stripe.

use std::collections::BTreeMap;

use crate::error::{Error, Result};
use crate::math::{dv, to_f32, DQuat, DVec3};
use crate::mesh::{vertex_normals, Attribute, TriMesh, TriMeshParts};

/// A sequence of stripes: one tracker pose each, points in the sensor frame.
#[derive(Debug, Clone, Copy)]
pub struct Stripes<'a> {
    /// sensor origin in the world, per stripe: `#S × 3`
    pub positions: &'a [[f32; 3]],
    /// unit quaternion (x, y, z, w) rotating sensor → world, per stripe: `#S × 4`
    pub quaternions: &'a [[f32; 4]],
    /// stripe `s` owns points `offsets[s] .. offsets[s+1]`: `#S + 1`, non-decreasing
    pub offsets: &'a [u32],
    /// points in the sensor frame: `#P × 3`
    pub points: &'a [[f32; 3]],
    /// point `i` is a measurement: `#P`
    pub valid: &'a [bool],
}

impl Stripes<'_> {
    /// Check that the arrays agree; errors name the array and row.
    pub fn validate(&self) -> Result<()> {
        let s = self.positions.len();
        if self.quaternions.len() != s {
            return Err(Error::Shape {
                what: "quaternions".into(),
                expected: format!("{s} rows (one per stripe)"),
                got: format!("{} rows", self.quaternions.len()),
            });
        }
        if self.offsets.len() != s + 1 {
            return Err(Error::Shape {
                what: "offsets".into(),
                expected: format!("{} entries (stripes + 1)", s + 1),
                got: format!("{}", self.offsets.len()),
            });
        }
        if self.valid.len() != self.points.len() {
            return Err(Error::Shape {
                what: "valid".into(),
                expected: format!("{} entries (one per point)", self.points.len()),
                got: format!("{}", self.valid.len()),
            });
        }
        if self.offsets[0] != 0 || *self.offsets.last().unwrap_or(&0) as usize != self.points.len()
        {
            return Err(Error::invalid(format!(
                "offsets must start at 0 and end at the number of points ({}), got {} .. {}",
                self.points.len(),
                self.offsets[0],
                self.offsets.last().unwrap_or(&0)
            )));
        }
        for (row, w) in self.offsets.windows(2).enumerate() {
            if w[1] < w[0] {
                return Err(Error::invalid(format!(
                    "offsets[{}] = {} is less than offsets[{row}] = {}; offsets must not decrease",
                    row + 1,
                    w[1],
                    w[0]
                )));
            }
        }
        for (row, q) in self.quaternions.iter().enumerate() {
            let n = (q.iter().map(|&x| (x as f64).powi(2)).sum::<f64>()).sqrt();
            if !n.is_finite() || (n - 1.0).abs() > 1e-3 {
                return Err(Error::invalid(format!(
                    "quaternions[{row}] has norm {n}; expected a unit quaternion (x, y, z, w)"
                )));
            }
        }
        for (what, rows) in [("positions", self.positions), ("points", self.points)] {
            if let Some(row) = rows.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
                if what == "positions" || self.valid[row] {
                    return Err(Error::NonFinite {
                        what: what.into(),
                        row,
                    });
                }
            }
        }
        Ok(())
    }

    /// Number of stripes.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// No stripes.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    fn rotation(&self, s: usize) -> DQuat {
        let q = self.quaternions[s];
        DQuat::from_xyzw(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64).normalize()
    }
}

/// World positions of all points (`#P × 3`, f64 arithmetic): `position + R · point`.
/// Invalid points are transformed too (their values carry no meaning).
pub fn world_points(st: &Stripes<'_>) -> Result<Vec<[f32; 3]>> {
    st.validate()?;
    let mut out = vec![[0.0f32; 3]; st.points.len()];
    for s in 0..st.len() {
        let (q, p) = (st.rotation(s), dv(st.positions[s]));
        for i in st.offsets[s] as usize..st.offsets[s + 1] as usize {
            let v = dv(st.points[i]);
            out[i] = if v.is_finite() {
                to_f32(p + q * v)
            } else {
                [0.0; 3]
            };
        }
    }
    Ok(out)
}

/// Parameters of [`stitch`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StitchParams {
    /// longest edge = `max_edge_factor` × resolution (SPEC §4: 3)
    pub max_edge_factor: f64,
    /// the sampling resolution; `None` estimates it from the stripes
    pub resolution: Option<f64>,
}

impl Default for StitchParams {
    fn default() -> Self {
        StitchParams {
            max_edge_factor: 3.0,
            resolution: None,
        }
    }
}

/// A stitched patch.
#[derive(Debug, Clone, PartialEq)]
pub struct StripePatch {
    /// the patch, with a `"confidence"` vertex attribute (`#V`, in [0, 1])
    pub mesh: TriMesh,
    /// for each patch vertex, the index of the input point: `#V`
    pub source: Vec<u32>,
    /// the sampling resolution used
    pub resolution: f64,
    /// the longest edge allowed
    pub max_edge: f64,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let k = v.len() / 2;
    v.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    Some(v[k])
}

/// Stitch the stripes of one sweep (in order) into a patch. Triangles face the sensor.
pub fn stitch(st: &Stripes<'_>, params: StitchParams) -> Result<StripePatch> {
    if !(params.max_edge_factor > 0.0 && params.max_edge_factor.is_finite()) {
        return Err(Error::invalid(format!(
            "max_edge_factor must be a positive number, got {}",
            params.max_edge_factor
        )));
    }
    if let Some(r) = params.resolution {
        if !(r > 0.0 && r.is_finite()) {
            return Err(Error::invalid(format!(
                "resolution must be a positive number, got {r}"
            )));
        }
    }
    let world = world_points(st)?;
    let w = |i: u32| dv(world[i as usize]);
    // valid point indices of every stripe, in order along the stripe
    let lines: Vec<Vec<u32>> = (0..st.len())
        .map(|s| {
            (st.offsets[s]..st.offsets[s + 1])
                .filter(|&i| st.valid[i as usize])
                .collect()
        })
        .collect();

    let resolution = match params.resolution {
        Some(r) => r,
        None => {
            let along: Vec<f64> = lines
                .iter()
                .flat_map(|l| l.windows(2).map(|p| (w(p[0]) - w(p[1])).length()))
                .collect();
            // a sample of ≤ 64 stripe pairs × ≤ 16 points (brute-force nearest)
            let mut across = Vec::new();
            let pair_step = (lines.len() / 64).max(1);
            for pair in lines.windows(2).step_by(pair_step) {
                let (a, b) = (&pair[0], &pair[1]);
                if b.is_empty() {
                    continue;
                }
                let step = (a.len() / 16).max(1);
                for &i in a.iter().step_by(step) {
                    let pi = w(i);
                    let d = b
                        .iter()
                        .map(|&j| (pi - w(j)).length_squared())
                        .fold(f64::INFINITY, f64::min);
                    across.push(d.sqrt());
                }
            }
            let m = median(along)
                .into_iter()
                .chain(median(across))
                .fold(0.0f64, f64::max);
            if m <= 0.0 {
                return Err(Error::invalid(
                    "cannot estimate the sampling resolution: the sweep has fewer than two \
                     distinct valid points in a row; pass resolution explicitly",
                ));
            }
            m
        }
    };
    let max_edge = params.max_edge_factor * resolution;
    let max2 = max_edge * max_edge;

    let mut faces: Vec<[u32; 3]> = Vec::new();
    for s in 0..st.len().saturating_sub(1) {
        let (a, b) = (&lines[s], &lines[s + 1]);
        if a.is_empty() || b.is_empty() || a.len() + b.len() < 3 {
            continue;
        }
        // keep the two stripes running the same way along the line
        let reversed = a.len() >= 2 && b.len() >= 2 && {
            let (a0, a1) = (w(a[0]), w(*a.last().unwrap_or(&a[0])));
            let (b0, b1) = (w(b[0]), w(*b.last().unwrap_or(&b[0])));
            (a0 - b1).length() + (a1 - b0).length() < (a0 - b0).length() + (a1 - b1).length()
        };
        let bj = |j: usize| if reversed { b[b.len() - 1 - j] } else { b[j] };
        let eye = (dv(st.positions[s]) + dv(st.positions[s + 1])) * 0.5;
        let (mut i, mut j) = (0usize, 0usize);
        let (n, m) = (a.len(), b.len());
        while i + 1 < n || j + 1 < m {
            let advance_a = if i + 1 == n {
                false
            } else if j + 1 == m {
                true
            } else {
                (w(a[i + 1]) - w(bj(j))).length_squared()
                    <= (w(a[i]) - w(bj(j + 1))).length_squared()
            };
            let tri = if advance_a {
                i += 1;
                [a[i - 1], a[i], bj(j)]
            } else {
                j += 1;
                [a[i], bj(j), bj(j - 1)]
            };
            let (p0, p1, p2) = (w(tri[0]), w(tri[1]), w(tri[2]));
            if (p0 - p1).length_squared() > max2
                || (p1 - p2).length_squared() > max2
                || (p2 - p0).length_squared() > max2
            {
                continue;
            }
            let nrm = (p1 - p0).cross(p2 - p0);
            if nrm.length_squared() == 0.0 {
                continue;
            }
            let c = (p0 + p1 + p2) / 3.0;
            let tri = if nrm.dot(eye - c) >= 0.0 {
                tri
            } else {
                [tri[0], tri[2], tri[1]]
            };
            faces.push(tri);
        }
    }

    // compact: keep referenced points, in input order
    let mut used: Vec<u32> = faces.iter().flatten().copied().collect();
    used.sort_unstable();
    used.dedup();
    let mut remap = vec![u32::MAX; st.points.len()];
    for (k, &i) in used.iter().enumerate() {
        remap[i as usize] = k as u32;
    }
    let vertices: Vec<[f32; 3]> = used.iter().map(|&i| world[i as usize]).collect();
    let faces: Vec<[u32; 3]> = faces
        .iter()
        .map(|f| {
            [
                remap[f[0] as usize],
                remap[f[1] as usize],
                remap[f[2] as usize],
            ]
        })
        .collect();
    // each point's stripe, for its view direction
    let stripe_of = |i: u32| -> usize { st.offsets.partition_point(|&o| o <= i) - 1 };
    let (normals, _) = vertex_normals(&vertices, &faces);
    let confidence: Vec<f32> = used
        .iter()
        .zip(&normals)
        .map(|(&i, nrm)| {
            let eye = dv(st.positions[stripe_of(i)]);
            let to_eye = (eye - w(i)).normalize_or_zero();
            DVec3::new(nrm[0] as f64, nrm[1] as f64, nrm[2] as f64)
                .dot(to_eye)
                .clamp(0.0, 1.0) as f32
        })
        .collect();
    let mut attributes = BTreeMap::new();
    attributes.insert(
        "confidence".to_string(),
        Attribute::F32 {
            cols: 1,
            data: confidence,
        },
    );
    let mesh = TriMesh::from_parts(TriMeshParts {
        vertices,
        faces,
        attributes,
        ..Default::default()
    })?;
    Ok(StripePatch {
        mesh,
        source: used,
        resolution,
        max_edge,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Topology;

    /// positions, quaternions, offsets, points, valid
    type StripeArrays = (
        Vec<[f32; 3]>,
        Vec<[f32; 4]>,
        Vec<u32>,
        Vec<[f32; 3]>,
        Vec<bool>,
    );

    /// A plane z = 0 seen from z = +1 by stripes along x, stepping in y, with a
    /// sensor frame rotated so that the sensor looks down (−z).
    fn plane_stripes(n_stripes: usize, n_points: usize, hole: Option<(f64, f64)>) -> StripeArrays {
        let q = DQuat::from_rotation_x(std::f64::consts::PI); // sensor z → world −z
        let (mut pos, mut quat, mut off, mut pts, mut valid) =
            (vec![], vec![], vec![0u32], vec![], vec![]);
        for s in 0..n_stripes {
            let y = s as f64 * 0.01;
            let eye = DVec3::new(0.0, y, 1.0);
            pos.push(to_f32(eye));
            quat.push([q.x as f32, q.y as f32, q.z as f32, q.w as f32]);
            for i in 0..n_points {
                // slight jitter: stripes do not lie on a grid
                let x = -0.5 + i as f64 * 0.01 + 0.003 * ((s * 7 + i) as f64).sin();
                let world = DVec3::new(x, y + 0.002 * (x * 5.0).sin(), 0.0);
                let local = q.inverse() * (world - eye);
                pts.push(to_f32(local));
                let in_hole = hole.is_some_and(|(a, b)| x > a && x < b && s > 5 && s < 15);
                valid.push(!in_hole);
            }
            off.push(pts.len() as u32);
        }
        (pos, quat, off, pts, valid)
    }

    #[test]
    fn plane_patch_is_a_clean_disc_facing_the_sensor() {
        let (pos, quat, off, pts, valid) = plane_stripes(20, 101, None);
        let st = Stripes {
            positions: &pos,
            quaternions: &quat,
            offsets: &off,
            points: &pts,
            valid: &valid,
        };
        let p = stitch(&st, StitchParams::default()).unwrap();
        let m = &p.mesh;
        assert_eq!(m.n_vertices(), 20 * 101);
        assert!((p.resolution - 0.01).abs() < 0.002, "{}", p.resolution);
        // 2 triangles per cell of the 19 × 100 ladder
        assert_eq!(m.n_faces(), 2 * 19 * 100);
        let t = Topology::new(m.n_vertices(), m.faces());
        assert_eq!(t.components, 1);
        assert!(t.is_consistently_oriented());
        assert!(t.non_manifold_edges.is_empty());
        for f in crate::mesh::face_normals(m.vertices(), m.faces()) {
            assert!(f[2] > 0.99, "faces the sensor at +z: {f:?}");
        }
        let Some(Attribute::F32 { data, .. }) = m.attributes().get("confidence") else {
            panic!("no confidence")
        };
        assert!(data.iter().all(|&c| (0.5..=1.0).contains(&c)));
        // a point right below the sensor has confidence ~1
        assert!(data.iter().cloned().fold(0.0, f32::max) > 0.999);
        for f in m.faces() {
            for k in 0..3 {
                let e = dv(m.vertices()[f[k] as usize]) - dv(m.vertices()[f[(k + 1) % 3] as usize]);
                assert!(e.length() <= p.max_edge);
            }
        }
    }

    #[test]
    fn holes_are_not_bridged() {
        let (pos, quat, off, pts, valid) = plane_stripes(20, 101, Some((-0.1, 0.1)));
        let st = Stripes {
            positions: &pos,
            quaternions: &quat,
            offsets: &off,
            points: &pts,
            valid: &valid,
        };
        let p = stitch(&st, StitchParams::default()).unwrap();
        let m = &p.mesh;
        let t = Topology::new(m.n_vertices(), m.faces());
        // one hole: the outer boundary and the hole's boundary
        assert_eq!(t.boundary_loops.len(), 2);
        for f in m.faces() {
            let c = f
                .iter()
                .map(|&v| dv(m.vertices()[v as usize]))
                .fold(DVec3::ZERO, |a, b| a + b)
                / 3.0;
            let inside = c.x > -0.08 && c.x < 0.08 && c.y > 0.065 && c.y < 0.135;
            assert!(!inside, "triangle bridges the hole at {c:?}");
        }
        // an explicit tiny resolution disconnects everything
        let none = stitch(
            &st,
            StitchParams {
                max_edge_factor: 3.0,
                resolution: Some(1e-4),
            },
        )
        .unwrap();
        assert_eq!(none.mesh.n_faces(), 0);
    }

    #[test]
    fn reversed_stripes_are_stitched_the_same() {
        let (pos, quat, off, mut pts, valid) = plane_stripes(6, 30, None);
        for s in (1..6).step_by(2) {
            pts[off[s] as usize..off[s + 1] as usize].reverse();
        }
        let st = Stripes {
            positions: &pos,
            quaternions: &quat,
            offsets: &off,
            points: &pts,
            valid: &valid,
        };
        let p = stitch(&st, StitchParams::default()).unwrap();
        assert_eq!(p.mesh.n_faces(), 2 * 5 * 29);
        assert!(Topology::new(p.mesh.n_vertices(), p.mesh.faces()).is_consistently_oriented());
    }

    #[test]
    fn bad_input_is_rejected() {
        let (pos, quat, off, pts, valid) = plane_stripes(3, 5, None);
        let bad_q = vec![[0.0f32, 0.0, 0.0, 2.0]; 3];
        let st = Stripes {
            positions: &pos,
            quaternions: &bad_q,
            offsets: &off,
            points: &pts,
            valid: &valid,
        };
        assert!(stitch(&st, StitchParams::default())
            .unwrap_err()
            .to_string()
            .contains("quaternions[0]"));
        let st = Stripes {
            positions: &pos,
            quaternions: &quat,
            offsets: &off[..3],
            points: &pts,
            valid: &valid,
        };
        assert!(matches!(
            stitch(&st, StitchParams::default()),
            Err(Error::Shape { .. })
        ));
    }
}
