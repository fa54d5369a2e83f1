//! The point-cloud half of the paper (§IV): pixels to the laser plane, rows along the belt, meshing.

pub mod calibration;
