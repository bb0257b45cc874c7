//! lidarslam-core: odometry-free 2D lidar SLAM, the pure-Rust core.
//!
//! No Python here: `lidarslam-py` wraps this crate for the `lidarslam` package.
//! Everything that takes user data returns [`Result`]; nothing here panics on input
//! (the hidden `testing` fixtures, which are not API, may). Options are defined once,
//! beside their component, with the [`options!`] macro (see [`options`]); the
//! system is [`pipeline::Slam`]. README's "Layout" maps the modules.

pub mod codec;
pub mod error;
pub mod frontend;
pub mod geometry;
pub mod grid;
pub mod interrupt;
pub mod localization;
pub mod loop_closure;
pub mod map_store;
pub mod matching;
pub mod options;
pub mod pipeline;
pub mod pose_graph;
pub mod sim;
pub mod submap;
/// Fixtures of the unit tests, benches and examples (seeded RNG, simulated scenes,
/// shared set-up): not API, hidden from the documentation and free to change.
#[doc(hidden)]
pub mod testing;

pub use error::{Error, Result};
pub use geometry::Pose2;
