//! A virtual laser-stripe sensor on a six-degree-of-freedom tracker, swept by hand
//! over a mesh "like spraying paint".
//!
//! Based on: SPEC §4 (Sun et al. 2001 §3.1). The laser fans out in the sensor's x–z
//! plane from the sensor origin; each ray is cast through the mesh's AABB tree. A
//! sample is lost when the ray misses, meets the surface beyond `max_incidence`
//! (grazing), is hidden from the camera (offset by `baseline` along the sensor's y
//! axis: the occlusion of a triangulation sensor), or drops out at random. Range
//! noise is along the ray; the tracker reports the pose with position and
//! orientation noise, which dominates the error of such sensors: every point of a
//! stripe shares its pose error. Sweeps come from directions spread over the sphere
//! (a Fibonacci lattice) with a random sweep direction and offset and a smooth hand
//! wobble, so the object is covered from many sides.
//!
//! Deterministic for a seed: sweep paths are drawn in order, each stripe has its own
//! random stream, stripes are computed in parallel and collected in order.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::math::{dv, to_f32, DMat3, DQuat, DVec3};
use crate::mesh::TriMesh;
use crate::sensor::rng::Rng;
use crate::spatial::AabbTree;

/// Parameters of [`simulate`]. Lengths are in the mesh's units.
#[derive(Debug, Clone, PartialEq)]
pub struct SimParams {
    /// number of sweeps (trigger pressed … released)
    pub sweeps: usize,
    /// stripes per sweep
    pub stripes_per_sweep: usize,
    /// samples along each stripe
    pub points_per_stripe: usize,
    /// distance from the object's bounding sphere to the sensor; `None`: 1.5 × its radius
    pub standoff: Option<f64>,
    /// full fan angle of the laser in degrees; `None`: covers the bounding sphere
    pub fov_deg: Option<f64>,
    /// camera offset from the laser (occlusion); `None`: 0.2 × the viewing distance; 0: off
    pub baseline: Option<f64>,
    /// standard deviation of the range along the ray
    pub range_noise: f64,
    /// standard deviation of each tracker position coordinate
    pub position_noise: f64,
    /// standard deviation of each tracker rotation angle (radians, small-angle)
    pub orientation_noise: f64,
    /// samples whose incidence angle exceeds this (degrees) are lost
    pub max_incidence_deg: f64,
    /// probability that any sample drops out
    pub dropout: f64,
    /// hand wobble amplitude as a fraction of the bounding-sphere radius
    pub wobble: f64,
    /// stripes per second (for timestamps)
    pub stripe_rate_hz: f64,
    /// random seed
    pub seed: u64,
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            sweeps: 24,
            stripes_per_sweep: 120,
            points_per_stripe: 256,
            standoff: None,
            fov_deg: None,
            baseline: None,
            range_noise: 0.0,
            position_noise: 0.0,
            orientation_noise: 0.0,
            max_incidence_deg: 80.0,
            dropout: 0.0,
            wobble: 0.05,
            stripe_rate_hz: 100.0,
            seed: 0,
        }
    }
}

/// A simulated scan: `#S = sweeps × stripes_per_sweep` stripes of `P` points each.
#[derive(Debug, Clone, PartialEq)]
pub struct SimScan {
    /// sweep number per stripe: `#S`
    pub sweep: Vec<u32>,
    /// timestamp per stripe in microseconds: `#S`
    pub timestamp_us: Vec<u64>,
    /// reported (noisy) sensor position per stripe: `#S × 3`
    pub positions: Vec<[f32; 3]>,
    /// reported (noisy) orientation per stripe, unit quaternion x, y, z, w: `#S × 4`
    pub quaternions: Vec<[f32; 4]>,
    /// points in the sensor frame: `#S·P × 3` (zero where invalid)
    pub points: Vec<[f32; 3]>,
    /// sample is a measurement: `#S·P`
    pub valid: Vec<bool>,
    /// ground truth: signed distance of each valid point (as the receiver computes it
    /// from the reported pose) to the true surface's tangent plane: `#S·P` (0 if invalid)
    pub error: Vec<f32>,
    /// samples per stripe
    pub points_per_stripe: usize,
    /// rms of `error` over valid points: the scan's true σ
    pub sigma: f64,
    /// samples lost because the ray missed the object
    pub missed: usize,
    /// samples lost at grazing incidence
    pub grazing: usize,
    /// samples hidden from the camera
    pub occluded: usize,
    /// samples lost at random
    pub dropped: usize,
}

