//! Deforming a high-res mesh with its control mesh through a surface binding.
//!
//! Based on: Sun et al. 2001, eq. 11 (SPEC §2.3). Bind once: every high-res vertex
//! stores `(t, α, β, d)` from the point-to-surface mapping (SPEC §2.2,
//! [`crate::mapping::point_to_surface`]). For a deformed control mesh `V'` the vertex
//! normals `N'` are recomputed by SPEC §1 and
//!
//! ```text
//! P' = α(V'_a + d N'_a) + β(V'_b + d N'_b) + γ(V'_c + d N'_c)
//!    = (V'_c + α(V'_a − V'_c) + β(V'_b − V'_c)) + d (N'_c + α(N'_a − N'_c) + β(N'_b − N'_c))
//! ```
//!
//! The second form is what the kernel evaluates, in f32 from one packed record per
//! control triangle (`V'_c, V'_a−V'_c, V'_b−V'_c, N'_c, N'_a−N'_c, N'_b−N'_c`): the
//! weights never have to sum to one in f32, so the error is relative to the control
//! edge lengths, not to the distance from the origin. Bind data is 16 bytes per
//! vertex (`u32` triangle, `f32` α, β, d). Every output vertex depends only on its
//! own record, computed in fixed chunks: any thread count gives the same bytes.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::mapping::point_to_surface::{map_points, ControlSurface, MapOptions, MappingReport};
use crate::mapping::seams::{relabel, seam_edge_count};
use crate::math::Vec3A;
use crate::mesh::{vertex_normals_into, Topology, TriMesh, VertexFaces};

/// One high-res vertex bound to a control triangle (16 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Bind {
    /// control triangle index
    pub face: u32,
    /// barycentric weight of the triangle's first vertex
    pub alpha: f32,
    /// barycentric weight of the second vertex
    pub beta: f32,
    /// offset along the interpolated normal
    pub d: f32,
}

/// The per-frame scratch of [`SurfaceBinding::deform_into`]: control normals and the
/// packed triangles (`#V_control`, `#F_control` sized; reused across frames).
#[derive(Debug, Clone, Default)]
pub struct DeformScratch {
    normals: Vec<[f32; 3]>,
    packed: Vec<Packed>,
}

#[derive(Debug, Clone, Copy, Default)]
struct Packed {
    vc: Vec3A,
    ea: Vec3A,
    eb: Vec3A,
    nc: Vec3A,
    fa: Vec3A,
    fb: Vec3A,
}

/// A high-res mesh bound to a control mesh: per vertex `(t, α, β, d)`.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceBinding {
    control_faces: Vec<[u32; 3]>,
    vertex_faces: VertexFaces,
    binds: Vec<Bind>,
    fallback: Vec<u32>,
    report: MappingReport,
}

/// High-res vertices per parallel work item (fixed, so results never depend on threads).
const CHUNK: usize = 1 << 14;

impl SurfaceBinding {
    /// Bind the high-res mesh `highres` to `control` (SPEC §2.2), with the
    /// seam-consistent relabelling over its edges when `opts.seams`
    /// ([`crate::mapping::seams`]).
    pub fn bind_mesh(highres: &TriMesh, control: &TriMesh, opts: &MapOptions) -> Result<Self> {
        Self::bind_with(highres.vertices(), Some(highres.faces()), control, opts)
    }

    /// Bind the points `highres` (`#V × 3` positions) to `control` (SPEC §2.2): no
    /// edges, so no seam relabelling.
    pub fn bind(highres: &[[f32; 3]], control: &TriMesh, opts: &MapOptions) -> Result<Self> {
        Self::bind_with(highres, None, control, opts)
    }

    fn bind_with(
        highres: &[[f32; 3]],
        faces: Option<&[[u32; 3]]>,
        control: &TriMesh,
        opts: &MapOptions,
    ) -> Result<Self> {
        let surface = ControlSurface::new(control)?;
        let (mut points, mut report) = map_points(&surface, highres, opts)?;
        if let Some(faces) = faces.filter(|_| opts.seams) {
            let seams = relabel(&surface, control.faces(), highres, faces, &mut points);
            report.seam_edges_before = seams.before;
            report.seam_edges_after = seams.after;
            report.seam_relabelled = seams.relabelled;
            if seams.relabelled > 0 {
                report.per_triangle.iter_mut().for_each(|c| *c = 0);
                for s in &points {
                    report.per_triangle[s.face as usize] += 1;
                }
            }
        } else if let Some(faces) = faces {
            let n = seam_edge_count(control.faces(), faces, &points);
            report.seam_edges_before = n;
            report.seam_edges_after = n;
        }
        let binds: Vec<Bind> = points
            .par_iter()
            .with_min_len(CHUNK)
            .map(|s| Bind {
                face: s.face,
                alpha: s.alpha as f32,
                beta: s.beta as f32,
                d: s.d as f32,
            })
            .collect();
        let fallback = points
            .iter()
            .enumerate()
            .filter(|(_, s)| s.fallback)
            .map(|(i, _)| i as u32)
            .collect();
        // report what is stored (f32), so a saved and reloaded binding reports the same
        report.max_abs_d = binds.iter().map(|b| b.d.abs() as f64).fold(0.0, f64::max);
        Ok(SurfaceBinding {
            control_faces: control.faces().to_vec(),
            vertex_faces: VertexFaces::new(control.n_vertices(), control.faces()),
            binds,
            fallback,
            report,
        })
    }

