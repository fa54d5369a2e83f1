//! Evaluation: the figures `flowtwin features`, `flowtwin bench` and `flowtwin eval` report, computed by
//! one set of plain functions so that the three commands (and the tests) measure the same way.
//!
//! - [`frameset`]: frames held in memory (decoded or rendered once, never timed).
//! - [`measure`]: the paper's measures of a detector (refining rate, error area; §V-A).
//! - [`features`]: the paper's Table I per detector ([`features::feature_table`]).
//! - [`bench`]: the per-frame benchmark of the image stage and the geometry ([`bench::bench_frames`]).
//! - [`compare`]: row RMSE of the measured profiles, RMSE of the mesh between rows against the floor the
//!   row spacing sets, volume error over a pass and the mesh-quality shares, against the simulator's truth;
//!   [`accuracy`] gathers them over the pipeline's outputs ([`accuracy::Accumulator`]), each beside the
//!   [`reference`]: a plain gray-weighted column centroid of the same frames.
//! - [`family`]: the same over scenes drawn from the simulator's family (`flowtwin eval --family`),
//!   the median and the worst decile per setting.
//! - [`plan`] and [`report`]: `flowtwin eval`: all of the above over ten simulated scenes per condition, with
//!   the paper's published numbers ([`paper`]) beside; written by [`output`] as Markdown ([`markdown`]),
//!   JSON, PNG histograms ([`plots`]) and a Rerun recording ([`record`]), with the [`machine`] it ran on.

mod accuracy;
mod bench;
mod compare;
pub mod family;
mod features;
mod frameset;
mod machine;
pub mod markdown;
mod measure;
pub mod output;
mod paper;
mod plan;
mod plots;
#[cfg(feature = "recording")]
mod record;
pub mod reference;
pub mod report;
mod stats;

pub use accuracy::{
    Accumulator, AccuracyReport, BetweenRows, EvalError, EvalOptions, MeasuredRow, MeshHeight,
    Paired, QualityShares, SquaredError, VolumeError, between_rows, evaluate, evaluate_preset,
    evaluate_scene, row_error, tare_simulated,
};
pub use bench::{BenchReport, BenchRun, bench_frames};
pub use features::{FeatureSample, FeatureTable, MethodRow, feature_table};
pub use frameset::{FrameSet, LoadedFrame, load_source};
pub use stats::Stat;
