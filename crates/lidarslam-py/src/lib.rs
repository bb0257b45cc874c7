//! `lidarslam._core`: thin PyO3 glue over `lidarslam-core`, one file per area.
//!
//! Private API: the `lidarslam` package wraps these with keyword arguments and
//! docs. Every array's shape is checked here and raises `ValueError`; core errors
//! become the exception of their kind (`errors.rs`). Nothing here panics on user data.

mod convert;
mod errors;
mod graphs;
mod interruptible;
mod localization;
mod maps;
mod matching;
mod sim;
mod slam;

use pyo3::prelude::*;

/// rust-numpy looks numpy's C API up on its first use, running Python code
/// (`numpy.lib.NumpyVersion`) on the way, and panics if that raises. A terminating
/// signal's handler raises at any bytecode (`lidarslam.interrupt`), so a Ctrl-C landing
/// there turned the first array argument of a run into a panic. The same steps are run
/// here first, fallibly, so that an interruption while the module loads is a plain
/// exception, and the API is in place before any call.
fn look_up_numpy_api(py: Python<'_>) -> PyResult<()> {
    let numpy = PyModule::import(py, "numpy")?;
    let version = numpy.getattr("__version__")?;
    let parsed = PyModule::import(py, "numpy.lib")?
        .getattr("NumpyVersion")?
        .call1((version,))?;
    let major: u8 = parsed.getattr("major")?.extract()?;
    PyModule::import(
        py,
        if major >= 2 {
            "numpy._core.multiarray"
        } else {
            "numpy.core.multiarray"
        },
    )?;
    let _ = numpy::PyArray1::<f64>::zeros(py, 0, false);
    Ok(())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    look_up_numpy_api(py)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("InputError", py.get_type::<errors::InputError>())?;
    m.add("IoError", py.get_type::<errors::IoError>())?;
    m.add("NumericalError", py.get_type::<errors::NumericalError>())?;
    m.add("InternalError", py.get_type::<errors::InternalError>())?;
    m.add_class::<matching::MatchResult>()?;
    m.add_class::<slam::Slam>()?;
    m.add_class::<localization::Localizer>()?;
    m.add_function(wrap_pyfunction!(slam::slam_options, m)?)?;
    m.add_function(wrap_pyfunction!(slam::slam_config_toml, m)?)?;
    m.add_function(wrap_pyfunction!(sim::cast_rays, m)?)?;
    m.add_function(wrap_pyfunction!(matching::pattern_match, m)?)?;
    m.add_function(wrap_pyfunction!(matching::study_icp_match, m)?)?;
    m.add_function(wrap_pyfunction!(maps::occupancy_map, m)?)?;
    m.add_function(wrap_pyfunction!(maps::occupancy_pixels, m)?)?;
    m.add_function(wrap_pyfunction!(graphs::optimize_g2o, m)?)?;
    m.add_function(wrap_pyfunction!(maps::release_free_memory, m)?)?;
    m.add_function(wrap_pyfunction!(interruptible::request_interrupt, m)?)?;
    m.add_class::<matching::PyIcpTarget>()?;
    m.add_function(wrap_pyfunction!(matching::icp_match, m)?)?;
    Ok(())
}
