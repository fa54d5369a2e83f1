//! `flowtwin simulate`: writes a simulated scene in the frame-sequence format, with its ground truth.

use std::path::PathBuf;

use anyhow::Context;

use flowtwin_sim::{ImageFormat, SceneConfig, Simulator};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    /// RGB PNG, lossless.
    Png,
    /// 8-bit gray PGM (BT.601 gray).
    Pgm,
}

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Output directory: frame_00000.png..., frames.csv, calibration.toml, truth.json, scene.toml.
    #[arg(long)]
    pub out: PathBuf,
    /// Scene preset: low-speed, high-speed, empty-belt, harsh, realistic or realistic-slow
    /// (assets/presets/NAME.toml).
    #[arg(long, default_value = flowtwin_sim::DEFAULT_PRESET, conflicts_with = "scene")]
    pub preset: String,
    /// A scene file in the preset format instead of a preset.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Number of frames to render (default: the preset's).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Random seed; the same seed gives the same bytes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Image file format.
    #[arg(long, value_enum, default_value_t = FormatArg::Png)]
    pub format: FormatArg,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// A scene file in the presets' format (`simulate --scene`, `run --scene`).
pub(super) fn read_scene(path: &std::path::Path) -> anyhow::Result<SceneConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the scene file {}", path.display()))?;
    SceneConfig::from_toml(&text).with_context(|| format!("{}", path.display()))
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let mut config = match &args.scene {
        Some(path) => read_scene(path)?,
        None => SceneConfig::preset(&args.preset)?,
    };
    if let Some(n) = args.frames {
        config.frames = n;
    }
    let sim = Simulator::new(&config, args.seed)?;
    let format = match args.format {
        FormatArg::Png => ImageFormat::Png,
        FormatArg::Pgm => ImageFormat::Pgm,
    };
    let n = sim.frame_count();
    let quiet = args.quiet;
    flowtwin_sim::write_sequence(&sim, &args.out, format, |k| {
        if !quiet && (k + 1) % 50 == 0 {
            eprintln!("flowtwin simulate: {} / {n} frames", k + 1);
        }
    })?;
    if !quiet {
        out!(
            "wrote {n} frames of `{}` (seed {}) to {}: belt travel {:.1} mm, true volume {:.6} m³",
            sim.config().name,
            args.seed,
            args.out.display(),
            sim.z_mm(n - 1),
            sim.total_volume_mm3() * 1e-9
        );
    }
    Ok(())
}
