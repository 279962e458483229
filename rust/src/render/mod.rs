//! Based on: z-buffered software rendering with Lambert + ambient shading
//! (beyond the paper: the pictures of SPEC §0 and the diagnostics of paper fig. 9).
//!
//! [`render`] draws a triangle mesh into an RGBA image: rasterise a visibility
//! buffer ([`raster`]), shade each pixel from its nearest triangle (texture, per-vertex
//! or per-face colours, smooth or flat normals, two-sided lighting), draw the line
//! overlay (skeleton segments and joint dots), then average `supersample²` samples
//! per output pixel. Every pass is parallel over rows and deterministic.

pub mod camera;
pub mod raster;

use rayon::prelude::*;

pub use camera::{Camera, Projection, ScreenPoint, View};

use crate::error::{Error, Result};
use crate::math::{dv, DVec3};

/// The most samples (pixels × supersample²) one render may use.
pub const MAX_SAMPLES: usize = 1 << 26;

/// An RGBA image, row-major from the top row: `height × width × 4` bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// width in pixels
    pub width: usize,
    /// height in pixels
    pub height: usize,
    /// `height·width·4` bytes, RGBA
    pub rgba: Vec<u8>,
}

/// A texture image: `height × width × 4` RGBA bytes, row 0 = top of the picture
/// (so texture coordinate v = 1 is row 0, as OBJ has it).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Texture {
    /// width in texels
    pub width: usize,
    /// height in texels
    pub height: usize,
    /// `height·width·4` bytes
    pub rgba: Vec<u8>,
}

/// Surface colours.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Colors {
    /// the base colour (or the texture, when one is given with UVs)
    #[default]
    None,
    /// per-vertex RGB: `#V × 3`, interpolated
    Vertex(Vec<[u8; 3]>),
    /// per-face RGB: `#F × 3`
    Face(Vec<[u8; 3]>),
}

/// How surfaces are lit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shading {
    /// Lambert + ambient with interpolated vertex normals
    Smooth,
    /// Lambert + ambient with face normals
    Flat,
    /// the colours as they are (for label and scalar diagnostics)
    Unlit,
}

/// Lines and dots drawn over the mesh (a skeleton).
#[derive(Debug, Clone, PartialEq)]
pub struct Overlay {
    /// positions: `#P × 3` (joints)
    pub points: Vec<[f32; 3]>,
    /// segments: `#S × 2` indices into `points`
    pub segments: Vec<[u32; 2]>,
    /// segment colour RGBA
    pub line_color: [u8; 4],
    /// dot colour RGBA
    pub point_color: [u8; 4],
    /// line width in output pixels
    pub line_width: f64,
    /// dot radius in output pixels (0 = no dots)
    pub point_radius: f64,
    /// draw over everything (true) or hide behind the surface (false)
    pub on_top: bool,
}

/// Texture coordinates `#UV × 2` and their per-corner indices `#F × 3`.
pub type Uvs<'a> = (&'a [[f32; 2]], &'a [[u32; 3]]);

/// What to draw.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// positions: `#V × 3`
    pub vertices: &'a [[f32; 3]],
    /// counter-clockwise triangles: `#F × 3`
    pub faces: &'a [[u32; 3]],
    /// unit vertex normals `#V × 3` for smooth shading (computed when `None`)
    pub normals: Option<&'a [[f32; 3]]>,
    /// texture coordinates `#UV × 2` and per-corner indices `#F × 3`
    pub uvs: Option<Uvs<'a>>,
    /// explicit colours (take precedence over the texture)
    pub colors: &'a Colors,
    /// texture image (used with `uvs` when `colors` is `None`)
    pub texture: Option<&'a Texture>,
    /// skeleton overlay
    pub overlay: Option<&'a Overlay>,
}

/// How to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// output width in pixels
    pub width: usize,
    /// output height in pixels
    pub height: usize,
    /// the camera
    pub camera: Camera,
    /// background RGBA
    pub background: [u8; 4],
    /// lighting model
    pub shading: Shading,
    /// surface colour when there are no colours and no texture
    pub base_color: [u8; 3],
    /// ambient light (0..1)
    pub ambient: f64,
    /// diffuse light (0..1)
    pub diffuse: f64,
    /// direction towards the light in camera space (x right, y up, z towards the viewer)
    pub light: [f64; 3],
    /// samples per pixel along each axis (1 = none, 2–4 anti-alias)
    pub supersample: usize,
}

