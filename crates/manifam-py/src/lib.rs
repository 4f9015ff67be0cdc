//! The native part of the `manifam` Python package (`manifam._native`): parameter spaces, the
//! built-in tasks, family files, runs driven by ask/tell, and the command line. The Python
//! modules in `python/manifam/` build the public API on top (`manifam.run`, `manifam.dask`).
//!
//! Every call that does numerical work or waits for the pipeline releases the GIL.

mod arrays;
mod cli;
mod family;
mod run;
mod space;
mod task;

use pyo3::prelude::*;

/// The module `manifam._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<space::Space>()?;
    m.add_class::<task::PyTask>()?;
    m.add_class::<family::PyFamily>()?;
    m.add_class::<run::PyRun>()?;
    m.add_function(wrap_pyfunction!(task::tasks, m)?)?;
    m.add_function(wrap_pyfunction!(task::task, m)?)?;
    m.add_function(wrap_pyfunction!(family::family_from_json, m)?)?;
    m.add_function(wrap_pyfunction!(space::space_from_bounds, m)?)?;
    m.add_function(wrap_pyfunction!(cli::cli_main, m)?)?;
    Ok(())
}