struct SweepPath {
    view: DVec3,
    motion: DVec3,
    across: DVec3,
    offset: f64,
    phase: [f64; 6],
}

struct StripeOut {
    pos: [f32; 3],
    quat: [f32; 4],
    points: Vec<[f32; 3]>,
    valid: Vec<bool>,
    error: Vec<f32>,
    lost: [usize; 4],
}

fn perpendicular(v: DVec3) -> (DVec3, DVec3) {
    let a = if v.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let e1 = v.cross(a).normalize();
    (e1, v.cross(e1))
}

fn check(name: &str, x: f64, min: f64) -> Result<()> {
    if !(x.is_finite() && x >= min) {
        return Err(Error::invalid(format!(
            "{name} must be a finite number ≥ {min}, got {x}"
        )));
    }
    Ok(())
}

/// Simulate a hand-held scan of `mesh`.
pub fn simulate(mesh: &TriMesh, p: &SimParams) -> Result<SimScan> {
    if mesh.n_faces() == 0 {
        return Err(Error::Empty {
            what: "mesh to scan (no faces)".into(),
        });
    }
    if p.sweeps == 0 || p.stripes_per_sweep < 2 || p.points_per_stripe < 2 {
        return Err(Error::invalid(format!(
            "need ≥ 1 sweep, ≥ 2 stripes per sweep and ≥ 2 points per stripe; got {}, {}, {}",
            p.sweeps, p.stripes_per_sweep, p.points_per_stripe
        )));
    }
    if p.points_per_stripe > 4096 {
        return Err(Error::invalid(format!(
            "points_per_stripe is {}; the wire protocol carries at most 4096",
            p.points_per_stripe
        )));
    }
    check("range_noise", p.range_noise, 0.0)?;
    check("position_noise", p.position_noise, 0.0)?;
    check("orientation_noise", p.orientation_noise, 0.0)?;
    check("wobble", p.wobble, 0.0)?;
    check("stripe_rate_hz", p.stripe_rate_hz, 1e-9)?;
    if !(0.0..1.0).contains(&p.dropout) {
        return Err(Error::invalid(format!(
            "dropout must be in [0, 1), got {}",
            p.dropout
        )));
    }
    if !(p.max_incidence_deg > 0.0 && p.max_incidence_deg <= 90.0) {
        return Err(Error::invalid(format!(
            "max_incidence_deg must be in (0, 90], got {}",
            p.max_incidence_deg
        )));
    }
    let (lo, hi) = mesh.bounds().ok_or_else(|| Error::Empty {
        what: "mesh to scan".into(),
    })?;
    let center = (dv(lo) + dv(hi)) * 0.5;
    let radius = mesh
        .vertices()
        .iter()
        .map(|&v| (dv(v) - center).length())
        .fold(0.0f64, f64::max)
        .max(1e-12);
    let standoff = p.standoff.unwrap_or(1.5 * radius);
    check("standoff", standoff, 0.0)?;
    let dist = radius + standoff;
    let half_fov = match p.fov_deg {
        Some(f) => {
            if !(f > 0.0 && f < 180.0) {
                return Err(Error::invalid(format!(
                    "fov_deg must be in (0, 180), got {f}"
                )));
            }
            f.to_radians() * 0.5
        }
        None => (1.1 * radius / dist).atan(),
    };
    let baseline = p.baseline.unwrap_or(0.2 * dist);
    check("baseline", baseline, 0.0)?;
    let cos_max = p.max_incidence_deg.to_radians().cos();
    let tree = AabbTree::build(mesh.vertices(), mesh.faces())?;

    // sweep paths, drawn in order
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut rng = Rng::new(p.seed, u64::MAX);
    let paths: Vec<SweepPath> = (0..p.sweeps)
        .map(|k| {
            let z = 1.0 - 2.0 * (k as f64 + 0.5) / p.sweeps as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = k as f64 * golden;
            let view = DVec3::new(r * phi.cos(), r * phi.sin(), z);
            let (e1, e2) = perpendicular(view);
            let psi = rng.uniform() * std::f64::consts::PI;
            let motion = e1 * psi.cos() + e2 * psi.sin();
            let across = view.cross(motion);
            let offset = (rng.uniform() - 0.5) * radius;
            let phase = std::array::from_fn(|_| rng.uniform() * std::f64::consts::TAU);
            SweepPath {
                view,
                motion,
                across,
                offset,
                phase,
            }
        })
        .collect();

    let n_s = p.sweeps * p.stripes_per_sweep;
    let np = p.points_per_stripe;
    let w = p.wobble * radius;
    let stripes: Vec<StripeOut> = (0..n_s)
        .into_par_iter()
        .map(|g| {
            let (k, s) = (g / p.stripes_per_sweep, g % p.stripes_per_sweep);
            let path = &paths[k];
            let u = -1.0 + 2.0 * s as f64 / (p.stripes_per_sweep - 1) as f64;
            let ph = &path.phase;
            let tau = std::f64::consts::TAU;
            // hand: a straight pass with a slow, smooth wobble of position and aim
            let pos = center
                + path.view * dist
                + path.motion * (u * 1.1 * radius)
                + path.across * (path.offset + w * (tau * 0.7 * u + ph[0]).sin())
                + path.motion * (w * 0.5 * (tau * 1.1 * u + ph[1]).sin())
                + path.view * (w * (tau * 0.9 * u + ph[2]).sin());
            let aim = center
                + path.motion * (u * 0.9 * radius)
                + path.across * (path.offset + w * (tau * 0.6 * u + ph[3]).sin())
                + path.view.cross(path.across) * (w * (tau * 1.3 * u + ph[4]).sin());
            let fwd = (aim - pos).normalize();
            let x = path.motion.cross(fwd).normalize();
            let y = fwd.cross(x);
            let q_true = DQuat::from_mat3(&DMat3::from_cols(x, y, fwd)).normalize();
            let mut rng = Rng::new(p.seed, g as u64);
            // the tracker's report
            let pos_rep =
                pos + DVec3::new(rng.normal(), rng.normal(), rng.normal()) * p.position_noise;
            let rot_err = DQuat::from_scaled_axis(
                DVec3::new(rng.normal(), rng.normal(), rng.normal()) * p.orientation_noise,
            );
            let q_rep = (q_true * rot_err).normalize();
            let pos_f = to_f32(pos_rep);
            let quat_f = [
                q_rep.x as f32,
                q_rep.y as f32,
                q_rep.z as f32,
                q_rep.w as f32,
            ];
            let q_recv = DQuat::from_xyzw(
                quat_f[0] as f64,
                quat_f[1] as f64,
                quat_f[2] as f64,
                quat_f[3] as f64,
            )
            .normalize();
            let camera = pos + y * baseline;
            let mut out = StripeOut {
                pos: pos_f,
                quat: quat_f,
                points: vec![[0.0; 3]; np],
                valid: vec![false; np],
                error: vec![0.0; np],
                lost: [0; 4],
            };
            for i in 0..np {
                let a = -half_fov + 2.0 * half_fov * i as f64 / (np - 1) as f64;
                let d_s = DVec3::new(a.sin(), 0.0, a.cos());
                let d_w = q_true * d_s;
                let Some(hit) = tree.ray(pos, d_w, dist + 2.0 * radius) else {
                    out.lost[0] += 1;
                    continue;
                };
                let [ta, tb, tc] = tree.triangle(hit.face);
                let n = (tb - ta).cross(tc - ta).normalize_or_zero();
                if n.dot(d_w).abs() < cos_max {
                    out.lost[1] += 1;
                    continue;
                }
                let x_hit = pos + d_w * hit.t;
                if baseline > 0.0 {
                    let to_cam = camera - x_hit;
                    let side = if n.dot(to_cam) >= 0.0 { n } else { -n };
                    let o = x_hit + side * (1e-7 * dist);
                    if side.dot(-d_w) < 0.0 || tree.ray(o, camera - o, 1.0).is_some() {
                        out.lost[2] += 1;
                        continue;
                    }
                }
                if p.dropout > 0.0 && rng.uniform() < p.dropout {
                    out.lost[3] += 1;
                    continue;
                }
                let range = hit.t + rng.normal() * p.range_noise;
                let pt = to_f32(d_s * range);
                let world = dv(pos_f) + q_recv * dv(pt);
                out.points[i] = pt;
                out.valid[i] = true;
                out.error[i] = ((world - x_hit).dot(n)) as f32;
            }
            out
        })
        .collect();

    let mut scan = SimScan {
        sweep: Vec::with_capacity(n_s),
        timestamp_us: Vec::with_capacity(n_s),
        positions: Vec::with_capacity(n_s),
        quaternions: Vec::with_capacity(n_s),
        points: Vec::with_capacity(n_s * np),
        valid: Vec::with_capacity(n_s * np),
        error: Vec::with_capacity(n_s * np),
        points_per_stripe: np,
        sigma: 0.0,
        missed: 0,
        grazing: 0,
        occluded: 0,
        dropped: 0,
    };
    let gap_us = 500_000u64; // half a second between sweeps
    let (mut sum2, mut count) = (0.0f64, 0usize);
    for (g, st) in stripes.into_iter().enumerate() {
        let k = g / p.stripes_per_sweep;
        scan.sweep.push(k as u32);
        let t = (g as f64 / p.stripe_rate_hz * 1e6) as u64 + k as u64 * gap_us;
        scan.timestamp_us.push(t);
        scan.positions.push(st.pos);
        scan.quaternions.push(st.quat);
        for (e, v) in st.error.iter().zip(&st.valid) {
            if *v {
                sum2 += (*e as f64).powi(2);
                count += 1;
            }
        }
        scan.points.extend(st.points);
        scan.valid.extend(st.valid);
        scan.error.extend(st.error);
        scan.missed += st.lost[0];
        scan.grazing += st.lost[1];
        scan.occluded += st.lost[2];
        scan.dropped += st.lost[3];
    }
    scan.sigma = if count > 0 {
        (sum2 / count as f64).sqrt()
    } else {
        0.0
    };
    Ok(scan)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A UV sphere of `radius` at the origin, outward faces.
    pub(crate) fn sphere(radius: f64, rings: usize, segs: usize) -> TriMesh {
        let mut v = vec![[0.0f32, 0.0, radius as f32]];
        for r in 1..rings {
            let th = std::f64::consts::PI * r as f64 / rings as f64;
            for s in 0..segs {
                let ph = std::f64::consts::TAU * s as f64 / segs as f64;
                v.push(to_f32(
                    DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()) * radius,
                ));
            }
        }
        v.push([0.0, 0.0, -radius as f32]);
        let last = (v.len() - 1) as u32;
        let at = |r: usize, s: usize| (1 + (r - 1) * segs + s % segs) as u32;
        let mut f = vec![];
        for s in 0..segs {
            f.push([0, at(1, s), at(1, s + 1)]);
            f.push([last, at(rings - 1, s + 1), at(rings - 1, s)]);
        }
        for r in 1..rings - 1 {
            for s in 0..segs {
                f.push([at(r, s), at(r + 1, s), at(r + 1, s + 1)]);
                f.push([at(r, s), at(r + 1, s + 1), at(r, s + 1)]);
            }
        }
        TriMesh::new(v, f).unwrap()
    }

    #[test]
    fn noiseless_points_lie_on_the_surface_and_are_deterministic() {
        let m = sphere(1.0, 40, 80);
        let p = SimParams {
            sweeps: 6,
            stripes_per_sweep: 20,
            points_per_stripe: 64,
            ..Default::default()
        };
        let a = simulate(&m, &p).unwrap();
        assert_eq!(a.positions.len(), 120);
        assert_eq!(a.points.len(), 120 * 64);
        let n_valid = a.valid.iter().filter(|&&v| v).count();
        assert!(
            n_valid > 120 * 64 / 4,
            "{n_valid} {} {} {}",
            a.missed,
            a.grazing,
            a.occluded
        );
        assert_eq!(
            n_valid + a.missed + a.grazing + a.occluded + a.dropped,
            120 * 64
        );
        // f32 rounding only
        assert!(a.sigma < 1e-5, "{}", a.sigma);
        for s in 0..120 {
            let q = a.quaternions[s];
            let q = DQuat::from_xyzw(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64);
            for i in 0..64 {
                if a.valid[s * 64 + i] {
                    let w = dv(a.positions[s]) + q * dv(a.points[s * 64 + i]);
                    // a convex sphere mesh: inside the true sphere by at most the sagitta
                    assert!((w.length() - 1.0).abs() < 2e-3, "{}", w.length());
                }
            }
        }
        let b = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| simulate(&m, &p).unwrap());
        assert_eq!(a, b);
    }

    #[test]
    fn noise_sets_sigma_and_grazing_drops() {
        let m = sphere(1.0, 40, 80);
        let p = SimParams {
            sweeps: 6,
            stripes_per_sweep: 20,
            points_per_stripe: 64,
            range_noise: 0.01,
            max_incidence_deg: 60.0,
            dropout: 0.1,
            ..Default::default()
        };
        let a = simulate(&m, &p).unwrap();
        // range noise along rays at incidence ≤ 60°: σ between 0.5 and 1 × range noise
        assert!(a.sigma > 0.005 && a.sigma < 0.0105, "{}", a.sigma);
        assert!(a.grazing > 0 && a.dropped > 0);
        let v = a.valid.iter().filter(|&&v| v).count() as f64;
        let frac = a.dropped as f64 / (v + a.dropped as f64);
        assert!((frac - 0.1).abs() < 0.03, "{frac}");
    }

    #[test]
    fn concave_object_shows_occlusion() {
        // two spheres side by side: each hides part of the other from the camera
        let a = sphere(1.0, 20, 40);
        let mut v = a.vertices().to_vec();
        let mut f = a.faces().to_vec();
        let n = v.len() as u32;
        v.extend(a.vertices().iter().map(|p| [p[0] + 2.2, p[1], p[2]]));
        f.extend(a.faces().iter().map(|t| [t[0] + n, t[1] + n, t[2] + n]));
        let m = TriMesh::new(v, f).unwrap();
        let s = simulate(
            &m,
            &SimParams {
                sweeps: 8,
                stripes_per_sweep: 20,
                points_per_stripe: 64,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(s.occluded > 0);
    }

    #[test]
    fn bad_parameters_are_rejected() {
        let m = sphere(1.0, 8, 16);
        for p in [
            SimParams {
                dropout: 1.0,
                ..Default::default()
            },
            SimParams {
                range_noise: f64::NAN,
                ..Default::default()
            },
            SimParams {
                points_per_stripe: 5000,
                ..Default::default()
            },
        ] {
            assert!(matches!(simulate(&m, &p), Err(Error::Invalid { .. })));
        }
    }
}
