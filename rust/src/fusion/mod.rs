//! Geometric fusion of overlapping mesh patches into one mesh (SPEC §3).
//!
//! [`Fusion`] is the incremental volume: [`Fusion::integrate`] adds a patch
//! ([`integrate`]), [`Fusion::extract_mesh`] polygonises the fused zero level
//! ([`marching_cubes`]). Storage is the sparse block grid of [`sparse_grid`].

pub mod integrate;
pub mod marching_cubes;
pub mod mc_tables;
pub mod pinholes;
pub mod sparse_grid;

pub use integrate::{FusionParams, IntegrateReport, Patch};

/// One patch for [`Fusion::integrate_many`] (arguments as for [`Fusion::integrate`]).
#[derive(Debug, Clone, Copy)]
pub struct PatchIn<'a> {
    /// positions `#V × 3`
    pub vertices: &'a [[f32; 3]],
    /// faces `#F × 3`, normals facing the sensor
    pub faces: &'a [[u32; 3]],
    /// measurement error (weight `1/σ²`)
    pub sigma: Option<f64>,
    /// optional per-vertex confidence `#V`
    pub confidence: Option<&'a [f32]>,
}
pub use sparse_grid::{GridStats, SparseGrid};

use crate::error::{Error, Result};
use crate::mesh::TriMesh;

/// Default envelope in voxel lengths, when neither `d_max` nor σ is given.
pub const DEFAULT_DMAX_VOXELS: f64 = 4.0;
/// Default envelope in units of σ when σ is known (`d_max = max(4h, 3σ)`).
pub const DEFAULT_DMAX_SIGMAS: f64 = 3.0;
/// Weights taper to zero over this many voxel lengths towards patch boundaries.
pub const TAPER_VOXELS: f64 = 3.0;
/// Default largest perimeter of a patch hole closed before integration, in units of
/// `d_max` (see [`crate::mesh::small_hole_fills`]).
pub const DEFAULT_HOLE_DMAX: f64 = 4.0;

/// An incremental fusion volume.
#[derive(Debug, Clone)]
pub struct Fusion {
    grid: SparseGrid,
    voxel_size: f64,
    d_max: Option<f64>,
    cos_max: f64,
    max_hole: Option<f64>,
    patches: usize,
    triangles: u64,
    bounds: Option<([f64; 3], [f64; 3])>,
    /// the memory budget in bytes (None: what the system has available)
    memory_limit: Option<f64>,
    /// buffers of the two patches [`Fusion::integrate_many`] prepares side by side
    scratch: [integrate::Scratch; 2],
}

/// Statistics of a fusion volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionStats {
    /// grid occupancy and memory
    pub grid: GridStats,
    /// patches integrated
    pub patches: usize,
    /// triangles integrated
    pub triangles: u64,
    /// the envelope in use (None until fixed by the first patch)
    pub d_max: Option<f64>,
}

impl Fusion {
    /// A volume with voxel size `h`, envelope `d_max` (None: `max(4h, 3σ)`, fixed at
    /// the first patch) and orientation threshold `cos θ_max = normal_agreement`.
    pub fn new(voxel_size: f64, d_max: Option<f64>, normal_agreement: f64) -> Result<Self> {
        if !(voxel_size > 0.0 && voxel_size.is_finite()) {
            return Err(Error::invalid(format!(
                "voxel_size must be a positive number, got {voxel_size}"
            )));
        }
        if let Some(d) = d_max {
            if !(d > 0.0 && d.is_finite()) {
                return Err(Error::invalid(format!(
                    "d_max must be a positive number, got {d}"
                )));
            }
            if d < voxel_size {
                return Err(Error::invalid(format!(
                    "d_max {d} is smaller than the voxel size {voxel_size}: the envelope \
                     would miss voxels and leave holes; use d_max ≥ 2 × voxel size"
                )));
            }
        }
        if !(-1.0..=1.0).contains(&normal_agreement) {
            return Err(Error::invalid(format!(
                "normal_agreement is cos θ_max and must lie in [-1, 1], got {normal_agreement}"
            )));
        }
        Ok(Fusion {
            grid: SparseGrid::new(),
            voxel_size,
            d_max,
            cos_max: normal_agreement,
            max_hole: None,
            patches: 0,
            triangles: 0,
            bounds: None,
            memory_limit: None,
            scratch: Default::default(),
        })
    }