    /// Rebuild from stored parts (a saved binding) for `control`, validated: every
    /// triangle index in range, every value finite, fallback indices ascending and
    /// in range. `max_fallback_residual` is carried into the report.
    pub fn from_parts(
        control: &TriMesh,
        binds: Vec<Bind>,
        fallback: Vec<u32>,
        max_fallback_residual: f64,
    ) -> Result<Self> {
        if binds.is_empty() {
            return Err(Error::Empty {
                what: "binding (no high-res vertices)".into(),
            });
        }
        if control.n_faces() == 0 {
            return Err(Error::Empty {
                what: "control mesh".into(),
            });
        }
        let nf = control.n_faces();
        let mut per_triangle = vec![0u32; nf];
        let mut max_abs_d = 0.0f64;
        for (row, b) in binds.iter().enumerate() {
            if b.face as usize >= nf {
                return Err(Error::IndexOutOfRange {
                    what: "binding triangle".into(),
                    row,
                    index: b.face as u64,
                    len: nf,
                });
            }
            if !(b.alpha.is_finite() && b.beta.is_finite() && b.d.is_finite()) {
                return Err(Error::NonFinite {
                    what: "binding (α, β, d)".into(),
                    row,
                });
            }
            per_triangle[b.face as usize] += 1;
            max_abs_d = max_abs_d.max(b.d.abs() as f64);
        }
        for (row, w) in fallback.windows(2).enumerate() {
            if w[0] >= w[1] {
                return Err(Error::invalid(format!(
                    "binding fallback vertices must be strictly ascending; rows {row} and {} hold {} and {}",
                    row + 1,
                    w[0],
                    w[1]
                )));
            }
        }
        if let Some(&last) = fallback.last() {
            if last as usize >= binds.len() {
                return Err(Error::IndexOutOfRange {
                    what: "binding fallback vertices".into(),
                    row: fallback.len() - 1,
                    index: last as u64,
                    len: binds.len(),
                });
            }
        }
        if !(max_fallback_residual.is_finite() && max_fallback_residual >= 0.0) {
            return Err(Error::invalid(format!(
                "max_fallback_residual must be finite and ≥ 0; got {max_fallback_residual}"
            )));
        }
        let topo = Topology::new(control.n_vertices(), control.faces());
        let report = MappingReport {
            vertices: binds.len(),
            inside: binds.len() - fallback.len(),
            fallback: fallback.len(),
            window_grown: 0,
            max_abs_d,
            max_fallback_residual,
            per_triangle,
            control_isolated_vertices: topo.isolated_vertices,
            control_boundary_edges: topo.boundary_edges,
            control_non_manifold_edges: topo.non_manifold_edges.len(),
            ..Default::default()
        };
        Ok(SurfaceBinding {
            control_faces: control.faces().to_vec(),
            vertex_faces: VertexFaces::new(control.n_vertices(), control.faces()),
            binds,
            fallback,
            report,
        })
    }

    /// Number of bound (high-res) vertices.
    pub fn len(&self) -> usize {
        self.binds.len()
    }

    /// Never true for a valid binding (kept for clippy's `len_without_is_empty`).
    pub fn is_empty(&self) -> bool {
        self.binds.is_empty()
    }

    /// Number of control vertices the binding expects.
    pub fn n_control_vertices(&self) -> usize {
        self.vertex_faces.n_vertices()
    }

    /// Control triangles: `#F_control × 3`.
    pub fn control_faces(&self) -> &[[u32; 3]] {
        &self.control_faces
    }

    /// The per-vertex records: `#V`.
    pub fn binds(&self) -> &[Bind] {
        &self.binds
    }

    /// High-res vertices bound by the Euclidean fallback, ascending.
    pub fn fallback(&self) -> &[u32] {
        &self.fallback
    }

    /// What the mapping found.
    pub fn report(&self) -> &MappingReport {
        &self.report
    }

    /// Bytes of bind data per vertex.
    pub const fn bytes_per_vertex() -> usize {
        std::mem::size_of::<Bind>()
    }

