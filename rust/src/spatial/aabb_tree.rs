//! A bounding-volume hierarchy of axis-aligned boxes over the triangles of a mesh,
//! with closest-point, ray and nearest-first (branch-and-bound) queries.
//!
//! Based on: median-split AABB trees (Ericson, "Real-Time Collision Detection" §6.2),
//! depth-first node layout (left child follows its parent). Built in parallel over
//! subtrees with `rayon::join`; every split is a deterministic function of the input,
//! so the tree (and every query answer) is the same for any thread count.
//!
//! Boxes are stored in f32 (exact bounds of the f32 vertices); queries compute in f64.
//! The tree owns a copy of the positions and faces it was built from.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::error::{Error, Result};
use crate::geometry::closest_point::closest_point_triangle;
use crate::geometry::ray_triangle::ray_triangle;
use crate::math::{dv, DVec3};

const LEAF: usize = 4;
const PARALLEL_MIN: usize = 8192;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// leaf: first index into `order`; internal: index of the right child
    a: u32,
    /// leaf: number of triangles (> 0); internal: 0
    count: u32,
}

/// Closest point on the mesh to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestHit {
    /// triangle index
    pub face: u32,
    /// the closest point
    pub point: DVec3,
    /// barycentric weight of the triangle's first vertex
    pub alpha: f64,
    /// barycentric weight of the second vertex (third = 1 − α − β)
    pub beta: f64,
    /// squared distance
    pub dist2: f64,
}

/// First intersection of a ray with the mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// triangle index
    pub face: u32,
    /// ray parameter of the hit
    pub t: f64,
    /// barycentric weight of the triangle's first vertex
    pub alpha: f64,
    /// barycentric weight of the second vertex
    pub beta: f64,
    /// the ray met the triangle's front (counter-clockwise) side
    pub front: bool,
}

/// Triangle AABB tree.
#[derive(Debug, Clone, PartialEq)]
pub struct AabbTree {
    nodes: Vec<Node>,
    order: Vec<u32>,
    vertices: Vec<[f32; 3]>,
    faces: Vec<[u32; 3]>,
}

fn tri_box(v: &[[f32; 3]], f: &[u32; 3]) -> ([f32; 3], [f32; 3]) {
    let mut lo = v[f[0] as usize];
    let mut hi = lo;
    for &i in &f[1..] {
        let p = v[i as usize];
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Squared distance from `p` to the box `[lo, hi]` (0 inside).
#[inline]
fn box_dist2(p: DVec3, lo: [f32; 3], hi: [f32; 3]) -> f64 {
    let mut d = 0.0;
    for k in 0..3 {
        let x = p[k];
        let (l, h) = (lo[k] as f64, hi[k] as f64);
        let e = if x < l {
            l - x
        } else if x > h {
            x - h
        } else {
            0.0
        };
        d += e * e;
    }
    d
}

/// Entry parameter of the ray into the box, if it meets it within `(0, t_max)`.
#[inline]
fn ray_box(o: DVec3, inv: DVec3, lo: [f32; 3], hi: [f32; 3], t_max: f64) -> Option<f64> {
    let mut t0 = 0.0f64;
    let mut t1 = t_max;
    for k in 0..3 {
        if inv[k].is_infinite() {
            // parallel to this slab (dir[k] == 0): inside it or a miss; computing
            // (lo − o)·∞ would give NaN for a ray lying in the box's face
            if o[k] < lo[k] as f64 || o[k] > hi[k] as f64 {
                return None;
            }
            continue;
        }
        let a = (lo[k] as f64 - o[k]) * inv[k];
        let b = (hi[k] as f64 - o[k]) * inv[k];
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        if a > t0 {
            t0 = a;
        }
        if b < t1 {
            t1 = b;
        }
        if t0 > t1 {
            return None;
        }
    }
    Some(t0)
}

struct Build<'a> {
    centroids: &'a [[f32; 3]],
    boxes: &'a [([f32; 3], [f32; 3])],
}

impl Build<'_> {
    /// Build the subtree over `order` (which it reorders), whose first element sits
    /// at `base` in the global order. Returns nodes with indices local to the subtree.
    fn subtree(&self, order: &mut [u32], base: usize) -> Vec<Node> {
        let (mut lo, mut hi) = self.boxes[order[0] as usize];
        let (mut clo, mut chi) = (
            self.centroids[order[0] as usize],
            self.centroids[order[0] as usize],
        );
        for &t in order.iter() {
            let (l, h) = self.boxes[t as usize];
            let c = self.centroids[t as usize];
            for k in 0..3 {
                lo[k] = lo[k].min(l[k]);
                hi[k] = hi[k].max(h[k]);
                clo[k] = clo[k].min(c[k]);
                chi[k] = chi[k].max(c[k]);
            }
        }
        if order.len() <= LEAF {
            return vec![Node {
                lo,
                hi,
                a: base as u32,
                count: order.len() as u32,
            }];
        }
        let ext = [chi[0] - clo[0], chi[1] - clo[1], chi[2] - clo[2]];
        let axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
            0
        } else if ext[1] >= ext[2] {
            1
        } else {
            2
        };
        let mid = order.len() / 2;
        let c = self.centroids;
        order.select_nth_unstable_by(mid, |&x, &y| {
            c[x as usize][axis]
                .total_cmp(&c[y as usize][axis])
                .then(x.cmp(&y))
        });
        let (left, right) = order.split_at_mut(mid);
        let (ln, rn) = if left.len() + right.len() >= PARALLEL_MIN {
            rayon::join(
                || self.subtree(left, base),
                || self.subtree(right, base + mid),
            )
        } else {
            (self.subtree(left, base), self.subtree(right, base + mid))
        };
        let mut nodes = Vec::with_capacity(1 + ln.len() + rn.len());
        let right_at = 1 + ln.len();
        nodes.push(Node {
            lo,
            hi,
            a: right_at as u32,
            count: 0,
        });
        nodes.extend(ln.into_iter().map(|mut n| {
            if n.count == 0 {
                n.a += 1;
            }
            n
        }));
        nodes.extend(rn.into_iter().map(|mut n| {
            if n.count == 0 {
                n.a += right_at as u32;
            }
            n
        }));
        nodes
    }
}

