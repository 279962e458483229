//! The normal volume of a triangle and the point-to-surface mapping of one triangle.
//!
//! Based on: Sun et al. 2001, §3.2, eqs. 2, 7–9 (SPEC §2, §2.1).
//!
//! For `T = (V_a, V_b, V_c)` with vertex normals `(N_a, N_b, N_c)` the offset triangle
//! at parameter `d` has corners `V_k + d N_k`. A point `P` lies in its plane iff the
//! cubic `g(d) = c0 + c1 d + c2 d² + c3 d³ = 0`, with
//! `e1 = V_b−V_a, e2 = V_c−V_a, f1 = N_b−N_a, f2 = N_c−N_a, q = P−V_a`,
//! `n0 = e1×e2, n1 = e1×f2 + f1×e2, n2 = f1×f2` and
//! `c0 = q·n0, c1 = q·n1 − N_a·n0, c2 = q·n2 − N_a·n1, c3 = −N_a·n2`.
//!
//! Root finding never divides by the leading coefficient: the window `[−D, D]` is
//! cut at the critical points of `g` (stable quadratic formula), and every monotone
//! piece with a sign change is solved by safeguarded Newton–bisection to full f64
//! precision. This is exact when the cubic degenerates to a quadratic or a line
//! (equal normals: a flat triangle gives `d` = signed distance to its plane).
//! Roots where the offset triangle has folded over (`(n0 + d n1 + d² n2)·n0 ≤ 0`) are
//! discarded; a root is valid when the barycentrics of `P` in `T(d)` are all `≥ −ε`;
//! the mapping is the valid root of smallest `|d|`. A root is also checked to give `P`
//! back (to 1e-9 of the triangle's size): where converging normals collapse the
//! offset triangle, `g` vanishes without `P` lying in `T(d)`.

use crate::math::DVec3;

/// One triangle with its vertex normals, prepared for repeated solves (f64).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NvTriangle {
    /// first vertex `V_a`
    pub va: DVec3,
    /// `e1 = V_b − V_a`
    pub e1: DVec3,
    /// `e2 = V_c − V_a`
    pub e2: DVec3,
    /// normal at `V_a` (not necessarily unit)
    pub na: DVec3,
    /// `f1 = N_b − N_a`
    pub f1: DVec3,
    /// `f2 = N_c − N_a`
    pub f2: DVec3,
    /// `n0 = e1 × e2`
    pub n0: DVec3,
    /// `n1 = e1 × f2 + f1 × e2`
    pub n1: DVec3,
    /// `n2 = f1 × f2`
    pub n2: DVec3,
    /// `(N_a·n0, N_a·n1, N_a·n2)`, the point-independent parts of the cubic
    pub k: [f64; 3],
    /// `|e1|₁ + |e2|₁`: the triangle's size for the round-trip tolerance
    pub size: f64,
    /// `|n0|²`
    pub n0n0: f64,
}

/// A point's coordinates in one triangle's normal volume: `P = α(V_a + d N_a) +
/// β(V_b + d N_b) + γ(V_c + d N_c)`, `γ = 1 − α − β`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NvCoord {
    /// barycentric weight of `V_a`
    pub alpha: f64,
    /// barycentric weight of `V_b`
    pub beta: f64,
    /// offset along the interpolated normal
    pub d: f64,
}

impl NvCoord {
    /// `γ = 1 − α − β`.
    #[inline]
    pub fn gamma(&self) -> f64 {
        1.0 - self.alpha - self.beta
    }
}

impl NvTriangle {
    /// Prepare triangle `(va, vb, vc)` with vertex normals `(na, nb, nc)`.
    #[inline]
    pub fn new(va: DVec3, vb: DVec3, vc: DVec3, na: DVec3, nb: DVec3, nc: DVec3) -> Self {
        let e1 = vb - va;
        let e2 = vc - va;
        let f1 = nb - na;
        let f2 = nc - na;
        let (n0, n1, n2) = (e1.cross(e2), e1.cross(f2) + f1.cross(e2), f1.cross(f2));
        NvTriangle {
            va,
            e1,
            e2,
            na,
            f1,
            f2,
            n0,
            n1,
            n2,
            k: [na.dot(n0), na.dot(n1), na.dot(n2)],
            size: e1.abs().element_sum() + e2.abs().element_sum(),
            n0n0: n0.length_squared(),
        }
    }

