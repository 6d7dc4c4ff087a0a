//! Bindings of `pst-dataset`: a dataset crosses as one `DatasetArrays` (the metadata record's
//! fields, and the steps of all episodes laid end to end in one array per field), and a file
//! that is not a readable dataset raises `DatasetError` naming the file and the problem.

use numpy::{IntoPyArray, PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pst_dataset::{self as ds, EpisodeInfo, Layout, Metadata, Pose, ReadError, Steps, WriteError};
use pst_transforms::error::shape_string;
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::gate::{gate, Refusal};

create_exception!(
    pst._native,
    DatasetError,
    PyValueError,
    "A file that is not a readable pst dataset (truncated, corrupt, or another kind of MCAP)."
);

impl Refusal for WriteError {}

/// A read error with the name of the file it is about.
struct Unreadable<'a> {
    name: &'a str,
    error: ReadError,
}

impl std::fmt::Display for Unreadable<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.name, self.error)
    }
}

impl Refusal for Unreadable<'_> {
    fn exception(&self) -> PyErr {
        DatasetError::new_err(self.to_string())
    }
}

type Floats = Py<PyArrayDyn<f64>>;

/// A dataset's metadata and numbers: what `dataset_read` returns and `dataset_write` takes.
/// Steps of all episodes are laid end to end (`N = lengths.sum()`): `ee (N, P)`,
/// `entities (N, K, P)`, `targets (N, F, Q)`, `extras (N, E)`, `actions (N, D_a)`,
/// `rewards (N,)`; per episode `init (n, D_init)`, `success (n,)`, `meta_json` (n JSON objects).
#[pyclass(frozen, module = "pst._native")]
pub struct DatasetArrays {
    #[pyo3(get)]
    task: String,
    #[pyo3(get)]
    params_json: String,
    #[pyo3(get)]
    seed: Option<i64>,
    #[pyo3(get)]
    source: String,
    #[pyo3(get)]
    pst_version: String,
    #[pyo3(get)]
    format_version: u32,
    #[pyo3(get)]
    pose: String,
    #[pyo3(get)]
    entity_names: Vec<String>,
    #[pyo3(get)]
    target_names: Vec<String>,
    #[pyo3(get)]
    extra_names: Vec<String>,
    #[pyo3(get)]
    action_names: Vec<String>,
    #[pyo3(get)]
    init_names: Vec<String>,
    #[pyo3(get)]
    dt: f64,
    #[pyo3(get)]
    lengths: Py<PyArray1<i64>>,
    #[pyo3(get)]
    ee: Floats,
    #[pyo3(get)]
    entities: Floats,
    #[pyo3(get)]
    targets: Floats,
    #[pyo3(get)]
    extras: Floats,
    #[pyo3(get)]
    actions: Floats,
    #[pyo3(get)]
    rewards: Floats,
    #[pyo3(get)]
    init: Floats,
    #[pyo3(get)]
    success: Py<PyArray1<bool>>,
    #[pyo3(get)]
    meta_json: Vec<String>,
}

fn pose_group(name: &str) -> PyResult<Pose> {
    Pose::from_name(name).ok_or_else(|| {
        PyValueError::new_err(format!("pose: expected 'SE2' or 'SE3', got {name:?}"))
    })
}

fn check_shape(
    name: &str,
    array: &Bound<'_, PyArrayDyn<f64>>,
    shape: &[usize],
    symbols: &str,
) -> PyResult<()> {
    if array.shape() != shape {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape {symbols} = {}, got {}",
            shape_string(shape),
            shape_string(array.shape())
        )));
    }
    Ok(())
}

