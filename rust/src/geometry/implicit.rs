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
use crate::math::DVec3;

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
pub fn sample(
    capsules: &[Capsule],
    blend: f64,
    relief: Option<Relief>,
    grid: &Grid,
) -> Result<Vec<f32>> {
    validate(capsules, blend, grid)?;
    let [nx, ny, _] = grid.dims;
    let o = DVec3::from(grid.origin);
    let h = grid.spacing;
    let mut out = vec![0.0f32; grid.dims.iter().product()];
    out.par_chunks_mut(nx).enumerate().for_each(|(row, line)| {
        let (y, z) = (row % ny, row / ny);
        for (x, v) in line.iter_mut().enumerate() {
            let p = o + DVec3::new(x as f64, y as f64, z as f64) * h;
            *v = field(p, capsules, blend, relief) as f32;
        }
    });
    Ok(out)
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
