//! Renderer benchmark: a 100k-vertex bumpy sphere rendered at several sizes, and the
//! per-frame cost of a 36-frame contact sheet. Run with
//! `cargo bench --no-default-features --bench render`.

use std::time::Instant;

use layeranim::mesh::vertex_normals;
use layeranim::render::{render, Camera, Colors, Projection, RenderOptions, Scene, Shading, View};

fn sphere(rings: usize) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut v = Vec::new();
    let mut f = Vec::new();
    let m = 2 * rings;
    for i in 0..=rings {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..m {
            let ph = std::f32::consts::PI * j as f32 / rings as f32;
            let r = 1.0 + 0.05 * (7.0 * th).sin() * (9.0 * ph).cos();
            v.push([
                r * th.sin() * ph.cos(),
                r * th.cos(),
                r * th.sin() * ph.sin(),
            ]);
        }
    }
    let m = m as u32;
    for i in 0..rings as u32 {
        for j in 0..m {
            let (a, b) = (i * m + j, i * m + (j + 1) % m);
            f.push([a, b + m, a + m]);
            f.push([a, b, b + m]);
        }
    }
    (v, f)
}

fn best<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let (v, f) = sphere(224);
    let (n, _) = vertex_normals(&v, &f);
    let colors = Colors::None;
    let scene = Scene {
        vertices: &v,
        faces: &f,
        normals: Some(&n),
        uvs: None,
        colors: &colors,
        texture: None,
        overlay: None,
    };
    println!(
        "Renderer on a bumpy sphere: {} vertices, {} triangles, {} threads\n",
        v.len(),
        f.len(),
        rayon::current_num_threads()
    );
    println!("| picture | shading | supersample | best of 5 | pictures/s |");
    println!("|---|---|---:|---:|---:|");
    for &(w, h, ss, shading) in &[
        (320, 240, 1, Shading::Smooth),
        (320, 240, 2, Shading::Smooth),
        (640, 480, 2, Shading::Smooth),
        (640, 480, 2, Shading::Unlit),
        (1024, 1024, 2, Shading::Smooth),
    ] {
        let cam = Camera::fit(
            [-1.1; 3],
            [1.1; 3],
            View::named("front").unwrap(),
            Projection::Orthographic,
            w,
            h,
            0.05,
        )
        .unwrap();
        let opts = RenderOptions {
            shading,
            supersample: ss,
            ..RenderOptions::new(w, h, cam)
        };
        let t = best(5, || render(&scene, &opts).unwrap());
        println!(
            "| {w}×{h} | {shading:?} | {ss} | {:.1} ms | {:.1} |",
            t * 1e3,
            1.0 / t
        );
    }
}