    /// Close the holes of each patch whose boundary loop is at most `perimeter` long
    /// (and has at most [`crate::mesh::MAX_HOLE_EDGES`] edges) before integrating it;
    /// `0` closes none. The default (`None`) is `4·d_max`: dropouts in good data are
    /// fused as the surface around them instead of tapering it away.
    pub fn set_max_hole_perimeter(&mut self, perimeter: Option<f64>) -> Result<()> {
        if let Some(p) = perimeter {
            if !(p >= 0.0 && p.is_finite()) {
                return Err(Error::invalid(format!(
                    "max_hole_perimeter must be a number ≥ 0, got {p}"
                )));
            }
        }
        self.max_hole = perimeter;
        Ok(())
    }

    /// Refuse a patch whose integration would take more memory than `bytes` in all
    /// (the grid, and the patch's prepared triangles and candidates; see
    /// [`integrate::memory_estimate`]), before allocating any of it. `None` (the
    /// default): what the system has available before each patch (Linux: the
    /// smaller of `MemAvailable` and the cgroup's headroom; no check elsewhere);
    /// infinity: no check.
    pub fn set_memory_limit(&mut self, bytes: Option<f64>) -> Result<()> {
        if let Some(b) = bytes {
            if b.is_nan() || b <= 0.0 {
                return Err(Error::invalid(format!(
                    "max_memory must be a positive number of bytes, got {b}"
                )));
            }
        }
        self.memory_limit = bytes;
        Ok(())
    }

    /// The memory budget (None: what the system has available).
    pub fn memory_limit(&self) -> Option<f64> {
        self.memory_limit
    }

    /// What integrating this patch would take in memory (see
    /// [`integrate::memory_estimate`]), with the `d_max` it would be integrated with.
    pub fn memory_estimate(
        &self,
        vertices: &[[f32; 3]],
        faces: &[[u32; 3]],
        sigma: Option<f64>,
    ) -> integrate::MemoryEstimate {
        let params = self.params_at(self.d_max.unwrap_or_else(|| self.default_d_max(sigma)));
        let patch = Patch {
            vertices,
            faces,
            weight: 1.0,
            confidence: None,
        };
        integrate::memory_estimate(&params, &patch)
    }

    /// Check that integrating `patch` fits the memory budget, with `pending` bytes
    /// already taken by a patch prepared beside it; returns its estimate.
    fn check_memory(&self, params: &FusionParams, patch: &Patch<'_>, pending: f64) -> Result<f64> {
        if self.memory_limit == Some(f64::INFINITY) {
            return Ok(0.0);
        }
        let est = integrate::memory_estimate(params, patch);
        let held = self.grid.bytes() as f64;
        let (budget, what) = match self.memory_limit {
            Some(b) => (
                b - held,
                format!(
                    "the memory limit of {} (max_memory; the volume holds {})",
                    human_bytes(b),
                    human_bytes(held)
                ),
            ),
            None => match available_memory() {
                Some(a) => (a, format!("the {} of memory available", human_bytes(a))),
                None => return Ok(est.bytes),
            },
        };
        if pending + est.bytes <= budget {
            return Ok(est.bytes);
        }
        let h = params.voxel_size;
        let tri = est.triangle_bytes;
        let room = budget - pending - tri;
        let advice = if room > 0.0 {
            // the envelope's voxels grow as 1/h² (d_max ∝ h) to 1/h³ (d_max fixed)
            let at_least = h * (1.2 * (est.bytes - tri) / room).sqrt();
            format!(
                "use a voxel size of at least {} (memory grows as 1/voxel_size²), \
                 split the data, or raise max_memory",
                sig(at_least)
            )
        } else {
            "the patch has too many triangles for this memory: split it, or raise \
             max_memory"
                .to_string()
        };
        Err(Error::invalid(format!(
            "integrating this patch would take about {}: about {} voxels lie within \
             d_max = {} of its {} units² of surface at voxel size {h}{}, more than \
             {what}; {advice}",
            human_bytes(est.bytes),
            sig(est.voxels),
            sig(params.d_max),
            sig(est.area),
            if pending > 0.0 {
                format!(", beside {} for the patch before it", human_bytes(pending))
            } else {
                String::new()
            },
        )))
    }

