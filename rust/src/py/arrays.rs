//! numpy ⇄ Rust arrays. Inputs must be C-contiguous numpy arrays of the documented
//! shape; the error names the fix. Outputs are Rust `Vec`s moved into numpy without
//! copying.

use numpy::ndarray::{Array1, Array2};
use numpy::{
    Element, IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

fn describe(obj: &Bound<'_, PyAny>) -> String {
    match obj.cast::<numpy::PyUntypedArray>() {
        Ok(a) => format!(
            "a {} array of shape {:?}{}",
            a.dtype(),
            a.shape(),
            if a.is_c_contiguous() {
                ""
            } else {
                " (not C-contiguous)"
            }
        ),
        Err(_) => obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "an object".into()),
    }
}

fn type_error(what: &str, expected: &str, obj: &Bound<'_, PyAny>, fix: &str) -> PyErr {
    PyTypeError::new_err(format!(
        "{what} must be {expected}; got {}. Fix: {fix}",
        describe(obj)
    ))
}

/// Reject arrays that are not C-contiguous (numpy's `as_slice` accepts Fortran
/// order too, which would silently transpose rows and columns).
pub fn c_order(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<()> {
    if let Ok(a) = obj.cast::<numpy::PyUntypedArray>() {
        if !a.is_c_contiguous() {
            return Err(PyValueError::new_err(format!(
                "{what} must be C-contiguous (row-major); got {}. Fix: np.ascontiguousarray({what})",
                describe(obj)
            )));
        }
    }
    Ok(())
}

/// Rows of `K` values from a 2-D C-contiguous array of element `T` with `K` columns.
fn rows_of<T: Element + Copy, const K: usize>(
    a: &Bound<'_, PyArray2<T>>,
    what: &str,
) -> PyResult<Vec<[T; K]>> {
    let shape = a.shape();
    if shape[1] != K {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape (n, {K}); got shape ({}, {})",
            shape[0], shape[1]
        )));
    }
    c_order(a.as_any(), what)?;
    let ro = a.readonly();
    let s = ro.as_slice()?;
    Ok(s.chunks_exact(K)
        .map(|c| std::array::from_fn(|i| c[i]))
        .collect())
}

/// `(n, K)` float array → rows of f32. float32 is taken as is; float64 is rounded to
/// the float32 storage precision (documented); anything else is a `TypeError`.
pub fn float_rows<const K: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f32; K]>> {
    if let Ok(a) = obj.cast::<PyArray2<f32>>() {
        return rows_of::<f32, K>(a, what);
    }
    if let Ok(a) = obj.cast::<PyArray2<f64>>() {
        let r = rows_of::<f64, K>(a, what)?;
        return Ok(r
            .into_iter()
            .map(|row| std::array::from_fn(|i| row[i] as f32))
            .collect());
    }
    Err(type_error(
        what,
        &format!("a C-contiguous (n, {K}) float32 or float64 numpy array"),
        obj,
        &format!("np.ascontiguousarray({what}, dtype=np.float32)"),
    ))
}

/// `(n, K)` float array → rows of f64 (query points and solver inputs keep their
/// precision; float32 is widened exactly).
pub fn f64_rows<const K: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f64; K]>> {
    if let Ok(a) = obj.cast::<PyArray2<f64>>() {
        return rows_of::<f64, K>(a, what);
    }
    if let Ok(a) = obj.cast::<PyArray2<f32>>() {
        let r = rows_of::<f32, K>(a, what)?;
        return Ok(r
            .into_iter()
            .map(|row| std::array::from_fn(|i| row[i] as f64))
            .collect());
    }
    Err(type_error(
        what,
        &format!("a C-contiguous (n, {K}) float64 or float32 numpy array"),
        obj,
        &format!("np.ascontiguousarray({what}, dtype=np.float64)"),
    ))
}

fn check_u32(v: i64, what: &str, flat: usize, k: usize) -> PyResult<u32> {
    if v < 0 || v > u32::MAX as i64 {
        return Err(PyValueError::new_err(format!(
            "{what}[{}] holds {v}; indices must be in 0..2^32",
            flat / k
        )));
    }
    Ok(v as u32)
}

/// `(n, K)` integer index array → rows of u32 (uint32 as is; int32/int64/uint64
/// checked for range).
pub fn index_rows<const K: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[u32; K]>> {
    if let Ok(a) = obj.cast::<PyArray2<u32>>() {
        return rows_of::<u32, K>(a, what);
    }
    macro_rules! widen {
        ($t:ty) => {
            if let Ok(a) = obj.cast::<PyArray2<$t>>() {
                let r = rows_of::<$t, K>(a, what)?;
                let mut out = Vec::with_capacity(r.len());
                for (i, row) in r.iter().enumerate() {
                    let mut o = [0u32; K];
                    for k in 0..K {
                        o[k] = check_u32(row[k] as i64, what, i * K, K)?;
                    }
                    out.push(o);
                }
                return Ok(out);
            }
        };
    }
    widen!(i64);
    widen!(i32);
    if let Ok(a) = obj.cast::<PyArray2<u64>>() {
        let r = rows_of::<u64, K>(a, what)?;
        return r
            .iter()
            .enumerate()
            .map(|(i, row)| {
                let mut o = [0u32; K];
                for k in 0..K {
                    o[k] = check_u32(row[k].min(i64::MAX as u64) as i64, what, i * K, K)?;
                }
                Ok(o)
            })
            .collect();
    }
    Err(type_error(
        what,
        &format!("a C-contiguous (n, {K}) integer numpy array (uint32, int32 or int64)"),
        obj,
        &format!("np.ascontiguousarray({what}, dtype=np.uint32)"),
    ))
}

