//! Least-squares sphere fit, for calibrating the sensor on a sphere of known radius.
//!
//! Based on: SPEC §4 "Calibration" (Sun et al. 2001 §3.1: σ is the rms residual of a
//! scanned sphere). Initial centre from the algebraic fit
//! `|x|² + D·x + G = 0` (linear least squares, Pratt 1987), then Gauss–Newton on the
//! geometric residuals `|x − c| − r` (Ahn et al. 2001), with `r` fixed when it is known.
//! All in f64.

use crate::error::{Error, Result};
use crate::math::{dv, DVec3};

/// Result of [`fit_sphere`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereFit {
    /// centre
    pub center: [f64; 3],
    /// radius (the given one when fixed)
    pub radius: f64,
    /// rms of the geometric residuals `|x − c| − r`
    pub rms: f64,
    /// largest absolute residual
    pub max_abs: f64,
    /// mean residual (positive: points outside the sphere)
    pub mean: f64,
    /// number of points used
    pub n: usize,
    /// Gauss–Newton iterations taken
    pub iterations: usize,
}

/// Solve the `K × K` system `a · x = b` by Gaussian elimination with partial pivoting.
fn solve<const K: usize>(mut a: [[f64; K]; K], mut b: [f64; K]) -> Option<[f64; K]> {
    for c in 0..K {
        let p = (c..K).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..K {
            let f = a[r][c] / a[c][c];
            for k in c..K {
                a[r][k] -= f * a[c][k];
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; K];
    for c in (0..K).rev() {
        let s: f64 = (c + 1..K).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Fit a sphere to `points` (`#P × 3`, at least 4 not coplanar). With `radius` given,
/// only the centre is fitted.
pub fn fit_sphere(points: &[[f32; 3]], radius: Option<f64>) -> Result<SphereFit> {
    if points.len() < 4 {
        return Err(Error::invalid(format!(
            "a sphere fit needs at least 4 points, got {}",
            points.len()
        )));
    }
    if let Some(row) = points.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(Error::NonFinite {
            what: "points".into(),
            row,
        });
    }
    if let Some(r) = radius {
        if !(r > 0.0 && r.is_finite()) {
            return Err(Error::invalid(format!(
                "radius must be a positive number, got {r}"
            )));
        }
    }
    // centre the data for conditioning
    let mean = points.iter().map(|&p| dv(p)).sum::<DVec3>() / points.len() as f64;
    let xs: Vec<DVec3> = points.iter().map(|&p| dv(p) - mean).collect();
    // algebraic fit: x·x + d·x + g = 0  →  [x 1]·[d g] = −x·x
    let mut a = [[0.0; 4]; 4];
    let mut b = [0.0; 4];
    for x in &xs {
        let row = [x.x, x.y, x.z, 1.0];
        let rhs = -x.length_squared();
        for i in 0..4 {
            for j in 0..4 {
                a[i][j] += row[i] * row[j];
            }
            b[i] += row[i] * rhs;
        }
    }
    let sol = solve(a, b).ok_or_else(|| {
        Error::invalid("the points are coplanar or collinear: no sphere fits them")
    })?;
    let mut c = DVec3::new(-sol[0], -sol[1], -sol[2]) * 0.5;
    let mut r = radius.unwrap_or_else(|| (c.length_squared() - sol[3]).max(0.0).sqrt());
    let mut iterations = 0;
    for it in 0..50 {
        iterations = it + 1;
        // residual e_i = |x_i − c| − r; ∂e/∂c = −u_i, ∂e/∂r = −1
        let mut jtj = [[0.0; 4]; 4];
        let mut jte = [0.0; 4];
        for x in &xs {
            let d = *x - c;
            let l = d.length();
            if l == 0.0 {
                continue;
            }
            let u = d / l;
            let e = l - r;
            let jrow = [-u.x, -u.y, -u.z, -1.0];
            for i in 0..4 {
                for j in 0..4 {
                    jtj[i][j] += jrow[i] * jrow[j];
                }
                jte[i] += jrow[i] * e;
            }
        }
        let step = if radius.is_some() {
            let a3 = [
                [jtj[0][0], jtj[0][1], jtj[0][2]],
                [jtj[1][0], jtj[1][1], jtj[1][2]],
                [jtj[2][0], jtj[2][1], jtj[2][2]],
            ];
            let s = solve(a3, [-jte[0], -jte[1], -jte[2]]);
            s.map(|s| [s[0], s[1], s[2], 0.0])
        } else {
            solve(jtj, [-jte[0], -jte[1], -jte[2], -jte[3]])
        };
        let Some(s) = step else { break };
        c += DVec3::new(s[0], s[1], s[2]);
        r += s[3];
        if DVec3::new(s[0], s[1], s[2]).length() + s[3].abs() < 1e-10 * r.max(1e-300) {
            break;
        }
    }
    let res: Vec<f64> = xs.iter().map(|x| (*x - c).length() - r).collect();
    let n = res.len() as f64;
    Ok(SphereFit {
        center: (c + mean).to_array(),
        radius: r,
        rms: (res.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
        max_abs: res.iter().fold(0.0, |m, e| m.max(e.abs())),
        mean: res.iter().sum::<f64>() / n,
        n: res.len(),
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::rng::Rng;

    fn noisy_sphere(c: DVec3, r: f64, sigma: f64, n: usize, cap: bool) -> Vec<[f32; 3]> {
        let mut rng = Rng::new(3, 0);
        (0..n)
            .map(|_| {
                let mut d = DVec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
                if cap {
                    d.z = d.z.abs(); // only a hemisphere is seen
                }
                crate::math::to_f32(c + d * (r + sigma * rng.normal()))
            })
            .collect()
    }

    #[test]
    fn recovers_centre_radius_and_sigma() {
        let c = DVec3::new(10.0, -3.0, 5.0);
        let pts = noisy_sphere(c, 2.0, 0.01, 20_000, true);
        let f = fit_sphere(&pts, None).unwrap();
        assert!((dv_arr(f.center) - c).length() < 1e-3, "{:?}", f.center);
        assert!((f.radius - 2.0).abs() < 1e-3);
        assert!((f.rms - 0.01).abs() < 5e-4, "{}", f.rms);
        let g = fit_sphere(&pts, Some(2.0)).unwrap();
        assert_eq!(g.radius, 2.0);
        assert!((g.rms - 0.01).abs() < 5e-4);
        // exact data
        let e = fit_sphere(&noisy_sphere(c, 2.0, 0.0, 100, false), None).unwrap();
        assert!(e.rms < 1e-5 && (e.radius - 2.0).abs() < 1e-5);
    }

    fn dv_arr(a: [f64; 3]) -> DVec3 {
        DVec3::from_array(a)
    }

    #[test]
    fn degenerate_input_is_rejected() {
        assert!(fit_sphere(&[[0.0; 3]; 3], None).is_err());
        let plane: Vec<[f32; 3]> = (0..20)
            .map(|i| [i as f32, (i * i % 7) as f32, 0.0])
            .collect();
        assert!(fit_sphere(&plane, None).is_err());
        assert!(fit_sphere(&[[f32::NAN, 0.0, 0.0]; 5], None).is_err());
    }
}
