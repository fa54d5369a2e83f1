//! What `flowtwin eval` runs: the conditions (the paper's low- and high-speed experiments), the
//! reconstructions (a feature method with the paper's geometry or the project's) and the [`Plan`] that
//! puts them together with the scenes' seeds.

use flowtwin_core::choice::Choice;
use serde::Serialize;

use super::accuracy::EvalOptions;
use super::paper::{self, ReconstructionRow};
use flowtwin_core::geometry::interpolate::InterpolationMethod;
use flowtwin_core::geometry::mesh::Triangulator;
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::{ImageParams, Method};

/// Default first seed: scenes nobody tuned on (the developers looked at 1–11, the tests use 2026–3031).
pub const DEFAULT_SEED_BASE: u64 = 7001;

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{0}")]
    Plan(String),
    #[error("{condition}: no scene could be evaluated (first problem: {first})")]
    NoScenes { condition: String, first: String },
}

/// One of the paper's two operating conditions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Condition {
    /// The simulator preset (and the condition's name).
    pub preset: &'static str,
    pub speed_m_s: f64,
    /// The paper's table and figure for it.
    pub table: &'static str,
    pub figure: &'static str,
    /// Whether the paper interpolated (§V-B: not at 1.2 m/s; §V-C: z_d = 20 mm at 6 m/s).
    pub paper_interpolates: bool,
}

impl Condition {
    pub const LOW_SPEED: Condition = Condition {
        preset: "low-speed",
        speed_m_s: 1.2,
        table: "II",
        figure: "9",
        paper_interpolates: false,
    };
    pub const HIGH_SPEED: Condition = Condition {
        preset: "high-speed",
        speed_m_s: 6.0,
        table: "III",
        figure: "11",
        paper_interpolates: true,
    };
    pub const ALL: [Condition; 2] = [Condition::LOW_SPEED, Condition::HIGH_SPEED];

    /// By preset name.
    pub fn named(name: &str) -> Option<Condition> {
        Condition::ALL.into_iter().find(|c| c.preset == name)
    }

    /// The paper's Table II or III.
    pub fn paper_rows(&self) -> &'static [ReconstructionRow; 2] {
        if self.paper_interpolates {
            &paper::TABLE3
        } else {
            &paper::TABLE2
        }
    }
}

/// Which geometry a reconstruction runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum GeometryKind {
    /// The paper's: eqs. (3)–(8) (z_d = 20 mm, c_f = 10 mm; none at 1.2 m/s, as §V-B), Delaunay per strip.
    Paper,
    /// The project's defaults (`flowtwin run`): resampled staggered rows, z_d = 20 mm, the zipper.
    Ours,
}

impl GeometryKind {
    pub fn name(self) -> &'static str {
        match self {
            GeometryKind::Paper => "paper",
            GeometryKind::Ours => "ours",
        }
    }
}

/// A feature method with a geometry: one row of Tables II/III and of the accuracy table.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Reconstruction {
    /// `method@geometry`, e.g. `paper@paper` (the paper's reconstruction), `subpixel@ours`.
    pub name: String,
    pub method: Method,
    pub geometry: GeometryKind,
}

impl Reconstruction {
    pub fn new(method: Method, geometry: GeometryKind) -> Reconstruction {
        Reconstruction {
            name: format!("{}@{}", method.name(), geometry.name()),
            method,
            geometry,
        }
    }

    /// The paper's two reconstructions (Algorithm 1 and Harris with its geometry), then every feature
    /// method with the project's geometry.
    pub fn standard(methods: &[Method]) -> Vec<Reconstruction> {
        let mut out: Vec<Reconstruction> = [Method::Paper, Method::PaperAdjacent, Method::Harris]
            .into_iter()
            .filter(|m| methods.contains(m))
            .map(|m| Reconstruction::new(m, GeometryKind::Paper))
            .collect();
        out.extend(
            methods
                .iter()
                .map(|&m| Reconstruction::new(m, GeometryKind::Ours)),
        );
        out
    }

    /// The paper's published row for this reconstruction (its method with its geometry), if any.
    pub fn paper_row(&self, condition: &Condition) -> Option<&'static ReconstructionRow> {
        if self.geometry != GeometryKind::Paper {
            return None;
        }
        condition
            .paper_rows()
            .iter()
            .find(|r| r.method == self.method.name())
    }

    /// The published time this one's speed-up is measured against: the paper's time for the same method, or
    /// for the paper's method (Algorithm 1) when the paper has no such row.
    pub fn paper_time_ms(&self, condition: &Condition) -> f64 {
        let rows = condition.paper_rows();
        rows.iter()
            .find(|r| r.method == self.method.name())
            .unwrap_or(&rows[0])
            .time_ms
            .mean
    }
}

/// What to run.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// Scenes per condition.
    pub scenes: usize,
    /// Frames per scene (`None`: the preset's 300).
    pub frames: Option<usize>,
    /// Scene `i` of every condition has seed `seed_base + i`.
    pub seed_base: u64,
    pub conditions: Vec<Condition>,
    /// Table I's methods.
    pub methods: Vec<Method>,
    pub reconstructions: Vec<Reconstruction>,
    /// Image-stage options (threshold, the paper's c2/c31/c32, the ε of simplify/subpixel); the method is
    /// set per use.
    #[serde(skip)]
    pub image: ImageParams,
    /// The interpolation's z_d and c_f (mm) where it runs.
    pub z_d_mm: f64,
    pub c_f_mm: f64,
    pub options: EvalOptions,
    /// Threads that render frames and tare (the timed work runs on one).
    pub workers: usize,
}

