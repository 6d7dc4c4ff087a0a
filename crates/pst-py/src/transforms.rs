//! Bindings of `pst-transforms`: shapes and errors converted, the maths left to the crate.
//!
//! Inputs are float64 numpy arrays, read in place where C-contiguous and otherwise copied
//! once with the GIL released (fallibly: a copy or an output too large for free memory is a
//! `MemoryError`, never an abort); anything else numpy reads as an array of bools, integers or
//! floats (lists, float32 arrays) is converted first. Outputs are new arrays allocated by
//! numpy (which asks the kernel for huge pages on large buffers, cutting the page-fault cost
//! of a fresh output) and written in place with the GIL released.

use numpy::ndarray::ArrayViewD;
use numpy::{
    PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pst_transforms::cloud::{self, Ball, CloudShape};
use pst_transforms::error::shape_string;
use pst_transforms::{project, se2, se3, validate, TransformError};
use pyo3::exceptions::{PyMemoryError, PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::gate::{empty_array, gate, Failure};

type Input<'a, 'py> = &'a Bound<'py, PyAny>;
type Output<'py> = Bound<'py, PyArrayDyn<f64>>;
type FrameFn = fn(&[f64], &[f64], usize, &mut [f64]) -> Result<(), TransformError>;

fn value_error(error: TransformError) -> PyErr {
    PyValueError::new_err(error.to_string())
}

/// `value` as a float64 array: a float64 ndarray as it is, other real arrays converted.
fn read<'py>(arg: &str, value: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    if let Ok(array) = value.cast::<PyArrayDyn<f64>>() {
        return array
            .try_readonly()
            .map_err(|e| PyValueError::new_err(format!("{arg}: {e}")));
    }
    let py = value.py();
    let memory = |e: &PyErr| {
        e.is_instance_of::<PyMemoryError>(py).then(|| {
            PyMemoryError::new_err(format!("{arg}: cannot convert to a float64 array ({e})"))
        })
    };
    let array = py
        .import("numpy")?
        .call_method1("asarray", (value,))
        .map_err(|e| {
            memory(&e).unwrap_or_else(|| {
                PyTypeError::new_err(format!("{arg}: expected a float64 array, got {e}"))
            })
        })?;
    let array = array.cast_into::<PyUntypedArray>()?;
    let dtype = array.dtype();
    if !matches!(dtype.kind(), b'b' | b'i' | b'u' | b'f') {
        return Err(PyTypeError::new_err(format!(
            "{arg}: expected a float64 array, got dtype {dtype}"
        )));
    }
    let converted = array
        .call_method1("astype", ("float64",))
        .map_err(|e| memory(&e).unwrap_or(e))?;
    Ok(converted.cast_into::<PyArrayDyn<f64>>()?.readonly())
}

/// Runs `work` on the row-major buffer of `view`, copying it first only if it is not one.
/// The copy is allocated fallibly: a strided or broadcast input larger than free memory is a
/// `MemoryError` naming `arg`, not an abort of the interpreter.
fn with_slice<R>(
    arg: &str,
    view: &ArrayViewD<'_, f64>,
    work: impl FnOnce(&[f64]) -> Result<R, Failure>,
) -> Result<R, Failure> {
    if let Some(slice) = view.as_slice() {
        return work(slice);
    }
    let mut copy = Vec::new();
    copy.try_reserve_exact(view.len()).map_err(|_| {
        Failure::Memory(format!(
            "{arg}: cannot allocate {} bytes for a C-contiguous copy of shape {}",
            view.len().saturating_mul(8),
            shape_string(view.shape())
        ))
    })?;
    copy.extend(view.iter().copied());
    work(&copy)
}

/// A new C-ordered float64 array of `shape`, filled by `fill` with the GIL released.
/// `fill` must write every element: the buffer starts as numpy's `empty` (not zeroed, which
/// would cost a pass over the memory), and is only returned if `fill` succeeds. An output that
/// cannot be allocated is a `MemoryError` naming `arg`, the input whose shape it has.
fn output<'py, F>(py: Python<'py>, shape: &[usize], arg: &str, fill: F) -> PyResult<Output<'py>>
where
    F: FnOnce(&mut [f64]) -> Result<(), Failure> + Send,
{
    // SAFETY: `fill` writes every element, and the array is returned only if it succeeds.
    let array = unsafe { empty_array::<f64>(py, shape, arg, "the output")? };
    let len = array.len();
    // SAFETY: the array is new, C-contiguous and not yet visible to Python or anything else, so
    // the slice over its `len` elements is the only reference to the buffer while it lives.
    // numpy's allocator returns foreign memory whose bytes are arbitrary but initialised, and
    // every bit pattern is a valid f64. A 0-element array gets an empty slice (no pointer use).
    let out: &mut [f64] = if len == 0 {
        &mut []
    } else {
        unsafe { std::slice::from_raw_parts_mut(array.data(), len) }
    };
    gate(py, || fill(out))?;
    Ok(array)
}

