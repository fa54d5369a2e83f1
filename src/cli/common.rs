//! Options shared by the commands that run the image stage (`features`, later `run`, `bench`, `eval`).

use flowtwin::image::stage::{ImageParams, Method};

/// The image-stage options of `../shared/CONTRACT.md` (`--method`, `--threshold`, `--c2`, …).
#[derive(Debug, Clone, clap::Args)]
pub struct ImageArgs {
    /// Binarisation threshold (0–255): a pixel is laser when its gray value is above it.
    #[arg(long, default_value_t = 60)]
    pub threshold: u8,
    /// Algorithm 1, step 2: minimum Manhattan distance (px) between retained points (paper: 2).
    #[arg(long, default_value_t = 2)]
    pub c2: u32,
    /// Algorithm 1, step 3: collinearity tolerance (px) to the neighbours' line (paper: 0.5).
    #[arg(long, default_value_t = 0.5)]
    pub c31: f64,
    /// Algorithm 1, step 3: Manhattan distance (px) after which a point is always kept (paper: 30).
    #[arg(long, default_value_t = 30)]
    pub c32: u32,
    /// `simplify` method: the largest vertical distance (px) of the polyline from the skeleton.
    #[arg(long, default_value_t = 1.0)]
    pub epsilon: f64,
}

impl ImageArgs {
    /// The image-stage parameters for one detector.
    pub fn params(&self, method: Method) -> anyhow::Result<ImageParams> {
        anyhow::ensure!(
            self.c31.is_finite() && self.c31 >= 0.0,
            "--c31 {}: must be a finite number ≥ 0",
            self.c31
        );
        anyhow::ensure!(
            self.epsilon.is_finite() && self.epsilon >= 0.0,
            "--epsilon {}: must be a finite number ≥ 0",
            self.epsilon
        );
        let mut p = ImageParams {
            method,
            ..Default::default()
        };
        p.preprocess.threshold = self.threshold;
        p.paper.c2 = self.c2;
        p.paper.c31 = self.c31;
        p.paper.c32 = self.c32;
        p.simplify.epsilon = self.epsilon;
        Ok(p)
    }
}
