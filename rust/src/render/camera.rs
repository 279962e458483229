//! Based on: the standard look-at camera with orthographic and perspective
//! projection (beyond the paper: the pictures of SPEC §0 "files, pictures" and the
//! two orthogonal views of SPEC §9).
//!
//! World → pixel: `x_px = W/2 + f·(r·(P−E)) / w`, `y_px = H/2 − f·(u·(P−E)) / w`,
//! with the camera basis right `r`, up `u`, forward `d` (unit, right-handed
//! `r = d × u`), eye `E`, and `w = 1` (orthographic, `f = H / (2·half_height)`) or
//! `w = d·(P−E)` (perspective, `f = H / (2·tan(fov_y/2))`). Pixel centres are at
//! `(i + ½, j + ½)`; row 0 is the top of the image.
//!
//! Named views (+y up): `front` looks from +z towards −z, `back` from −z, `side`
//! (= `right`) from +x, `left` from −x, `top` from +y (image up = −z), `bottom`
//! from −y. An azimuth turns the eye about +y from +z towards +x; an elevation lifts
//! it towards +y.

use crate::error::{Error, Result};
use crate::math::DVec3;

/// How the camera projects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Projection {
    /// parallel projection; `half_height` is half the visible world height
    Orthographic,
    /// pin-hole projection with the vertical field of view in degrees (0 < fov < 180)
    Perspective {
        /// vertical field of view, degrees
        fov_y_deg: f64,
    },
}

/// A viewing direction: azimuth and elevation in degrees (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// degrees about +y, from +z towards +x
    pub azimuth_deg: f64,
    /// degrees above the horizontal plane (±90 = top/bottom)
    pub elevation_deg: f64,
}

impl View {
    /// The named views: front, back, side/right, left, top, bottom.
    pub fn named(name: &str) -> Result<View> {
        let (az, el) = match name.to_ascii_lowercase().as_str() {
            "front" => (0.0, 0.0),
            "back" => (180.0, 0.0),
            "side" | "right" => (90.0, 0.0),
            "left" => (-90.0, 0.0),
            "top" => (0.0, 90.0),
            "bottom" => (0.0, -90.0),
            other => {
                return Err(Error::invalid(format!(
                    "unknown view {other:?}; expected front, back, side, right, left, top, \
                     bottom (or an azimuth/elevation)"
                )))
            }
        };
        Ok(View {
            azimuth_deg: az,
            elevation_deg: el,
        })
    }

    /// Unit vector from the target towards the eye.
    pub fn eye_direction(&self) -> DVec3 {
        let (az, el) = (
            self.azimuth_deg.to_radians(),
            self.elevation_deg.to_radians(),
        );
        DVec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos())
    }
}

/// A camera: eye, orthonormal basis and projection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// eye position
    pub eye: DVec3,
    /// unit viewing direction
    pub forward: DVec3,
    /// unit image-right direction
    pub right: DVec3,
    /// unit image-up direction
    pub up: DVec3,
    /// projection
    pub projection: Projection,
    /// orthographic: half the visible world height (ignored for perspective)
    pub half_height: f64,
}

/// A point in screen space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScreenPoint {
    /// pixel column (continuous; pixel centres at i + ½)
    pub x: f64,
    /// pixel row from the top (continuous)
    pub y: f64,
    /// depth key, linear in screen space, smaller = nearer
    /// (orthographic: distance along `forward`; perspective: −1/distance)
    pub z: f64,
    /// 1/w for perspective-correct interpolation (1 for orthographic)
    pub inv_w: f64,
    /// false when the point is behind the eye (perspective) — not drawable
    pub visible: bool,
}

