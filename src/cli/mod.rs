//! Subcommands of the `flowtwin` binary. Each module parses its own arguments and calls the library;
//! `anyhow` lives only here, at the boundary. Option values are checked as they are parsed
//! ([`values`]); the options shared by several commands are in [`input`] and [`options`].

/// `println!` for a command's results: a closed stdout (`flowtwin bench --json | head -c 5`) is an
/// error of one line, not a panic.
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::cli::stdout_line(format_args!($($arg)*))?
    };
}

mod bench;
mod calibrate;
mod eval;
mod features;
mod input;
mod interrupt;
mod options;
mod run;
mod serve;
mod simulate;
mod tare;
mod values;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "flowtwin",
    version,
    about = "Line-laser conveyor scanner: a live 3-D digital twin of bulk material flow",
    long_about = "Line-laser conveyor scanner: a live 3-D digital twin of bulk material flow.\n\n\
                  Each camera frame's laser line becomes a handful of feature points, the points a \
                  cross-section on the laser plane, consecutive cross-sections a height-coloured surface \
                  along the belt, streamed to the Rerun viewer. With no input, `flowtwin run` runs the \
                  built-in simulated conveyor."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// The main job: frames (simulated by default) → feature points → 3-D surface → Rerun and files.
    Run(Box<run::RunArgs>),
    /// Time the image stage and the geometry per frame on frames held in memory (JSON with --json).
    Bench(Box<bench::BenchArgs>),
    /// Detect feature points on frames and print the paper's Table I per method.
    Features(features::FeaturesArgs),
    /// Write a simulated conveyor scene (frames, frames.csv, calibration.toml, truth.json).
    Simulate(simulate::SimulateArgs),
    /// Fit calibration.toml (the pixel → laser-plane homography) from point correspondences.
    Calibrate(calibrate::CalibrateArgs),
    /// Learn the empty belt's cross-section (belt.toml) from a recording of the empty belt.
    Tare(tare::TareArgs),
    /// Reproduce the paper's Tables I–III and Figs. 9/11 on simulated scenes, with accuracy (report.md/json/rrd).
    Eval(Box<eval::EvalArgs>),
    /// The plant service: conveyors measured around the clock; flow, totals and alarms over MQTT.
    Serve(Box<serve::ServeArgs>),
}

/// Runs the command; its exit status (128 + the signal's number after one that stopped it).
pub fn run(cli: Cli) -> anyhow::Result<std::process::ExitCode> {
    let done = |r: anyhow::Result<()>| r.map(|()| std::process::ExitCode::SUCCESS);
    match cli.command {
        Command::Run(args) => run::run(*args),
        Command::Bench(args) => done(bench::run(*args)),
        Command::Features(args) => done(features::run(args)),
        Command::Simulate(args) => done(simulate::run(args)),
        Command::Calibrate(args) => done(calibrate::run(args)),
        Command::Tare(args) => done(tare::run(args)),
        Command::Eval(args) => done(eval::run(*args)),
        Command::Serve(args) => serve::run(*args),
    }
}

/// Standard output carries the recording (`run --stdout`): the lines meant for it go to stderr.
static STDOUT_IS_THE_RECORDING: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

/// From now on [`stdout_line`] writes to stderr: stdout carries the `.rrd` stream.
pub fn stdout_is_the_recording() {
    STDOUT_IS_THE_RECORDING.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// One line on stdout; a reader that went away is said plainly.
pub fn stdout_line(args: std::fmt::Arguments) -> anyhow::Result<()> {
    use std::io::Write;
    if STDOUT_IS_THE_RECORDING.load(std::sync::atomic::Ordering::Relaxed) {
        eprintln!("{args}");
        return Ok(());
    }
    let mut o = std::io::stdout().lock();
    o.write_fmt(args)
        .and_then(|()| o.write_all(b"\n"))
        .and_then(|()| o.flush())
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::BrokenPipe => {
                anyhow::anyhow!("stdout was closed before the output was written (broken pipe)")
            }
            _ => anyhow::anyhow!("cannot write to stdout: {e}"),
        })
}
