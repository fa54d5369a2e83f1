//! flowtwin's core: a camera frame to the feature points of its laser line (§III of "Rapid and Precise
//! Online Surface Reconstruction Method for Digital Modeling of Bulk Material Flow"), and those points to
//! rows on the laser plane, interpolated and meshed along the belt (§IV).
//!
//! Where to start: [`process_frame`] takes a [`Frame`] and its [`Roi`] through the image stage with
//! [`ImageParams`] (the paper's coefficients and the project's defaults) to [`FrameFeatures`]: the
//! feature points and the stripe's centre line. A [`Reconstructor`], placed on the laser plane by a
//! [`Calibration`], turns each frame's points into a row at the belt's travel and meshes it onto its
//! [`Surface`] ([`GeometryParams`]); [`cross_section`] over a [`BeltProfile`] of the empty belt and a
//! [`FlowMeter`] give the load and its volume.
//!
//! - [`frame`]: a decoded frame and the region of interest,
//! - [`image`]: ROI → binary → skeleton → feature points, each stage a plain function,
//! - [`geometry`]: calibration, point cloud, interpolation, meshing, measurements,
//! - [`table`]: the CSV dialect of the files read and written, rows as serde types,
//! - [`choice`]: the names of the settings with a fixed set of values,
//! - [`rng`] and [`synthetic`]: the deterministic generator the simulator and the tests draw from, and
//!   synthetic rows of a heap for tests and benchmarks.
//!
//! No I/O threads, no viewer, no command line: everything above builds on these types.

pub mod choice;
pub mod frame;
pub mod geometry;
pub mod image;
pub mod rng;
pub mod synthetic;
pub mod table;

pub use frame::{Frame, Roi};
pub use geometry::calibration::Calibration;
pub use geometry::measure::{BeltProfile, FlowMeter, cross_section};
pub use geometry::mesh::Surface;
pub use geometry::reconstruct::{GeometryParams, Reconstructor};
pub use image::stage::{FrameFeatures, ImageParams, Method, process_frame};
