//! Synthetic rows for tests, benchmarks and the mesh-quality experiment: a heap of gravel on a flat belt,
//! sampled at irregularly spaced "feature points" the way a laser-line feature detector reports them.
//! Deterministic for a seed; no image stage involved.

use crate::geometry::cloud::{PlanePoint, Row};

/// A slowly varying heap along the belt with per-row gravel roughness.
#[derive(Debug, Clone)]
pub struct SyntheticHeap {
    state: u64,
    /// The rows span `x ∈ [−half_width, half_width]` (mm).
    pub half_width_mm: f64,
    /// Mean number of feature points per row.
    pub features_per_row: usize,
    /// Amplitude (mm) of the gravel roughness on the heap.
    pub roughness_mm: f64,
    /// Share of gaps between feature points that are only 2–5 mm (clusters, as a detector leaves at corners).
    pub cluster_share: f64,
}

impl SyntheticHeap {
    pub fn new(seed: u64) -> Self {
        SyntheticHeap {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            half_width_mm: 400.0,
            features_per_row: 50,
            roughness_mm: 2.0,
            cluster_share: 0.0,
        }
    }

    /// SplitMix64 → [0, 1).
    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The smooth heap height (mm) at `(x, z)`, without roughness.
    pub fn height(x: f64, z: f64) -> f64 {
        let tau = std::f64::consts::TAU;
        let h = 80.0 + 30.0 * (tau * z / 3000.0).sin() + 15.0 * (tau * z / 1100.0 + 1.0).sin();
        let w = 300.0 + 40.0 * (tau * z / 2300.0).sin();
        let c = 30.0 * (tau * z / 1700.0).sin();
        let u = (x - c) / w;
        if u.abs() < 1.0 {
            h * (1.0 - u * u).powf(0.7)
        } else {
            0.0
        }
    }

    /// The feature points of the row at `z`: irregular gaps of 0.25–1.75 × the mean spacing (or, with
    /// [`SyntheticHeap::cluster_share`], 2–5 mm), both ends included.
    pub fn row(&mut self, z_mm: f64) -> Row {
        let width = 2.0 * self.half_width_mm;
        let mean_gap = width / self.features_per_row.max(1) as f64;
        let waves: Vec<(f64, f64, f64)> = (0..6)
            .map(|_| {
                let lambda = 20.0 + 60.0 * self.uniform();
                let phase = std::f64::consts::TAU * self.uniform();
                let amp = self.roughness_mm * (0.5 + self.uniform()) / 2.0;
                (lambda, phase, amp)
            })
            .collect();
        let profile = |x: f64| {
            let base = Self::height(x, z_mm);
            let rough: f64 = waves
                .iter()
                .map(|&(l, p, a)| a * (std::f64::consts::TAU * x / l + p).sin())
                .sum();
            if base > 0.0 {
                base + rough.max(-base)
            } else {
                0.0
            }
        };
        let mut points = Vec::with_capacity(self.features_per_row + 2);
        let mut x = -self.half_width_mm;
        while x < self.half_width_mm {
            points.push(PlanePoint::new(x, profile(x)));
            x += if self.uniform() < self.cluster_share {
                2.0 + 3.0 * self.uniform()
            } else {
                mean_gap * (0.25 + 1.5 * self.uniform())
            };
        }
        points.push(PlanePoint::new(
            self.half_width_mm,
            profile(self.half_width_mm),
        ));
        Row::new(z_mm, points)
    }
}
