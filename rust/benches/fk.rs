//! Skeleton kernels benchmark: FK of a 1,000-frame, 60-joint clip (whole clip,
//! parallel over frames, and per pose), and the joint frames of every frame.
//! Run with `cargo bench --no-default-features --bench fk`.

use std::time::Instant;

use layeranim::math::{DQuat, DVec3};
use layeranim::skeleton::{fk_clip, fk_into, Clip, JointPlanes, Skeleton, WorldPose};

fn best<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// A 60-joint body-like tree: a spine of 10 and five limbs of 10 hanging off it.
fn skeleton() -> Skeleton {
    let mut parents = vec![None];
    let mut offsets = vec![[0.0, 1.0, 0.0]];
    for i in 1..10 {
        parents.push(Some(i - 1));
        offsets.push([0.0, 0.1, 0.0]);
    }
    for limb in 0..5 {
        let start = parents.len();
        for k in 0..10 {
            parents.push(Some(if k == 0 { limb * 2 } else { start + k - 1 }));
            offsets.push([0.05 * (limb as f64 - 2.0), -0.08, 0.01 * k as f64]);
        }
    }
    let names = (0..parents.len()).map(|i| format!("j{i}")).collect();
    Skeleton::new(names, parents, offsets, None).unwrap()
}

fn main() {
    let s = skeleton();
    let (frames, n) = (1000, s.len());
    let mut rot = Vec::with_capacity(frames * n);
    for f in 0..frames {
        for j in 0..n {
            let axis = DVec3::new(1.0, (f as f64 * 0.01).sin(), j as f64 * 0.1).normalize();
            rot.push(DQuat::from_axis_angle(axis, 0.001 * (f * j) as f64).to_array());
        }
    }
    let roots = (0..frames).map(|f| [f as f64 * 0.01, 1.0, 0.0]).collect();
    let clip = Clip::new(n, rot, roots, None).unwrap();
    let planes = JointPlanes::new(&s);
    let threads = rayon::current_num_threads();
    let t_clip = best(20, || fk_clip(&s, &clip).unwrap());
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let t_clip1 = single.install(|| best(20, || fk_clip(&s, &clip).unwrap()));
    let mut w = WorldPose::default();
    let poses: Vec<_> = (0..frames).map(|f| clip.pose(f)).collect();
    let t_pose = best(20, || {
        for p in &poses {
            fk_into(&s, p, &mut w).unwrap();
        }
    });
    let cw = fk_clip(&s, &clip).unwrap();
    let t_frames = best(20, || planes.clip(&cw).unwrap());
    println!("| kernel | frames × joints | best of 20 | per frame |");
    println!("|---|---|---:|---:|");
    for (name, t) in [
        (format!("fk_clip ({threads} threads)"), t_clip),
        ("fk_clip (1 thread)".to_string(), t_clip1),
        ("fk_into per pose (1 thread)".to_string(), t_pose),
        (
            format!("joint frames of the clip ({threads} threads)"),
            t_frames,
        ),
    ] {
        println!(
            "| {name} | {frames} × {n} | {:.3} ms | {:.2} µs |",
            t * 1e3,
            t * 1e6 / frames as f64
        );
    }
}
