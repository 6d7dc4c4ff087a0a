//! Bindings of `pst-pusht-sim`: `PushTBatch`, `PushTExpert`, the ID/OOD sampler and the
//! task's constants.
//!
//! Arrays are C-contiguous float64 (the Python wrappers in `pst.envs.pusht` make them so);
//! `step` and `observe` write into buffers the caller owns, so a step allocates nothing.

use numpy::{
    IntoPyArray, PyArrayDyn, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray1,
    PyReadwriteArray2,
};
use numpy::{PyArrayMethods, PyUntypedArrayMethods};
use pst_pusht_sim::{self as sim, ActionMode, SimError, Split, OBS_DIM};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::gate::{empty_array, gate, refused};

fn rows<'a, const D: usize>(
    name: &str,
    data: &'a [f64],
    shape: &[usize],
) -> PyResult<&'a [[f64; D]]> {
    let (rows, rest) = data.as_chunks::<D>();
    if shape.len() != 2 || shape[1] != D || !rest.is_empty() {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape (N, {D}), got {shape:?}"
        )));
    }
    Ok(rows)
}

fn rows_mut<'a, const D: usize>(
    name: &str,
    data: &'a mut [f64],
    shape: &[usize],
) -> PyResult<&'a mut [[f64; D]]> {
    if shape.len() != 2 || shape[1] != D {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape (N, {D}), got {shape:?}"
        )));
    }
    Ok(data.as_chunks_mut::<D>().0)
}

/// `slice` of an array whose C-contiguity is `c_order`: `as_slice` also accepts Fortran-ordered
/// arrays, whose buffer would be read transposed.
fn contiguous<T>(name: &str, c_order: bool, slice: Result<T, numpy::AsSliceError>) -> PyResult<T> {
    let refuse = || PyValueError::new_err(format!("{name}: expected a C-contiguous float64 array"));
    if !c_order {
        return Err(refuse());
    }
    slice.map_err(|_| refuse())
}

/// N PushT envs stepped together in Rust (rayon over envs, GIL released).
#[pyclass(name = "PushTBatch", module = "pst._native")]
pub struct PyPushTBatch {
    inner: sim::PushTBatch,
}

#[pymethods]
impl PyPushTBatch {
    #[new]
    #[pyo3(signature = (num_envs, action_mode = "absolute", num_threads = None))]
    fn new(
        py: Python<'_>,
        num_envs: usize,
        action_mode: &str,
        num_threads: Option<usize>,
    ) -> PyResult<Self> {
        let mode = match action_mode {
            "absolute" => ActionMode::Absolute,
            "delta" => ActionMode::Delta,
            other => {
                return Err(PyValueError::new_err(format!(
                    "action_mode: expected 'absolute' or 'delta', got {other:?}"
                )))
            }
        };
        let inner = py
            .detach(|| sim::PushTBatch::new(num_envs, mode, num_threads))
            .map_err(refused)?;
        Ok(Self { inner })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    /// Resets envs `indices (M,)` to the T at keypoint poses `poses (M, 3)`, agent at the target.
    fn reset(
        &mut self,
        py: Python<'_>,
        indices: PyReadonlyArray1<'_, i64>,
        poses: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<()> {
        let idx: Vec<usize> = contiguous("indices", indices.is_c_contiguous(), indices.as_slice())?
            .iter()
            .map(|&i| {
                usize::try_from(i)
                    .map_err(|_| PyValueError::new_err(format!("indices: {i} is negative")))
            })
            .collect::<PyResult<_>>()?;
        let shape = poses.shape().to_vec();
        let poses = rows::<3>(
            "poses",
            contiguous("poses", poses.is_c_contiguous(), poses.as_slice())?,
            &shape,
        )?;
        let inner = &mut self.inner;
        gate(py, || inner.reset(&idx, poses))
    }

    /// Steps every env with `actions (N, 2)`; writes `obs_out (N, 5)` and `reward_out (N,)`.
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f64>,
        mut obs_out: PyReadwriteArray2<'_, f64>,
        mut reward_out: PyReadwriteArray1<'_, f64>,
    ) -> PyResult<()> {
        let a_shape = actions.shape().to_vec();
        let actions = rows::<2>(
            "actions",
            contiguous("actions", actions.is_c_contiguous(), actions.as_slice())?,
            &a_shape,
        )?;
        let o_shape = obs_out.shape().to_vec();
        let obs = rows_mut::<OBS_DIM>(
            "obs_out",
            contiguous("obs_out", obs_out.is_c_contiguous(), obs_out.as_slice_mut())?,
            &o_shape,
        )?;
        let reward = contiguous(
            "reward_out",
            reward_out.is_c_contiguous(),
            reward_out.as_slice_mut(),
        )?;
        let inner = &mut self.inner;
        gate(py, || inner.step(actions, obs, reward))
    }

    /// Writes every env's observation into `obs_out (N, 5)`.
    fn observe(&self, py: Python<'_>, mut obs_out: PyReadwriteArray2<'_, f64>) -> PyResult<()> {
        let o_shape = obs_out.shape().to_vec();
        let obs = rows_mut::<OBS_DIM>(
            "obs_out",
            contiguous("obs_out", obs_out.is_c_contiguous(), obs_out.as_slice_mut())?,
            &o_shape,
        )?;
        let inner = &self.inner;
        gate(py, || inner.observe(obs))
    }

    /// Keypoint distance to the target at each env's last reset `(N,)`, px.
    fn initial_distance<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        self.inner.initial_distance().to_vec().into_pyarray(py)
    }
}