#[pymethods]
impl DatasetArrays {
    #[new]
    #[pyo3(signature = (
        task, params_json, seed, source, pst_version, pose, entity_names, target_names,
        extra_names, action_names, init_names, dt, lengths, ee, entities, targets, extras,
        actions, rewards, init, success, meta_json
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        task: String,
        params_json: String,
        seed: Option<i64>,
        source: String,
        pst_version: String,
        pose: String,
        entity_names: Vec<String>,
        target_names: Vec<String>,
        extra_names: Vec<String>,
        action_names: Vec<String>,
        init_names: Vec<String>,
        dt: f64,
        lengths: Bound<'_, PyArray1<i64>>,
        ee: Bound<'_, PyArrayDyn<f64>>,
        entities: Bound<'_, PyArrayDyn<f64>>,
        targets: Bound<'_, PyArrayDyn<f64>>,
        extras: Bound<'_, PyArrayDyn<f64>>,
        actions: Bound<'_, PyArrayDyn<f64>>,
        rewards: Bound<'_, PyArrayDyn<f64>>,
        init: Bound<'_, PyArrayDyn<f64>>,
        success: Bound<'_, PyArray1<bool>>,
        meta_json: Vec<String>,
    ) -> PyResult<Self> {
        let group = pose_group(&pose)?;
        let (p, q) = (group.dim(), group.point_dim());
        let counts = lengths.to_vec()?;
        if counts.iter().any(|&l| l < 0) {
            return Err(PyValueError::new_err(
                "lengths: expected non-negative step counts",
            ));
        }
        let (n, e) = (counts.iter().sum::<i64>() as usize, counts.len());
        check_shape("ee", &ee, &[n, p], "(N, P)")?;
        check_shape(
            "entities",
            &entities,
            &[n, entity_names.len(), p],
            "(N, K, P)",
        )?;
        check_shape(
            "targets",
            &targets,
            &[n, target_names.len(), q],
            "(N, F, Q)",
        )?;
        check_shape("extras", &extras, &[n, extra_names.len()], "(N, E)")?;
        check_shape("actions", &actions, &[n, action_names.len()], "(N, D_a)")?;
        check_shape("rewards", &rewards, &[n], "(N,)")?;
        check_shape("init", &init, &[e, init_names.len()], "(n, D_init)")?;
        if success.len() != e || meta_json.len() != e {
            return Err(PyValueError::new_err(format!(
                "success, meta_json: expected one per episode ({e}), got {} and {}",
                success.len(),
                meta_json.len()
            )));
        }
        Ok(DatasetArrays {
            task,
            params_json,
            seed,
            source,
            pst_version,
            format_version: ds::FORMAT_VERSION,
            pose,
            entity_names,
            target_names,
            extra_names,
            action_names,
            init_names,
            dt,
            lengths: lengths.unbind(),
            ee: ee.unbind(),
            entities: entities.unbind(),
            targets: targets.unbind(),
            extras: extras.unbind(),
            actions: actions.unbind(),
            rewards: rewards.unbind(),
            init: init.unbind(),
            success: success.unbind(),
            meta_json,
        })
    }
}

impl DatasetArrays {
    fn metadata(&self) -> PyResult<Metadata> {
        Ok(Metadata {
            task: self.task.clone(),
            params: self.params_json.clone(),
            seed: self.seed,
            source: self.source.clone(),
            pst_version: self.pst_version.clone(),
            format_version: self.format_version,
            layout: Layout {
                pose: pose_group(&self.pose)?,
                entities: self.entity_names.clone(),
                targets: self.target_names.clone(),
                extras: self.extra_names.clone(),
                actions: self.action_names.clone(),
                init: self.init_names.clone(),
                dt: self.dt,
            },
        })
    }
}