impl RenderOptions {
    /// Defaults for a `width × height` picture seen by `camera`: white background,
    /// smooth shading, light from the upper left front, 2× supersampling.
    pub fn new(width: usize, height: usize, camera: Camera) -> Self {
        RenderOptions {
            width,
            height,
            camera,
            background: [255, 255, 255, 255],
            shading: Shading::Smooth,
            base_color: [196, 200, 210],
            ambient: 0.3,
            diffuse: 0.75,
            light: [-0.35, 0.55, 0.75],
            supersample: 2,
        }
    }
}

fn validate(scene: &Scene<'_>, o: &RenderOptions) -> Result<()> {
    let nv = scene.vertices.len();
    let nf = scene.faces.len();
    if o.width == 0 || o.height == 0 {
        return Err(Error::invalid(format!(
            "image size must be positive; got {}×{}",
            o.width, o.height
        )));
    }
    if !(1..=8).contains(&o.supersample) {
        return Err(Error::invalid(format!(
            "supersample must be 1..=8; got {}",
            o.supersample
        )));
    }
    let samples = o
        .width
        .saturating_mul(o.height)
        .saturating_mul(o.supersample * o.supersample);
    if samples > MAX_SAMPLES {
        return Err(Error::invalid(format!(
            "{}×{} pixels × {}² samples is more than {MAX_SAMPLES} samples; use a smaller \
             size or supersample",
            o.width, o.height, o.supersample
        )));
    }
    for (row, f) in scene.faces.iter().enumerate() {
        for &i in f {
            if i as usize >= nv {
                return Err(Error::IndexOutOfRange {
                    what: "faces".into(),
                    row,
                    index: i as u64,
                    len: nv,
                });
            }
        }
    }
    let rows = |what: &str, got: usize, want: usize, of: &str| -> Result<()> {
        if got != want {
            return Err(Error::Shape {
                what: what.into(),
                expected: format!("{want} rows (one per {of})"),
                got: format!("{got} rows"),
            });
        }
        Ok(())
    };
    match scene.colors {
        Colors::None => {}
        Colors::Vertex(c) => rows("vertex colors", c.len(), nv, "vertex")?,
        Colors::Face(c) => rows("face colors", c.len(), nf, "face")?,
    }
    if let Some(n) = scene.normals {
        rows("normals", n.len(), nv, "vertex")?;
    }
    if let Some((uv, uvf)) = scene.uvs {
        rows("uv_faces", uvf.len(), nf, "face")?;
        for (row, f) in uvf.iter().enumerate() {
            for &i in f {
                if i as usize >= uv.len() {
                    return Err(Error::IndexOutOfRange {
                        what: "uv_faces".into(),
                        row,
                        index: i as u64,
                        len: uv.len(),
                    });
                }
            }
        }
    }
    if let Some(t) = scene.texture {
        if t.width == 0 || t.height == 0 || t.rgba.len() != t.width * t.height * 4 {
            return Err(Error::Shape {
                what: "texture".into(),
                expected: "a non-empty height × width × 4 RGBA image".into(),
                got: format!("{} bytes for {}×{}", t.rgba.len(), t.width, t.height),
            });
        }
    }
    if let Some(ov) = scene.overlay {
        for (row, s) in ov.segments.iter().enumerate() {
            for &i in s {
                if i as usize >= ov.points.len() {
                    return Err(Error::IndexOutOfRange {
                        what: "segments".into(),
                        row,
                        index: i as u64,
                        len: ov.points.len(),
                    });
                }
            }
        }
        for (row, p) in ov.points.iter().enumerate() {
            if !p.iter().all(|x| x.is_finite()) {
                return Err(Error::NonFinite {
                    what: "points".into(),
                    row,
                });
            }
        }
    }
    Ok(())
}

/// Render `scene` as `options` say. Errors name the array and row at fault.
pub fn render(scene: &Scene<'_>, options: &RenderOptions) -> Result<Image> {
    validate(scene, options)?;
    let ss = options.supersample;
    let (w, h) = (options.width * ss, options.height * ss);
    let cam = &options.camera;
    let focal = cam.focal(h);

    let screen: Vec<ScreenPoint> = scene
        .vertices
        .par_iter()
        .map(|&p| cam.project(dv(p), w, h, focal))
        .collect();
    let vis = raster::rasterize(&screen, scene.faces, w, h);

    let computed;
    let normals: &[[f32; 3]] = match (options.shading, scene.normals) {
        (Shading::Smooth, Some(n)) => n,
        (Shading::Smooth, None) => {
            computed = crate::mesh::vertex_normals(scene.vertices, scene.faces).0;
            &computed
        }
        _ => &[],
    };
    let face_n: Vec<[f32; 3]> = if options.shading == Shading::Flat {
        crate::mesh::face_normals(scene.vertices, scene.faces)
    } else {
        Vec::new()
    };
    let l = DVec3::from_array(options.light);
    let light = (cam.right * l.x + cam.up * l.y - cam.forward * l.z).normalize_or_zero();
    let to_eye = -cam.forward;
    let shader = Shader {
        scene,
        options,
        screen: &screen,
        normals,
        face_n: &face_n,
        light,
        to_eye,
    };

    let bg = options.background.map(|c| c as f32 / 255.0);
    let mut buf = vec![[0f32; 4]; w * h];
    buf.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, px) in row.iter_mut().enumerate() {
            let t = vis.id[y * w + x];
            *px = if t == raster::NONE {
                bg
            } else {
                let c = shader.shade(t as usize, x as f64 + 0.5, y as f64 + 0.5);
                [c[0], c[1], c[2], 1.0]
            };
        }
    });
    if let Some(ov) = scene.overlay {
        draw_overlay(&mut buf, &vis, ov, cam, focal, ss as f64);
    }
    Ok(downsample(&buf, w, h, ss))
}

