//! Control-model deformers benchmark: joint-plane (SPEC §7), LBS and DQS on a capped
//! cylinder around a two-segment chain, one thread (per-core throughput) and all
//! threads, FK and joint frames included in every frame.
//! Run with `cargo bench --no-default-features --bench deform`.

use std::time::Instant;

use layeranim::deform::{Deformer, DualQuaternionSkinning, LinearBlendSkinning, SkinWeights};
use layeranim::mapping::SkeletonBinding;
use layeranim::math::DQuat;
use layeranim::skeleton::{Pose, Skeleton};
use layeranim::TriMesh;

fn cylinder(around: usize, along: usize) -> (TriMesh, Skeleton) {
    let r = 0.15;
    let mut v = Vec::new();
    let mut f = Vec::new();
    for k in 0..=along {
        let y = 2.0 * k as f64 / along as f64;
        for j in 0..around {
            let t = std::f64::consts::TAU * j as f64 / around as f64;
            v.push([(r * t.cos()) as f32, y as f32, (-r * t.sin()) as f32]);
        }
    }
    let m = around as u32;
    for k in 0..along as u32 {
        for j in 0..m {
            let a = k * m + j;
            let b = k * m + (j + 1) % m;
            f.push([a, b, b + m]);
            f.push([a, b + m, a + m]);
        }
    }
    let mesh = TriMesh::new(v, f).unwrap();
    let s = Skeleton::new(
        vec!["root".into(), "mid".into(), "end".into()],
        vec![None, Some(0), Some(1)],
        vec![[0.0; 3], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
        None,
    )
    .unwrap();
    (mesh, s)
}

fn pose(s: &Skeleton, t: f64) -> Pose {
    let mut r = Pose::rest(s).rotations().to_vec();
    r[1] = DQuat::from_rotation_z(1.2 * t.sin()).to_array();
    r[2] = DQuat::from_rotation_y(2.0 * t.cos()).to_array();
    Pose::new(r, [0.0; 3], None).unwrap()
}

/// CPU time of the calling thread in seconds (Linux `/proc/thread-self/schedstat`),
/// so the single-thread figure is per core even on a loaded machine.
fn thread_cpu() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    Some(s.split_whitespace().next()?.parse::<f64>().ok()? * 1e-9)
}

/// (best wall time, best CPU time of this thread) per frame.
fn per_frame(d: &dyn Deformer, s: &Skeleton, frames: usize) -> (f64, f64) {
    let mut out = vec![[0.0f32; 3]; d.n_vertices()];
    let (mut best, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
    for rep in 0..5 {
        let t0 = Instant::now();
        let c0 = thread_cpu().unwrap_or(f64::NAN);
        for f in 0..frames {
            let p = pose(s, (rep * frames + f) as f64 * 0.01);
            d.deform_into(&p, &mut out).unwrap();
        }
        best = best.min(t0.elapsed().as_secs_f64() / frames as f64);
        best_cpu = best_cpu.min((thread_cpu().unwrap_or(f64::NAN) - c0) / frames as f64);
        std::hint::black_box(&out);
    }
    (best, best_cpu)
}

fn main() {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    println!("| deformer | vertices | triangles | threads | per frame (wall) | vertices/s (wall) | per frame (CPU, 1 thread) | vertices/s per core |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for (around, along, frames) in [(16, 64, 2000), (64, 1600, 20)] {
        let (mesh, s) = cylinder(around, along);
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        let w = SkinWeights::from_binding(&b);
        let lbs = LinearBlendSkinning::new(mesh.vertices(), &s, w.clone()).unwrap();
        let dqs = DualQuaternionSkinning::new(mesh.vertices(), &s, w).unwrap();
        let ds: [(&str, &dyn Deformer); 3] = [("joint-plane", &b), ("LBS", &lbs), ("DQS", &dqs)];
        for (name, d) in ds {
            for threads in [1, 0] {
                let (t, cpu) = if threads == 1 {
                    one.install(|| per_frame(d, &s, frames))
                } else {
                    (per_frame(d, &s, frames).0, f64::NAN)
                };
                let n = mesh.n_vertices() as f64;
                let (cpu_t, cpu_rate) = if cpu.is_finite() {
                    (
                        format!("{:.1} µs", cpu * 1e6),
                        format!("{:.1} M", n / cpu / 1e6),
                    )
                } else {
                    ("".into(), "".into())
                };
                println!(
                    "| {name} | {} | {} | {} | {:.1} µs | {:.1} M | {cpu_t} | {cpu_rate} |",
                    mesh.n_vertices(),
                    mesh.n_faces(),
                    if threads == 1 {
                        "1".to_string()
                    } else {
                        rayon::current_num_threads().to_string()
                    },
                    t * 1e6,
                    n / t / 1e6
                );
            }
        }
    }
}