/// The MCAP bytes of `arrays` (checked first: a refusal is a `ValueError` naming the field).
#[pyfunction]
fn dataset_write<'py>(py: Python<'py>, arrays: &DatasetArrays) -> PyResult<Bound<'py, PyBytes>> {
    let metadata = arrays.metadata()?;
    let lengths = arrays.lengths.bind(py).to_vec()?;
    let success = arrays.success.bind(py).to_vec()?;
    let init = arrays.init.bind(py).to_vec()?;
    let width = metadata.layout.init.len();
    let episodes: Vec<EpisodeInfo> = (0..lengths.len())
        .map(|i| EpisodeInfo {
            length: lengths[i] as usize,
            init: init[i * width..(i + 1) * width].to_vec(),
            success: success[i],
            meta: arrays.meta_json[i].clone(),
        })
        .collect();
    let read = |name: &str, array: &Floats| {
        array
            .bind(py)
            .try_readonly()
            .map_err(|e| PyValueError::new_err(format!("{name}: {e}")))
    };
    let fields = [
        read("ee", &arrays.ee)?,
        read("entities", &arrays.entities)?,
        read("targets", &arrays.targets)?,
        read("extras", &arrays.extras)?,
        read("actions", &arrays.actions)?,
        read("rewards", &arrays.rewards)?,
    ];
    let names = ["ee", "entities", "targets", "extras", "actions", "rewards"];
    let mut slices = Vec::with_capacity(6);
    for (name, field) in names.iter().zip(&fields) {
        // `as_slice` also takes Fortran order, whose numbers are in another order.
        let slice = field.as_slice().ok().filter(|_| field.is_c_contiguous());
        slices.push(slice.ok_or_else(|| {
            PyValueError::new_err(format!("{name}: expected a C-contiguous float64 array"))
        })?);
    }
    let steps = Steps {
        ee: slices[0],
        entities: slices[1],
        targets: slices[2],
        extras: slices[3],
        actions: slices[4],
        rewards: slices[5],
    };
    let bytes = gate(py, || ds::write(&metadata, &episodes, &steps))?;
    Ok(PyBytes::new(py, &bytes))
}

/// The dataset in the MCAP bytes `data` of the file `name`; `DatasetError` naming `name` and
/// the problem if they are not one.
#[pyfunction]
fn dataset_read(py: Python<'_>, data: &[u8], name: &str) -> PyResult<DatasetArrays> {
    let dataset = gate(py, || {
        ds::read(data).map_err(|error| Unreadable { name, error })
    })?;
    let metadata = dataset.metadata;
    let layout = metadata.layout;
    let (p, q) = (layout.pose.dim(), layout.pose.point_dim());
    let n = dataset.steps.rewards.len();
    let e = dataset.episodes.len();
    let array = |values: Vec<f64>, shape: Vec<usize>| -> PyResult<Floats> {
        Ok(values.into_pyarray(py).reshape(shape)?.unbind())
    };
    let steps = dataset.steps;
    let init: Vec<f64> = dataset
        .episodes
        .iter()
        .flat_map(|x| x.init.iter().copied())
        .collect();
    Ok(DatasetArrays {
        lengths: dataset
            .episodes
            .iter()
            .map(|x| x.length as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py)
            .unbind(),
        success: dataset
            .episodes
            .iter()
            .map(|x| x.success)
            .collect::<Vec<_>>()
            .into_pyarray(py)
            .unbind(),
        ee: array(steps.ee, vec![n, p])?,
        entities: array(steps.entities, vec![n, layout.entities.len(), p])?,
        targets: array(steps.targets, vec![n, layout.targets.len(), q])?,
        extras: array(steps.extras, vec![n, layout.extras.len()])?,
        actions: array(steps.actions, vec![n, layout.actions.len()])?,
        rewards: array(steps.rewards, vec![n])?,
        init: array(init, vec![e, layout.init.len()])?,
        meta_json: dataset.episodes.into_iter().map(|x| x.meta).collect(),
        task: metadata.task,
        params_json: metadata.params,
        seed: metadata.seed,
        source: metadata.source,
        pst_version: metadata.pst_version,
        format_version: metadata.format_version,
        pose: layout.pose.name().to_string(),
        entity_names: layout.entities,
        target_names: layout.targets,
        extra_names: layout.extras,
        action_names: layout.actions,
        init_names: layout.init,
        dt: layout.dt,
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("DatasetError", m.py().get_type::<DatasetError>())?;
    m.add("DATASET_FORMAT_VERSION", ds::FORMAT_VERSION)?;
    m.add_class::<DatasetArrays>()?;
    m.add_function(wrap_pyfunction!(dataset_read, m)?)?;
    m.add_function(wrap_pyfunction!(dataset_write, m)?)?;
    Ok(())
}
