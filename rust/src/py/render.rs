//! Binding of [`crate::render`]: `render(mesh, …) -> (h, w, 4) uint8` and
//! `fit_camera(…) -> dict` (the camera a render uses, for pages that draw over it).

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::arrays::{attribute, c_order, float_rows, index_rows, AttrData};
use super::detach::run;
use super::errors::to_py;
use super::mesh::PyTriMesh;
use crate::error::Error;
use crate::render::{
    render as core_render, Camera, Colors, Overlay, Projection, RenderOptions, Scene, Shading,
    Texture, View,
};

fn view_of(obj: &Bound<'_, PyAny>) -> PyResult<View> {
    if let Ok(name) = obj.extract::<String>() {
        return View::named(&name).map_err(to_py);
    }
    if let Ok((az, el)) = obj.extract::<(f64, f64)>() {
        return Ok(View {
            azimuth_deg: az,
            elevation_deg: el,
        });
    }
    Err(PyTypeError::new_err(
        "view must be a name (front, back, side, right, left, top, bottom) or an \
         (azimuth, elevation) pair in degrees",
    ))
}

fn projection_of(name: &str, fov: f64) -> PyResult<Projection> {
    match name {
        "orthographic" | "ortho" => Ok(Projection::Orthographic),
        "perspective" => Ok(Projection::Perspective { fov_y_deg: fov }),
        other => Err(to_py(Error::invalid(format!(
            "unknown projection {other:?}; expected 'orthographic' or 'perspective'"
        )))),
    }
}

fn rgb_rows(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[u8; 3]>> {
    match attribute(obj, what)? {
        AttrData::U8(cols, data) if cols == 3 || cols == 4 => Ok(data
            .chunks_exact(cols)
            .map(|c| [c[0], c[1], c[2]])
            .collect()),
        _ => Err(PyTypeError::new_err(format!(
            "{what} must be a C-contiguous (n, 3) or (n, 4) uint8 array. \
             Fix: np.ascontiguousarray({what}, dtype=np.uint8)"
        ))),
    }
}

fn texture_of(obj: &Bound<'_, PyAny>) -> PyResult<Texture> {
    c_order(obj, "texture")?;
    let a = obj.cast::<PyArray3<u8>>().map_err(|_| {
        PyTypeError::new_err(
            "texture must be a C-contiguous (h, w, 4) or (h, w, 3) uint8 array (row 0 = top). \
             Fix: np.ascontiguousarray(np.asarray(PIL.Image.open(p).convert('RGBA')))",
        )
    })?;
    let shape = a.shape().to_vec();
    let ro = a.readonly();
    let s = ro.as_slice()?;
    let (h, w, c) = (shape[0], shape[1], shape[2]);
    let rgba = match c {
        4 => s.to_vec(),
        3 => s
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect(),
        _ => {
            return Err(PyValueError::new_err(format!(
                "texture must have 3 or 4 channels; got shape ({h}, {w}, {c})"
            )))
        }
    };
    Ok(Texture {
        width: w,
        height: h,
        rgba,
    })
}

fn shading_of(name: &str) -> PyResult<Shading> {
    match name {
        "smooth" => Ok(Shading::Smooth),
        "flat" => Ok(Shading::Flat),
        "unlit" | "none" => Ok(Shading::Unlit),
        other => Err(to_py(Error::invalid(format!(
            "unknown shading {other:?}; expected 'smooth', 'flat' or 'unlit'"
        )))),
    }
}

fn camera_for(
    lo: [f32; 3],
    hi: [f32; 3],
    view: &Bound<'_, PyAny>,
    projection: &str,
    fov: f64,
    width: usize,
    height: usize,
    margin: f64,
) -> PyResult<Camera> {
    let v = view_of(view)?;
    let p = projection_of(projection, fov)?;
    Camera::fit(lo, hi, v, p, width, height, margin).map_err(to_py)
}

fn bounds_of(
    bounds: Option<([f32; 3], [f32; 3])>,
    vertices: &[[f32; 3]],
) -> PyResult<([f32; 3], [f32; 3])> {
    if let Some(b) = bounds {
        return Ok(b);
    }
    let mut lo = [f32::MAX; 3];
    let mut hi = [f32::MIN; 3];
    for p in vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if vertices.is_empty() {
        return Err(to_py(Error::Empty {
            what: "mesh (nothing to frame; pass bounds=)".into(),
        }));
    }
    Ok((lo, hi))
}

/// render(mesh, width=512, height=512, view="front", ...) -> (height, width, 4) uint8
///
/// Render `mesh` (positions replaced by `vertices (n,3)` when given). The camera
/// looks along `view` (a name or (azimuth, elevation) degrees) and frames `bounds`
/// ((lo, hi), default: the mesh's box). Colours: `face_colors (m,3|4)` or
/// `vertex_colors (n,3|4)` uint8, else `texture (h,w,4)` uint8 with the mesh's UVs,
/// else `base_color`. Overlay: `points (k,3)` and `segments (s,2)`. `normals (n,3)`:
/// unit vertex normals for smooth shading (computed when not given).
#[pyfunction]
#[pyo3(signature = (mesh, width=512, height=512, view=None, projection="orthographic",
    fov=35.0, bounds=None, margin=0.05, vertices=None, normals=None,
    background=(255, 255, 255, 255),
    shading="smooth", base_color=(196, 200, 210), vertex_colors=None, face_colors=None,
    texture=None, points=None, segments=None, line_color=(30, 30, 30, 255),
    point_color=(255, 170, 0, 255), line_width=2.5, point_radius=4.5, overlay_on_top=true,
    supersample=2, ambient=0.3, diffuse=0.75, light=(-0.35, 0.55, 0.75)))]
