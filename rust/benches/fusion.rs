//! Fusion kernels: integration throughput (patch triangles/s), sparse Marching Cubes
//! throughput (output triangles/s) and bytes per stored voxel, on simulated pinhole
//! views of a sphere of diameter 1 (σ = 0.5 % of its size, voxels at 1/256 of it —
//! the setting of the issue). `cargo bench --no-default-features --bench fusion`.

use std::time::Instant;

use layeranim::fusion::{Fusion, PatchIn};
use layeranim::math::DVec3;
use layeranim::sensor::rng::splitmix64;
use layeranim::simplify::decimate;

/// A `w × h` pinhole range view of the sphere (centre 0, radius r) from `eye`, with
/// Gaussian noise σ along the ray (Box–Muller on a splitmix stream).
fn view(eye: DVec3, r: f64, w: usize, h: usize, sigma: f64, seed: u64) -> View {
    let fwd = (-eye).normalize();
    let right = fwd.any_orthonormal_vector();
    let up = right.cross(fwd);
    let f = 1.2 * w as f64 / 2.0 / (r / eye.length()).asin().tan() / 1.25;
    let mut s = seed;
    let mut rnd = || (splitmix64(&mut s) >> 11) as f64 / (1u64 << 53) as f64;
    let mut idx = vec![u32::MAX; w * h];
    let mut pts = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let d = (fwd * f
                + right * (x as f64 + 0.5 - w as f64 / 2.0)
                + up * (y as f64 + 0.5 - h as f64 / 2.0))
                .normalize();
            let b = eye.dot(d);
            let c = eye.length_squared() - r * r;
            let disc = b * b - c;
            if disc <= 0.0 {
                continue;
            }
            let t = -b - disc.sqrt();
            let g = (-2.0 * rnd().max(1e-300).ln()).sqrt() * (std::f64::consts::TAU * rnd()).cos();
            let p = eye + d * (t + sigma * g);
            idx[y * w + x] = pts.len() as u32;
            pts.push([p.x as f32, p.y as f32, p.z as f32]);
        }
    }
    let mut faces = Vec::new();
    let at = |x: usize, y: usize| idx[y * w + x];
    for y in 0..h - 1 {
        for x in 0..w - 1 {
            let (a, b, c, d) = (at(x, y), at(x + 1, y), at(x + 1, y + 1), at(x, y + 1));
            // counter-clockwise as seen from the eye
            if a != u32::MAX && c != u32::MAX && b != u32::MAX {
                faces.push([a, c, b]);
            }
            if a != u32::MAX && d != u32::MAX && c != u32::MAX {
                faces.push([a, d, c]);
            }
        }
    }
    (pts, faces)
}

/// One view: its points and triangles.
type View = (Vec<[f32; 3]>, Vec<[u32; 3]>);

/// The views as `integrate_many`'s input.
fn patch_ins(patches: &[View], sigma: f64) -> Vec<PatchIn<'_>> {
    patches
        .iter()
        .map(|(v, f)| PatchIn {
            vertices: v,
            faces: f,
            sigma: Some(sigma),
            confidence: None,
        })
        .collect()
}

fn main() {
    // `-- --views N`: integrate only the first N views, once (with integrate_many),
    // print the time, and stop (for A/B timings, and for instruction counts:
    // `RAYON_NUM_THREADS=1 valgrind --tool=callgrind …`)
    let args: Vec<String> = std::env::args().collect();
    let only = args
        .iter()
        .position(|a| a == "--views")
        .and_then(|i| args.get(i + 1))
        .map(|n| n.parse::<usize>().expect("--views takes a count"));
    let (size, views) = (1.0, 20);
    let sigma = 0.005 * size;
    let h = size / 256.0;
    let patches: Vec<_> = (0..views)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / views as f64;
            let phi = std::f64::consts::PI * (1.0 + 5f64.sqrt()) * i as f64;
            let rr = (1.0 - z * z).sqrt();
            let eye = DVec3::new(rr * phi.cos(), rr * phi.sin(), z) * 1.5;
            view(eye, 0.5 * size, 320, 240, sigma, i as u64)
        })
        .collect();
    if let Some(n) = only {
        let ins = patch_ins(&patches[..n.min(views)], sigma);
        let tris: usize = patches[..n.min(views)].iter().map(|p| p.1.len()).sum();
        let mut vol = Fusion::new(h, None, 0.5).unwrap();
        let t0 = Instant::now();
        for r in vol.integrate_many(&ins) {
            r.unwrap();
        }
        let t = t0.elapsed().as_secs_f64();
        println!(
            "{} views, {tris} triangles integrated in {t:.3} s ({:.2} M tri/s); {} voxels observed",
            ins.len(),
            tris as f64 / t / 1e6,
            vol.stats().grid.observed_voxels
        );
        return;
    }
    let tris: usize = patches.iter().map(|p| p.1.len()).sum();
    let mut vol = Fusion::new(h, None, 0.5).unwrap();
    let t0 = Instant::now();
    for (v, f) in &patches {
        vol.integrate(v, f, Some(sigma), None).unwrap();
    }
    let tone = t0.elapsed().as_secs_f64();
    let ins = patch_ins(&patches, sigma);
    let mut vol = Fusion::new(h, None, 0.5).unwrap();
    let t0 = Instant::now();
    for r in vol.integrate_many(&ins) {
        r.unwrap();
    }
    let ti = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let all = vol.extract_mesh(0.0, 0, true).unwrap();
    let te = t1.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let mesh = vol.extract_mesh(0.0, 16, true).unwrap();
    let tf = t1.elapsed().as_secs_f64();
    let st = vol.stats();
    let rms = (mesh
        .vertices()
        .iter()
        .map(|p| (layeranim::math::dv(*p).length() - 0.5 * size).powi(2))
        .sum::<f64>()
        / mesh.n_vertices() as f64)
        .sqrt();
    let t2 = Instant::now();
    let (dec, _) = decimate(&mesh, Some(2000), None).unwrap();
    let td = t2.elapsed().as_secs_f64();
    println!("| step | time | throughput |");
    println!("|---|---:|---:|");
    println!(
        "| integrate {views} views, {tris} triangles, one by one | {tone:.3} s | {:.2} M tri/s |",
        tris as f64 / tone / 1e6
    );
    println!(
        "| integrate_many, the same | {ti:.3} s | {:.2} M tri/s |",
        tris as f64 / ti / 1e6
    );
    println!(
        "| sparse MC, {} triangles | {te:.3} s | {:.2} M tri/s |",
        all.n_faces(),
        all.n_faces() as f64 / te / 1e6
    );
    println!(
        "| sparse MC + drop pieces < 16 faces ({} faces dropped) | {tf:.3} s | |",
        all.n_faces() - mesh.n_faces()
    );
    println!("| decimate to {} faces | {td:.3} s | |", dec.n_faces());
    println!(
        "grid: {} blocks, {} voxels, {:.1} MiB, {:.2} bytes/voxel; rms error {:.3} σ",
        st.grid.blocks,
        st.grid.voxels,
        st.grid.bytes as f64 / 1048576.0,
        st.grid.bytes as f64 / st.grid.voxels as f64,
        rms / sigma
    );
}