fn frame_map<'py>(
    py: Python<'py>,
    frame: Input<'_, 'py>,
    frame_dim: usize,
    entity_arg: &'static str,
    entities: Input<'_, 'py>,
    entity_dim: usize,
    transform: FrameFn,
) -> PyResult<Output<'py>> {
    let (frame, entities) = (read("frame", frame)?, read(entity_arg, entities)?);
    let k = validate::entity_shape(
        frame.shape(),
        frame_dim,
        entity_arg,
        entities.shape(),
        entity_dim,
    )
    .map_err(value_error)?;
    let leading = &frame.shape()[..frame.ndim() - 1];
    let shape = entities.shape();
    let (frame, entities) = (frame.as_array(), entities.as_array());
    output(py, shape, entity_arg, |out| {
        with_slice("frame", &frame, |f| {
            with_slice(entity_arg, &entities, |e| {
                transform(f, e, k, out).map_err(|e| Failure::Value(e.message(leading)))
            })
        })
    })
}

macro_rules! frame_functions {
    ($($(#[$doc:meta])* $name:ident($entities:ident: $frame_dim:literal, $entity_dim:literal) = $transform:path;)*) => {
        $(
            $(#[$doc])*
            #[pyfunction]
            fn $name<'py>(py: Python<'py>, frame: Input<'_, 'py>, $entities: Input<'_, 'py>) -> PyResult<Output<'py>> {
                frame_map(py, frame, $frame_dim, stringify!($entities), $entities, $entity_dim, $transform)
            }
        )*

        fn register_frame_functions(m: &Bound<'_, PyModule>) -> PyResult<()> {
            $(m.add_function(wrap_pyfunction!($name, m)?)?;)*
            Ok(())
        }
    };
}

frame_functions! {
    /// Poses `(..., K, 3)` (x, y, theta) measured in `frame` `(..., 3)`: position
    /// R_fᵀ(p − t_f), angle θ_p − θ_f wrapped to (-π, π]. Returns a new `(..., K, 3)` array.
    se2_to_frame(poses: 3, 3) = se2::to_frame;
    /// Poses `(..., K, 3)` measured in `frame` `(..., 3)`, back in the world: the inverse of
    /// `se2_to_frame`.
    se2_from_frame(poses: 3, 3) = se2::from_frame;
    /// Points `(..., K, 2)` measured in `frame` `(..., 3)`: R_fᵀ(p − t_f).
    se2_points_to_frame(points: 3, 2) = se2::points_to_frame;
    /// Points `(..., K, 2)` measured in `frame` `(..., 3)`, back in the world: t_f + R_f p.
    se2_points_from_frame(points: 3, 2) = se2::points_from_frame;
    /// Free vectors `(..., K, 2)` (offsets, velocities) rotated into `frame` `(..., 3)`: R_fᵀ v.
    se2_vectors_to_frame(vectors: 3, 2) = se2::vectors_to_frame;
    /// Free vectors `(..., K, 2)` in `frame` `(..., 3)`, rotated back to the world: R_f v.
    se2_vectors_from_frame(vectors: 3, 2) = se2::vectors_from_frame;
    /// Poses `(..., K, 7)` (x, y, z, qw, qx, qy, qz) measured in `frame` `(..., 7)`: position
    /// R_fᵀ(p − t_f), orientation q_f* ⊗ q_p, normalised with qw >= 0.
    se3_to_frame(poses: 7, 7) = se3::to_frame;
    /// Poses `(..., K, 7)` measured in `frame` `(..., 7)`, back in the world: the inverse of
    /// `se3_to_frame`.
    se3_from_frame(poses: 7, 7) = se3::from_frame;
    /// Points `(..., K, 3)` measured in `frame` `(..., 7)`: R_fᵀ(p − t_f).
    se3_points_to_frame(points: 7, 3) = se3::points_to_frame;
    /// Points `(..., K, 3)` measured in `frame` `(..., 7)`, back in the world: t_f + R_f p.
    se3_points_from_frame(points: 7, 3) = se3::points_from_frame;
    /// Free vectors `(..., K, 3)` (offsets, velocities) rotated into `frame` `(..., 7)`: R_fᵀ v.
    se3_vectors_to_frame(vectors: 7, 3) = se3::vectors_to_frame;
    /// Free vectors `(..., K, 3)` in `frame` `(..., 7)`, rotated back to the world: R_f v.
    se3_vectors_from_frame(vectors: 7, 3) = se3::vectors_from_frame;
}

/// Points `(..., D)` projected onto the ball of radius `lam` > 0 around the origin (T2's
/// proj): a point with norm < `lam` is unchanged, any other is scaled to norm `lam`.
#[pyfunction]
fn project_to_ball<'py>(
    py: Python<'py>,
    points: Input<'_, 'py>,
    lam: f64,
) -> PyResult<Output<'py>> {
    let points = read("points", points)?;
    let d = validate::point_shape("points", points.shape()).map_err(value_error)?;
    let leading = &points.shape()[..points.ndim() - 1];
    let shape = points.shape();
    let view = points.as_array();
    output(py, shape, "points", |out| {
        with_slice("points", &view, |p| {
            project::project_to_ball(p, d, lam, out).map_err(|e| Failure::Value(e.message(leading)))
        })
    })
}