    /// The cubic's coefficients `[c0, c1, c2, c3]` for point `p`.
    #[inline]
    pub fn cubic(&self, p: DVec3) -> [f64; 4] {
        let q = p - self.va;
        [
            q.dot(self.n0),
            q.dot(self.n1) - self.k[0],
            q.dot(self.n2) - self.k[1],
            -self.k[2],
        ]
    }

    /// The point with coordinates `c` (eq. 8): `α(V_a+dN_a) + β(V_b+dN_b) + γ(V_c+dN_c)`.
    #[inline]
    pub fn point(&self, c: NvCoord) -> DVec3 {
        // = V_a + d N_a + β(e1 + d f1) + γ(e2 + d f2)
        let g = c.gamma();
        self.va + self.na * c.d + (self.e1 + self.f1 * c.d) * c.beta + (self.e2 + self.f2 * c.d) * g
    }

    /// Barycentrics `(α, β)` of `p` in the offset triangle `T(d)` (projected onto its
    /// plane); `None` when `T(d)` is degenerate or has folded over (eq. 9 check).
    #[inline]
    pub fn barycentric_at(&self, p: DVec3, d: f64) -> Option<(f64, f64)> {
        self.barycentric_and_fold(p, d).map(|(a, b, _)| (a, b))
    }

    /// [`Self::barycentric_at`] and `n(d)·n0` (`|n0|²` for parallel normals, → 0 as
    /// `T(d)` collapses).
    #[inline(always)]
    fn barycentric_and_fold(&self, p: DVec3, d: f64) -> Option<(f64, f64, f64)> {
        let n = self.n0 + self.n1 * d + self.n2 * (d * d);
        let along = n.dot(self.n0);
        if along <= 0.0 {
            return None;
        }
        let nn = n.length_squared();
        if nn <= 0.0 || !nn.is_finite() {
            return None;
        }
        let a = self.va + self.na * d;
        let ab = self.e1 + self.f1 * d;
        let ac = self.e2 + self.f2 * d;
        let ap = p - a;
        // P = A + β AB + γ AC (in the plane)
        let inv = 1.0 / nn;
        let beta = ap.cross(ac).dot(n) * inv;
        let gamma = ab.cross(ap).dot(n) * inv;
        Some((1.0 - beta - gamma, beta, along))
    }

    /// Map `p` into this triangle's normal volume within `|d| ≤ window`: the valid
    /// root of smallest `|d|` whose barycentrics are all `≥ −eps`, or `None`.
    #[inline(always)]
    pub fn map(&self, p: DVec3, window: f64, eps: f64) -> Option<NvCoord> {
        let c = self.cubic(p);
        let w = window;
        // Fast path: |g'| ≥ |c1| − (2|c2| + 3|c3|w)w > 0 on the window, so g is monotone
        // there and has one root at most, bracketed by the window's ends.
        if c[1].abs() > (2.0 * c[2].abs() + 3.0 * c[3].abs() * w) * w {
            let (glo, ghi) = (eval(c, -w), eval(c, w));
            // (a root at an end of the window goes to the general path below)
            if glo != 0.0 && ghi != 0.0 {
                if (glo < 0.0) == (ghi < 0.0) {
                    return None;
                }
                // start from the quadratic's root near the line's (c3 is of second
                // order in the normals' differences, so Newton is then done in a step)
                let disc = c[1] * c[1] - 4.0 * c[0] * c[2];
                let start = if disc >= 0.0 {
                    -2.0 * c[0] / (c[1] + disc.sqrt().copysign(c[1]))
                } else {
                    -c[0] / c[1]
                };
                return self.valid_root(p, polish(c, -w, w, glo, start.clamp(-w, w)), eps);
            }
        }
        self.map_general(p, c, w, eps)
    }

