//! Based on: the Reeb graph of the geodesic distance from one surface point (Hilaga et
//! al. 2001, "Topology matching for fully automatic similarity estimation of 3D
//! shapes"; Lazarus & Verroust 1999, "Level set diagrams of polyhedral objects") —
//! the curve skeleton from which `layeranim_rs.auto_skeleton` makes joints (beyond
//! the paper, whose skeletons are placed by hand).
//!
//! The distance `d(v)` along mesh edges from a source vertex is cut into bands of
//! width `band`; the vertices of one band that are connected by edges inside it form a
//! level-set piece: a ring around a limb, a cap at a tip. Each piece is one node, at
//! the area-weighted centroid of its vertices (a ring's centroid lies on the limb's
//! axis); two nodes are joined when a mesh edge joins their pieces. A limb gives a
//! chain of nodes, a fork a node with several successors: the graph is the shape's
//! curve skeleton, whatever its orientation or pose, and it is cheap (one Dijkstra,
//! one union-find).
//!
//! The source is, unless given, an extremity: the vertex farthest along edges from the
//! vertex nearest the mean of the largest connected piece (the classic double sweep),
//! so the first band is a cap at a tip and no band straddles the body.

use crate::error::{Error, Result};
use crate::math::dv;
use crate::mesh::{face_components, surface_distances, EdgeGraph};

/// The Reeb graph of [`reeb_graph`].
#[derive(Debug, Clone, PartialEq)]
pub struct ReebGraph {
    /// the source vertex of the distances
    pub source: u32,
    /// per vertex its distance along edges from `source` (infinity: other piece)
    pub distance: Vec<f64>,
    /// per vertex its node (`u32::MAX`: not reached)
    pub node_of: Vec<u32>,
    /// per node the area-weighted centroid of its vertices
    pub centroids: Vec<[f64; 3]>,
    /// per node its band index (distance / band)
    pub levels: Vec<u32>,
    /// per node the area its vertices stand for (a third of their faces' areas)
    pub areas: Vec<f64>,
    /// per node the area-weighted mean distance of its vertices to the centroid
    pub radii: Vec<f64>,
    /// node pairs `(a, b)`, `a < b`, ascending: pieces joined by a mesh edge
    pub edges: Vec<[u32; 2]>,
}

fn find(p: &mut [u32], mut x: u32) -> u32 {
    while p[x as usize] != x {
        p[x as usize] = p[p[x as usize] as usize];
        x = p[x as usize];
    }
    x
}