pub fn render<'py>(
    py: Python<'py>,
    mesh: &PyTriMesh,
    width: usize,
    height: usize,
    view: Option<&Bound<'py, PyAny>>,
    projection: &str,
    fov: f64,
    bounds: Option<([f32; 3], [f32; 3])>,
    margin: f64,
    vertices: Option<&Bound<'py, PyAny>>,
    normals: Option<&Bound<'py, PyAny>>,
    background: (u8, u8, u8, u8),
    shading: &str,
    base_color: (u8, u8, u8),
    vertex_colors: Option<&Bound<'py, PyAny>>,
    face_colors: Option<&Bound<'py, PyAny>>,
    texture: Option<&Bound<'py, PyAny>>,
    points: Option<&Bound<'py, PyAny>>,
    segments: Option<&Bound<'py, PyAny>>,
    line_color: (u8, u8, u8, u8),
    point_color: (u8, u8, u8, u8),
    line_width: f64,
    point_radius: f64,
    overlay_on_top: bool,
    supersample: usize,
    ambient: f64,
    diffuse: f64,
    light: (f64, f64, f64),
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let m = mesh.inner.clone();
    let verts = match vertices {
        Some(v) => {
            let v = float_rows::<3>(v, "vertices")?;
            if v.len() != m.n_vertices() {
                return Err(PyValueError::new_err(format!(
                    "vertices must have shape ({}, 3) like the mesh; got {} rows",
                    m.n_vertices(),
                    v.len()
                )));
            }
            Some(v)
        }
        None => None,
    };
    let normals = normals.map(|n| float_rows::<3>(n, "normals")).transpose()?;
    let (lo, hi) = bounds_of(bounds, verts.as_deref().unwrap_or(m.vertices()))?;
    let default_view = pyo3::types::PyString::new(py, "front").into_any();
    let cam = camera_for(
        lo,
        hi,
        view.unwrap_or(&default_view),
        projection,
        fov,
        width,
        height,
        margin,
    )?;
    let colors = match (face_colors, vertex_colors) {
        (Some(_), Some(_)) => {
            return Err(PyValueError::new_err(
                "give face_colors or vertex_colors, not both",
            ))
        }
        (Some(c), None) => Colors::Face(rgb_rows(c, "face_colors")?),
        (None, Some(c)) => Colors::Vertex(rgb_rows(c, "vertex_colors")?),
        (None, None) => Colors::None,
    };
    let tex = texture.map(texture_of).transpose()?;
    let overlay = match points {
        Some(p) => Some(Overlay {
            points: float_rows::<3>(p, "points")?,
            segments: segments
                .map(|s| index_rows::<2>(s, "segments"))
                .transpose()?
                .unwrap_or_default(),
            line_color: line_color.into(),
            point_color: point_color.into(),
            line_width,
            point_radius,
            on_top: overlay_on_top,
        }),
        None if segments.is_some() => {
            return Err(PyValueError::new_err(
                "segments index points: give points too",
            ))
        }
        None => None,
    };
    let options = RenderOptions {
        background: background.into(),
        shading: shading_of(shading)?,
        base_color: base_color.into(),
        ambient,
        diffuse,
        light: light.into(),
        supersample,
        ..RenderOptions::new(width, height, cam)
    };
    let img = run(py, move || {
        let scene = Scene {
            vertices: verts.as_deref().unwrap_or(m.vertices()),
            faces: m.faces(),
            normals: normals.as_deref(),
            uvs: m.uvs().zip(m.uv_faces()),
            colors: &colors,
            texture: tex.as_ref(),
            overlay: overlay.as_ref(),
        };
        core_render(&scene, &options)
    })?;
    let arr = Array3::from_shape_vec((img.height, img.width, 4), img.rgba)
        .expect("image buffer has height·width·4 bytes");
    Ok(arr.into_pyarray(py))
}

/// fit_camera(lo, hi, width, height, view="front", projection="orthographic",
/// fov=35.0, margin=0.05) -> dict
///
/// The camera `render` uses for these arguments: `eye`, `forward`, `right`, `up`
/// (3-lists), `half_height`, `focal` (pixels per unit at unit distance),
/// `projection`, `width`, `height`. Pixel of a point P (orthographic):
/// `x = width/2 + focal·right·(P−eye)`, `y = height/2 − focal·up·(P−eye)`.
#[pyfunction]
#[pyo3(signature = (lo, hi, width, height, view=None, projection="orthographic",
    fov=35.0, margin=0.05))]
pub fn fit_camera<'py>(
    py: Python<'py>,
    lo: [f32; 3],
    hi: [f32; 3],
    width: usize,
    height: usize,
    view: Option<&Bound<'py, PyAny>>,
    projection: &str,
    fov: f64,
    margin: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let default_view = pyo3::types::PyString::new(py, "front").into_any();
    let cam = camera_for(
        lo,
        hi,
        view.unwrap_or(&default_view),
        projection,
        fov,
        width,
        height,
        margin,
    )?;
    let d = PyDict::new(py);
    d.set_item("eye", cam.eye.to_array())?;
    d.set_item("forward", cam.forward.to_array())?;
    d.set_item("right", cam.right.to_array())?;
    d.set_item("up", cam.up.to_array())?;
    d.set_item("half_height", cam.half_height)?;
    d.set_item("focal", cam.focal(height))?;
    d.set_item(
        "projection",
        match cam.projection {
            Projection::Orthographic => "orthographic",
            Projection::Perspective { .. } => "perspective",
        },
    )?;
    d.set_item("width", width)?;
    d.set_item("height", height)?;
    Ok(d)
}
