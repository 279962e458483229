//! Based on: Dijkstra's shortest paths over the mesh's edge graph (rest edge lengths)
//! — the surface distance used by the fusion's boundary taper (SPEC §3 step 2) and the
//! seam blending of the control model (SPEC §7, beyond the paper).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::math::dv;

/// A heap entry: min-heap on distance, ties by vertex index (deterministic).
#[derive(PartialEq)]
struct Item(f64, u32);
impl Eq for Item {}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Multi-source surface distances along mesh edges from `sources` (distance 0), not
/// beyond `limit`, entering only vertices with `inside(v)`.
///
/// `verts`: #V×3 positions; `neighbours(v)`: the vertices sharing an edge with `v`;
/// `dist` (#V) is lowered where a shorter path is found (pass `f64::INFINITY` for
/// unreached). Returns the vertices reached, ascending.
pub fn surface_distances<'a>(
    verts: &[[f32; 3]],
    neighbours: impl Fn(usize) -> &'a [u32],
    sources: impl IntoIterator<Item = u32>,
    limit: f64,
    inside: impl Fn(usize) -> bool,
    dist: &mut [f64],
) -> Vec<u32> {
    let mut heap = BinaryHeap::new();
    let mut reached = Vec::new();
    for s in sources {
        if dist[s as usize] > 0.0 {
            dist[s as usize] = 0.0;
            heap.push(Item(0.0, s));
        }
    }
    while let Some(Item(d, v)) = heap.pop() {
        let vu = v as usize;
        if d > dist[vu] {
            continue;
        }
        reached.push(v);
        let p = verts[vu];
        for &w in neighbours(vu) {
            let wu = w as usize;
            if !inside(wu) {
                continue;
            }
            let e = (dv(p) - dv(verts[wu])).length();
            let nd = d + e;
            if nd < dist[wu] && nd <= limit {
                dist[wu] = nd;
                heap.push(Item(nd, w));
            }
        }
    }
    reached.sort_unstable();
    reached.dedup();
    reached
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_along_a_path_stop_at_the_limit_and_outside() {
        // a path 0-1-2-3-4 of unit edges
        let v: Vec<[f32; 3]> = (0..5).map(|i| [i as f32, 0.0, 0.0]).collect();
        let nb: Vec<Vec<u32>> = (0..5u32)
            .map(|i| {
                [i.wrapping_sub(1), i + 1]
                    .into_iter()
                    .filter(|&j| j < 5)
                    .collect()
            })
            .collect();
        let mut d = vec![f64::INFINITY; 5];
        let r = surface_distances(&v, |i| &nb[i], [0], 2.5, |_| true, &mut d);
        assert_eq!(r, vec![0, 1, 2]);
        assert_eq!(&d[..3], &[0.0, 1.0, 2.0]);
        assert!(d[3].is_infinite());
        let mut d = vec![f64::INFINITY; 5];
        let r = surface_distances(&v, |i| &nb[i], [4, 0], 10.0, |w| w != 2, &mut d);
        assert_eq!(r, vec![0, 1, 3, 4]);
        assert_eq!(d[1], 1.0);
        assert_eq!(d[3], 1.0);
    }
}
