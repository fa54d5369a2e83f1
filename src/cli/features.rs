//! `flowtwin features`: the paper's Table I on a frame sequence.

#[derive(Debug, clap::Args)]
pub struct FeaturesArgs {
    /// The frame-sequence directory (images and frames.csv).
    #[arg(long)]
    pub frames: std::path::PathBuf,
}

pub fn run(args: FeaturesArgs) -> anyhow::Result<()> {
    anyhow::bail!("features on {} is being built", args.frames.display())
}