    /// The voxel size.
    pub fn voxel_size(&self) -> f64 {
        self.voxel_size
    }

    /// The envelope in use, once fixed.
    pub fn d_max(&self) -> Option<f64> {
        self.d_max
    }

    /// The grid.
    pub fn grid(&self) -> &SparseGrid {
        &self.grid
    }

    /// Integrate one patch: positions `#V × 3`, faces `#F × 3` (normals facing the
    /// sensor / outward), measurement error `sigma` (weight `1/σ²`), optional
    /// per-vertex confidence `#V`.
    pub fn integrate(
        &mut self,
        vertices: &[[f32; 3]],
        faces: &[[u32; 3]],
        sigma: Option<f64>,
        confidence: Option<&[f32]>,
    ) -> Result<IntegrateReport> {
        let p = PatchIn {
            vertices,
            faces,
            sigma,
            confidence,
        };
        let (params, patch, _) = self.params_for(&p, 0.0)?;
        let c = integrate::patch_candidates(&params, &patch, &mut self.scratch[0])?;
        Ok(self.fuse_in(&params, &p, c))
    }

    /// Integrate `patches` in order, with the same result as [`Self::integrate`] on
    /// each in turn, but faster: two consecutive patches are prepared side by side
    /// (their candidates do not depend on the grid), then fused one after the other.
    /// Stops at the first patch that fails: the reports of the patches integrated,
    /// then that patch's error (the patches before it stay integrated).
    pub fn integrate_many(&mut self, patches: &[PatchIn<'_>]) -> Vec<Result<IntegrateReport>> {
        let mut out = Vec::with_capacity(patches.len());
        for pair in patches.chunks(2) {
            // (the first patch of all fixes d_max: its parameters come first)
            let a = match self.params_for(&pair[0], 0.0) {
                Ok(a) => a,
                Err(e) => {
                    out.push(Err(e));
                    return out;
                }
            };
            let b = pair.get(1).map(|p| self.params_for(p, a.2));
            let [s0, s1] = &mut self.scratch;
            let (ca, cb) = rayon::join(
                || integrate::patch_candidates(&a.0, &a.1, s0),
                || match &b {
                    Some(Ok((params, patch, _))) => {
                        Some(integrate::patch_candidates(params, patch, s1))
                    }
                    _ => None,
                },
            );
            match ca {
                Ok(c) => out.push(Ok(self.fuse_in(&a.0, &pair[0], c))),
                Err(e) => {
                    out.push(Err(e));
                    return out;
                }
            }
            match (b, cb) {
                (Some(Ok((params, _, _))), Some(Ok(c))) => {
                    out.push(Ok(self.fuse_in(&params, &pair[1], c)))
                }
                (Some(Err(e)), _) | (Some(Ok(_)), Some(Err(e))) => {
                    out.push(Err(e));
                    return out;
                }
                _ => {}
            }
        }
        out
    }

    /// The default `d_max`: `max(4h, 3σ)` (`4h` when σ is not known).
    fn default_d_max(&self, sigma: Option<f64>) -> f64 {
        let h = self.voxel_size;
        (DEFAULT_DMAX_VOXELS * h).max(sigma.map_or(0.0, |s| DEFAULT_DMAX_SIGMAS * s))
    }

    /// The fusion parameters with envelope `d_max`.
    fn params_at(&self, d_max: f64) -> FusionParams {
        let h = self.voxel_size;
        FusionParams {
            voxel_size: h,
            d_max,
            cos_max: self.cos_max,
            taper: TAPER_VOXELS * h,
            max_hole: self.max_hole.unwrap_or(DEFAULT_HOLE_DMAX * d_max),
        }
    }

    /// The fusion parameters and the patch for `p` (fixing `d_max` at the first), and
    /// its memory estimate once checked against the budget with `pending` bytes taken.
    fn params_for<'a>(
        &mut self,
        p: &PatchIn<'a>,
        pending: f64,
    ) -> Result<(FusionParams, Patch<'a>, f64)> {
        if let Some(s) = p.sigma {
            if !(s > 0.0 && s.is_finite()) {
                return Err(Error::invalid(format!(
                    "sigma must be a positive number, got {s}"
                )));
            }
        }
        let sigma = p.sigma;
        let d_max = match self.d_max {
            Some(d) => d,
            None => *self.d_max.insert(self.default_d_max(sigma)),
        };
        let params = self.params_at(d_max);
        let patch = Patch {
            vertices: p.vertices,
            faces: p.faces,
            weight: sigma.map_or(1.0, |s| 1.0 / (s * s)),
            confidence: p.confidence,
        };
        let bytes = self.check_memory(&params, &patch, pending)?;
        Ok((params, patch, bytes))
    }

