//! Accuracy against the simulator's ground truth, gathered over a run ([`Accumulator`]) from the
//! comparisons of [`super::compare`].
//!
//! What is measured, and over what:
//! - **Rows** ([`row_error`]): each frame's measured profile — the polyline through its feature points on the
//!   laser plane (or the full-resolution line) — against the frame's true profile, at the true samples (every
//!   1 mm across the belt) that the camera sees (`visible`), that lie inside the polyline's x-span, and that
//!   are on the *loaded belt*: the true height above the empty belt exceeds [`EvalOptions::loaded_mm`]
//!   (2 mm by default; `f64::NEG_INFINITY` gives the whole belt width).
//! - **Between rows** ([`between_rows`]): the mesh height at `(x, z)` between consecutive measured rows against
//!   the true surface `sim.height_at(x, z)`, and beside it the *floor* the row spacing sets: the exact true
//!   profiles at the two rows' z joined linearly in z, at the same `(x, z)`. Samples every
//!   [`EvalOptions::z_step_mm`] along z (strictly between the rows) and every [`EvalOptions::x_step`] true
//!   samples across, where both rows' true profiles are visible, x is inside both measured rows' x-spans and
//!   the true surface at `(x, z)` is loaded (as above). Occluded stretches are left out: there the rows are
//!   bridged by the measurement, not by the mesh.
//! - **Volume** ([`VolumeError`]): the cumulative volume above the tared belt (the flow meter over the
//!   full-resolution cross-sections, what `flowtwin run` reports) against `sim.true_volume_between(z_first,
//!   z_last)`; the mesh's own volume above the same belt beside it.
//! - **Mesh quality** ([`QualityShares`]): shares of triangles with aspect ratio below 2 and above 5 (the 3-D
//!   surface triangles, as the paper's Figs. 9 and 11; the plan view beside it).

use flowtwin_core::choice::Choice;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use serde::Serialize;

pub use super::compare::{
    BetweenRows, MeasuredRow, MeshHeight, Paired, QualityShares, SquaredError, VolumeError,
    between_rows, paired_row_error, point_error, row_error, row_error_px,
};
use super::reference::{CentroidParams, centroid_profile};

use flowtwin_core::geometry::cloud::Row;
use flowtwin_core::geometry::measure::BeltProfile;
use flowtwin_core::geometry::mesh::Surface;
use flowtwin_core::geometry::quality::{QualitySpace, mesh_quality};
use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::geometry::reconstruct::Reconstructor;
use flowtwin_core::image::stage::ImageParams;
use flowtwin_pipeline::tare::{self, TareOutcome};
use flowtwin_pipeline::{Flow, FrameOutput, PipelineConfig, PipelineError};
use flowtwin_sim::tare::SimTareError;
use flowtwin_sim::{SceneConfig, SimError, Simulator};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error("tare on the empty belt: {0}")]
    Tare(#[from] SimTareError),
    #[error("{0}")]
    Invalid(String),
}

/// How the comparison samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EvalOptions {
    /// A true sample is on the loaded belt when its height above the empty belt exceeds this (mm).
    pub loaded_mm: f64,
    /// Between rows: spacing of the sampled z (mm); at least the midpoint is sampled.
    pub z_step_mm: f64,
    /// Between rows: use every `x_step`-th true sample across the belt (1 mm apart).
    pub x_step: usize,
    /// Spacing (mm) of the belt profile learned by the tare.
    pub tare_step_mm: f64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            loaded_mm: 2.0,
            z_step_mm: 5.0,
            x_step: 2,
            tare_step_mm: tare::DEFAULT_STEP_MM,
        }
    }
}

/// Everything measured on one scene.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyReport {
    pub scene: String,
    pub seed: u64,
    pub method: String,
    pub frames: usize,
    pub features_per_frame: f64,
    pub options: EvalOptions,
    /// Polylines through the feature points, over the loaded belt.
    pub rows: SquaredError,
    /// The same over the whole belt width (the visible samples in the polyline's span).
    pub rows_whole_belt: SquaredError,
    /// The feature points themselves (not the polyline between them), over the loaded belt.
    pub at_points: SquaredError,
    /// The full-resolution lines, over the loaded belt.
    pub dense_rows: SquaredError,
    /// The same in the image (px): where the camera sees the measured height against the true one.
    pub dense_rows_px: SquaredError,
    /// The reference, a plain gray-weighted column centroid of the same frames
    /// ([`super::reference`]), over the loaded belt, its outliers included; empty when the run kept
    /// no gray images.
    pub reference_rows: SquaredError,
    /// The polylines through the feature points and the reference, at the same samples.
    pub rows_vs_reference: Paired,
    /// The full-resolution lines and the reference, at the same samples.
    pub dense_vs_reference: Paired,
    /// Each frame's measured cross-section (above the tared belt) against the true one (occluded parts
    /// included), mm²; empty without a belt.
    pub area: SquaredError,
    pub between: BetweenRows,
    pub volume: Option<VolumeError>,
    /// 3-D surface triangles.
    pub quality: QualityShares,
    /// Their plan view.
    pub plan_quality: QualityShares,
    /// The largest |pipeline z − simulator z| over the frames (mm): the belt travel agrees.
    pub z_mismatch_mm: f64,
    /// Frames of the empty-belt recording used for the tare (0 if the belt was given).
    pub tare_frames: usize,
}

