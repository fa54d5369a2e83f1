//! The paper's published figures (§V: Tables I–III, Figs. 9 and 11), put beside ours in
//! every table of `flowtwin eval`. Mean ± standard deviation as printed; per-frame figures the paper gives
//! only in its text are marked so.

use serde::Serialize;

use super::stats::Stat;

const fn s(mean: f64, std: f64) -> Stat {
    Stat { mean, std }
}

/// Where the paper's numbers were measured (§V).
pub const MACHINE: &str = "Intel Core i9-12900K (3.19 GHz base), Windows 10, Python: OpenCV (image \
    processing, Harris, FAST), scikit-image (thinning), NumPy (Algorithm 1), SciPy (Delaunay)";

/// Table I: the camera's 482.16 ± 89.05 skeleton pixels per frame, over ten videos of 3805 frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Table1Row {
    /// `paper`, `harris` or `fast` (the [`flowtwin_core::image::stage::Method`] names).
    pub method: &'static str,
    pub skeleton_px: Stat,
    pub features: Stat,
    pub error_mm2: Stat,
    pub time_ms: Stat,
}

pub const TABLE1_FRAMES: usize = 3805;

pub const TABLE1: [Table1Row; 3] = [
    Table1Row {
        method: "paper",
        skeleton_px: s(482.16, 89.05),
        features: s(53.91, 18.45),
        error_mm2: s(667.67, 443.89),
        time_ms: s(10.55, 1.33),
    },
    Table1Row {
        method: "harris",
        skeleton_px: s(482.16, 89.05),
        features: s(169.26, 47.25),
        error_mm2: s(1434.32, 547.95),
        time_ms: s(5.28, 1.02),
    },
    Table1Row {
        method: "fast",
        skeleton_px: s(482.16, 89.05),
        features: s(44.07, 10.77),
        error_mm2: s(3471.09, 1437.87),
        time_ms: s(0.25, 0.09),
    },
];

/// The refining rate the text gives for Algorithm 1 (§V-A).
pub const TABLE1_REFINING_RATE_PAPER: f64 = 0.1118;

/// A row of Table II or III (per video: totals over its frames), with the shares of Fig. 9 or 11.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReconstructionRow {
    /// `paper` (Algorithm 1) or `harris`.
    pub method: &'static str,
    pub frames: Stat,
    pub time_ms: Stat,
    /// Feature points per video.
    pub features: Stat,
    /// Interpolated points per video (Table III only).
    pub interpolated: Option<Stat>,
    /// Triangles per video.
    pub triangles: Stat,
    /// Feature points per frame, as the text states it.
    pub features_per_frame_text: f64,
    /// Share of triangles with aspect ratio below 2 and above 5 (Fig. 9 / 11, as the text states them).
    pub below_2: f64,
    pub above_5: f64,
}

impl ReconstructionRow {
    /// A per-video total divided by the mean frame count: the per-frame figure.
    pub fn per_frame(&self, total: Stat) -> f64 {
        total.mean / self.frames.mean
    }
}

/// Table II, 1.2 m/s, 20 mm between frames, no interpolation; Fig. 9.
pub const TABLE2: [ReconstructionRow; 2] = [
    ReconstructionRow {
        method: "paper",
        frames: s(37.80, 0.42),
        time_ms: s(23.65, 0.44),
        features: s(2037.00, 125.29),
        interpolated: None,
        triangles: s(3951.60, 241.69),
        features_per_frame_text: 53.89,
        below_2: 0.23,
        above_5: 0.25,
    },
    ReconstructionRow {
        method: "harris",
        frames: s(37.80, 0.42),
        time_ms: s(32.65, 1.42),
        features: s(15503.70, 870.37),
        interpolated: None,
        triangles: s(30064.90, 1770.43),
        features_per_frame_text: 410.15,
        below_2: 0.04,
        above_5: 0.84,
    },
];

/// Table III, 6 m/s, 100 mm between frames, z_d = 20 mm; Fig. 11.
pub const TABLE3: [ReconstructionRow; 2] = [
    ReconstructionRow {
        method: "paper",
        frames: s(381.10, 2.18),
        time_ms: s(24.09, 0.42),
        features: s(20750.00, 861.44),
        interpolated: Some(s(54583.50, 764.52)),
        triangles: s(149865.50, 3047.43),
        features_per_frame_text: 54.45,
        below_2: 0.50,
        above_5: 0.09,
    },
    ReconstructionRow {
        method: "harris",
        frames: s(381.10, 2.18),
        time_ms: s(33.23, 0.84),
        features: s(157108.50, 3842.99),
        interpolated: Some(s(44812.20, 405.32)),
        triangles: s(401802.30, 7849.82),
        features_per_frame_text: 412.25,
        below_2: 0.16,
        above_5: 0.69,
    },
];

/// The paper's Table I row of a method, if it has one.
/// `paper-adjacent` is Algorithm 1 too (another reading of its step 2), so it gets Algorithm 1's row.
pub fn table1(method: &str) -> Option<&'static Table1Row> {
    let method = if method == "paper-adjacent" {
        "paper"
    } else {
        method
    };
    TABLE1.iter().find(|r| r.method == method)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tables agree with the text: per-frame features are the totals over the frame counts.
    #[test]
    fn tables_agree_with_the_text() {
        for r in TABLE2.iter().chain(&TABLE3) {
            let per_frame = r.per_frame(r.features);
            assert!(
                (per_frame - r.features_per_frame_text).abs() < 0.1,
                "{}: {per_frame} vs {}",
                r.method,
                r.features_per_frame_text
            );
        }
        // "only 13.14% of the last value", "27.57% faster".
        assert!(
            (TABLE2[0].features_per_frame_text / TABLE2[1].features_per_frame_text - 0.1314).abs()
                < 1e-3
        );
        assert!((1.0 - TABLE2[0].time_ms.mean / TABLE2[1].time_ms.mean - 0.2757).abs() < 1e-3);
        // Refining rate 11.18% = 53.91 / 482.16.
        assert!(
            (TABLE1[0].features.mean / TABLE1[0].skeleton_px.mean - TABLE1_REFINING_RATE_PAPER)
                .abs()
                < 1e-3
        );
        assert_eq!(table1("harris").map(|r| r.time_ms.mean), Some(5.28));
        assert!(table1("subpixel").is_none());
    }
}