    /// New positions `#V × 3` for the control positions `control_vertices`
    /// (`#V_control × 3`).
    pub fn deform(&self, control_vertices: &[[f32; 3]]) -> Result<Vec<[f32; 3]>> {
        let mut out = vec![[0.0f32; 3]; self.binds.len()];
        self.deform_into(control_vertices, &mut DeformScratch::default(), &mut out)?;
        Ok(out)
    }

    /// The per-frame path: write the new positions into `out` (`#V × 3`, caller
    /// owned). Only `scratch` (control-sized) may grow, on the first call.
    pub fn deform_into(
        &self,
        control_vertices: &[[f32; 3]],
        scratch: &mut DeformScratch,
        out: &mut [[f32; 3]],
    ) -> Result<()> {
        let nv = self.n_control_vertices();
        if control_vertices.len() != nv {
            return Err(Error::Shape {
                what: "control vertices".into(),
                expected: format!("{nv} rows (the control mesh of the binding)"),
                got: format!("{} rows", control_vertices.len()),
            });
        }
        if out.len() != self.binds.len() {
            return Err(Error::Shape {
                what: "output buffer".into(),
                expected: format!("{} rows (one per high-res vertex)", self.binds.len()),
                got: format!("{} rows", out.len()),
            });
        }
        if let Some(row) = control_vertices
            .iter()
            .position(|p| !p.iter().all(|x| x.is_finite()))
        {
            return Err(Error::NonFinite {
                what: "control vertices".into(),
                row,
            });
        }
        scratch.normals.resize(nv, [0.0; 3]);
        vertex_normals_into(
            control_vertices,
            &self.control_faces,
            &self.vertex_faces,
            &mut scratch.normals,
        );
        let n = &scratch.normals;
        scratch.packed.clear();
        scratch.packed.extend(self.control_faces.iter().map(|t| {
            let [a, b, c] = t.map(|i| i as usize);
            let v = |i: usize| Vec3A::from_array(control_vertices[i]);
            let nn = |i: usize| Vec3A::from_array(n[i]);
            Packed {
                vc: v(c),
                ea: v(a) - v(c),
                eb: v(b) - v(c),
                nc: nn(c),
                fa: nn(a) - nn(c),
                fb: nn(b) - nn(c),
            }
        }));
        eq11(&scratch.packed, &self.binds, out);
        Ok(())
    }
}

