//! Mesh kernels benchmark: vertex normals and topology on a large synthetic grid.
//! Run with `cargo bench --no-default-features --bench mesh`.

use std::time::Instant;

use layeranim::mesh::{vertex_normals, Topology};

fn grid(n: usize) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut v = Vec::with_capacity(n * n);
    let mut f = Vec::with_capacity(2 * n * n);
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (i as f32 / n as f32, j as f32 / n as f32);
            v.push([x, y, (x * 9.0).sin() * (y * 7.0).cos() * 0.05]);
        }
    }
    for i in 0..n - 1 {
        for j in 0..n - 1 {
            let a = (i * n + j) as u32;
            let n = n as u32;
            f.push([a, a + n, a + 1]);
            f.push([a + 1, a + n, a + n + 1]);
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
    let (v, f) = grid(1000);
    println!("| kernel | vertices | faces | best of 5 | throughput |");
    println!("|---|---:|---:|---:|---:|");
    let t = best(5, || vertex_normals(&v, &f));
    println!(
        "| vertex normals (eq. 1) | {} | {} | {:.1} ms | {:.0} M vertices/s |",
        v.len(),
        f.len(),
        t * 1e3,
        v.len() as f64 / t / 1e6
    );
    let t = best(5, || Topology::new(v.len(), &f));
    println!(
        "| topology | {} | {} | {:.1} ms | {:.0} M faces/s |",
        v.len(),
        f.len(),
        t * 1e3,
        f.len() as f64 / t / 1e6
    );
}
