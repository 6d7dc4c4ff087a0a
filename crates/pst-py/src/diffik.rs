//! Bindings of `pst-diffik`: the differential-IK QP, shapes and errors converted.
//!
//! Arrays are C-contiguous float64 (the Python wrapper in `pst.envs.aloha` makes them so).

use numpy::ndarray::Dimension;
use numpy::{
    IntoPyArray, PyArray2, PyReadonlyArray, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
};
use numpy::{PyArrayMethods, PyUntypedArrayMethods};
use pst_diffik::DiffIk;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::gate::{gate, refused};

fn slice<'a, D: Dimension>(name: &str, a: &'a PyReadonlyArray<'_, f64, D>) -> PyResult<&'a [f64]> {
    // `as_slice` also accepts Fortran-ordered arrays, whose buffer would be read transposed.
    let refuse = || PyValueError::new_err(format!("{name}: expected a C-contiguous float64 array"));
    if !a.is_c_contiguous() {
        return Err(refuse());
    }
    a.as_slice().map_err(|_| refuse())
}

fn check_shape(name: &str, got: &[usize], expected: &[usize], text: &str) -> PyResult<()> {
    if got != expected {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape {text}, got {got:?}"
        )));
    }
    Ok(())
}

/// Differential IK as a QP (Clarabel): a commanded site pose to a joint step per control step.
#[pyclass(name = "DiffIk", module = "pst._native", frozen)]
pub struct PyDiffIk {
    inner: DiffIk,
}

#[pymethods]
impl PyDiffIk {
    #[new]
    #[pyo3(signature = (q_min, q_max, v_max, dt, task_weights, posture_weight, damping))]
    fn new(
        q_min: Vec<f64>,
        q_max: Vec<f64>,
        v_max: Vec<f64>,
        dt: f64,
        task_weights: [f64; 6],
        posture_weight: f64,
        damping: f64,
    ) -> PyResult<Self> {
        let inner = DiffIk::new(
            q_min,
            q_max,
            v_max,
            dt,
            task_weights,
            posture_weight,
            damping,
        )
        .map_err(refused)?;
        Ok(Self { inner })
    }

    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// Joint steps `(N, n)` for `jac (N, 6, n)`, site and target poses `(N, 7)`, joint
    /// positions `q (N, n)` and the posture `(n,)`.
    fn solve<'py>(
        &self,
        py: Python<'py>,
        jac: PyReadonlyArray3<'py, f64>,
        site: PyReadonlyArray2<'py, f64>,
        target: PyReadonlyArray2<'py, f64>,
        q: PyReadonlyArray2<'py, f64>,
        posture: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.inner.dof();
        let batch = q.shape()[0];
        check_shape("q", q.shape(), &[batch, n], &format!("(N, {n})"))?;
        check_shape(
            "jac",
            jac.shape(),
            &[batch, 6, n],
            &format!("({batch}, 6, {n})"),
        )?;
        check_shape("site", site.shape(), &[batch, 7], &format!("({batch}, 7)"))?;
        check_shape(
            "target",
            target.shape(),
            &[batch, 7],
            &format!("({batch}, 7)"),
        )?;
        check_shape("posture", posture.shape(), &[n], &format!("({n},)"))?;
        let (jac, site, target, q, posture) = (
            slice("jac", &jac)?,
            slice("site", &site)?,
            slice("target", &target)?,
            slice("q", &q)?,
            slice("posture", &posture)?,
        );
        let inner = &self.inner;
        let out = gate(py, || {
            let mut out = vec![0.0; batch * n];
            inner
                .solve_batch(jac, site, target, q, posture, &mut out)
                .map(|()| out)
        })?;
        out.into_pyarray(py).reshape([batch, n])
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDiffIk>()
}