/// Eq. 11 over all vertices: the tight parallel loop.
fn eq11(packed: &[Packed], binds: &[Bind], out: &mut [[f32; 3]]) {
    out.par_chunks_mut(CHUNK)
        .zip(binds.par_chunks(CHUNK))
        .for_each(|(o, b)| {
            for (dst, r) in o.iter_mut().zip(b) {
                let t = &packed[r.face as usize];
                let s = t.vc + t.ea * r.alpha + t.eb * r.beta;
                let n = t.nc + t.fa * r.alpha + t.fb * r.beta;
                let p = s + n * r.d;
                *dst = [p.x, p.y, p.z];
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::point_to_surface::tests::icosphere;
    use crate::math::{dv, DQuat, DVec3};

    fn bumpy(r: f32, k: usize) -> TriMesh {
        let s = icosphere(r, k);
        let v = s
            .vertices()
            .iter()
            .map(|p| {
                let q = dv(*p);
                let w =
                    1.0 + 0.05 * (7.0 * q.x).sin() * (5.0 * q.y).cos() + 0.03 * (9.0 * q.z).sin();
                (q * w).as_vec3().to_array()
            })
            .collect();
        s.with_vertices(v).unwrap()
    }

    fn max_dist(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(p, q)| (dv(*p) - dv(*q)).length())
            .fold(0.0, f64::max)
    }

    #[test]
    fn rest_pose_is_identity_and_bind_is_16_bytes() {
        assert_eq!(SurfaceBinding::bytes_per_vertex(), 16);
        let control = icosphere(1.0, 2);
        let high = bumpy(1.0, 5);
        let b = SurfaceBinding::bind(high.vertices(), &control, &MapOptions::default()).unwrap();
        assert_eq!(b.report().fallback, 0);
        let out = b.deform(control.vertices()).unwrap();
        assert!(max_dist(&out, high.vertices()) <= 1e-6 * high.diagonal());
    }

    #[test]
    fn rigid_motion_moves_the_mesh_rigidly_and_threads_agree() {
        let control = icosphere(1.0, 2);
        let high = bumpy(1.0, 4);
        let b = SurfaceBinding::bind(high.vertices(), &control, &MapOptions::default()).unwrap();
        let q = DQuat::from_axis_angle(DVec3::new(1.0, 2.0, -0.5).normalize(), 0.9);
        let t = DVec3::new(0.3, -1.2, 2.0);
        let moved: Vec<[f32; 3]> = control
            .vertices()
            .iter()
            .map(|p| (q * dv(*p) + t).as_vec3().to_array())
            .collect();
        let out = b.deform(&moved).unwrap();
        let want: Vec<[f32; 3]> = high
            .vertices()
            .iter()
            .map(|p| (q * dv(*p) + t).as_vec3().to_array())
            .collect();
        assert!(max_dist(&out, &want) <= 1e-5 * high.diagonal());
        let run = |n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
                .install(|| {
                    let b = SurfaceBinding::bind(high.vertices(), &control, &MapOptions::default())
                        .unwrap();
                    let o = b.deform(&moved).unwrap();
                    (b, o)
                })
        };
        let (b1, o1) = run(1);
        let (b2, o2) = run(2);
        assert_eq!(b1, b2);
        let bits = |o: &[[f32; 3]]| o.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&o1), bits(&o2));
    }

    #[test]
    fn mapping_is_continuous_across_a_control_edge() {
        let control = icosphere(1.0, 1);
        // a non-rigid deformation of the control mesh
        let moved: Vec<[f32; 3]> = control
            .vertices()
            .iter()
            .map(|p| {
                let q = dv(*p);
                (q * DVec3::new(1.3, 0.8, 1.0) + DVec3::new(0.0, 0.2 * q.x * q.x, 0.0))
                    .as_vec3()
                    .to_array()
            })
            .collect();
        let f = control.faces();
        // the edge shared by face 0 and its neighbour
        let (a, bb) = (f[0][0], f[0][1]);
        let mid = (dv(control.vertices()[a as usize]) + dv(control.vertices()[bb as usize])) * 0.5;
        let across = (dv(control.vertices()[f[0][2] as usize]) - mid).normalize();
        let off = mid * 1.08;
        let h = 1e-4;
        let pts: Vec<[f32; 3]> = [-h, h]
            .iter()
            .map(|s| (off + across * *s).as_vec3().to_array())
            .collect();
        let b = SurfaceBinding::bind(&pts, &control, &MapOptions::default()).unwrap();
        assert_ne!(
            b.binds()[0].face,
            b.binds()[1].face,
            "the points straddle the edge"
        );
        assert!((b.binds()[0].d - b.binds()[1].d).abs() < 1e-3);
        let out = b.deform(&moved).unwrap();
        let gap = (dv(out[0]) - dv(out[1])).length();
        assert!(gap < 10.0 * 2.0 * h, "gap {gap}");
    }

    #[test]
    fn bad_deform_input_and_parts_are_errors() {
        let control = icosphere(1.0, 1);
        let b = SurfaceBinding::bind(&[[0.0, 1.2, 0.0]], &control, &MapOptions::default()).unwrap();
        assert!(matches!(
            b.deform(&control.vertices()[1..]),
            Err(Error::Shape { .. })
        ));
        let mut v = control.vertices().to_vec();
        v[3][1] = f32::INFINITY;
        assert!(matches!(b.deform(&v), Err(Error::NonFinite { row: 3, .. })));
        let mut out = vec![[0.0; 3]; 2];
        assert!(b
            .deform_into(control.vertices(), &mut DeformScratch::default(), &mut out)
            .is_err());
        let rec = b.binds()[0];
        let bad = Bind {
            face: 10_000,
            ..rec
        };
        assert!(matches!(
            SurfaceBinding::from_parts(&control, vec![bad], vec![], 0.0),
            Err(Error::IndexOutOfRange { .. })
        ));
        let nan = Bind { d: f32::NAN, ..rec };
        assert!(SurfaceBinding::from_parts(&control, vec![nan], vec![], 0.0).is_err());
        assert!(SurfaceBinding::from_parts(&control, vec![rec], vec![1], 0.0).is_err());
        assert!(SurfaceBinding::from_parts(&control, vec![], vec![], 0.0).is_err());
        let again = SurfaceBinding::from_parts(&control, vec![rec], vec![], 0.0).unwrap();
        assert_eq!(again.binds(), b.binds());
    }

    #[test]
    fn degenerate_control_motion_never_gives_nan() {
        let control = icosphere(1.0, 1);
        let high = bumpy(1.0, 3);
        let b = SurfaceBinding::bind(high.vertices(), &control, &MapOptions::default()).unwrap();
        // collapse every control vertex onto one point: all faces degenerate
        let flat = vec![[0.5, 0.5, 0.5]; control.n_vertices()];
        let out = b.deform(&flat).unwrap();
        assert!(out.iter().flatten().all(|x| x.is_finite()));
    }
}