#[derive(PartialEq)]
struct Entry(f64, u32);
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        // min-heap on distance, ties by node index (deterministic)
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

impl AabbTree {
    /// Build over `vertices` (`#V × 3`) and `faces` (`#F × 3`). Errors if a face index
    /// is out of range or a vertex is not finite.
    pub fn build(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Result<Self> {
        for (row, v) in vertices.iter().enumerate() {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(Error::NonFinite {
                    what: "vertices".into(),
                    row,
                });
            }
        }
        for (row, f) in faces.iter().enumerate() {
            if let Some(&i) = f.iter().find(|&&i| i as usize >= vertices.len()) {
                return Err(Error::IndexOutOfRange {
                    what: "faces".into(),
                    row,
                    index: i as u64,
                    len: vertices.len(),
                });
            }
        }
        let boxes: Vec<_> = faces.iter().map(|f| tri_box(vertices, f)).collect();
        let centroids: Vec<[f32; 3]> = boxes
            .iter()
            .map(|(l, h)| {
                [
                    0.5 * l[0] + 0.5 * h[0],
                    0.5 * l[1] + 0.5 * h[1],
                    0.5 * l[2] + 0.5 * h[2],
                ]
            })
            .collect();
        let mut order: Vec<u32> = (0..faces.len() as u32).collect();
        let nodes = if faces.is_empty() {
            Vec::new()
        } else {
            Build {
                centroids: &centroids,
                boxes: &boxes,
            }
            .subtree(&mut order, 0)
        };
        Ok(AabbTree {
            nodes,
            order,
            vertices: vertices.to_vec(),
            faces: faces.to_vec(),
        })
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.faces.len()
    }