impl Plan {
    /// The full evaluation: ten scenes per condition, every method, the standard reconstructions.
    pub fn full() -> Plan {
        Plan {
            scenes: 10,
            frames: None,
            seed_base: DEFAULT_SEED_BASE,
            conditions: Condition::ALL.to_vec(),
            methods: Method::ALL.to_vec(),
            reconstructions: Reconstruction::standard(Method::ALL),
            image: ImageParams::default(),
            z_d_mm: 20.0,
            c_f_mm: 10.0,
            options: EvalOptions::default(),
            workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
        }
    }

    /// A small run (`--quick`): two scenes of 60 frames per condition.
    pub fn quick() -> Plan {
        Plan {
            scenes: 2,
            frames: Some(60),
            ..Plan::full()
        }
    }

    /// The seed of scene `i`.
    pub fn seed(&self, i: usize) -> u64 {
        self.seed_base.wrapping_add(i as u64)
    }

    /// The image-stage parameters of `method`.
    pub fn image_params(&self, method: Method) -> ImageParams {
        ImageParams {
            method,
            ..self.image
        }
    }

    /// The geometry of `r` under `condition`.
    pub fn geometry_params(&self, r: &Reconstruction, condition: &Condition) -> GeometryParams {
        let mut g = GeometryParams::default();
        g.interpolation.z_d = self.z_d_mm;
        g.interpolation.c_f = self.c_f_mm;
        if r.geometry == GeometryKind::Paper {
            g.interpolation.method = InterpolationMethod::Paper;
            g.surface.triangulator = Triangulator::Delaunay;
            g.max_span_mm = f64::INFINITY;
            if !condition.paper_interpolates {
                // §V-B: "the interpolation algorithm was not employed" (eq. 3 gives no plane).
                g.interpolation.z_d = f64::INFINITY;
            }
        }
        g
    }

    pub(crate) fn check(&self) -> Result<(), ReportError> {
        let bad = |s: &str| Err(ReportError::Plan(s.to_string()));
        if self.scenes == 0 {
            return bad("--scenes 0: at least one scene per condition is needed");
        }
        if self.frames == Some(0) {
            return bad("--frames 0: at least one frame per scene is needed");
        }
        if self.conditions.is_empty() {
            return bad("no condition to evaluate");
        }
        if self.methods.is_empty() && self.reconstructions.is_empty() {
            return bad("no method to evaluate");
        }
        if !(self.z_d_mm.is_finite() && self.z_d_mm > 0.0) {
            return Err(ReportError::Plan(format!(
                "--zd {}: must be a positive number of mm",
                self.z_d_mm
            )));
        }
        if !(self.c_f_mm.is_finite() && self.c_f_mm >= 0.0) {
            return Err(ReportError::Plan(format!(
                "--cf {}: must be a number of mm ≥ 0",
                self.c_f_mm
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_reconstructions() {
        let names: Vec<String> = Reconstruction::standard(Method::ALL)
            .into_iter()
            .map(|r| r.name)
            .collect();
        assert_eq!(
            names,
            [
                "paper@paper",
                "paper-adjacent@paper",
                "harris@paper",
                "paper@ours",
                "paper-adjacent@ours",
                "harris@ours",
                "fast@ours",
                "simplify@ours",
                "subpixel@ours"
            ]
        );
        let only = Reconstruction::standard(&[Method::Subpixel]);
        assert_eq!(only.len(), 1);
        assert_eq!(only[0].geometry, GeometryKind::Ours);
    }

    #[test]
    fn the_paper_geometry_interpolates_only_at_high_speed() {
        let plan = Plan::full();
        let paper = Reconstruction::new(Method::Paper, GeometryKind::Paper);
        let low = plan.geometry_params(&paper, &Condition::LOW_SPEED);
        assert_eq!(low.interpolation.method, InterpolationMethod::Paper);
        assert_eq!(low.surface.triangulator, Triangulator::Delaunay);
        // No plane between rows 20 mm apart, nor between rows 1 m apart.
        use flowtwin_core::geometry::interpolate::plane_count;
        assert_eq!(plane_count(0.0, 20.0, low.interpolation.z_d), 0);
        assert_eq!(plane_count(0.0, 1000.0, low.interpolation.z_d), 0);
        let high = plan.geometry_params(&paper, &Condition::HIGH_SPEED);
        assert_eq!(plane_count(0.0, 100.0, high.interpolation.z_d), 5);
        let ours = plan.geometry_params(
            &Reconstruction::new(Method::Subpixel, GeometryKind::Ours),
            &Condition::LOW_SPEED,
        );
        assert_eq!(ours, GeometryParams::default());
    }

    #[test]
    fn speedups_are_against_the_same_method_or_algorithm_1() {
        let c = Condition::HIGH_SPEED;
        let harris = Reconstruction::new(Method::Harris, GeometryKind::Paper);
        assert_eq!(harris.paper_time_ms(&c), 33.23);
        assert_eq!(harris.paper_row(&c).map(|r| r.time_ms.mean), Some(33.23));
        let ours = Reconstruction::new(Method::Subpixel, GeometryKind::Ours);
        assert_eq!(ours.paper_time_ms(&c), 24.09);
        assert!(ours.paper_row(&c).is_none());
        assert_eq!(
            Reconstruction::new(Method::Paper, GeometryKind::Paper)
                .paper_time_ms(&Condition::LOW_SPEED),
            23.65
        );
    }

    #[test]
    fn bad_plans_are_refused() {
        let mut p = Plan::quick();
        p.scenes = 0;
        let e = p.check().expect_err("no scene");
        assert!(e.to_string().contains("--scenes 0"), "{e}");
        let mut p = Plan::quick();
        p.z_d_mm = -1.0;
        let e = p.check().expect_err("negative z_d");
        assert!(e.to_string().contains("--zd -1"), "{e}");
    }
}