/// Clouds `(B, N, C)` (coordinates, class channels, mask) mapped into a problem space: measured
/// in `frame` `(B, 3|7)` (None: the world frame), then, with `lam`, brought to the λ-ball by
/// `mode` `"project"` (points beyond λ onto the sphere) or `"crop"` (dropped; the kept points
/// packed to the front, empty slots after them). Empty slots (mask 0) come out all zeros.
#[pyfunction]
#[pyo3(signature = (cloud, frame=None, lam=None, mode="project", dim=2))]
fn cloud_to_space<'py>(
    py: Python<'py>,
    cloud: Input<'_, 'py>,
    frame: Option<Input<'_, 'py>>,
    lam: Option<f64>,
    mode: &str,
    dim: usize,
) -> PyResult<Output<'py>> {
    let cloud = read("cloud", cloud)?;
    let frame = frame.map(|f| read("frame", f)).transpose()?;
    if dim != 2 && dim != 3 {
        return Err(PyValueError::new_err(format!(
            "dim: expected 2 or 3, got {dim}"
        )));
    }
    let shape = cloud.shape().to_vec();
    let [rows, points, channels] = shape[..] else {
        return Err(PyValueError::new_err(format!(
            "cloud: expected shape (B, N, C), got {}",
            shape_string(&shape)
        )));
    };
    let layout = CloudShape {
        rows,
        points,
        channels,
        dim,
    };
    layout.check().map_err(value_error)?;
    let pose_dim = if dim == 2 { 3 } else { 7 };
    if let Some(f) = &frame {
        if f.shape() != [rows, pose_dim] {
            return Err(PyValueError::new_err(format!(
                "frame: expected shape (B={rows}, {pose_dim}), got {}",
                shape_string(f.shape())
            )));
        }
    }
    let ball = match (lam, mode) {
        (None, "project" | "crop") => None,
        (Some(lam), "project") => Some(Ball::Project(lam)),
        (Some(lam), "crop") => Some(Ball::Crop(lam)),
        (_, other) => {
            return Err(PyValueError::new_err(format!(
                "mode: expected 'project' or 'crop', got {other:?}"
            )))
        }
    };
    let view = cloud.as_array();
    let frame_view = frame.as_ref().map(|f| f.as_array());
    output(py, &shape, "cloud", |out| {
        with_slice("cloud", &view, |c| {
            let mut run = |f: Option<&[f64]>| {
                cloud::cloud_to_space(c, layout, f, ball, out)
                    .map_err(|e| Failure::Value(e.message(&[rows])))
            };
            match &frame_view {
                Some(fv) => with_slice("frame", fv, |f| run(Some(f))),
                None => run(None),
            }
        })
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    register_frame_functions(m)?;
    m.add_function(wrap_pyfunction!(cloud_to_space, m)?)?;
    m.add_function(wrap_pyfunction!(project_to_ball, m)?)?;
    Ok(())
}
