//! Marching Cubes case tables, generated (not transcribed) from one consistent rule.
//!
//! Based on: Lorensen & Cline 1987 (the 256 sign configurations of a cube), with the
//! face-ambiguity rule of Dürst 1988 / Nielson & Hamann 1991 applied uniformly:
//! on a cube face with four sign changes the negative ("inside", `d < 0`) corners are
//! kept apart. Because the two cubes sharing a face see the same four values, they
//! cut that face by the same segments, so the polygonised surface has no cracks.
//!
//! For every configuration: each cube face contributes the segments that separate
//! its inside corners from its outside ones, oriented with the inside on the left as
//! seen from outside the cube; the segments chain head-to-tail into closed loops
//! (every edge point has one incoming and one outgoing segment); every loop is
//! triangulated as a fan whose diagonals never join two points on one cube face —
//! such a pair also belongs to the neighbouring cube, and a diagonal there would give
//! an edge with four triangles. A loop with no such fan gets a centre vertex.
//! Triangles are wound so that their normals point to `d > 0` (outward).
//!
//! Conventions: corner `c = x + 2y + 4z` (bits of the corner's offset); edge
//! `e = 4·axis + j` joins corner `lo(e)` (bit `axis` clear) to `lo(e) | 1 << axis`,
//! with `j` enumerating the other two bits in order.

use std::sync::OnceLock;

/// A triangle corner in a case: `0..12` an edge vertex, `12 + k` the centre of the
/// case's `k`-th centred loop.
pub type Ref = u8;

/// One sign configuration's polygonisation.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Case {
    /// triangles, outward winding
    pub triangles: Vec<[Ref; 3]>,
    /// loops that need a centre vertex: their edges (the centre is their mean)
    pub centres: Vec<Vec<u8>>,
}

/// The lower corner and axis of cube edge `e` (`0..12`).
#[inline]
pub fn edge_corner_axis(e: u8) -> (u8, u8) {
    let axis = e / 4;
    let j = e % 4;
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let c = ((j & 1) << u) | (((j >> 1) & 1) << v);
    (c, axis)
}

/// The cube edge joining corners `a` and `b` (which differ in one bit).
fn edge_of(a: u8, b: u8) -> u8 {
    let diff = a ^ b;
    let axis = diff.trailing_zeros() as u8;
    let lo = a & b;
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let j = ((lo >> u) & 1) | (((lo >> v) & 1) << 1);
    axis * 4 + j
}

/// The two faces `(axis, side)` containing edge `e`, as ids `2·axis + side`.
fn edge_faces(e: u8) -> [u8; 2] {
    let (c, axis) = edge_corner_axis(e);
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    [2 * u + ((c >> u) & 1), 2 * v + ((c >> v) & 1)]
}

fn share_face(a: u8, b: u8) -> bool {
    let (fa, fb) = (edge_faces(a), edge_faces(b));
    fa.iter().any(|f| fb.contains(f))
}

fn build_case(inside: u8) -> Case {
    // directed segments: next[start edge] = end edge
    let mut next = [u8::MAX; 12];
    for axis in 0..3u8 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in 0..2u8 {
            // corners counter-clockwise seen from +axis, reversed for the −axis face
            let mut q: Vec<u8> = [(0, 0), (1, 0), (1, 1), (0, 1)]
                .iter()
                .map(|&(a, b)| (side << axis) | (a << u) | (b << v))
                .collect();
            if side == 0 {
                q.reverse();
            }
            let ins = |c: u8| inside & (1 << c) != 0;
            let n_in = q.iter().filter(|&&c| ins(c)).count();
            if n_in == 0 || n_in == 4 {
                continue;
            }
            // inside runs: for each inside corner whose predecessor is outside (or,
            // on an ambiguous face, every inside corner), walk to the run's end.
            let ambiguous = n_in == 2 && ins(q[0]) == ins(q[2]);
            for s in 0..4 {
                let prev = q[(s + 3) % 4];
                if !ins(q[s]) || (!ambiguous && ins(prev)) {
                    continue;
                }
                let enter = edge_of(prev, q[s]);
                let mut t = s;
                if !ambiguous {
                    while ins(q[(t + 1) % 4]) {
                        t = (t + 1) % 4;
                    }
                }
                let leave = edge_of(q[t], q[(t + 1) % 4]);
                // inside on the left: from the leaving point to the entering point
                debug_assert_eq!(next[leave as usize], u8::MAX);
                next[leave as usize] = enter;
            }
        }
    }
    let mut case = Case::default();
    let mut seen = [false; 12];
    for start in 0..12u8 {
        if next[start as usize] == u8::MAX || seen[start as usize] {
            continue;
        }
        let mut lp = Vec::new();
        let mut e = start;
        while !seen[e as usize] {
            seen[e as usize] = true;
            lp.push(e);
            e = next[e as usize];
        }
        // the loop's own order has inward normals; reverse it for outward ones
        lp.reverse();
        let n = lp.len();
        let fan = (0..n).find(|&s| (2..n - 1).all(|i| !share_face(lp[s], lp[(s + i) % n])));
        match fan {
            Some(s) => {
                for i in 1..n - 1 {
                    case.triangles
                        .push([lp[s], lp[(s + i) % n], lp[(s + i + 1) % n]]);
                }
            }
            None => {
                let c = 12 + case.centres.len() as u8;
                for i in 0..n {
                    case.triangles.push([c, lp[i], lp[(i + 1) % n]]);
                }
                case.centres.push(lp);
            }
        }
    }
    case
}

/// The 256 cases, indexed by the bit mask of inside (`d < 0`) corners.
pub fn cases() -> &'static [Case] {
    static CASES: OnceLock<Vec<Case>> = OnceLock::new();
    CASES.get_or_init(|| (0..=255u8).map(build_case).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_are_consistent() {
        for e in 0..12u8 {
            let (c, a) = edge_corner_axis(e);
            assert_eq!(c & (1 << a), 0);
            assert_eq!(edge_of(c, c | (1 << a)), e);
        }
    }

    #[test]
    fn every_sign_change_edge_is_used_and_complements_mirror() {
        let cs = cases();
        assert!(cs[0].triangles.is_empty() && cs[255].triangles.is_empty());
        for (m, case) in cs.iter().enumerate() {
            for e in 0..12u8 {
                let (c, a) = edge_corner_axis(e);
                let change = ((m >> c) & 1) != ((m >> (c | (1 << a))) & 1);
                let used = case.triangles.iter().any(|t| t.contains(&e));
                assert_eq!(change, used, "case {m} edge {e}");
            }
            // one corner inside: one triangle
            if (m as u32).count_ones() == 1 {
                assert_eq!(case.triangles.len(), 1);
            }
        }
    }
}
