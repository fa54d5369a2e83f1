//! Evaluation of a reconstruction against the simulator's ground truth (issue 4): the plain functions
//! that `tests/accuracy.rs` and the `flowtwin eval` command call, so that both measure the same way.
//!
//! [`accuracy`]: row RMSE of the measured profiles, RMSE of the mesh between rows against the floor the
//! row spacing sets, volume error over a pass and the mesh-quality shares, collected per scene in an
//! [`accuracy::AccuracyReport`].

pub mod accuracy;

pub use accuracy::{
    AccuracyReport, BetweenRows, EvalError, EvalOptions, MeasuredRow, MeshHeight, QualityShares,
    SquaredError, VolumeError, between_rows, evaluate, evaluate_preset, row_error,
};