struct Shader<'a> {
    scene: &'a Scene<'a>,
    options: &'a RenderOptions,
    screen: &'a [ScreenPoint],
    normals: &'a [[f32; 3]],
    face_n: &'a [[f32; 3]],
    light: DVec3,
    to_eye: DVec3,
}

fn rgb(c: [u8; 3]) -> [f64; 3] {
    [
        c[0] as f64 / 255.0,
        c[1] as f64 / 255.0,
        c[2] as f64 / 255.0,
    ]
}

impl Shader<'_> {
    fn shade(&self, t: usize, px: f64, py: f64) -> [f32; 3] {
        let f = self.scene.faces[t];
        let s = &raster::corners(self.screen, f);
        // perspective-correct barycentrics
        let b = raster::barycentric(s, px, py).unwrap_or([1.0 / 3.0; 3]);
        let q = [b[0] * s[0].inv_w, b[1] * s[1].inv_w, b[2] * s[2].inv_w];
        let sum = q[0] + q[1] + q[2];
        let b = if sum != 0.0 {
            [q[0] / sum, q[1] / sum, q[2] / sum]
        } else {
            b
        };
        let base = match self.scene.colors {
            Colors::Face(c) => rgb(c[t]),
            Colors::Vertex(c) => {
                let (a, bb, cc) = (
                    rgb(c[f[0] as usize]),
                    rgb(c[f[1] as usize]),
                    rgb(c[f[2] as usize]),
                );
                std::array::from_fn(|k| a[k] * b[0] + bb[k] * b[1] + cc[k] * b[2])
            }
            Colors::None => match (self.scene.texture, self.scene.uvs) {
                (Some(tex), Some((uv, uvf))) => {
                    let g = uvf[t];
                    let (u0, u1, u2) = (uv[g[0] as usize], uv[g[1] as usize], uv[g[2] as usize]);
                    let u = u0[0] as f64 * b[0] + u1[0] as f64 * b[1] + u2[0] as f64 * b[2];
                    let v = u0[1] as f64 * b[0] + u1[1] as f64 * b[1] + u2[1] as f64 * b[2];
                    sample(tex, u, v)
                }
                _ => rgb(self.options.base_color),
            },
        };
        let n = match self.options.shading {
            Shading::Unlit => return base.map(|c| c as f32),
            Shading::Flat => dv(self.face_n[t]),
            Shading::Smooth => {
                let (a, bb, c) = (
                    dv(self.normals[f[0] as usize]),
                    dv(self.normals[f[1] as usize]),
                    dv(self.normals[f[2] as usize]),
                );
                (a * b[0] + bb * b[1] + c * b[2]).normalize_or_zero()
            }
        };
        // two-sided: light the side that faces the viewer
        let n = if n.dot(self.to_eye) < 0.0 { -n } else { n };
        let k = (self.options.ambient + self.options.diffuse * n.dot(self.light).max(0.0)).min(1.0);
        base.map(|c| (c * k) as f32)
    }
}