/// The scripted expert: absolute commands `(N, 2)` from observations `(N, 5)`.
#[pyclass(name = "PushTExpert", module = "pst._native")]
pub struct PyPushTExpert {
    inner: sim::Expert,
}

#[pymethods]
impl PyPushTExpert {
    #[new]
    fn new(num_envs: usize, seed: u64) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs: must be at least 1"));
        }
        Ok(Self {
            inner: sim::Expert::new(num_envs, seed).map_err(refused)?,
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let shape = obs.shape().to_vec();
        let obs = rows::<OBS_DIM>(
            "obs",
            contiguous("obs", obs.is_c_contiguous(), obs.as_slice())?,
            &shape,
        )?;
        // SAFETY: `act` writes every row (or fails, and the array is dropped unread).
        let actions = unsafe { empty_array::<f64>(py, &[obs.len(), 2], "obs", "the actions")? };
        let mut out = actions.readwrite();
        let out = contiguous("actions", out.is_c_contiguous(), out.as_slice_mut())?
            .as_chunks_mut::<2>()
            .0;
        let inner = &self.inner;
        gate(py, || inner.act(obs, out))?;
        Ok(actions)
    }
}

/// `(n, 3)` keypoint poses of `split` (`"id"` or `"ood"`), reproducible from `seed`.
#[pyfunction]
fn pusht_sample_poses<'py>(
    py: Python<'py>,
    split: &str,
    n: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let split = match split {
        "id" => Split::Id,
        "ood" => Split::Ood,
        other => {
            return Err(PyValueError::new_err(format!(
                "split: expected 'id' or 'ood', got {other:?}"
            )))
        }
    };
    // SAFETY: `fill_poses` writes every row.
    let poses = unsafe { empty_array::<f64>(py, &[n, 3], "n", "the poses")? };
    let mut out = poses.readwrite();
    let out = contiguous("poses", out.is_c_contiguous(), out.as_slice_mut())?
        .as_chunks_mut::<3>()
        .0;
    gate(py, || {
        sim::fill_poses(split, seed, out);
        Ok::<_, SimError>(())
    })?;
    Ok(poses)
}

/// A seed per row of `rows` `(B, M)`: `seed` mixed with the bits of every value of the row
/// (`pst_pusht_sim::sensor::row_seeds`). Returns `(B,)` uint64.
#[pyfunction]
fn pusht_row_seeds<'py>(
    py: Python<'py>,
    rows: PyReadonlyArray2<'py, f64>,
    seed: u64,
) -> PyResult<Bound<'py, numpy::PyArray1<u64>>> {
    let shape = rows.shape().to_vec();
    if shape[1] == 0 {
        return Err(PyValueError::new_err(
            "rows: expected shape (B, M >= 1), got M = 0",
        ));
    }
    let data = contiguous("rows", rows.is_c_contiguous(), rows.as_slice())?;
    let seeds = py.detach(|| sim::sensor::row_seeds(data, shape[1], seed));
    Ok(seeds.into_pyarray(py))
}

