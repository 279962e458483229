//! Surface binding benchmark (SPEC §2.2–2.3): bind a 1M-vertex high-res torus onto a
//! 2,048-triangle control torus, then deform it per frame (eq. 11), against a plain
//! loop of eq. 11 and the machine's copy bandwidth measured in the same run.
//! Run with `cargo bench --no-default-features --bench mapping`.

use std::time::Instant;

use layeranim::deform::{DeformScratch, SurfaceBinding};
use layeranim::mapping::MapOptions;
use layeranim::mesh::vertex_normals;
use layeranim::TriMesh;
use rayon::prelude::*;

/// A torus grid `nu × nv` (major radius 1, minor 0.35), optionally bumpy.
fn torus(nu: usize, nv: usize, bumps: f64) -> TriMesh {
    let mut v = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            let (u, w) = (
                i as f64 / nu as f64 * std::f64::consts::TAU,
                j as f64 / nv as f64 * std::f64::consts::TAU,
            );
            let r = 0.35 * (1.0 + bumps * (7.0 * u).sin() * (5.0 * w).cos());
            let rr = 1.0 + r * w.cos();
            v.push([
                (rr * u.cos()) as f32,
                (r * w.sin()) as f32,
                (rr * u.sin()) as f32,
            ]);
        }
    }
    let mut f = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            let a = (i * nv + j) as u32;
            let b = (((i + 1) % nu) * nv + j) as u32;
            let c = (((i + 1) % nu) * nv + (j + 1) % nv) as u32;
            let d = (i * nv + (j + 1) % nv) as u32;
            f.push([a, d, c]);
            f.push([a, c, b]);
        }
    }
    TriMesh::new(v, f).unwrap()
}

/// CPU seconds (user + system) this process has used, from /proc (Linux; 0 elsewhere).
/// The machine may be shared: CPU time divided by the threads shows what idle cores
/// would give when the wall clock is inflated by other load.
fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // fields after the ")" of the command name: state is field 3; utime 14, stime 15
    let rest = s.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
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
    let threads = rayon::current_num_threads();
    let control = torus(32, 32, 0.0);
    let high = torus(1000, 1000, 0.04);
    let n = high.n_vertices();
    println!(
        "control: {} triangles; high-res: {} vertices; {} threads\n",
        control.n_faces(),
        n,
        threads
    );
    println!("| step | time (best of 3) | throughput |");
    println!("|---|---:|---:|");
    let opts = MapOptions::default();
    if std::env::args().any(|a| a == "--bind-once") {
        // for profilers: one bind and nothing else
        let b = SurfaceBinding::bind(high.vertices(), &control, &opts).unwrap();
        println!("fallback {}", b.report().fallback);
        return;
    }
    let c0 = cpu_seconds();
    let t = best(3, || {
        SurfaceBinding::bind(high.vertices(), &control, &opts).unwrap()
    });
    let cpu = (cpu_seconds() - c0) / 3.0;
    let b = SurfaceBinding::bind(high.vertices(), &control, &opts).unwrap();
    println!(
        "| bind (SPEC §2.2) | {:.3} s (CPU {:.2} s, i.e. {:.3} s on {} idle cores) | {:.2} M vertices/s |",
        t,
        cpu,
        cpu / threads as f64,
        threads,
        n as f64 / t / 1e6
    );
    let rep = b.report();
    eprintln!(
        "bind report: inside {} fallback {} window grown {} max|d| {:.4}",
        rep.inside, rep.fallback, rep.window_grown, rep.max_abs_d
    );

    // a deformed control mesh
    let moved: Vec<[f32; 3]> = control
        .vertices()
        .iter()
        .map(|p| [p[0] * 1.1, p[1] + 0.1 * p[0] * p[0], p[2] * 0.9])
        .collect();
    let mut out = vec![[0.0f32; 3]; n];
    let mut scratch = DeformScratch::default();
    let c0 = cpu_seconds();
    let t = best(100, || {
        b.deform_into(&moved, &mut scratch, &mut out).unwrap()
    });
    let cpu = (cpu_seconds() - c0) / 100.0;
    let deform_rate = n as f64 / t;
    println!(
        "| deform_into (eq. 11, incl. control normals) | {:.2} ms (CPU {:.2} ms: {:.0} M vertices/s on {} idle cores) | {:.0} M vertices/s |",
        t * 1e3,
        cpu * 1e3,
        n as f64 / (cpu / threads as f64) / 1e6,
        threads,
        deform_rate / 1e6
    );

    // a plain compiled loop of eq. 11: gather V', N' through the control faces
    let (normals, _) = vertex_normals(&moved, control.faces());
    let faces = control.faces();
    let binds = b.binds();
    let t = best(20, || {
        out.par_iter_mut().zip(binds.par_iter()).for_each(|(o, r)| {
            let f = faces[r.face as usize];
            let g = 1.0 - r.alpha - r.beta;
            for k in 0..3 {
                let (a, bb, c) = (f[0] as usize, f[1] as usize, f[2] as usize);
                o[k] = r.alpha * (moved[a][k] + r.d * normals[a][k])
                    + r.beta * (moved[bb][k] + r.d * normals[bb][k])
                    + g * (moved[c][k] + r.d * normals[c][k]);
            }
        })
    });
    println!(
        "| plain loop of eq. 11 (gather through faces) | {:.2} ms | {:.0} M vertices/s |",
        t * 1e3,
        n as f64 / t / 1e6
    );

    // roofline: copy bandwidth (read + write) over a buffer far larger than the caches
    let src = vec![1.0f32; 64 << 20];
    let mut dst = vec![0.0f32; 64 << 20];
    let t = best(5, || {
        dst.par_chunks_mut(1 << 16)
            .zip(src.par_chunks(1 << 16))
            .for_each(|(d, s)| d.copy_from_slice(s))
    });
    let bw = 2.0 * (src.len() * 4) as f64 / t; // bytes read + written per second
    let bytes_per_vertex = (SurfaceBinding::bytes_per_vertex() + 12) as f64;
    let roof = bw / bytes_per_vertex;
    println!(
        "| copy bandwidth (read + write) | {:.1} GB/s | roofline {:.0} M vertices/s at {} B/vertex |",
        bw / 1e9,
        roof / 1e6,
        bytes_per_vertex
    );
    println!(
        "\ndeform_into reaches {:.0}% of the copy roofline; bind data {} bytes/vertex",
        100.0 * deform_rate / roof,
        SurfaceBinding::bytes_per_vertex()
    );
}
