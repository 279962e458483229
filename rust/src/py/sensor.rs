//! Binding of [`crate::sensor`] and [`crate::geometry::sphere_fit`]: the simulator,
//! stripes → world points and patches, and the calibration sphere fit.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::arrays::{c_order, float_rows, index_vec, rows_to_py, vec_to_py};
use super::detach::run;
use super::mesh::PyTriMesh;
use crate::geometry::sphere_fit::fit_sphere as core_fit_sphere;
use crate::sensor::{simulate, stitch, world_points, SimParams, StitchParams, Stripes};

fn bool_vec(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<bool>> {
    c_order(obj, what)?;
    if let Ok(a) = obj.cast::<PyArray1<bool>>() {
        return Ok(a.readonly().as_slice()?.to_vec());
    }
    if let Ok(a) = obj.cast::<PyArray1<u8>>() {
        return Ok(a.readonly().as_slice()?.iter().map(|&v| v != 0).collect());
    }
    Err(PyTypeError::new_err(format!(
        "{what} must be a C-contiguous 1-D bool or uint8 numpy array. \
         Fix: np.ascontiguousarray({what}, dtype=bool)"
    )))
}

struct Owned {
    positions: Vec<[f32; 3]>,
    quaternions: Vec<[f32; 4]>,
    offsets: Vec<u32>,
    points: Vec<[f32; 3]>,
    valid: Vec<bool>,
}

impl Owned {
    fn view(&self) -> Stripes<'_> {
        Stripes {
            positions: &self.positions,
            quaternions: &self.quaternions,
            offsets: &self.offsets,
            points: &self.points,
            valid: &self.valid,
        }
    }
}

fn owned(
    positions: &Bound<'_, PyAny>,
    quaternions: &Bound<'_, PyAny>,
    offsets: &Bound<'_, PyAny>,
    points: &Bound<'_, PyAny>,
    valid: Option<&Bound<'_, PyAny>>,
) -> PyResult<Owned> {
    let points = float_rows::<3>(points, "points")?;
    let valid = match valid {
        Some(v) => bool_vec(v, "valid")?,
        None => vec![true; points.len()],
    };
    Ok(Owned {
        positions: float_rows::<3>(positions, "positions")?,
        quaternions: float_rows::<4>(quaternions, "quaternions")?,
        offsets: index_vec(offsets, "offsets")?,
        points,
        valid,
    })
}

/// stripes_to_world(positions (S,3), quaternions (S,4) x,y,z,w, offsets (S+1,),
/// points (P,3)) -> (P,3) float32: `position + R·point` per stripe.
#[pyfunction]
pub fn stripes_to_world<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    quaternions: &Bound<'py, PyAny>,
    offsets: &Bound<'py, PyAny>,
    points: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, numpy::PyArray2<f32>>> {
    let o = owned(positions, quaternions, offsets, points, None)?;
    let w = run(py, move || world_points(&o.view()))?;
    Ok(rows_to_py(py, w))
}

/// stitch_stripes(positions, quaternions, offsets, points, valid, max_edge_factor=3.0,
/// resolution=None) -> (TriMesh with a "confidence" attribute, source (V,) uint32,
/// resolution, max_edge). The stripes of one sweep, in order (SPEC §4).
#[pyfunction]
#[pyo3(signature = (positions, quaternions, offsets, points, valid, max_edge_factor=3.0, resolution=None))]
pub fn stitch_stripes<'py>(
    py: Python<'py>,
    positions: &Bound<'py, PyAny>,
    quaternions: &Bound<'py, PyAny>,
    offsets: &Bound<'py, PyAny>,
    points: &Bound<'py, PyAny>,
    valid: &Bound<'py, PyAny>,
    max_edge_factor: f64,
    resolution: Option<f64>,
) -> PyResult<(PyTriMesh, Bound<'py, PyArray1<u32>>, f64, f64)> {
    let o = owned(positions, quaternions, offsets, points, Some(valid))?;
    let p = run(py, move || {
        stitch(
            &o.view(),
            StitchParams {
                max_edge_factor,
                resolution,
            },
        )
    })?;
    Ok((
        PyTriMesh::wrap(p.mesh),
        vec_to_py(py, p.source),
        p.resolution,
        p.max_edge,
    ))
}

/// simulate_scan(mesh, ...) -> dict of arrays: sweep (S,) uint32, timestamp_us (S,)
/// uint64, positions (S,3) and quaternions (S,4) float32 (the tracker's noisy report),
/// points (S·P,3) float32 sensor frame, valid (S·P,) bool, error (S·P,) float32
/// (ground truth), points_per_stripe, sigma, missed, grazing, occluded, dropped.
#[pyfunction]
#[pyo3(signature = (mesh, sweeps=24, stripes_per_sweep=120, points_per_stripe=256,
    standoff=None, fov_deg=None, baseline=None, range_noise=0.0, position_noise=0.0,
    orientation_noise=0.0, max_incidence_deg=80.0, dropout=0.0, wobble=0.05,
    stripe_rate_hz=100.0, seed=0))]
pub fn simulate_scan<'py>(
    py: Python<'py>,
    mesh: &PyTriMesh,
    sweeps: usize,
    stripes_per_sweep: usize,
    points_per_stripe: usize,
    standoff: Option<f64>,
    fov_deg: Option<f64>,
    baseline: Option<f64>,
    range_noise: f64,
    position_noise: f64,
    orientation_noise: f64,
    max_incidence_deg: f64,
    dropout: f64,
    wobble: f64,
    stripe_rate_hz: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let params = SimParams {
        sweeps,
        stripes_per_sweep,
        points_per_stripe,
        standoff,
        fov_deg,
        baseline,
        range_noise,
        position_noise,
        orientation_noise,
        max_incidence_deg,
        dropout,
        wobble,
        stripe_rate_hz,
        seed,
    };
    let m = mesh.inner.clone();
    let s = run(py, move || simulate(&m, &params))?;
    let d = PyDict::new(py);
    d.set_item("sweep", vec_to_py(py, s.sweep))?;
    d.set_item("timestamp_us", vec_to_py(py, s.timestamp_us))?;
    d.set_item("positions", rows_to_py(py, s.positions))?;
    d.set_item("quaternions", rows_to_py(py, s.quaternions))?;
    d.set_item("points", rows_to_py(py, s.points))?;
    d.set_item("valid", vec_to_py(py, s.valid))?;
    d.set_item("error", vec_to_py(py, s.error))?;
    d.set_item("points_per_stripe", s.points_per_stripe)?;
    d.set_item("sigma", s.sigma)?;
    d.set_item("missed", s.missed)?;
    d.set_item("grazing", s.grazing)?;
    d.set_item("occluded", s.occluded)?;
    d.set_item("dropped", s.dropped)?;
    Ok(d)
}

/// fit_sphere(points (n,3), radius=None) -> dict: center (3-tuple), radius, rms,
/// max_abs, mean, n, iterations. With `radius`, only the centre is fitted.
#[pyfunction]
#[pyo3(signature = (points, radius=None))]
pub fn fit_sphere<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    radius: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let p = float_rows::<3>(points, "points")?;
    let f = run(py, move || core_fit_sphere(&p, radius))?;
    let d = PyDict::new(py);
    d.set_item("center", (f.center[0], f.center[1], f.center[2]))?;
    d.set_item("radius", f.radius)?;
    d.set_item("rms", f.rms)?;
    d.set_item("max_abs", f.max_abs)?;
    d.set_item("mean", f.mean)?;
    d.set_item("n", f.n)?;
    d.set_item("iterations", f.iterations)?;
    Ok(d)
}
