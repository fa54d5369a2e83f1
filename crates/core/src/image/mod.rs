//! The image half of the paper (§III): a camera frame to the feature points of its laser line.
//!
//! The stages, in order, each a plain function from one data type to the next:
//! [`preprocess`] (ROI, grayscale, 3×3 median, global threshold) → [`thin`] (Zhang–Suen) →
//! [`prune`] (topmost pixel per column) or [`path`] (the best path through every candidate) →
//! [`features`] (Algorithm 1 and the project's detectors) or [`corners`] (the Harris and FAST
//! baselines); [`subpixel`] refines the line beyond the paper. [`stage`] chains them for one frame.

pub mod bitmap;
pub mod continuity;
pub mod corners;
pub mod features;
pub mod path;
pub mod preprocess;
pub mod prune;
pub mod stage;
pub mod subpixel;
pub mod thin;
pub mod threshold;
