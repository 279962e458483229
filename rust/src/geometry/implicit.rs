//! Implicit "capsule bodies": a smooth union of tapered capsules along skeleton
//! segments, with optional surface relief, sampled on a regular grid.
//!
//! Based on: convolution/skeletal implicit surfaces (Bloomenthal & Wyvill 1990) with
//! the polynomial smooth minimum of Quílez (2013) as the blend. Used to make the
//! project's generic control models from a library skeleton and the demo's
//! procedural subject (beyond the paper, which takes control models from a library).
//!
//! The field is negative inside and positive outside. Each capsule contributes
//! `|P − closest(P, segment)| − r(t)` with the radius interpolated linearly from `r_a`
//! to `r_b` along the segment (not an exact distance for strongly tapered capsules,
//! but a smooth field whose zero set is the tube). Relief adds
//! `amplitude · sin(f x) sin(f y) sin(f z)` plus a finer octave, so a polygonised
//! subject carries high-frequency detail the control model does not.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::fusion::marching_cubes::marching_cubes;
use crate::fusion::sparse_grid::{block_key, local_index, SparseGrid, Voxel, BLOCK};
use crate::math::DVec3;
use crate::mesh::TriMesh;

/// A tapered capsule from `a` (radius `ra`) to `b` (radius `rb`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// first end
    pub a: [f64; 3],
    /// second end
    pub b: [f64; 3],
    /// radius at `a`
    pub ra: f64,
    /// radius at `b`
    pub rb: f64,
}

/// Surface relief added to the field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relief {
    /// amplitude (length units)
    pub amplitude: f64,
    /// spatial frequency (radians per length unit)
    pub frequency: f64,
}

/// A regular sampling grid: `dims` samples from `origin`, `spacing` apart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// position of sample (0, 0, 0)
    pub origin: [f64; 3],
    /// distance between samples
    pub spacing: f64,
    /// samples along x, y, z
    pub dims: [usize; 3],
}

#[inline]
fn smin(a: f64, b: f64, k: f64) -> f64 {
    if k <= 0.0 {
        return a.min(b);
    }
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.min(b) - h * h * k * 0.25
}

#[inline]
fn capsule_field(p: DVec3, c: &Capsule) -> f64 {
    let a = DVec3::from(c.a);
    let ab = DVec3::from(c.b) - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).length() - (c.ra + (c.rb - c.ra) * t)
}

/// The field at one point.
pub fn field(p: DVec3, capsules: &[Capsule], blend: f64, relief: Option<Relief>) -> f64 {
    let mut f = f64::INFINITY;
    for c in capsules {
        let d = capsule_field(p, c);
        f = if f.is_infinite() {
            d
        } else {
            smin(f, d, blend)
        };
    }
    if let Some(r) = relief {
        let (x, y, z) = (p.x * r.frequency, p.y * r.frequency, p.z * r.frequency);
        f += r.amplitude
            * (x.sin() * y.sin() * z.sin()
                + 0.35 * (2.7 * x).sin() * (2.3 * y).cos() * (2.9 * z).sin());
    }
    f
}

/// Check the inputs of [`sample`].
fn validate(capsules: &[Capsule], blend: f64, grid: &Grid) -> Result<()> {
    if capsules.is_empty() {
        return Err(Error::Empty {
            what: "capsules".into(),
        });
    }
    for (row, c) in capsules.iter().enumerate() {
        let ok = c.a.iter().chain(c.b.iter()).all(|x| x.is_finite())
            && c.ra.is_finite()
            && c.rb.is_finite();
        if !ok {
            return Err(Error::NonFinite {
                what: "capsules".into(),
                row,
            });
        }
        if c.ra < 0.0 || c.rb < 0.0 {
            return Err(Error::invalid(format!(
                "capsules[{row}] has a negative radius ({}, {})",
                c.ra, c.rb
            )));
        }
    }
    if !(blend.is_finite() && blend >= 0.0) {
        return Err(Error::invalid(format!("blend must be ≥ 0, got {blend}")));
    }
    if !(grid.spacing.is_finite() && grid.spacing > 0.0) {
        return Err(Error::invalid(format!(
            "grid spacing must be positive, got {}",
            grid.spacing
        )));
    }
    let n = grid.dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    match n {
        Some(n) if n > 0 && n <= 1 << 30 => Ok(()),
        _ => Err(Error::invalid(format!(
            "grid of {:?} samples is empty or larger than 2^30",
            grid.dims
        ))),
    }
}