/// Bilinear texture lookup with wrap-around; v = 1 is the top row.
pub fn sample(tex: &Texture, u: f64, v: f64) -> [f64; 3] {
    let (tw, th) = (tex.width as f64, tex.height as f64);
    let x = u * tw - 0.5;
    let y = (1.0 - v) * th - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let texel = |ix: f64, iy: f64| -> [f64; 3] {
        let i = (ix as i64).rem_euclid(tex.width as i64) as usize;
        let j = (iy as i64).rem_euclid(tex.height as i64) as usize;
        let o = (j * tex.width + i) * 4;
        rgb([tex.rgba[o], tex.rgba[o + 1], tex.rgba[o + 2]])
    };
    let (a, b, c, d) = (
        texel(x0, y0),
        texel(x0 + 1.0, y0),
        texel(x0, y0 + 1.0),
        texel(x0 + 1.0, y0 + 1.0),
    );
    std::array::from_fn(|k| {
        (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy
    })
}

fn blend(px: &mut [f32; 4], c: [u8; 4]) {
    let a = c[3] as f32 / 255.0;
    for k in 0..3 {
        px[k] = px[k] * (1.0 - a) + (c[k] as f32 / 255.0) * a;
    }
    px[3] = px[3] * (1.0 - a) + a;
}

fn draw_overlay(
    buf: &mut [[f32; 4]],
    vis: &raster::VisBuffer,
    ov: &Overlay,
    cam: &Camera,
    focal: f64,
    ss: f64,
) {
    let (w, h) = (vis.width, vis.height);
    let pts: Vec<ScreenPoint> = ov
        .points
        .iter()
        .map(|&p| cam.project(dv(p), w, h, focal))
        .collect();
    let passes = |z: f64, i: usize| -> bool {
        ov.on_top || z <= vis.depth[i] + 1e-6 * (1.0 + vis.depth[i].abs().min(1e12))
    };
    let r_line = (ov.line_width * ss * 0.5).max(0.5);
    for s in &ov.segments {
        let (a, b) = (pts[s[0] as usize], pts[s[1] as usize]);
        if !(a.visible && b.visible) {
            continue;
        }
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let len2 = dx * dx + dy * dy;
        let x0 = (a.x.min(b.x) - r_line).floor().max(0.0) as usize;
        let x1 = ((a.x.max(b.x) + r_line).ceil().max(0.0) as usize).min(w);
        let y0 = (a.y.min(b.y) - r_line).floor().max(0.0) as usize;
        let y1 = ((a.y.max(b.y) + r_line).ceil().max(0.0) as usize).min(h);
        for y in y0..y1 {
            for x in x0..x1 {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let t = if len2 > 0.0 {
                    (((px - a.x) * dx + (py - a.y) * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (cx, cy) = (a.x + t * dx, a.y + t * dy);
                if (px - cx).powi(2) + (py - cy).powi(2) <= r_line * r_line {
                    let i = y * w + x;
                    if passes(a.z + t * (b.z - a.z), i) {
                        blend(&mut buf[i], ov.line_color);
                    }
                }
            }
        }
    }
    if ov.point_radius > 0.0 {
        let r = ov.point_radius * ss;
        let ring = ss.max(1.0);
        let outline = [
            (ov.point_color[0] as f32 * 0.3) as u8,
            (ov.point_color[1] as f32 * 0.3) as u8,
            (ov.point_color[2] as f32 * 0.3) as u8,
            ov.point_color[3],
        ];
        for p in &pts {
            if !p.visible {
                continue;
            }
            let x0 = (p.x - r).floor().max(0.0) as usize;
            let x1 = ((p.x + r).ceil().max(0.0) as usize).min(w);
            let y0 = (p.y - r).floor().max(0.0) as usize;
            let y1 = ((p.y + r).ceil().max(0.0) as usize).min(h);
            for y in y0..y1 {
                for x in x0..x1 {
                    let d2 = (x as f64 + 0.5 - p.x).powi(2) + (y as f64 + 0.5 - p.y).powi(2);
                    let i = y * w + x;
                    if d2 <= r * r && passes(p.z, i) {
                        let c = if d2 > (r - ring).max(0.0).powi(2) {
                            outline
                        } else {
                            ov.point_color
                        };
                        blend(&mut buf[i], c);
                    }
                }
            }
        }
    }
}

fn downsample(buf: &[[f32; 4]], w: usize, h: usize, ss: usize) -> Image {
    let (ow, oh) = (w / ss, h / ss);
    let mut rgba = vec![0u8; ow * oh * 4];
    let inv = 1.0 / (ss * ss) as f32;
    rgba.par_chunks_mut(ow * 4)
        .enumerate()
        .for_each(|(y, row)| {
            for x in 0..ow {
                // premultiplied average so a transparent background does not bleed
                let mut acc = [0f32; 4];
                for sy in 0..ss {
                    for sx in 0..ss {
                        let p = buf[(y * ss + sy) * w + x * ss + sx];
                        for k in 0..3 {
                            acc[k] += p[k] * p[3];
                        }
                        acc[3] += p[3];
                    }
                }
                let a = acc[3] * inv;
                for k in 0..3 {
                    let c = if acc[3] > 0.0 { acc[k] / acc[3] } else { 0.0 };
                    row[x * 4 + k] = (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
                }
                row[x * 4 + 3] = (a.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
            }
        });
    Image {
        width: ow,
        height: oh,
        rgba,
    }
}

#[cfg(test)]
mod tests;