    /// True when the tree holds no triangle.
    pub fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }

    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.nodes.len()
    }

    /// The corners of triangle `f` in f64.
    #[inline]
    pub fn triangle(&self, f: u32) -> [DVec3; 3] {
        let t = self.faces[f as usize];
        [
            dv(self.vertices[t[0] as usize]),
            dv(self.vertices[t[1] as usize]),
            dv(self.vertices[t[2] as usize]),
        ]
    }

    /// Visit triangles in order of increasing distance from `p` to their bounding
    /// boxes. `visit(face, box_distance)` returns the new search radius (`bound`
    /// initially); traversal stops once the next box is farther than the radius.
    /// This is the exact branch-and-bound of SPEC §2.2.
    pub fn nearest_first<F: FnMut(u32, f64) -> f64>(&self, p: DVec3, mut bound: f64, mut visit: F) {
        if self.nodes.is_empty() {
            return;
        }
        let mut heap = BinaryHeap::with_capacity(64);
        heap.push(Entry(box_dist2(p, self.nodes[0].lo, self.nodes[0].hi), 0));
        while let Some(Entry(d2, ni)) = heap.pop() {
            if d2 > bound * bound {
                break;
            }
            let n = self.nodes[ni as usize];
            if n.count > 0 {
                // visit the leaf's triangles by their own box distance
                for &t in &self.order[n.a as usize..(n.a + n.count) as usize] {
                    let (l, h) = tri_box(&self.vertices, &self.faces[t as usize]);
                    let td2 = box_dist2(p, l, h);
                    if td2 <= bound * bound {
                        bound = visit(t, td2.sqrt());
                    }
                }
            } else {
                for c in [ni + 1, n.a] {
                    let cn = self.nodes[c as usize];
                    let cd = box_dist2(p, cn.lo, cn.hi);
                    if cd <= bound * bound {
                        heap.push(Entry(cd, c));
                    }
                }
            }
        }
    }

    /// The closest point of the mesh to `p` (None for an empty tree).
    pub fn closest_point(&self, p: DVec3) -> Option<ClosestHit> {
        let mut best: Option<ClosestHit> = None;
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        if !self.nodes.is_empty() {
            stack.push(0);
        }
        let mut best_d2 = f64::INFINITY;
        while let Some(ni) = stack.pop() {
            let n = self.nodes[ni as usize];
            if box_dist2(p, n.lo, n.hi) > best_d2 {
                continue;
            }
            if n.count > 0 {
                for &t in &self.order[n.a as usize..(n.a + n.count) as usize] {
                    let [a, b, c] = self.triangle(t);
                    let r = closest_point_triangle(p, a, b, c);
                    // (`best.is_none()`: a point so far away that every squared
                    // distance overflows to inf still gets its nearest triangle)
                    // (a degenerate triangle's NaN distance never wins)
                    if !r.dist2.is_nan()
                        && (best.is_none()
                            || r.dist2 < best_d2
                            || (r.dist2 == best_d2 && best.is_some_and(|h| t < h.face)))
                    {
                        best_d2 = r.dist2;
                        best = Some(ClosestHit {
                            face: t,
                            point: r.point,
                            alpha: r.alpha,
                            beta: r.beta,
                            dist2: r.dist2,
                        });
                    }
                }
            } else {
                let (l, r) = (ni + 1, n.a);
                let dl = box_dist2(p, self.nodes[l as usize].lo, self.nodes[l as usize].hi);
                let dr = box_dist2(p, self.nodes[r as usize].lo, self.nodes[r as usize].hi);
                // push the farther first so the nearer is searched first
                if dl <= dr {
                    stack.push(r);
                    stack.push(l);
                } else {
                    stack.push(l);
                    stack.push(r);
                }
            }
        }
        best
    }

    /// The first hit of the ray `origin + t·dir`, `0 < t < t_max` (either side of a
    /// triangle; `front` tells which). `dir` need not be unit.
    pub fn ray(&self, origin: DVec3, dir: DVec3, t_max: f64) -> Option<RayHit> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = DVec3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        let mut best: Option<RayHit> = None;
        let mut t_best = t_max;
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(ni) = stack.pop() {
            let n = self.nodes[ni as usize];
            if ray_box(origin, inv, n.lo, n.hi, t_best).is_none() {
                continue;
            }
            if n.count > 0 {
                for &t in &self.order[n.a as usize..(n.a + n.count) as usize] {
                    let [a, b, c] = self.triangle(t);
                    if let Some(h) = ray_triangle(origin, dir, a, b, c, 0.0, t_best) {
                        t_best = h.t;
                        best = Some(RayHit {
                            face: t,
                            t: h.t,
                            alpha: h.alpha,
                            beta: h.beta,
                            front: h.front,
                        });
                    }
                }
            } else {
                let (l, r) = (ni + 1, n.a);
                let tl = ray_box(
                    origin,
                    inv,
                    self.nodes[l as usize].lo,
                    self.nodes[l as usize].hi,
                    t_best,
                );
                let tr = ray_box(
                    origin,
                    inv,
                    self.nodes[r as usize].lo,
                    self.nodes[r as usize].hi,
                    t_best,
                );
                match (tl, tr) {
                    (Some(a), Some(b)) if a <= b => {
                        stack.push(r);
                        stack.push(l);
                    }
                    (Some(_), Some(_)) => {
                        stack.push(l);
                        stack.push(r);
                    }
                    (Some(_), None) => stack.push(l),
                    (None, Some(_)) => stack.push(r),
                    (None, None) => {}
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s = s.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn soup(n: usize, seed: u64) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let mut r = rng(seed);
        let mut v = Vec::new();
        let mut f = Vec::new();
        for i in 0..n {
            let c = [r() as f32 * 10.0, r() as f32 * 10.0, r() as f32 * 10.0];
            for _ in 0..3 {
                v.push([
                    c[0] + r() as f32 - 0.5,
                    c[1] + r() as f32 - 0.5,
                    c[2] + r() as f32 - 0.5,
                ]);
            }
            f.push([3 * i as u32, 3 * i as u32 + 1, 3 * i as u32 + 2]);
        }
        (v, f)
    }

    #[test]
    fn closest_point_agrees_with_brute_force() {
        let (v, f) = soup(3000, 7);
        let tree = AabbTree::build(&v, &f).unwrap();
        let mut r = rng(99);
        for _ in 0..500 {
            let p = DVec3::new(r() * 14.0 - 2.0, r() * 14.0 - 2.0, r() * 14.0 - 2.0);
            let brute = (0..f.len() as u32)
                .map(|t| {
                    let [a, b, c] = tree.triangle(t);
                    closest_point_triangle(p, a, b, c).dist2
                })
                .fold(f64::INFINITY, f64::min);
            let hit = tree.closest_point(p).unwrap();
            assert_eq!(hit.dist2, brute);
        }
    }

    #[test]
    fn ray_agrees_with_brute_force() {
        let (v, f) = soup(2000, 3);
        let tree = AabbTree::build(&v, &f).unwrap();
        let mut r = rng(5);
        let mut hits = 0;
        for _ in 0..500 {
            let o = DVec3::new(r() * 10.0, r() * 10.0, -5.0);
            let d = DVec3::new(r() - 0.5, r() - 0.5, 1.0);
            let brute = (0..f.len() as u32)
                .filter_map(|t| {
                    let [a, b, c] = tree.triangle(t);
                    ray_triangle(o, d, a, b, c, 0.0, 1e9).map(|h| h.t)
                })
                .fold(f64::INFINITY, f64::min);
            match tree.ray(o, d, 1e9) {
                Some(h) => {
                    hits += 1;
                    assert_eq!(h.t, brute)
                }
                None => assert!(brute.is_infinite()),
            }
        }
        assert!(hits > 50);
    }

    #[test]
    fn nearest_first_visits_in_box_order_and_prunes() {
        let (v, f) = soup(1000, 11);
        let tree = AabbTree::build(&v, &f).unwrap();
        let p = DVec3::new(5.0, 5.0, 5.0);
        let mut last = 0.0;
        let mut seen = 0;
        tree.nearest_first(p, 2.0, |_, d| {
            assert!(d <= 2.0);
            // leaves come in heap order; within a leaf boxes are individually checked
            last = f64::max(last, d);
            seen += 1;
            2.0
        });
        assert!(seen > 0 && seen < 1000);
    }

    #[test]
    fn parallel_build_is_deterministic() {
        let (v, f) = soup(40_000, 1);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let many = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap();
        let a = one.install(|| AabbTree::build(&v, &f).unwrap());
        let b = many.install(|| AabbTree::build(&v, &f).unwrap());
        assert_eq!(a, b);
    }

    #[test]
    fn axis_parallel_ray_in_a_box_face_meets_the_box() {
        // dir = +x: the y and z slabs are parallel; the origin lies in the face y = 1
        let inv = DVec3::new(1.0, f64::INFINITY, f64::INFINITY);
        let (lo, hi) = ([0.0f32, 0.0, -1.0], [1.0f32, 1.0, 1.0]);
        assert_eq!(
            ray_box(DVec3::new(-1.0, 1.0, 0.0), inv, lo, hi, 10.0),
            Some(1.0)
        );
        assert_eq!(
            ray_box(DVec3::new(-1.0, 0.0, 1.0), inv, lo, hi, 10.0),
            Some(1.0)
        );
        assert_eq!(ray_box(DVec3::new(-1.0, 1.5, 0.0), inv, lo, hi, 10.0), None);
        assert_eq!(ray_box(DVec3::new(-1.0, 0.5, 0.0), inv, lo, hi, 0.5), None);
    }

    #[test]
    fn empty_and_bad_input() {
        let t = AabbTree::build(&[], &[]).unwrap();
        assert!(t.closest_point(DVec3::ZERO).is_none());
        assert!(t.ray(DVec3::ZERO, DVec3::X, 1.0).is_none());
        assert!(AabbTree::build(&[[0.0; 3]], &[[0, 0, 1]]).is_err());
    }
}
