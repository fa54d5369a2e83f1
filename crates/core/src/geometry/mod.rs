//! The point-cloud half of the paper (§IV): pixels to the laser plane, rows along the belt, meshing.
//!
//! The stages, in the paper's order, each plain functions over plain types:
//! [`calibration`] (pixel → laser plane) → [`cloud`] (rows of points with their belt position z) →
//! [`interpolate`] (rows between frames, §IV-B) → [`mesh`] (Delaunay strips appended to a surface, §IV-C) →
//! [`quality`] (triangle aspect ratios, §V) and [`measure`] (cross-section, volume and mass flow), with
//! [`reconstruct`] chaining them frame by frame.

pub mod calibration;
pub mod cloud;
pub mod interpolate;
pub mod measure;
pub mod mesh;
pub mod quality;
pub mod reconstruct;