/// Sample the field on `grid`: `dims[0]·dims[1]·dims[2]` values, x fastest
/// (index `x + nx·(y + ny·z)`), in f32.
///
/// Narrow band: the grid is visited in 8³ tiles; a tile whose centre value proves
/// it lies farther than `3·spacing` from the surface (the field's slope is bounded
/// by 1.5 including relief) is filled with that centre value — the sign is right,
/// and values beyond the band are what [`polygonise`] ignores. Near the surface every
/// sample is exact.
pub fn sample(
    capsules: &[Capsule],
    blend: f64,
    relief: Option<Relief>,
    grid: &Grid,
) -> Result<Vec<f32>> {
    validate(capsules, blend, grid)?;
    let [nx, ny, nz] = grid.dims;
    let o = DVec3::from(grid.origin);
    let h = grid.spacing;
    const T: usize = 8;
    let (tx, ty, tz) = (nx.div_ceil(T), ny.div_ceil(T), nz.div_ceil(T));
    let slope = 1.5 + relief.map_or(0.0, |r| 1.4 * r.amplitude * r.frequency);
    let band = 3.0 * h + relief.map_or(0.0, |r| 1.35 * r.amplitude);
    // each tile row (fixed ty, tz) is one parallel task writing its own samples
    let tiles: Vec<(usize, Vec<f32>)> = (0..ty * tz)
        .into_par_iter()
        .map(|row| {
            let (j, k) = (row % ty, row / ty);
            let (y0, z0) = (j * T, k * T);
            let (y1, z1) = ((y0 + T).min(ny), (z0 + T).min(nz));
            let mut buf = vec![0.0f32; nx * (y1 - y0) * (z1 - z0)];
            for i in 0..tx {
                let (x0, x1) = (i * T, (i * T + T).min(nx));
                let c = o + DVec3::new(
                    (x0 + x1 - 1) as f64,
                    (y0 + y1 - 1) as f64,
                    (z0 + z1 - 1) as f64,
                ) * (0.5 * h);
                let half = DVec3::new(
                    (x1 - x0 - 1) as f64,
                    (y1 - y0 - 1) as f64,
                    (z1 - z0 - 1) as f64,
                ) * (0.5 * h);
                let fc = field(c, capsules, blend, relief);
                let far = fc.abs() > slope * half.length() + band;
                for z in z0..z1 {
                    for y in y0..y1 {
                        let base = nx * ((y - y0) + (y1 - y0) * (z - z0));
                        for x in x0..x1 {
                            buf[base + x] = if far {
                                fc as f32
                            } else {
                                let p = o + DVec3::new(x as f64, y as f64, z as f64) * h;
                                field(p, capsules, blend, relief) as f32
                            };
                        }
                    }
                }
            }
            (row, buf)
        })
        .collect();
    let mut out = vec![0.0f32; nx * ny * nz];
    for (row, buf) in tiles {
        let (j, k) = (row % ty, row / ty);
        let (y0, z0) = (j * T, k * T);
        let (y1, z1) = ((y0 + T).min(ny), (z0 + T).min(nz));
        for z in z0..z1 {
            for y in y0..y1 {
                let src = nx * ((y - y0) + (y1 - y0) * (z - z0));
                let dst = nx * (y + ny * z);
                out[dst..dst + nx].copy_from_slice(&buf[src..src + nx]);
            }
        }
    }
    Ok(out)
}

