//! flowtwin's core: a camera frame to the feature points of its laser line (§III of "Rapid and Precise
//! Online Surface Reconstruction Method for Digital Modeling of Bulk Material Flow"), and those points to
//! rows on the laser plane, interpolated and meshed along the belt (§IV).
//!
//! - [`frame`]: a decoded frame and the region of interest,
//! - [`image`]: ROI → binary → skeleton → feature points, each stage a plain function,
//! - [`geometry`]: calibration, point cloud, interpolation, meshing, measurements,
//! - [`rng`] and [`synthetic`]: the deterministic generator the simulator and the tests draw from, and
//!   synthetic rows of a heap for tests and benchmarks.
//!
//! No I/O threads, no viewer, no command line: everything above builds on these types.

pub mod choice;
pub mod csv;
pub mod frame;
pub mod geometry;
pub mod image;
pub mod rng;
pub mod synthetic;
