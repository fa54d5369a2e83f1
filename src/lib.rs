//! flowtwin: a line-laser camera over a conveyor belt, turned into a live 3-D digital twin of the bulk
//! material on the belt (the method of "Rapid and Precise Online Surface Reconstruction Method for Digital
//! Modeling of Bulk Material Flow").
//!
//! The modules follow the data flow of the paper:
//! - [`image`]: frame → ROI → binary → skeleton → feature points (§III),
//! - [`geometry`]: calibration, point cloud, interpolation, meshing, measurements (§IV),
//! - [`sim`]: a laser-line camera simulator with ground truth (the default input and the test bench),
//! - [`io`]: frame sequences on disk,
//! - [`pipeline`]: threads and channels from the frame source to the outputs,
//! - [`tare`]: the empty belt's profile from a recording of it (`flowtwin tare`),
//! - [`eval`]: the reconstruction against the simulator's ground truth.
//! - [`service`]: the plant service (`flowtwin serve`): measurements, totals and alarms over MQTT,
//!   OPC UA and Modbus TCP.
//! - [`viz`]: the Rerun recording (file and live viewers) and its default blueprint.

pub mod csv;
pub mod eval;
pub mod frame;
pub mod geometry;
pub mod image;
pub mod io;
pub mod pipeline;
pub mod runtime;
#[cfg(feature = "viz")]
pub mod service;
pub mod sim;
pub mod tare;
#[cfg(feature = "viz")]
pub mod viz;