    /// [`Self::map`] by all the real roots of the cubic `c` of `p` in the window.
    fn map_general(&self, p: DVec3, c: [f64; 4], w: f64, eps: f64) -> Option<NvCoord> {
        let mut roots = [0.0f64; 3];
        let n = real_roots_in(c, -w, w, &mut roots);
        let mut best: Option<NvCoord> = None;
        for &d in &roots[..n] {
            if best.is_some_and(|b| d.abs() >= b.d.abs()) {
                continue;
            }
            if let Some(c) = self.valid_root(p, d, eps) {
                best = Some(c);
            }
        }
        best
    }

    /// The coordinates of `p` at root `d` of its cubic, when valid: `T(d)` not folded
    /// over, barycentrics all `≥ −eps`, and `p` given back.
    #[inline(always)]
    fn valid_root(&self, p: DVec3, d: f64, eps: f64) -> Option<NvCoord> {
        let (alpha, beta, fold) = self.barycentric_and_fold(p, d)?;
        let gamma = 1.0 - alpha - beta;
        if !(alpha >= -eps && beta >= -eps && gamma >= -eps) {
            return None;
        }
        let c = NvCoord { alpha, beta, d };
        // where converging normals collapse T(d) (their focal point) g(d) vanishes
        // without P lying in T(d): accept only roots that give P back (sizes in the
        // L1 norm: within √3 of the Euclidean ones, no sqrt). While |n(d)| ≥ |n0|/4,
        // P lies in the plane of T(d) to the root's precision and is given back to
        // rounding: no need to check.
        let tol = 1e-9 * (self.size + (p - self.va).abs().element_sum());
        (fold >= 0.25 * self.n0n0 || (self.point(c) - p).length_squared() <= tol * tol).then_some(c)
    }
}

#[inline]
fn eval(c: [f64; 4], x: f64) -> f64 {
    ((c[3] * x + c[2]) * x + c[1]) * x + c[0]
}

#[inline]
fn deriv(c: [f64; 4], x: f64) -> f64 {
    (3.0 * c[3] * x + 2.0 * c[2]) * x + c[1]
}

/// Roots of `a x² + b x + c` (stable form; degenerates to the line), written to
/// `out`; returns how many.
#[inline]
fn quadratic_roots(a: f64, b: f64, c: f64, out: &mut [f64; 2]) -> usize {
    if a == 0.0 {
        if b == 0.0 {
            return 0;
        }
        out[0] = -c / b;
        return 1;
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return 0;
    }
    let s = disc.sqrt();
    let q = -0.5 * (b + if b >= 0.0 { s } else { -s });
    if q == 0.0 {
        out[0] = 0.0;
        return 1;
    }
    out[0] = q / a;
    out[1] = c / q;
    2
}

/// Solve on a bracket `[lo, hi]` where `g(lo)` and `g(hi)` differ in sign and `g` is
/// monotone: safeguarded Newton from `start`, falling back to bisection. Stops when
/// a step, or the step that would follow it (Newton converges quadratically near a
/// simple root), is below 1e-14 of the bracket.
#[inline]
fn polish(c: [f64; 4], mut lo: f64, mut hi: f64, mut glo: f64, start: f64) -> f64 {
    let mut x = start;
    let tol = 1e-14 * (hi - lo);
    for _ in 0..100 {
        let gx = eval(c, x);
        if gx == 0.0 {
            return x;
        }
        if (gx < 0.0) == (glo < 0.0) {
            lo = x;
            glo = gx;
        } else {
            hi = x;
        }
        let dg = deriv(c, x);
        let mut nx = x - gx / dg;
        let newton = nx > lo && nx < hi && nx.is_finite();
        if !newton {
            nx = 0.5 * (lo + hi);
        }
        let step = (nx - x).abs();
        // after a Newton step, quadratic convergence: the next step would be about
        // |g''/2g'|·step²; stop when that (×4) is below the tolerance too
        // (as `next·|g'| ≤ tol·|g'|`, without a division)
        let next_ok =
            newton && 4.0 * (c[2] + 3.0 * c[3] * nx).abs() * step * step <= tol * dg.abs();
        if step <= tol || next_ok || step <= 4.0 * f64::EPSILON * x.abs() || hi - lo == 0.0 {
            return nx;
        }
        if nx == lo || nx == hi {
            return nx;
        }
        x = nx;
    }
    x
}