/// 1-D integer array → u32 (range-checked).
pub fn index_vec(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<u32>> {
    c_order(obj, what)?;
    if let Ok(a) = obj.cast::<PyArray1<u32>>() {
        return Ok(a.readonly().as_slice()?.to_vec());
    }
    for_each_int_1d(obj, what)
}

fn for_each_int_1d(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<u32>> {
    macro_rules! widen {
        ($t:ty) => {
            if let Ok(a) = obj.cast::<PyArray1<$t>>() {
                let ro = a.readonly();
                let s = ro.as_slice()?;
                return s
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| check_u32(v as i64, what, i, 1))
                    .collect();
            }
        };
    }
    widen!(i64);
    widen!(i32);
    Err(type_error(
        what,
        "a C-contiguous 1-D integer numpy array",
        obj,
        &format!("np.ascontiguousarray({what}, dtype=np.uint32)"),
    ))
}

/// Any-shape array with first dimension `rows` → (columns, flat f32 data) or u8 data.
pub enum AttrData {
    /// floats
    F32(usize, Vec<f32>),
    /// bytes
    U8(usize, Vec<u8>),
}

/// A per-vertex attribute array: `(n,)` or `(n, k)`, float32/float64 or uint8.
pub fn attribute(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<AttrData> {
    fn cols(shape: &[usize], what: &str) -> PyResult<usize> {
        match shape.len() {
            1 => Ok(1),
            2 => Ok(shape[1]),
            _ => Err(PyValueError::new_err(format!(
                "{what} must be 1-D (n,) or 2-D (n, k); got {} dimensions",
                shape.len()
            ))),
        }
    }
    c_order(obj, what)?;
    if let Ok(a) = obj.cast::<PyArrayDyn<u8>>() {
        let c = cols(a.shape(), what)?;
        return Ok(AttrData::U8(c, a.readonly().as_slice()?.to_vec()));
    }
    if let Ok(a) = obj.cast::<PyArrayDyn<f32>>() {
        let c = cols(a.shape(), what)?;
        return Ok(AttrData::F32(c, a.readonly().as_slice()?.to_vec()));
    }
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        let c = cols(a.shape(), what)?;
        return Ok(AttrData::F32(
            c,
            a.readonly().as_slice()?.iter().map(|&x| x as f32).collect(),
        ));
    }
    Err(type_error(
        what,
        "a C-contiguous (n,) or (n, k) float32, float64 or uint8 numpy array",
        obj,
        &format!("np.ascontiguousarray({what}, dtype=np.float32)"),
    ))
}

/// Move rows into a `(n, K)` numpy array without copying the data.
pub fn rows_to_py<'py, T: Element + Copy, const K: usize>(
    py: Python<'py>,
    rows: Vec<[T; K]>,
) -> Bound<'py, PyArray2<T>> {
    let n = rows.len();
    let flat: Vec<T> = flatten(rows);
    Array2::from_shape_vec((n, K), flat)
        .expect("shape matches by construction")
        .into_pyarray(py)
}

/// Move a vector into a 1-D numpy array without copying.
pub fn vec_to_py<'py, T: Element>(py: Python<'py>, v: Vec<T>) -> Bound<'py, PyArray1<T>> {
    Array1::from_vec(v).into_pyarray(py)
}

/// Reinterpret `Vec<[T; K]>` as `Vec<T>` (same allocation).
pub fn flatten<T: Copy, const K: usize>(rows: Vec<[T; K]>) -> Vec<T> {
    let mut rows = std::mem::ManuallyDrop::new(rows);
    let (ptr, len, cap) = (rows.as_mut_ptr(), rows.len(), rows.capacity());
    // SAFETY: [T; K] has the size of K Ts and the alignment of T, so the allocation
    // holds len*K initialised Ts and has room for cap*K; it is freed with the same
    // layout (size cap*K*size_of::<T>(), align_of::<T>()).
    unsafe { Vec::from_raw_parts(ptr as *mut T, len * K, cap * K) }
}

/// Rows that must be finite (query points, times): the first non-finite row is an
/// `InvalidInputError` naming it, before any kernel sees a NaN.
pub fn finite_rows<const K: usize>(rows: &[[f64; K]], what: &str) -> PyResult<()> {
    match rows.iter().position(|r| r.iter().any(|x| !x.is_finite())) {
        Some(row) => Err(super::errors::to_py(crate::Error::NonFinite {
            what: what.into(),
            row,
        })),
        None => Ok(()),
    }
}