    /// Fuse patch `p`'s candidates `c` and count the patch in the statistics.
    fn fuse_in(
        &mut self,
        params: &FusionParams,
        p: &PatchIn<'_>,
        c: integrate::PatchCandidates,
    ) -> IntegrateReport {
        let rep = integrate::fuse_candidates(&mut self.grid, params, c);
        self.patches += 1;
        self.triangles += p.faces.len() as u64;
        for v in p.vertices {
            let (lo, hi) = self
                .bounds
                .get_or_insert(([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]));
            for k in 0..3 {
                lo[k] = lo[k].min(v[k] as f64);
                hi[k] = hi[k].max(v[k] as f64);
            }
        }
        rep
    }

    /// Polygonise the fused surface (SPEC §3 step 4): cubes whose eight corners all
    /// have weight > `min_weight`, after filling pinholes when `fill_pinholes` (see
    /// [`pinholes`]; beyond the paper). Pieces (face-connected components) of fewer than
    /// `min_piece_faces` faces are dropped unless every piece is that small: a lone
    /// voxel whose fused sign disagrees with all its neighbours — noise at the voxel
    /// scale — polygonises to a closed 8-face piece that no surface can be. So are
    /// pieces whose bounding box is less than `d_max` across: `d_max` bounds the
    /// measurement error, so a separate piece smaller than it is a bubble of noise
    /// (with two views overlapping, 2-voxel bubbles of 16 faces were seen beside the
    /// surface), not a resolved part. `min_piece_faces = 0` keeps every piece. Errors
    /// explain why no surface came out.
    pub fn extract_mesh(
        &self,
        min_weight: f64,
        min_piece_faces: usize,
        fill_pinholes: bool,
    ) -> Result<TriMesh> {
        if !(min_weight >= 0.0 && min_weight.is_finite()) {
            return Err(Error::invalid(format!(
                "min_weight must be a number ≥ 0, got {min_weight}"
            )));
        }
        let extent = self
            .bounds
            .map(|(lo, hi)| (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max));
        let Some(extent) = extent else {
            return Err(Error::Empty {
                what: "fusion volume (no patch with vertices was integrated)".into(),
            });
        };
        let h = self.voxel_size;
        if h > 0.5 * extent {
            return Err(Error::invalid(format!(
                "no surface can be resolved: voxel size {h} exceeds the data's extent \
                 {extent:.6} (use a voxel size well below the extent)"
            )));
        }
        if !self.grid.any_observed() {
            let why = if h > 0.5 * extent {
                format!("voxel size {h} exceeds the data's extent {extent:.6}")
            } else {
                "the patches may have no triangles, or only zero-weight ones (every \
                 vertex on a patch boundary: a triangle soup, whose triangles share no \
                 vertices, is all boundary — weld it first, e.g. \
                 layeranim_rs.io.stl.weld(vertices[faces].reshape(-1, 3)); STL files \
                 are welded when read)"
                    .to_string()
            };
            return Err(Error::invalid(format!(
                "no voxel lies within d_max = {} of any triangle: {why}",
                self.d_max.unwrap_or(0.0)
            )));
        }
        // pinholes (unobserved voxels enclosed by observed ones) are filled in copies
        // of their blocks
        let patched = if fill_pinholes {
            pinholes::filled_blocks(&self.grid, min_weight as f32)
        } else {
            Vec::new()
        };
        let (mut v, mut f) =
            marching_cubes::marching_cubes_with(&self.grid, &patched, h, min_weight as f32);
        if f.is_empty() && h > 0.5 * extent {
            return Err(Error::invalid(format!(
                "no fully observed voxel cube crosses the surface: voxel size {h} exceeds \
                 the data's extent {extent:.6}; use a voxel size well below the extent"
            )));
        }
        if f.is_empty() {
            return Err(Error::invalid(format!(
                "the fused volume has observed voxels but no fully observed cube crosses \
                 the surface (voxel size {h}, data extent {extent:.6}, min_weight \
                 {min_weight}): use a smaller voxel size, more overlap, or a lower \
                 min_weight"
            )));
        }
        let extent = if min_piece_faces > 0 {
            self.d_max.unwrap_or(0.0)
        } else {
            0.0
        };
        drop_small_pieces(&mut v, &mut f, min_piece_faces, extent);
        TriMesh::new(v, f)
    }