impl Camera {
    /// A camera at `eye` looking at `target` with `up` as the image-up hint.
    pub fn look_at(
        eye: DVec3,
        target: DVec3,
        up_hint: DVec3,
        projection: Projection,
        half_height: f64,
    ) -> Result<Camera> {
        let forward = (target - eye).normalize_or_zero();
        if forward == DVec3::ZERO {
            return Err(Error::invalid("camera eye and target coincide"));
        }
        let mut right = forward.cross(up_hint).normalize_or_zero();
        if right == DVec3::ZERO {
            // Looking along the up hint: fall back to −z as image up (top view).
            right = forward.cross(DVec3::NEG_Z).normalize_or_zero();
        }
        let up = right.cross(forward);
        if let Projection::Perspective { fov_y_deg } = projection {
            if !(fov_y_deg > 0.0 && fov_y_deg < 180.0) {
                return Err(Error::invalid(format!(
                    "perspective field of view must be in (0, 180) degrees; got {fov_y_deg}"
                )));
            }
        } else if !(half_height > 0.0 && half_height.is_finite()) {
            return Err(Error::invalid(format!(
                "orthographic half height must be positive; got {half_height}"
            )));
        }
        Ok(Camera {
            eye,
            forward,
            right,
            up,
            projection,
            half_height,
        })
    }

