//! Based on: the half-space (edge function) triangle rasteriser with a z-buffer and
//! the top-left fill rule (Pineda 1988; as in Direct3D/OpenGL), writing a
//! *visibility buffer* (nearest triangle id per pixel) that a later pass shades.
//!
//! Coverage: a pixel belongs to a triangle when its centre `(i+½, j+½)` is inside,
//! or on a top or left edge, so two triangles sharing an edge never both cover a
//! pixel and never leave a gap. Depth: the smaller key wins; equal keys go to the
//! lower triangle id, so the result does not depend on the order of work.
//!
//! Parallel and deterministic: the image is split into bands of rows; triangles
//! are binned to bands in index order; each band is rasterised by one task.

use rayon::prelude::*;

use super::camera::ScreenPoint;

/// Rows per band (the unit of parallel work).
pub const BAND_ROWS: usize = 16;

/// "No triangle" in the visibility buffer.
pub const NONE: u32 = u32::MAX;

/// The visibility buffer: per pixel the nearest depth key and triangle id.
#[derive(Debug, Clone)]
pub struct VisBuffer {
    /// image width in pixels
    pub width: usize,
    /// image height in pixels
    pub height: usize,
    /// depth key per pixel (row-major `height × width`), `f64::INFINITY` where empty
    pub depth: Vec<f64>,
    /// triangle id per pixel, [`NONE`] where empty
    pub id: Vec<u32>,
}

/// Edge function: twice the signed area of the triangle (a, b, p) in y-down screen
/// coordinates; positive when p is to the right of a→b as seen on screen.
#[inline]
pub fn edge(ax: f64, ay: f64, bx: f64, by: f64, px: f64, py: f64) -> f64 {
    (bx - ax) * (py - ay) - (by - ay) * (px - ax)
}

/// Barycentric weights of the pixel centre `(px, py)` in the screen triangle
/// `s[0..3]` (screen-linear, not perspective-corrected). `None` when degenerate.
#[inline]
pub fn barycentric(s: &[ScreenPoint; 3], px: f64, py: f64) -> Option<[f64; 3]> {
    let area = edge(s[0].x, s[0].y, s[1].x, s[1].y, s[2].x, s[2].y);
    if area == 0.0 || !area.is_finite() {
        return None;
    }
    let w0 = edge(s[1].x, s[1].y, s[2].x, s[2].y, px, py) / area;
    let w1 = edge(s[2].x, s[2].y, s[0].x, s[0].y, px, py) / area;
    Some([w0, w1, 1.0 - w0 - w1])
}

/// Top-left rule for the edge a→b of a triangle with positive [`edge`] area in
/// y-down screen coordinates: the edge is "top" when horizontal with the interior
/// below, "left" when it runs upwards on screen.
#[inline]
fn top_left(ax: f64, ay: f64, bx: f64, by: f64) -> bool {
    (ay == by && bx > ax) || by < ay
}

/// The screen corners of face `f`.
#[inline]
pub fn corners(screen: &[ScreenPoint], f: [u32; 3]) -> [ScreenPoint; 3] {
    [
        screen[f[0] as usize],
        screen[f[1] as usize],
        screen[f[2] as usize],
    ]
}

/// Rasterise the triangles `faces` (indices into the projected vertices `screen`)
/// into a `width × height` visibility buffer. Triangles with a corner behind the eye
/// are skipped. Indices must be in range (checked by the caller).
pub fn rasterize(
    screen: &[ScreenPoint],
    faces: &[[u32; 3]],
    width: usize,
    height: usize,
) -> VisBuffer {
    let n_bands = height.div_ceil(BAND_ROWS).max(1);
    // Bin: triangle ids per band, in increasing order.
    let boxes: Vec<[u32; 4]> = faces
        .par_iter()
        .map(|&f| {
            screen_box(&corners(screen, f), width, height)
                .map(|(a, b, c, d)| [a as u32, b as u32, c as u32, d as u32])
                .unwrap_or([0; 4])
        })
        .collect();
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); n_bands];
    for (i, b) in boxes.iter().enumerate() {
        let (y0, y1) = (b[2] as usize, b[3] as usize);
        if y1 > y0 {
            for band in (y0 / BAND_ROWS)..=((y1 - 1) / BAND_ROWS) {
                bins[band].push(i as u32);
            }
        }
    }
    let mut depth = vec![f64::INFINITY; width * height];
    let mut id = vec![NONE; width * height];
    depth
        .par_chunks_mut(BAND_ROWS * width.max(1))
        .zip(id.par_chunks_mut(BAND_ROWS * width.max(1)))
        .zip(bins.par_iter())
        .enumerate()
        .for_each(|(band, ((dband, iband), bin))| {
            let row0 = band * BAND_ROWS;
            let rows = dband.len() / width.max(1);
            for &t in bin {
                let [x0, x1, y0, y1] = boxes[t as usize].map(|v| v as usize);
                let (y0, y1) = (y0.max(row0), y1.min(row0 + rows));
                raster_one(
                    &corners(screen, faces[t as usize]),
                    t,
                    x0,
                    x1,
                    y0,
                    y1,
                    row0,
                    width,
                    dband,
                    iband,
                );
            }
        });
    VisBuffer {
        width,
        height,
        depth,
        id,
    }
}