    /// Occupancy, memory and counts.
    pub fn stats(&self) -> FusionStats {
        FusionStats {
            grid: self.grid.stats(),
            patches: self.patches,
            triangles: self.triangles,
            d_max: self.d_max,
        }
    }
}

/// Drop the faces of the pieces (face-connected components) of `faces` with fewer than
/// `min_faces` faces or a bounding box less than `min_extent` across (its diagonal),
/// unless every piece is that small, and the vertices only they used; in place,
/// keeping the order of what stays.
fn drop_small_pieces(
    vertices: &mut Vec<[f32; 3]>,
    faces: &mut Vec<[u32; 3]>,
    min_faces: usize,
    min_extent: f64,
) {
    if min_faces <= 1 && min_extent <= 0.0 {
        return;
    }
    let (pieces, piece) = crate::mesh::face_components(vertices.len(), faces);
    let mut size = vec![0usize; pieces];
    let mut lo = vec![[f32::INFINITY; 3]; pieces];
    let mut hi = vec![[f32::NEG_INFINITY; 3]; pieces];
    for (f, &r) in faces.iter().zip(&piece) {
        let r = r as usize;
        size[r] += 1;
        for &v in f {
            for k in 0..3 {
                lo[r][k] = lo[r][k].min(vertices[v as usize][k]);
                hi[r][k] = hi[r][k].max(vertices[v as usize][k]);
            }
        }
    }
    let small: Vec<bool> = (0..pieces)
        .map(|r| {
            let diag = (0..3)
                .map(|k| (hi[r][k] as f64 - lo[r][k] as f64).powi(2))
                .sum::<f64>()
                .sqrt();
            size[r] < min_faces || diag < min_extent
        })
        .collect();
    if small.iter().all(|&s| !s) || small.iter().all(|&s| s) {
        return;
    }
    let mut used = vec![false; vertices.len()];
    let mut kept = piece.iter().map(|&p| !small[p as usize]);
    faces.retain(|f| {
        let keep = kept.next().expect("one piece per face");
        if keep {
            for &v in f {
                used[v as usize] = true;
            }
        }
        keep
    });
    let mut new_index = vec![u32::MAX; vertices.len()];
    let mut n = 0;
    for v in 0..vertices.len() {
        if used[v] {
            new_index[v] = n as u32;
            vertices[n] = vertices[v];
            n += 1;
        }
    }
    vertices.truncate(n);
    for f in faces.iter_mut() {
        *f = f.map(|v| new_index[v as usize]);
    }
}