impl AccuracyReport {
    pub fn row_rmse_mm(&self) -> f64 {
        self.rows.rmse().unwrap_or(f64::NAN)
    }

    pub fn dense_row_rmse_mm(&self) -> f64 {
        self.dense_rows.rmse().unwrap_or(f64::NAN)
    }

    pub fn between_rmse_mm(&self) -> f64 {
        self.between.mesh.rmse().unwrap_or(f64::NAN)
    }

    pub fn floor_rmse_mm(&self) -> f64 {
        self.between.floor.rmse().unwrap_or(f64::NAN)
    }

    pub fn between_ratio(&self) -> f64 {
        self.between.ratio().unwrap_or(f64::NAN)
    }

    /// The reference's RMSE where it and the dense line read the line (the samples of [`Paired`]).
    pub fn reference_rmse_mm(&self) -> f64 {
        self.dense_vs_reference.reference.rmse().unwrap_or(f64::NAN)
    }

    /// The feature polylines' RMSE over the reference's at the same samples.
    pub fn rows_ratio(&self) -> f64 {
        self.rows_vs_reference.ratio().unwrap_or(f64::NAN)
    }

    /// The dense lines' RMSE over the reference's at the same samples.
    pub fn dense_ratio(&self) -> f64 {
        self.dense_vs_reference.ratio().unwrap_or(f64::NAN)
    }

    pub fn volume_error_pct(&self) -> f64 {
        self.volume.map_or(f64::NAN, |v| v.error_pct())
    }

    /// One line for logs and test output.
    pub fn summary(&self) -> String {
        let (vol, mesh_vol) = self.volume.map_or((f64::NAN, f64::NAN), |v| {
            (v.error_pct(), v.mesh_error_pct())
        });
        format!(
            "{} seed {} {}: {} frames, {:.1} features/frame | rows RMSE {:.3} mm (n {}; whole belt {:.3}; at the points {:.3}; dense line {:.3} = {:.3} px) \
             | reference centroid {:.3} mm where both read the line (lost: reference {:.1}%, dense line {:.1}%; reference everywhere {:.3} mm): rows {:.2}x, dense line {:.2}x of it \
             | between rows {:.3} mm vs floor {:.3} mm = {:.3}x (n {}, missed {}) | volume {:+.3}% (mesh {:+.3}%) \
             | area RMSE {:.0} mm² | triangles {}: <2 {:.1}% >5 {:.1}% median {:.2} (plan <2 {:.1}% >5 {:.1}%)",
            self.scene,
            self.seed,
            self.method,
            self.frames,
            self.features_per_frame,
            self.row_rmse_mm(),
            self.rows.n,
            self.rows_whole_belt.rmse().unwrap_or(f64::NAN),
            self.at_points.rmse().unwrap_or(f64::NAN),
            self.dense_row_rmse_mm(),
            self.dense_rows_px.rmse().unwrap_or(f64::NAN),
            self.reference_rmse_mm(),
            100.0 * self.dense_vs_reference.reference_lost_share(),
            100.0 * self.dense_vs_reference.method_lost_share(),
            self.reference_rows.rmse().unwrap_or(f64::NAN),
            self.rows_ratio(),
            self.dense_ratio(),
            self.between_rmse_mm(),
            self.floor_rmse_mm(),
            self.between_ratio(),
            self.between.mesh.n,
            self.between.missed,
            vol,
            mesh_vol,
            self.area.rmse().unwrap_or(f64::NAN),
            self.quality.triangles,
            100.0 * self.quality.below_2,
            100.0 * self.quality.above_5,
            self.quality.median,
            100.0 * self.plan_quality.below_2,
            100.0 * self.plan_quality.above_5,
        )
    }
}

