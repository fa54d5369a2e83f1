//! The conveyor simulator: a laser-line camera over a belt carrying bulk material, with ground truth.