/// `x` to 3 significant digits: fixed for 1e-3 ≤ |x| < 1e6, else `1.23e11`.
fn sig(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || !a.is_finite() {
        format!("{x}")
    } else if (1e-3..1e6).contains(&a) {
        let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{x:.2e}")
    }
}

/// `bytes` for people: "512 B", "3.2 MB", "1.5 GB", "23 TB" (powers of 1000).
fn human_bytes(bytes: f64) -> String {
    const UNITS: [&str; 6] = ["B", "kB", "MB", "GB", "TB", "PB"];
    let mut x = bytes.max(0.0);
    let mut u = 0;
    while x >= 1000.0 && u + 1 < UNITS.len() {
        x /= 1000.0;
        u += 1;
    }
    if u == 0 {
        format!("{x:.0} B")
    } else {
        format!("{x:.1} {}", UNITS[u])
    }
}

/// Bytes this process can still allocate without swapping, when the system says:
/// on Linux the smaller of `MemAvailable` (/proc/meminfo) and the cgroup v2 limit's
/// headroom (`memory.max − memory.current`); elsewhere `None`.
pub fn available_memory() -> Option<f64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kb = meminfo.lines().find_map(|l| {
        let rest = l.strip_prefix("MemAvailable:")?;
        rest.trim().strip_suffix("kB")?.trim().parse::<f64>().ok()
    })?;
    let mut avail = kb * 1024.0;
    let read = |name: &str| -> Option<f64> {
        std::fs::read_to_string(format!("/sys/fs/cgroup/{name}"))
            .ok()?
            .trim()
            .parse::<f64>()
            .ok()
    };
    if let (Some(max), Some(cur)) = (read("memory.max"), read("memory.current")) {
        avail = avail.min((max - cur).max(0.0));
    }
    Some(avail)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Topology;

    #[test]
    fn sizes_read_well_in_messages() {
        assert_eq!(human_bytes(512.0), "512 B");
        assert_eq!(human_bytes(2.36e10), "23.6 GB");
        assert_eq!(human_bytes(2.36e13), "23.6 TB");
        assert_eq!(sig(0.0199), "0.0199");
        assert_eq!(sig(4.0983), "4.10");
        assert_eq!(sig(158993.2), "158993");
        assert_eq!(sig(1.59e9), "1.59e9");
        assert_eq!(sig(4e-5), "4.00e-5");
    }

    #[test]
    fn a_patch_that_cannot_fit_is_refused_before_it_is_integrated() {
        let (v, f) = sphere_view([0.0, 0.0, 1.0], 40, 0.0);
        let mut vol = Fusion::new(0.005, None, 0.5).unwrap();
        vol.set_memory_limit(Some(1e7)).unwrap();
        let e = vol.integrate(&v, &f, None, None).unwrap_err().to_string();
        assert!(e.contains("more than the memory limit of 10.0 MB"), "{e}");
        assert_eq!(vol.stats().patches, 0);
        assert_eq!(vol.grid().len(), 0);
        vol.set_memory_limit(Some(f64::INFINITY)).unwrap();
        let est = vol.memory_estimate(&v, &f, None);
        let rep = vol.integrate(&v, &f, None, None).unwrap();
        let ratio = est.voxels / rep.candidates as f64;
        assert!((0.8..2.5).contains(&ratio), "{ratio}");
    }

    /// An orthographic range patch of the unit sphere seen from direction `dir`,
    /// `n × n` samples, radial noise from a hash (amplitude `noise`).
    pub(crate) fn sphere_view(
        dir: [f64; 3],
        n: usize,
        noise: f64,
    ) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        use crate::math::DVec3;
        let w = DVec3::from(dir).normalize();
        let u = w.any_orthonormal_vector();
        let v = w.cross(u);
        let mut idx = vec![u32::MAX; n * n];
        let mut pts = Vec::new();
        let mut s = 0x9e37_79b9u64 ^ (dir[0].to_bits() >> 3);
        for r in 0..n {
            for c in 0..n {
                let a = (c as f64 + 0.5) / n as f64 * 2.2 - 1.1;
                let b = (r as f64 + 0.5) / n as f64 * 2.2 - 1.1;
                let q = a * a + b * b;
                if q >= 0.97 {
                    continue;
                }
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let e = ((s >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 2.0 * noise;
                let p = u * a + v * b + w * ((1.0 - q).sqrt() + e);
                idx[r * n + c] = pts.len() as u32;
                pts.push([p.x as f32, p.y as f32, p.z as f32]);
            }
        }
        let mut faces = Vec::new();
        for r in 0..n - 1 {
            for c in 0..n - 1 {
                let (a, b, cc, d) = (
                    idx[r * n + c],
                    idx[r * n + c + 1],
                    idx[(r + 1) * n + c + 1],
                    idx[(r + 1) * n + c],
                );
                if a != u32::MAX && b != u32::MAX && cc != u32::MAX {
                    faces.push([a, b, cc]);
                }
                if a != u32::MAX && cc != u32::MAX && d != u32::MAX {
                    faces.push([a, cc, d]);
                }
            }
        }
        (pts, faces)
    }

    fn views() -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        for s in [-1.0, 1.0] {
            out.push([s, 0.0, 0.0]);
            out.push([0.0, s, 0.0]);
            out.push([0.0, 0.0, s]);
            for t in [-1.0, 1.0] {
                for q in [-1.0, 1.0] {
                    out.push([s, t, q]);
                }
            }
        }
        out.truncate(14);
        out
    }

    fn fuse_sphere() -> TriMesh {
        let mut f = Fusion::new(0.05, None, 0.5).unwrap();
        for d in views() {
            let (v, fc) = sphere_view(d, 48, 0.005);
            f.integrate(&v, &fc, None, None).unwrap();
        }
        f.extract_mesh(0.0, 0, true).unwrap()
    }

    #[test]
    fn fused_sphere_is_watertight_and_near_the_surface() {
        let m = fuse_sphere();
        let t = Topology::new(m.n_vertices(), m.faces());
        assert!(t.is_watertight(), "{} boundary edges", t.boundary_edges);
        assert!(t.is_consistently_oriented());
        assert_eq!(t.components, 1);
        assert!(m.signed_volume() > 0.0);
        let rms = (m
            .vertices()
            .iter()
            .map(|p| {
                let r = (p[0] as f64).hypot(p[1] as f64).hypot(p[2] as f64);
                (r - 1.0).powi(2)
            })
            .sum::<f64>()
            / m.n_vertices() as f64)
            .sqrt();
        assert!(rms < 0.005, "rms {rms}");
    }

    #[test]
    fn one_thread_and_two_give_identical_bytes() {
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(fuse_sphere);
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap()
            .install(fuse_sphere);
        assert_eq!(one, two);
    }

    #[test]
    fn integrate_many_equals_one_by_one_and_stops_at_a_bad_patch() {
        let data: Vec<_> = views()
            .into_iter()
            .take(5)
            .map(|d| sphere_view(d, 32, 0.005))
            .collect();
        let ins: Vec<PatchIn<'_>> = data
            .iter()
            .map(|(v, f)| PatchIn {
                vertices: v,
                faces: f,
                sigma: Some(0.005),
                confidence: None,
            })
            .collect();
        let mut one = Fusion::new(0.05, None, 0.5).unwrap();
        let singly: Vec<_> = ins
            .iter()
            .map(|p| one.integrate(p.vertices, p.faces, p.sigma, None).unwrap())
            .collect();
        let mut many = Fusion::new(0.05, None, 0.5).unwrap();
        let reps: Vec<_> = many
            .integrate_many(&ins)
            .into_iter()
            .map(|r| r.unwrap())
            .collect();
        assert_eq!(reps, singly);
        assert_eq!(many.stats(), one.stats());
        assert_eq!(
            many.extract_mesh(0.0, 0, true).unwrap(),
            one.extract_mesh(0.0, 0, true).unwrap()
        );
        // the third patch is bad: two reports, then its error, and the rest not read
        let bad_faces = [[0u32, 1, 1_000_000]];
        let mut batch = ins.clone();
        batch[2].faces = &bad_faces;
        let mut f = Fusion::new(0.05, None, 0.5).unwrap();
        let out = f.integrate_many(&batch);
        assert_eq!(out.len(), 3);
        assert!(out[..2].iter().all(|r| r.is_ok()));
        assert!(matches!(out[2], Err(Error::IndexOutOfRange { row: 0, .. })));
        assert_eq!(f.stats().patches, 2);
    }

    #[test]
    fn a_lone_view_stays_open_and_bad_input_is_explained() {
        let mut f = Fusion::new(0.05, None, 0.5).unwrap();
        let (v, fc) = sphere_view([0.0, 0.0, 1.0], 48, 0.0);
        f.integrate(&v, &fc, None, None).unwrap();
        let m = f.extract_mesh(0.0, 0, true).unwrap();
        let t = Topology::new(m.n_vertices(), m.faces());
        assert_eq!(t.boundary_loops.len(), 1);
        assert!(
            m.vertices().iter().all(|p| p[2] > 0.0),
            "no invented surface behind"
        );

        let mut f = Fusion::new(10.0, None, 0.5).unwrap();
        f.integrate(&v, &fc, None, None).unwrap();
        let e = f.extract_mesh(0.0, 0, true).unwrap_err().to_string();
        assert!(e.contains("exceeds the data's extent"), "{e}");
        assert!(Fusion::new(-1.0, None, 0.5).is_err());
        assert!(Fusion::new(1.0, None, 2.0).is_err());
        let mut f = Fusion::new(0.05, None, 0.5).unwrap();
        assert!(f.integrate(&v, &[[0, 1, 999_999]], None, None).is_err());
    }

    #[test]
    fn small_pieces_are_dropped_unless_all_are_small() {
        // a tetrahedron (4 faces) beside an octahedron (8 faces)
        let mut v: Vec<[f32; 3]> = vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]];
        let mut f: Vec<[u32; 3]> = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        let o = [
            [3., 0., 0.],
            [5., 0., 0.],
            [4., -1., 0.],
            [4., 1., 0.],
            [4., 0., -1.],
            [4., 0., 1.],
        ];
        v.extend(o);
        for [a, b, c] in [
            [0, 2, 5],
            [2, 1, 5],
            [1, 3, 5],
            [3, 0, 5],
            [2, 0, 4],
            [1, 2, 4],
            [3, 1, 4],
            [0, 3, 4],
        ] {
            f.push([a + 4, b + 4, c + 4]);
        }
        let dropped = |min: usize| {
            let (mut v, mut f) = (v.clone(), f.clone());
            drop_small_pieces(&mut v, &mut f, min, 0.0);
            (v, f)
        };
        // the octahedron stays, its vertices and faces in their order, renumbered
        let (kv, kf) = dropped(6);
        assert_eq!(kv, o.to_vec());
        assert_eq!(
            kf,
            f[4..].iter().map(|t| t.map(|i| i - 4)).collect::<Vec<_>>()
        );
        assert_eq!(dropped(100), (v.clone(), f.clone()));
        assert_eq!(dropped(0), (v.clone(), f.clone()));
        // by extent: the tetrahedron is 1.73 across, the octahedron 3.46
        let (mut ev, mut ef) = (v.clone(), f.clone());
        drop_small_pieces(&mut ev, &mut ef, 0, 2.0);
        assert_eq!(ev, o.to_vec());
        assert_eq!(ef, kf);
        let (mut ev, mut ef) = (v.clone(), f.clone());
        drop_small_pieces(&mut ev, &mut ef, 0, 4.0);
        assert_eq!((ev, ef), (v, f));
    }
}
