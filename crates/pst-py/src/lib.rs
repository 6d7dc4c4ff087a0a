//! `pst._native`: the Python face of the pure crates. Each domain has its own small
//! binding file; every call passes `gate::gate`, which releases the GIL, catches
//! panics and maps errors to Python exceptions.

mod dataset;
mod diffik;
mod gate;
mod pusht;
mod transforms;

use pyo3::prelude::*;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // The git commit it was built from (build.rs): a wheel's provenance.
    m.add("__build_commit__", env!("PST_BUILD_COMMIT"))?;
    transforms::register(m)?;
    dataset::register(m)?;
    pusht::register(m)?;
    diffik::register(m)?;
    Ok(())
}