/// Real roots of the cubic `c` in `[lo, hi]`, ascending, into `out`; returns how
/// many (at most 3). Robust for any leading coefficient, including zero.
pub fn real_roots_in(c: [f64; 4], lo: f64, hi: f64, out: &mut [f64; 3]) -> usize {
    // cut points: lo, critical points inside (lo, hi), hi
    let mut crit = [0.0f64; 2];
    let nc = quadratic_roots(3.0 * c[3], 2.0 * c[2], c[1], &mut crit);
    let mut cuts = [lo, 0.0, 0.0, hi];
    let mut k = 1;
    let (mut c0, mut c1) = (crit[0], crit[1]);
    if nc == 2 && c0 > c1 {
        std::mem::swap(&mut c0, &mut c1);
    }
    for &x in [c0, c1].iter().take(nc) {
        if x > lo && x < hi && x.is_finite() {
            cuts[k] = x;
            k += 1;
        }
    }
    cuts[k] = hi;
    let cuts = &cuts[..=k];
    let scale =
        c[0].abs() + (c[1].abs() + (c[2].abs() + c[3].abs() * hi.abs()) * hi.abs()) * hi.abs();
    let tol = 1e-13 * scale;
    let mut n = 0;
    let mut push = |x: f64, out: &mut [f64; 3]| {
        if n < 3 && (n == 0 || x > out[n - 1]) {
            out[n] = x;
            n += 1;
        }
    };
    let mut ga = eval(c, cuts[0]);
    if ga == 0.0 {
        push(cuts[0], out);
    }
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let gb = eval(c, b);
        if gb == 0.0 {
            push(b, out);
        } else if ga != 0.0 && (ga < 0.0) != (gb < 0.0) {
            let r = polish(c, a, b, ga, 0.5 * (a + b));
            push(r, out);
        } else if b < hi && gb.abs() <= tol {
            // a double root touching zero at a critical point
            push(b, out);
        }
        ga = gb;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reproducible stream of uniform numbers in [0, 1) (SplitMix64).
    fn uniform(mut state: u64) -> impl FnMut() -> f64 {
        move || (crate::sensor::rng::splitmix64(&mut state) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn roots(c: [f64; 4], lo: f64, hi: f64) -> Vec<f64> {
        let mut o = [0.0; 3];
        let n = real_roots_in(c, lo, hi, &mut o);
        o[..n].to_vec()
    }

    #[test]
    fn cubic_quadratic_linear_and_constant() {
        // (x-1)(x+0.5)(x-0.25)
        let c = [0.125, -0.375, -0.75, 1.0];
        let r = roots(c, -2.0, 2.0);
        assert_eq!(r.len(), 3);
        for (a, b) in r.iter().zip([-0.5, 0.25, 1.0]) {
            assert!((a - b).abs() < 1e-14, "{r:?}");
        }
        assert_eq!(roots(c, 0.0, 0.9).len(), 1);
        // quadratic with a tiny cubic term: x^2 - 0.04
        let r = roots([-0.04, 0.0, 1.0, 1e-20], -1.0, 1.0);
        assert_eq!(r.len(), 2);
        assert!((r[0] + 0.2).abs() < 1e-14 && (r[1] - 0.2).abs() < 1e-14);
        // line
        let r = roots([0.3, -2.0, 0.0, 0.0], -1.0, 1.0);
        assert_eq!(r, vec![0.15]);
        assert!(roots([1.0, 0.0, 0.0, 0.0], -1.0, 1.0).is_empty());
        // double root x^2
        let r = roots([0.0, 0.0, 1.0, 0.0], -1.0, 1.0);
        assert_eq!(r, vec![0.0]);
    }

    #[test]
    fn flat_triangle_gives_signed_plane_distance() {
        let n = DVec3::Z;
        let t = NvTriangle::new(DVec3::ZERO, DVec3::X, DVec3::Y, n, n, n);
        let c = t.map(DVec3::new(0.2, 0.3, 0.7), 1.0, 1e-9).unwrap();
        assert!((c.d - 0.7).abs() < 1e-15);
        assert!((c.alpha - 0.5).abs() < 1e-15 && (c.beta - 0.2).abs() < 1e-15);
        let c = t.map(DVec3::new(0.2, 0.3, -0.4), 1.0, 1e-9).unwrap();
        assert!((c.d + 0.4).abs() < 1e-15);
        assert!(t.map(DVec3::new(0.2, 0.3, 2.0), 1.0, 1e-9).is_none());
        assert!(t.map(DVec3::new(2.0, 0.3, 0.1), 1.0, 1e-9).is_none());
    }

    #[test]
    fn collapsed_offset_triangle_is_not_a_mapping() {
        // normals converging on the point (0.25, 0.25, 1): T(1) collapses to it
        let (va, vb, vc) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        let focus = DVec3::new(0.25, 0.25, 1.0);
        let t = NvTriangle::new(va, vb, vc, focus - va, focus - vb, focus - vc);
        let p = DVec3::new(0.9, -0.3, 1.0); // in the collapsed plane, far outside
        if let Some(c) = t.map(p, 2.0, 1e-9) {
            assert!((t.point(c) - p).length() < 1e-9);
        }
    }

    #[test]
    fn random_points_round_trip() {
        let mut rnd = uniform(0x1234_5678_9abc_def0u64);
        let mut tested = 0;
        for _ in 0..4000 {
            let mut v = || DVec3::new(rnd(), rnd(), rnd());
            let (va, vb, vc) = (v() * 2.0, v() * 2.0, v() * 2.0);
            let n0 = (vb - va).cross(vc - va).normalize();
            let mut tilt = || (n0 + (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * 0.8).normalize();
            let t = NvTriangle::new(va, vb, vc, tilt(), tilt(), tilt());
            let (a, b) = (rnd(), rnd());
            let (a, b) = if a + b > 1.0 {
                (1.0 - a, 1.0 - b)
            } else {
                (a, b)
            };
            let want = NvCoord {
                alpha: a,
                beta: b,
                d: (rnd() - 0.5) * 0.2,
            };
            if t.n0.length() < 0.2 || t.barycentric_at(t.point(want), want.d).is_none() {
                continue; // a sliver, or an offset triangle that has folded over
            }
            tested += 1;
            let p = t.point(want);
            let got = t.map(p, 0.2, 1e-9).expect("inside its own normal volume");
            let back = t.point(got);
            assert!((back - p).length() < 1e-9, "{want:?} {got:?}");
            assert!(got.d.abs() <= want.d.abs() + 1e-12);
        }
        assert!(tested > 1000, "only {tested} cases");
    }

    #[test]
    fn the_fast_path_agrees_with_all_roots() {
        // strongly varying normals (general cubics) and points inside and around the
        // normal volume: the monotone fast path finds the root all roots give
        let mut rnd = uniform(0x0fed_cba9_8765_4321u64);
        let (mut found, mut general) = (0, 0);
        for case in 0..20000 {
            let mut v = || DVec3::new(rnd(), rnd(), rnd());
            let (va, vb, vc) = (v(), v(), v());
            let n0 = (vb - va).cross(vc - va).normalize();
            let spread = [0.05, 0.5, 1.5][case % 3];
            let mut tilt = || (n0 + (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * spread).normalize();
            let t = NvTriangle::new(va, vb, vc, tilt(), tilt(), tilt());
            let p = (va + vb + vc) / 3.0 + (DVec3::new(rnd(), rnd(), rnd()) - 0.5) * 0.8;
            let w = 0.05 + rnd();
            let c = t.cubic(p);
            let fast = t.map(p, w, 1e-9);
            let all = t.map_general(p, c, w, 1e-9);
            match (fast, all) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    found += 1;
                    let tol = 1e-9 * (1.0 + b.d.abs());
                    assert!((a.d - b.d).abs() <= tol, "{case}: {a:?} vs {b:?}");
                    assert!((a.alpha - b.alpha).abs() < 1e-6 && (a.beta - b.beta).abs() < 1e-6);
                }
                _ => panic!("{case}: fast {fast:?}, all roots {all:?}"),
            }
            if c[1].abs() <= (2.0 * c[2].abs() + 3.0 * c[3].abs() * w) * w {
                general += 1;
            }
        }
        // both paths are exercised
        assert!(
            found > 2000 && general > 2000 && general < 18000,
            "{found} mappings, {general} general"
        );
    }
}
