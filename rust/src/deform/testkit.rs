//! Test fixtures shared by the deformer tests: a capped cylinder around a two-segment
//! chain, its poses, and the quality figures of SPEC §7.

use crate::math::{dv, DQuat, DVec3};
use crate::mesh::TriMesh;
use crate::skeleton::{fk, Pose, Skeleton};

/// Cylinder radius.
pub const R: f64 = 0.15;
/// Vertices around a ring.
pub const AROUND: usize = 32;
/// Ring intervals along the length 2 (rings `0..=ALONG`).
pub const ALONG: usize = 80;

/// Capped cylinder of radius [`R`] along +y from 0 to 2 around joints 0 → 1 → 2 at
/// y = 0, 1, 2. Vertex `k·AROUND + j` is ring `k` (y = 2k/ALONG), angle `2πj/AROUND`
/// from +x towards −z; the two cap centres come last.
pub fn cylinder_chain() -> (TriMesh, Skeleton) {
    let mut v = Vec::new();
    let mut f = Vec::new();
    for k in 0..=ALONG {
        let y = 2.0 * k as f64 / ALONG as f64;
        for j in 0..AROUND {
            let t = std::f64::consts::TAU * j as f64 / AROUND as f64;
            v.push([(R * t.cos()) as f32, y as f32, (-R * t.sin()) as f32]);
        }
    }
    let m = AROUND as u32;
    for k in 0..ALONG as u32 {
        for j in 0..m {
            let a = k * m + j;
            let b = k * m + (j + 1) % m;
            // outward: rings go +y, angle runs from +x towards −z
            f.push([a, b, b + m]);
            f.push([a, b + m, a + m]);
        }
    }
    let c0 = v.len() as u32;
    v.push([0.0, 0.0, 0.0]);
    let c1 = v.len() as u32;
    v.push([0.0, 2.0, 0.0]);
    let top = ALONG as u32 * m;
    for j in 0..m {
        let jn = (j + 1) % m;
        f.push([c0, jn, j]);
        f.push([c1, top + j, top + jn]);
    }
    let mesh = TriMesh::new(v, f).unwrap();
    assert!(mesh.signed_volume() > 0.0, "outward faces");
    let s = Skeleton::new(
        vec!["root".into(), "mid".into(), "end".into()],
        vec![None, Some(0), Some(1)],
        vec![[0.0; 3], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
        None,
    )
    .unwrap();
    (mesh, s)
}

fn pose(s: &Skeleton, bend: f64, twist: f64) -> Pose {
    let mut r = Pose::rest(s).rotations().to_vec();
    r[1] = DQuat::from_rotation_z(bend).to_array();
    r[2] = DQuat::from_rotation_y(twist).to_array();
    Pose::new(r, [0.0; 3], None).unwrap()
}

/// Bend the middle joint by `a` radians about z.
pub fn bend_pose(s: &Skeleton, a: f64) -> Pose {
    pose(s, a, 0.0)
}

/// Twist the end joint by `phi` about its bone (y).
pub fn twist_pose(s: &Skeleton, phi: f64) -> Pose {
    pose(s, 0.0, phi)
}

/// Both.
pub fn bend_twist_pose(s: &Skeleton, a: f64, phi: f64) -> Pose {
    pose(s, a, phi)
}

/// Distance between stored points.
pub fn dist(a: [f32; 3], b: [f32; 3]) -> f64 {
    (dv(a) - dv(b)).length()
}

fn polyline_distance(p: DVec3, joints: &[[f64; 3]]) -> f64 {
    let mut best = f64::INFINITY;
    for w in joints.windows(2) {
        let a = DVec3::from_array(w[0]);
        let d = DVec3::from_array(w[1]) - a;
        let l = ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0);
        best = best.min((p - a - l * d).length());
    }
    best
}

/// Quality figures of a deformed cylinder (SPEC §7).
#[derive(Debug)]
pub struct Quality {
    /// largest (distance to the skeleton) / (rest distance)
    pub bulge: f64,
    /// largest edge length / rest length
    pub stretch: f64,
    /// smallest distance to the skeleton of the rings at joints 1 and 2, over R
    pub min_ring_radius: f64,
    /// smallest / largest ring cross-section area over rest
    pub min_area: f64,
    /// largest ring area ratio
    pub max_area: f64,
    /// largest deviation (radians) of the ring turn from `φ·(y − 1)` on segment 1 → 2
    /// (meaningful for twist poses)
    pub twist_error: f64,
}

/// Measure `out` (deformed `mesh` for `pose` of `s`).
pub fn quality(mesh: &TriMesh, s: &Skeleton, pose: &Pose, out: &[[f32; 3]]) -> Quality {
    let rest_j = fk(s, &Pose::rest(s)).unwrap().positions;
    let pj = fk(s, pose).unwrap().positions;
    let rv = mesh.vertices();
    let mut bulge: f64 = 0.0;
    for (p, r) in out.iter().zip(rv) {
        let d0 = polyline_distance(dv(*r), &rest_j);
        if d0 > 0.5 * R {
            bulge = bulge.max(polyline_distance(dv(*p), &pj) / d0);
        }
    }
    let mut stretch: f64 = 0.0;
    for f in mesh.faces() {
        for e in 0..3 {
            let (a, b) = (f[e] as usize, f[(e + 1) % 3] as usize);
            stretch = stretch.max(dist(out[a], out[b]) / dist(rv[a], rv[b]));
        }
    }
    let ring = |k: usize| (k * AROUND..(k + 1) * AROUND).collect::<Vec<_>>();
    let mut min_ring_radius = f64::INFINITY;
    for k in [ALONG / 2, ALONG] {
        for v in ring(k) {
            min_ring_radius = min_ring_radius.min(polyline_distance(dv(out[v]), &pj) / R);
        }
    }
    let area = |pts: &[DVec3]| {
        let c = pts.iter().copied().sum::<DVec3>() / pts.len() as f64;
        let mut a = DVec3::ZERO;
        for i in 0..pts.len() {
            a += (pts[i] - c).cross(pts[(i + 1) % pts.len()] - c);
        }
        0.5 * a.length()
    };
    let (mut min_area, mut max_area) = (f64::INFINITY, 0.0f64);
    for k in 0..=ALONG {
        let r: Vec<DVec3> = ring(k).iter().map(|&v| dv(rv[v])).collect();
        let d: Vec<DVec3> = ring(k).iter().map(|&v| dv(out[v])).collect();
        let ratio = area(&d) / area(&r);
        min_area = min_area.min(ratio);
        max_area = max_area.max(ratio);
    }
    // twist of vertex j = 0 of each ring of segment 1 → 2, about +y
    let rot = pose.rotations()[2];
    let q = DQuat::from_xyzw(rot[0], rot[1], rot[2], rot[3]);
    let phi = 2.0 * q.y.atan2(q.w);
    let mut twist_error: f64 = 0.0;
    let mut prev = 0.0;
    for k in ALONG / 2..=ALONG {
        let p = dv(out[k * AROUND]);
        let raw = (-p.z).atan2(p.x);
        let mut a = raw;
        while a - prev > std::f64::consts::PI {
            a -= std::f64::consts::TAU;
        }
        while a - prev < -std::f64::consts::PI {
            a += std::f64::consts::TAU;
        }
        prev = a;
        let y = 2.0 * k as f64 / ALONG as f64;
        twist_error = twist_error.max((a - phi * (y - 1.0)).abs());
    }
    Quality {
        bulge,
        stretch,
        min_ring_radius,
        min_area,
        max_area,
        twist_error,
    }
}