/// Pixel box `[x0, x1) × [y0, y1)` of the pixel centres a triangle may cover.
fn screen_box(
    t: &[ScreenPoint; 3],
    width: usize,
    height: usize,
) -> Option<(usize, usize, usize, usize)> {
    if !(t[0].visible && t[1].visible && t[2].visible) {
        return None;
    }
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in t {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return None;
        }
        xmin = xmin.min(p.x);
        xmax = xmax.max(p.x);
        ymin = ymin.min(p.y);
        ymax = ymax.max(p.y);
    }
    // centres i+½ in [xmin, xmax] → i in [ceil(xmin−½), floor(xmax−½)]
    let x0 = (xmin - 0.5).ceil().max(0.0);
    let x1 = ((xmax - 0.5).floor() + 1.0).min(width as f64);
    let y0 = (ymin - 0.5).ceil().max(0.0);
    let y1 = ((ymax - 0.5).floor() + 1.0).min(height as f64);
    if x0 >= x1 || y0 >= y1 {
        return None;
    }
    Some((x0 as usize, x1 as usize, y0 as usize, y1 as usize))
}

#[allow(clippy::too_many_arguments)]
fn raster_one(
    t: &[ScreenPoint; 3],
    tid: u32,
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
    row0: usize,
    width: usize,
    depth: &mut [f64],
    ids: &mut [u32],
) {
    let mut s = *t;
    let mut area = edge(s[0].x, s[0].y, s[1].x, s[1].y, s[2].x, s[2].y);
    if area == 0.0 || !area.is_finite() {
        return;
    }
    if area < 0.0 {
        s.swap(1, 2);
        area = -area;
    }
    // edge k is opposite corner k: e0 = (1→2), e1 = (2→0), e2 = (0→1)
    let e = [(1, 2), (2, 0), (0, 1)];
    let tl: [bool; 3] = std::array::from_fn(|k| {
        let (a, b) = e[k];
        top_left(s[a].x, s[a].y, s[b].x, s[b].y)
    });
    let inv_area = 1.0 / area;
    for y in y0..y1 {
        let py = y as f64 + 0.5;
        let row = (y - row0) * width;
        for x in x0..x1 {
            let px = x as f64 + 0.5;
            let mut w = [0.0f64; 3];
            let mut inside = true;
            for k in 0..3 {
                let (a, b) = e[k];
                let v = edge(s[a].x, s[a].y, s[b].x, s[b].y, px, py);
                if v < 0.0 || (v == 0.0 && !tl[k]) {
                    inside = false;
                    break;
                }
                w[k] = v;
            }
            if !inside {
                continue;
            }
            let z = (w[0] * s[0].z + w[1] * s[1].z + w[2] * s[2].z) * inv_area;
            let i = row + x;
            if z < depth[i] || (z == depth[i] && tid < ids[i]) {
                depth[i] = z;
                ids[i] = tid;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sp(x: f64, y: f64, z: f64) -> ScreenPoint {
        ScreenPoint {
            x,
            y,
            z,
            inv_w: 1.0,
            visible: true,
        }
    }

    #[test]
    fn shared_edges_cover_each_pixel_once() {
        // A fan of triangles around a centre with irrational-ish coordinates.
        let c = sp(17.3, 12.9, 0.0);
        let ring: Vec<ScreenPoint> = (0..7)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 7.0;
                sp(17.3 + 11.0 * a.cos(), 12.9 + 11.0 * a.sin(), 0.0)
            })
            .collect();
        let mut count = vec![0u32; 40 * 30];
        for k in 0..7 {
            let t = [c, ring[k], ring[(k + 1) % 7]];
            let vb = rasterize(&t, &[[0, 1, 2]], 40, 30);
            for (i, &id) in vb.id.iter().enumerate() {
                if id != NONE {
                    count[i] += 1;
                }
            }
        }
        assert!(count.iter().all(|&n| n <= 1));
        // the pixel under the centre is covered
        assert_eq!(count[12 * 40 + 17], 1);
    }

    #[test]
    fn nearer_triangle_wins_and_ties_go_to_lower_id() {
        let far = [sp(0.0, 0.0, 5.0), sp(10.0, 0.0, 5.0), sp(0.0, 10.0, 5.0)];
        let near = [sp(0.0, 0.0, 1.0), sp(10.0, 0.0, 1.0), sp(0.0, 10.0, 1.0)];
        let pts: Vec<ScreenPoint> = far.into_iter().chain(near).collect();
        let vb = rasterize(&pts, &[[0, 1, 2], [3, 4, 5]], 10, 10);
        assert_eq!(vb.id[0], 1);
        let vb = rasterize(&pts, &[[3, 4, 5], [3, 4, 5]], 10, 10);
        assert_eq!(vb.id[0], 0);
    }
}