/// Collects the accuracy figures frame by frame from the pipeline's outputs ([`FrameOutput`], in frame
/// order), whoever runs the pipeline: [`evaluate`] (the threaded [`flowtwin_pipeline::run`]) or `flowtwin eval` (the
/// single-threaded benchmark, `super::bench::bench_frames`). [`Accumulator::finish`] adds the figures that
/// need the finished surface.
#[derive(Debug)]
pub struct Accumulator<'a> {
    sim: &'a Simulator,
    options: EvalOptions,
    rows_err: SquaredError,
    whole: SquaredError,
    at_points: SquaredError,
    dense: SquaredError,
    dense_px: SquaredError,
    reference: SquaredError,
    rows_vs_reference: Paired,
    dense_vs_reference: Paired,
    area: SquaredError,
    rows: Vec<MeasuredRow>,
    z_mismatch: f64,
    features: usize,
    frames: usize,
    z_range: Option<(f64, f64)>,
    cumulative_m3: f64,
}

impl<'a> Accumulator<'a> {
    pub fn new(sim: &'a Simulator, options: &EvalOptions) -> Self {
        Accumulator {
            sim,
            options: *options,
            rows_err: SquaredError::default(),
            whole: SquaredError::default(),
            at_points: SquaredError::default(),
            dense: SquaredError::default(),
            dense_px: SquaredError::default(),
            reference: SquaredError::default(),
            rows_vs_reference: Paired::default(),
            dense_vs_reference: Paired::default(),
            area: SquaredError::default(),
            rows: Vec::new(),
            z_mismatch: 0.0,
            features: 0,
            frames: 0,
            z_range: None,
            cumulative_m3: 0.0,
        }
    }

    /// One frame's output (the reference read from its gray ROI, when the run kept it).
    pub fn push(&mut self, out: &FrameOutput) {
        self.push_with_gray(out, out.roi_gray.as_ref());
    }

    /// [`Accumulator::push`] with the frame's gray ROI given beside the output (a run that does not
    /// keep it in its outputs).
    pub fn push_with_gray(&mut self, out: &FrameOutput, gray: Option<&::image::GrayImage>) {
        let (sim, options) = (self.sim, &self.options);
        let k = out.index as usize;
        if k < sim.frame_count() {
            self.z_mismatch = self.z_mismatch.max((out.z_mm - sim.z_mm(k)).abs());
        }
        // Where the sensor saw it (a rolling shutter's cut), which is where the twin places it.
        let truth = sim.seen_profile(k, out.z_mm);
        self.rows_err
            .merge(row_error(&out.profile, &truth, options.loaded_mm));
        self.whole
            .merge(row_error(&out.profile, &truth, f64::NEG_INFINITY));
        self.at_points
            .merge(point_error(&out.profile, &truth, options.loaded_mm));
        self.dense
            .merge(row_error(&out.dense_profile, &truth, options.loaded_mm));
        self.dense_px.merge(row_error_px(
            &out.dense_profile,
            &truth,
            options.loaded_mm,
            sim.calibration(),
        ));
        if let Some(gray) = gray {
            let reference = centroid_profile(gray, sim.calibration(), &CentroidParams::default());
            self.reference
                .merge(row_error(&reference, &truth, options.loaded_mm));
            self.rows_vs_reference.merge(paired_row_error(
                &out.profile,
                &reference,
                &truth,
                options.loaded_mm,
            ));
            self.dense_vs_reference.merge(paired_row_error(
                &out.dense_profile,
                &reference,
                &truth,
                options.loaded_mm,
            ));
        }
        if let Some(s) = &out.cross_section {
            self.area.add(s.area_mm2 - truth.area_mm2());
        }
        self.features += out.profile.len();
        self.frames += 1;
        self.z_range = Some(
            self.z_range
                .map_or((out.z_mm, out.z_mm), |(a, _)| (a, out.z_mm)),
        );
        self.cumulative_m3 = out.metrics.cumulative_volume_m3;
        self.rows.push(MeasuredRow {
            index: k,
            z_mm: out.z_mm,
            points: Row::new(out.z_mm, out.profile.clone()).points,
            truth,
        });
    }