/// The Reeb graph of the edge distance from `source` (default: an extremity of the
/// largest piece) over `vertices` (#V×3) and `faces` (#F×3), cut in bands of width
/// `band` (> 0, mesh units; choose a few edge lengths so each ring stays connected).
pub fn reeb_graph(
    vertices: &[[f32; 3]],
    faces: &[[u32; 3]],
    band: f64,
    source: Option<u32>,
) -> Result<ReebGraph> {
    let nv = vertices.len();
    if faces.is_empty() || nv == 0 {
        return Err(Error::invalid("a Reeb graph needs a mesh with faces"));
    }
    if !(band > 0.0 && band.is_finite()) {
        return Err(Error::invalid(format!(
            "the band width must be a positive number, got {band}"
        )));
    }
    if let Some(s) = source {
        if s as usize >= nv {
            return Err(Error::invalid(format!(
                "source vertex {s} is out of range (the mesh has {nv} vertices)"
            )));
        }
    }
    let graph = EdgeGraph::new(nv, faces);
    let nbrs = |v: usize| graph.neighbours(v);
    let source = match source {
        Some(s) => s,
        None => {
            // the largest piece by face count, its vertex nearest its mean
            let (count, comp) = face_components(nv, faces);
            let mut size = vec![0usize; count];
            for &c in &comp {
                size[c as usize] += 1;
            }
            let big = (0..count)
                .max_by_key(|&c| (size[c], usize::MAX - c))
                .unwrap_or(0);
            let mut member = vec![false; nv];
            for (f, &c) in faces.iter().zip(&comp) {
                if c as usize == big {
                    for &v in f {
                        member[v as usize] = true;
                    }
                }
            }
            let (mut mean, mut n) = ([0.0f64; 3], 0.0);
            for v in (0..nv).filter(|&v| member[v]) {
                for k in 0..3 {
                    mean[k] += vertices[v][k] as f64;
                }
                n += 1.0;
            }
            let mean = dv([
                (mean[0] / n) as f32,
                (mean[1] / n) as f32,
                (mean[2] / n) as f32,
            ]);
            let start = (0..nv)
                .filter(|&v| member[v])
                .min_by(|&a, &b| {
                    let da = (dv(vertices[a]) - mean).length_squared();
                    let db = (dv(vertices[b]) - mean).length_squared();
                    da.total_cmp(&db).then(a.cmp(&b))
                })
                .unwrap_or(0) as u32;
            let mut d = vec![f64::INFINITY; nv];
            let reached =
                surface_distances(vertices, nbrs, [start], f64::INFINITY, |_| true, &mut d);
            reached
                .iter()
                .copied()
                .max_by(|&a, &b| d[a as usize].total_cmp(&d[b as usize]).then(b.cmp(&a)))
                .unwrap_or(start)
        }
    };
    let mut distance = vec![f64::INFINITY; nv];
    surface_distances(
        vertices,
        nbrs,
        [source],
        f64::INFINITY,
        |_| true,
        &mut distance,
    );
    let level = |v: usize| -> Option<u32> {
        let d = distance[v];
        d.is_finite().then(|| (d / band).floor() as u32)
    };
    // pieces: union-find over edges whose ends share a band
    let mut parent: Vec<u32> = (0..nv as u32).collect();
    for v in 0..nv {
        let Some(lv) = level(v) else { continue };
        for &w in graph.neighbours(v) {
            if (w as usize) > v && level(w as usize) == Some(lv) {
                let (a, b) = (find(&mut parent, v as u32), find(&mut parent, w));
                if a != b {
                    parent[a.max(b) as usize] = a.min(b);
                }
            }
        }
    }
    // vertex areas
    let mut varea = vec![0.0f64; nv];
    for f in faces {
        let [a, b, c] = f.map(|i| dv(vertices[i as usize]));
        let area = 0.5 * (b - a).cross(c - a).length();
        for &i in f {
            varea[i as usize] += area / 3.0;
        }
    }
    // nodes numbered by their least vertex (deterministic)
    let mut node_of = vec![u32::MAX; nv];
    let mut node_of_root = vec![u32::MAX; nv];
    let mut sums: Vec<[f64; 4]> = Vec::new();
    let mut levels = Vec::new();
    for v in 0..nv {
        let Some(lv) = level(v) else { continue };
        let r = find(&mut parent, v as u32) as usize;
        if node_of_root[r] == u32::MAX {
            node_of_root[r] = sums.len() as u32;
            sums.push([0.0; 4]);
            levels.push(lv);
        }
        let n = node_of_root[r];
        node_of[v] = n;
        // a vertex without faces still counts, a little, so every node has a centroid
        let w = varea[v].max(1e-30);
        let s = &mut sums[n as usize];
        for k in 0..3 {
            s[k] += w * vertices[v][k] as f64;
        }
        s[3] += w;
    }
    let centroids: Vec<[f64; 3]> = sums
        .iter()
        .map(|s| [s[0] / s[3], s[1] / s[3], s[2] / s[3]])
        .collect();
    let mut rad = vec![0.0f64; sums.len()];
    for v in 0..nv {
        let n = node_of[v];
        if n != u32::MAX {
            let c = centroids[n as usize];
            let d = (dv(vertices[v]) - crate::math::DVec3::from_array(c)).length();
            rad[n as usize] += varea[v].max(1e-30) * d;
        }
    }
    let radii = rad.iter().zip(&sums).map(|(r, s)| r / s[3]).collect();
    let areas = sums.iter().map(|s| s[3]).collect();
    let mut edges = Vec::new();
    for v in 0..nv {
        let a = node_of[v];
        if a == u32::MAX {
            continue;
        }
        for &w in graph.neighbours(v) {
            let b = node_of[w as usize];
            if b != u32::MAX && b != a {
                edges.push([a.min(b), a.max(b)]);
            }
        }
    }
    edges.sort_unstable();
    edges.dedup();
    Ok(ReebGraph {
        source,
        distance,
        node_of,
        centroids,
        levels,
        areas,
        radii,
        edges,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::implicit::{polygonise, sample, Capsule, Grid};

    fn capsules(caps: &[([f64; 3], [f64; 3], f64)], h: f64) -> crate::mesh::TriMesh {
        let list: Vec<Capsule> = caps
            .iter()
            .map(|&(a, b, r)| Capsule { a, b, ra: r, rb: r })
            .collect();
        let n = (3.0 / h) as usize + 1;
        let grid = Grid {
            origin: [-1.5, -1.5, -1.5],
            spacing: h,
            dims: [n, n, n],
        };
        let field = sample(&list, 0.02, None, &grid).unwrap();
        polygonise(&field, &grid).unwrap()
    }

    #[test]
    fn a_straight_capsule_gives_a_chain_along_its_axis() {
        let m = capsules(&[([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.15)], 0.04);
        let g = reeb_graph(m.vertices(), m.faces(), 0.1, None).unwrap();
        let mut deg = vec![0; g.centroids.len()];
        for e in &g.edges {
            deg[e[0] as usize] += 1;
            deg[e[1] as usize] += 1;
        }
        assert_eq!(deg.iter().filter(|&&d| d == 1).count(), 2, "two ends");
        assert!(deg.iter().all(|&d| d <= 2), "no branch: {deg:?}");
        // rings are on the axis; the caps at the two tips are partial rings around
        // wherever the distance starts and ends, so they are left out
        for c in g.centroids.iter().filter(|c| c[0].abs() < 0.9) {
            assert!(
                (c[1].powi(2) + c[2].powi(2)).sqrt() < 0.03,
                "on the axis: {c:?}"
            );
        }
    }

    #[test]
    fn a_three_armed_star_has_one_fork_and_three_ends() {
        let arms: Vec<([f64; 3], [f64; 3], f64)> = (0..3)
            .map(|k| {
                let a = k as f64 * 2.0 * std::f64::consts::PI / 3.0;
                ([0.0, 0.0, 0.0], [a.cos(), a.sin(), 0.0], 0.12)
            })
            .collect();
        let m = capsules(&arms, 0.035);
        let g = reeb_graph(m.vertices(), m.faces(), 0.08, None).unwrap();
        let mut deg = vec![0; g.centroids.len()];
        for e in &g.edges {
            deg[e[0] as usize] += 1;
            deg[e[1] as usize] += 1;
        }
        assert_eq!(deg.iter().filter(|&&d| d == 1).count(), 3);
        assert!(deg.iter().any(|&d| d >= 3));
    }

    #[test]
    fn bad_input_is_refused() {
        let m = capsules(&[([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.15)], 0.1);
        assert!(reeb_graph(m.vertices(), m.faces(), 0.0, None).is_err());
        assert!(reeb_graph(m.vertices(), m.faces(), 0.1, Some(u32::MAX)).is_err());
    }
}