/// Polygonise the zero level of a field sampled on `grid` (x fastest, as [`sample`]
/// returns it; negative inside) with the sparse Marching Cubes of the fusion module:
/// only a narrow band of samples (|f| < 3 spacings) is stored, faces are oriented
/// outward (towards positive values) and vertices welded. A closed zero level inside
/// the grid gives a watertight mesh.
pub fn polygonise(values: &[f32], grid: &Grid) -> Result<TriMesh> {
    let [nx, ny, nz] = grid.dims;
    if values.len() != nx * ny * nz {
        return Err(Error::Shape {
            what: "field".into(),
            expected: format!("{nx}×{ny}×{nz} = {} samples", nx * ny * nz),
            got: format!("{} samples", values.len()),
        });
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: "field".into(),
            row: i,
        });
    }
    if !(grid.spacing.is_finite() && grid.spacing > 0.0) {
        return Err(Error::invalid(format!(
            "grid spacing must be positive, got {}",
            grid.spacing
        )));
    }
    let h = grid.spacing;
    let band = (3.0 * h) as f32;
    let mut g = SparseGrid::new();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let v = values[x + nx * (y + ny * z)];
                if v.abs() >= band {
                    continue;
                }
                let (xi, yi, zi) = (x as i64, y as i64, z as i64);
                let b = g.get_or_insert(block_key([xi / BLOCK, yi / BLOCK, zi / BLOCK]));
                g.blocks_mut()[b as usize][local_index(xi % BLOCK, yi % BLOCK, zi % BLOCK)] =
                    Voxel {
                        d: v,
                        w: 1.0,
                        n: [0, 0],
                    };
            }
        }
    }
    let (mut vertices, faces) = marching_cubes(&g, h, 0.5);
    for p in &mut vertices {
        for k in 0..3 {
            p[k] = (p[k] as f64 + grid.origin[k]) as f32;
        }
    }
    TriMesh::new(vertices, faces)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_capsule_is_a_distance() {
        let c = Capsule {
            a: [0.0, 0.0, 0.0],
            b: [0.0, 2.0, 0.0],
            ra: 0.5,
            rb: 0.5,
        };
        assert!((field(DVec3::new(1.0, 1.0, 0.0), &[c], 0.1, None) - 0.5).abs() < 1e-12);
        assert!((field(DVec3::new(0.0, 3.0, 0.0), &[c], 0.1, None) - 0.5).abs() < 1e-12);
        assert!(field(DVec3::new(0.0, 1.0, 0.0), &[c], 0.1, None) < 0.0);
    }

    #[test]
    fn blend_only_adds_material() {
        let c1 = Capsule {
            a: [0.0; 3],
            b: [1.0, 0.0, 0.0],
            ra: 0.2,
            rb: 0.2,
        };
        let c2 = Capsule {
            a: [1.0, 0.0, 0.0],
            b: [1.0, 1.0, 0.0],
            ra: 0.2,
            rb: 0.2,
        };
        let p = DVec3::new(0.9, 0.3, 0.0);
        let hard = field(p, &[c1, c2], 0.0, None);
        let soft = field(p, &[c1, c2], 0.2, None);
        assert!(soft <= hard);
    }

    #[test]
    fn polygonised_capsule_is_closed_and_outward() {
        let c = Capsule {
            a: [0.0, 0.0, 0.0],
            b: [0.0, 1.0, 0.0],
            ra: 0.3,
            rb: 0.2,
        };
        let g = Grid {
            origin: [-0.5, -0.5, -0.5],
            spacing: 0.04,
            dims: [26, 51, 26],
        };
        let v = sample(&[c], 0.0, None, &g).unwrap();
        let m = polygonise(&v, &g).unwrap();
        let t = crate::mesh::Topology::new(m.n_vertices(), m.faces());
        assert!(t.is_watertight() && t.is_consistently_oriented(), "{t:?}");
        assert_eq!(t.components, 1);
        // volume of the tapered capsule: frustum + two half spheres
        let (r1, r2, l) = (0.3f64, 0.2f64, 1.0f64);
        let vol = std::f64::consts::PI * l * (r1 * r1 + r1 * r2 + r2 * r2) / 3.0
            + 2.0 / 3.0 * std::f64::consts::PI * (r1.powi(3) + r2.powi(3));
        assert!(
            (m.signed_volume() / vol - 1.0).abs() < 0.05,
            "{}",
            m.signed_volume()
        );
    }

    #[test]
    fn narrow_band_is_exact_near_the_surface() {
        let caps = [
            Capsule {
                a: [0.0, 0.0, 0.0],
                b: [0.0, 1.0, 0.0],
                ra: 0.2,
                rb: 0.1,
            },
            Capsule {
                a: [0.0, 1.0, 0.0],
                b: [0.6, 1.1, 0.0],
                ra: 0.1,
                rb: 0.05,
            },
        ];
        let relief = Some(Relief {
            amplitude: 0.01,
            frequency: 40.0,
        });
        let g = Grid {
            origin: [-0.4, -0.4, -0.4],
            spacing: 0.013,
            dims: [83, 125, 61],
        };
        let v = sample(&caps, 0.05, relief, &g).unwrap();
        let mut checked = 0;
        for z in 0..61 {
            for y in 0..125 {
                for x in 0..83 {
                    let p = DVec3::from(g.origin)
                        + DVec3::new(x as f64, y as f64, z as f64) * g.spacing;
                    let f = field(p, &caps, 0.05, relief) as f32;
                    let got = v[x + 83 * (y + 125 * z)];
                    assert_eq!(got.signum(), f.signum());
                    if f.abs() < 3.0 * g.spacing as f32 {
                        assert_eq!(got, f);
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 1000);
    }

    #[test]
    fn sample_layout_and_validation() {
        let c = Capsule {
            a: [0.0; 3],
            b: [0.0; 3],
            ra: 1.0,
            rb: 1.0,
        };
        let g = Grid {
            origin: [-1.0, -1.0, -1.0],
            spacing: 1.0,
            dims: [3, 3, 3],
        };
        let v = sample(&[c], 0.0, None, &g).unwrap();
        assert_eq!(v.len(), 27);
        assert_eq!(v[13], -1.0); // centre
        assert!((v[14] - 0.0).abs() < 1e-7); // x+1
        assert!(sample(&[], 0.0, None, &g).is_err());
        let bad = Grid { spacing: 0.0, ..g };
        assert!(sample(&[c], 0.0, None, &bad).is_err());
    }
}