    /// A camera looking along `view` that frames the box `lo..hi` in a
    /// `width × height` image, leaving `margin` (a fraction, e.g. 0.05) on each side.
    pub fn fit(
        lo: [f32; 3],
        hi: [f32; 3],
        view: View,
        projection: Projection,
        width: usize,
        height: usize,
        margin: f64,
    ) -> Result<Camera> {
        if width == 0 || height == 0 {
            return Err(Error::invalid(format!(
                "image size must be positive; got {width}×{height}"
            )));
        }
        let lo = crate::math::dv(lo);
        let hi = crate::math::dv(hi);
        let centre = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-9);
        let dir = view.eye_direction();
        let aspect = width as f64 / height as f64;
        let m = 1.0 + 2.0 * margin.max(0.0);
        // Basis from a provisional camera; the eye is placed below.
        let probe = Camera::look_at(centre + dir, centre, DVec3::Y, projection, 1.0)?;
        // Extent of the box corners in the image plane.
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for i in 0..8 {
            let c = DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            ) - centre;
            let (x, y) = (c.dot(probe.right), c.dot(probe.up));
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let mid = centre + probe.right * (x0 + x1) * 0.5 + probe.up * (y0 + y1) * 0.5;
        let half_w = ((x1 - x0) * 0.5).max(1e-9);
        let half_h = ((y1 - y0) * 0.5).max(1e-9);
        let half_height = half_w.max(half_h * aspect) / aspect * m;
        let eye = match projection {
            Projection::Orthographic => mid + dir * (2.0 * radius + 1.0),
            Projection::Perspective { fov_y_deg } => {
                // The nearest eye distance D from `mid` (along −forward) at which every
                // box corner is inside the margin-shrunk frustum: a corner at lateral
                // (x, y) and depth z beyond `mid` needs |x| ≤ tx (D + z), |y| ≤ ty (D + z).
                let ty = (fov_y_deg.to_radians() * 0.5).tan() / m;
                let tx = ty * aspect;
                let mut dist: f64 = 0.0;
                for i in 0..8 {
                    let c = DVec3::new(
                        if i & 1 == 0 { lo.x } else { hi.x },
                        if i & 2 == 0 { lo.y } else { hi.y },
                        if i & 4 == 0 { lo.z } else { hi.z },
                    ) - mid;
                    let (x, y, z) = (c.dot(probe.right), c.dot(probe.up), c.dot(probe.forward));
                    dist = dist
                        .max(x.abs() / tx - z)
                        .max(y.abs() / ty - z)
                        .max(1e-3 * radius - z);
                }
                mid + dir * dist
            }
        };
        Camera {
            eye,
            half_height,
            ..probe
        }
        .checked()
    }

    fn checked(self) -> Result<Camera> {
        Camera::look_at(
            self.eye,
            self.eye + self.forward,
            self.up,
            self.projection,
            self.half_height,
        )
    }

    /// Pixels per world unit at unit distance (`f` in the module docs).
    pub fn focal(&self, height: usize) -> f64 {
        match self.projection {
            Projection::Orthographic => height as f64 / (2.0 * self.half_height),
            Projection::Perspective { fov_y_deg } => {
                height as f64 / (2.0 * (fov_y_deg.to_radians() * 0.5).tan())
            }
        }
    }

    /// Project a world point into a `width × height` image.
    #[inline]
    pub fn project(&self, p: DVec3, width: usize, height: usize, focal: f64) -> ScreenPoint {
        let q = p - self.eye;
        let (x, y, d) = (q.dot(self.right), q.dot(self.up), q.dot(self.forward));
        let (w2, h2) = (width as f64 * 0.5, height as f64 * 0.5);
        match self.projection {
            Projection::Orthographic => ScreenPoint {
                x: w2 + focal * x,
                y: h2 - focal * y,
                z: d,
                inv_w: 1.0,
                visible: true,
            },
            Projection::Perspective { .. } => {
                let near = 1e-6;
                let inv = 1.0 / d.max(near);
                ScreenPoint {
                    x: w2 + focal * x * inv,
                    y: h2 - focal * y * inv,
                    z: -inv,
                    inv_w: inv,
                    visible: d > near,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_views_look_along_axes() {
        let c = Camera::fit(
            [-1.0; 3],
            [1.0; 3],
            View::named("front").unwrap(),
            Projection::Orthographic,
            100,
            100,
            0.0,
        )
        .unwrap();
        assert!((c.forward - DVec3::NEG_Z).length() < 1e-12);
        assert!((c.right - DVec3::X).length() < 1e-12);
        assert!((c.up - DVec3::Y).length() < 1e-12);
        let s = Camera::fit(
            [-1.0; 3],
            [1.0; 3],
            View::named("side").unwrap(),
            Projection::Orthographic,
            100,
            100,
            0.0,
        )
        .unwrap();
        assert!((s.forward - DVec3::NEG_X).length() < 1e-12);
        assert!((s.right - DVec3::NEG_Z).length() < 1e-12);
        let t = Camera::fit(
            [-1.0; 3],
            [1.0; 3],
            View::named("top").unwrap(),
            Projection::Orthographic,
            100,
            100,
            0.0,
        )
        .unwrap();
        assert!((t.forward - DVec3::NEG_Y).length() < 1e-12);
        assert!((t.up - DVec3::NEG_Z).length() < 1e-9);
        assert!(View::named("diagonal").is_err());
    }

    #[test]
    fn orthographic_fit_maps_box_to_image_edges() {
        let c = Camera::fit(
            [-1.0, -2.0, -1.0],
            [1.0, 2.0, 1.0],
            View::named("front").unwrap(),
            Projection::Orthographic,
            200,
            100,
            0.0,
        )
        .unwrap();
        let f = c.focal(100);
        let top = c.project(DVec3::new(0.0, 2.0, 0.0), 200, 100, f);
        let bottom = c.project(DVec3::new(1.0, -2.0, 0.0), 200, 100, f);
        assert!((top.y - 0.0).abs() < 1e-9 && (top.x - 100.0).abs() < 1e-9);
        assert!((bottom.y - 100.0).abs() < 1e-9 && (bottom.x - 125.0).abs() < 1e-9);
    }

    #[test]
    fn perspective_keeps_the_box_in_view() {
        let c = Camera::fit(
            [-1.0; 3],
            [1.0; 3],
            View {
                azimuth_deg: 30.0,
                elevation_deg: 20.0,
            },
            Projection::Perspective { fov_y_deg: 40.0 },
            120,
            80,
            0.0,
        )
        .unwrap();
        let f = c.focal(80);
        let mut touches = false;
        for i in 0..8 {
            let p = DVec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            );
            let s = c.project(p, 120, 80, f);
            let e = 1e-9;
            assert!(s.visible && s.x >= -e && s.x <= 120.0 + e && s.y >= -e && s.y <= 80.0 + e);
            touches |= s.x < 1e-6 || s.x > 120.0 - 1e-6 || s.y < 1e-6 || s.y > 80.0 - 1e-6;
        }
        assert!(touches, "with no margin the box fills the frame");
    }
}