/// The top-down sensor's clouds `(B, n_points, 4)` = `x, y, class, mask` of the T at the keypoint
/// poses `blocks` `(B, 3)` and the goal outline around `targets` `(B, 2)`, one cloud per seed of
/// `seeds` `(B,)` uint64 (`pst_pusht_sim::sensor`).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn pusht_sensor_clouds<'py>(
    py: Python<'py>,
    blocks: PyReadonlyArray2<'py, f64>,
    targets: PyReadonlyArray2<'py, f64>,
    seeds: PyReadonlyArray1<'py, u64>,
    n_points: usize,
    goal_fraction: f64,
    noise: f64,
    dropout: f64,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let sensor = sim::sensor::Sensor {
        n_points,
        goal_fraction,
        noise,
        dropout,
    };
    sensor.check().map_err(refused)?;
    let rows = seeds.len();
    for (name, array, d) in [("blocks", &blocks, 3), ("targets", &targets, 2)] {
        if array.shape() != [rows, d] {
            return Err(PyValueError::new_err(format!(
                "{name}: expected shape (B={rows}, {d}) (one row per seed), got {:?}",
                array.shape()
            )));
        }
    }
    let b = contiguous("blocks", blocks.is_c_contiguous(), blocks.as_slice())?;
    let t = contiguous("targets", targets.is_c_contiguous(), targets.as_slice())?;
    let s = seeds
        .as_slice()
        .map_err(|_| PyValueError::new_err("seeds: expected a contiguous uint64 array"))?;
    let shape = [rows, n_points, sim::sensor::CLOUD_CHANNELS];
    // SAFETY: `sensor_clouds` writes every value when it succeeds; on failure the array is dropped.
    let clouds = unsafe { empty_array::<f64>(py, &shape, "n_points", "the clouds")? };
    let mut out = clouds.readwrite();
    let out = contiguous("clouds", out.is_c_contiguous(), out.as_slice_mut())?;
    gate(py, || sim::sensor::sensor_clouds(&sensor, b, t, s, out))?;
    Ok(clouds)
}

/// The task's fixed numbers, as module constants `PUSHT_*`: the one definition is the crate's
/// (`geometry`, `sampler`, `batch`), so Python reads them instead of restating them. Pairs are
/// tuples `(x, y)` or `(low, high)`, px.
fn add_constants(m: &Bound<'_, PyModule>) -> PyResult<()> {
    use sim::geometry as g;
    m.add("PUSHT_WORLD_SIZE", g::WORLD_SIZE)?;
    m.add("PUSHT_TARGET", (g::TARGET[0], g::TARGET[1]))?;
    m.add("PUSHT_AGENT_RADIUS", g::AGENT_RADIUS)?;
    m.add("PUSHT_SUCCESS_DISTANCE", g::SUCCESS_DISTANCE)?;
    m.add("PUSHT_KEYPOINT", (g::KEYPOINT[0], g::KEYPOINT[1]))?;
    let boxes: Vec<_> = g::T_BOXES
        .iter()
        .map(|(c, h)| ((c[0], c[1]), (h[0], h[1])))
        .collect();
    m.add("PUSHT_T_BOXES", pyo3::types::PyTuple::new(m.py(), boxes)?)?;
    m.add("PUSHT_T_REACH", g::T_REACH)?;
    m.add("PUSHT_ID_RADII", sim::sampler::ID_RADII)?;
    m.add("PUSHT_OOD_RADII", sim::sampler::OOD_RADII)?;
    m.add("PUSHT_START_GAP", sim::sampler::START_GAP)?;
    m.add("PUSHT_OBS_DIM", OBS_DIM)?;
    m.add("PUSHT_MAX_ENVS", sim::MAX_ENVS)?;
    m.add("PUSHT_CLOUD_CHANNELS", sim::sensor::CLOUD_CHANNELS)?;
    m.add("PUSHT_CLASS_T", sim::sensor::CLASS_T)?;
    m.add("PUSHT_CLASS_GOAL", sim::sensor::CLASS_GOAL)?;
    m.add("PUSHT_GOAL_RADIUS", sim::sensor::GOAL_RADIUS)?;
    Ok(())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    add_constants(m)?;
    m.add_class::<PyPushTBatch>()?;
    m.add_class::<PyPushTExpert>()?;
    m.add_function(wrap_pyfunction!(pusht_sample_poses, m)?)?;
    m.add_function(wrap_pyfunction!(pusht_row_seeds, m)?)?;
    m.add_function(wrap_pyfunction!(pusht_sensor_clouds, m)?)?;
    Ok(())
}
