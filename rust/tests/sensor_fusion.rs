//! Sensor → patches → fusion (SPEC §4 → §3): a simulated hand-held scan of a closed
//! object, stitched per sweep and fused, lies within 2σ (rms) of the true surface,
//! where σ is the simulator's ground-truth error of the measured points.

use layeranim::fusion::Fusion;
use layeranim::mesh::{Attribute, TriMesh};
use layeranim::sensor::{simulate, stitch, SimParams, StitchParams, Stripes};
use layeranim::spatial::AabbTree;

fn torus(big: f64, small: f64, nu: usize, nv: usize) -> TriMesh {
    let mut v = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        let u = std::f64::consts::TAU * i as f64 / nu as f64;
        for j in 0..nv {
            let w = std::f64::consts::TAU * j as f64 / nv as f64;
            let r = big + small * w.cos();
            v.push([
                (r * u.cos()) as f32,
                (r * u.sin()) as f32,
                (small * w.sin()) as f32,
            ]);
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + j % nv) as u32;
    let mut f = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::new(v, f).unwrap()
}

#[test]
fn fused_simulated_scan_of_a_torus_is_within_two_sigma() {
    let mesh = torus(0.1, 0.035, 160, 80);
    assert!(mesh.signed_volume() > 0.0);
    let diag = mesh.diagonal();
    let p = SimParams {
        sweeps: 32,
        stripes_per_sweep: 40,
        points_per_stripe: 64,
        range_noise: 2e-4 * diag,
        position_noise: 5e-4 * diag,
        orientation_noise: 5e-4,
        seed: 7,
        ..Default::default()
    };
    let scan = simulate(&mesh, &p).unwrap();
    let sigma = scan.sigma;
    assert!(sigma > 1e-4, "noise dominates faceting: σ = {sigma}");
    let np = scan.points_per_stripe as u32;
    let h = 2e-3;
    let mut fusion = Fusion::new(h, Some((3.0 * sigma).max(2.0 * h)), 0.5).unwrap();
    let sps = p.stripes_per_sweep;
    let mut patches = 0;
    for k in 0..p.sweeps {
        let (a, b) = (k * sps, (k + 1) * sps);
        let offsets: Vec<u32> = (0..=sps as u32).map(|s| s * np).collect();
        let st = Stripes {
            positions: &scan.positions[a..b],
            quaternions: &scan.quaternions[a..b],
            offsets: &offsets,
            points: &scan.points[a * np as usize..b * np as usize],
            valid: &scan.valid[a * np as usize..b * np as usize],
        };
        let Ok(patch) = stitch(&st, StitchParams::default()) else {
            continue; // a sweep that missed the object
        };
        let m = &patch.mesh;
        if m.n_faces() == 0 {
            continue;
        }
        let conf = match m.attributes().get("confidence") {
            Some(Attribute::F32 { data, .. }) => data.clone(),
            _ => panic!("patch without confidence"),
        };
        fusion
            .integrate(m.vertices(), m.faces(), Some(sigma), Some(&conf))
            .unwrap();
        patches += 1;
    }
    assert!(patches >= 24, "{patches} patches");
    let fused = fusion.extract_mesh(0.0, 16, true).unwrap();
    let tree = AabbTree::build(mesh.vertices(), mesh.faces()).unwrap();
    let d2: Vec<f64> = fused
        .vertices()
        .iter()
        .map(|&v| {
            tree.closest_point(layeranim::math::dv(v))
                .map(|c| c.dist2)
                .unwrap_or(f64::INFINITY)
        })
        .collect();
    let rms = (d2.iter().sum::<f64>() / d2.len() as f64).sqrt();
    assert!(rms <= 2.0 * sigma, "fused rms {rms} > 2σ = {}", 2.0 * sigma);
    // and it is the object, not a fragment of it
    assert!(
        fused.area() > 0.8 * mesh.area(),
        "fused area {} vs true {}",
        fused.area(),
        mesh.area()
    );
    eprintln!(
        "σ = {sigma:.3e}, fused rms = {rms:.3e} ({:.2} σ), area {:.1} %, {} vertices",
        rms / sigma,
        100.0 * fused.area() / mesh.area(),
        fused.n_vertices()
    );
}