    /// The report, given the finished reconstruction and the belt the volume was measured above.
    pub fn finish(
        self,
        recon: &Reconstructor,
        belt: Option<&BeltProfile>,
        method: &str,
    ) -> AccuracyReport {
        let sim = self.sim;
        let surface = recon.surface();
        let lookup = MeshHeight::new(surface);
        let between = between_rows(&lookup, sim, &self.rows, &self.options);
        let volume = match (belt, self.z_range) {
            (Some(belt), Some((z0, z1))) => Some(volume_error(
                sim,
                belt,
                surface,
                z0,
                z1,
                self.cumulative_m3 * 1e9,
            )),
            _ => None,
        };
        let pos: Vec<[f64; 3]> = surface.positions().collect();
        let quality = mesh_quality(&pos, surface.triangles(), QualitySpace::Surface);
        let plan = mesh_quality(&pos, surface.triangles(), QualitySpace::Plan);
        AccuracyReport {
            scene: sim.config().name.clone(),
            seed: sim.seed(),
            method: method.to_string(),
            frames: self.frames,
            features_per_frame: self.features as f64 / self.frames.max(1) as f64,
            options: self.options,
            rows: self.rows_err,
            rows_whole_belt: self.whole,
            at_points: self.at_points,
            dense_rows: self.dense,
            dense_rows_px: self.dense_px,
            reference_rows: self.reference,
            rows_vs_reference: self.rows_vs_reference,
            dense_vs_reference: self.dense_vs_reference,
            area: self.area,
            between,
            volume,
            quality: (&quality).into(),
            plan_quality: (&plan).into(),
            z_mismatch_mm: self.z_mismatch,
            tare_frames: 0,
        }
    }
}

/// Runs the simulated scene through [`flowtwin_pipeline::run`] with `config` (its calibration, image and geometry
/// parameters; its belt for the volume) and compares everything with the truth.
pub fn evaluate(
    sim: &Arc<Simulator>,
    config: &PipelineConfig,
    options: &EvalOptions,
) -> Result<AccuracyReport, EvalError> {
    let stop = AtomicBool::new(false);
    let mut acc = Accumulator::new(sim, options);
    let (_, recon) = flowtwin_pipeline::run(sim.as_ref(), config, &stop, |out| {
        acc.push(&out);
        Flow::Continue
    })?;
    Ok(acc.finish(&recon, config.belt.as_ref(), config.image.method.name()))
}

fn volume_error(
    sim: &Simulator,
    belt: &BeltProfile,
    surface: &Surface,
    z0: f64,
    z1: f64,
    measured_mm3: f64,
) -> VolumeError {
    VolumeError {
        z_first_mm: z0,
        z_last_mm: z1,
        true_mm3: sim.true_volume_between(z0, z1),
        measured_mm3,
        mesh_mm3: surface.volume_above(|x| belt.y_at(x)),
    }
}

/// The belt of a simulated scene as a user would learn it ([`flowtwin_sim::tare::tare_simulated`], on the
/// options' grid).
pub fn tare_simulated(
    sim: &Simulator,
    config: &PipelineConfig,
    options: &EvalOptions,
) -> Result<TareOutcome, EvalError> {
    let stop = AtomicBool::new(false);
    Ok(flowtwin_sim::tare::tare_simulated(
        sim,
        config,
        options.tare_step_mm,
        &stop,
    )?)
}

/// A whole evaluation as a user would run it: the preset (its first `frames` frames, if given) with `seed`,
/// the belt tared first from an empty recording of the same conveyor (the `empty-belt` preset with the scene's
/// belt, camera, laser and image conditions; seed + [`TARE_SEED_OFFSET`]) and the same image parameters, then the scene measured above that belt.
pub fn evaluate_preset(
    preset: &str,
    seed: u64,
    frames: Option<usize>,
    image: ImageParams,
    geometry: GeometryParams,
    options: &EvalOptions,
) -> Result<AccuracyReport, EvalError> {
    let mut scene = SceneConfig::preset(preset)?;
    if let Some(n) = frames {
        scene.frames = n;
    }
    evaluate_scene(&scene, seed, image, geometry, options)
}

/// [`evaluate_preset`] on any scene: tares on the same conveyor's empty belt, then evaluates.
pub fn evaluate_scene(
    scene: &SceneConfig,
    seed: u64,
    image: ImageParams,
    geometry: GeometryParams,
    options: &EvalOptions,
) -> Result<AccuracyReport, EvalError> {
    let sim = Arc::new(Simulator::new(scene, seed)?);
    let mut config = PipelineConfig {
        image,
        geometry,
        calibration: sim.calibration().clone(),
        belt: None,
        bulk_density_kg_m3: None,
        // Every frame's gray ROI, for the reference centroid beside the method.
        image_every: 1,
        keep_skeleton: false,
        workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
        limit: None,
        realtime: false,
    };
    let tared = tare_simulated(&sim, &config, options)?;
    config.belt = Some(tared.belt);
    let mut report = evaluate(&sim, &config, options)?;
    report.tare_frames = tared.frames_used;
    Ok(report)
}
