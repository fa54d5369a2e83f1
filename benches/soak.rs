//! The soak: an hour of simulated 60 fps input (216 000 frames of the `high-speed` scene, 6 m/s, its
//! material repeating every 28 m) through the real pipeline, keeping only the latest 10 m of surface.
//! Prints each simulated minute's peak, median and last resident memory (sampled every simulated
//! second), the wall time and the real-time factor, and exits non-zero if the peak grew by more than
//! 10 % from minute 1 to the last minute (or if the run was slower than real time, or lost frames).
//!
//! ```sh
//! cargo bench --bench soak                        # the hour (≈ 10 min of wall time on 2 cores)
//! cargo bench --bench soak -- --minutes 2         # a short one
//! cargo bench --bench soak -- --keep-m 5 --workers 2 --seed 7 --tolerance 0.1
//! cargo bench --bench soak -- --save /tmp/soak.rrd   # recording every frame, as `run --save`
//! ```

#[path = "support/soak.rs"]
mod soak;

use std::process::ExitCode;

fn usage() -> &'static str {
    "usage: cargo bench --bench soak -- [--minutes N] [--keep-m M] [--workers W] [--seed S] \
     [--preset NAME] [--repeat-mm MM] [--tolerance F] [--save PATH.rrd] [--part-minutes M]"
}

fn parse() -> Result<soak::SoakOptions, String> {
    let mut o = soak::SoakOptions::default();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--bench" {
            continue; // cargo bench passes it to every bench binary
        }
        let mut value = |name: &str| {
            args.next()
                .ok_or_else(|| format!("{name} needs a value; {}", usage()))
        };
        let num = |name: &str, v: String| -> Result<f64, String> {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x > 0.0)
                .ok_or_else(|| format!("{name} {v}: must be a positive number"))
        };
        match a.as_str() {
            "--minutes" => o.minutes = num("--minutes", value("--minutes")?)?.round() as usize,
            "--keep-m" => o.keep_m = num("--keep-m", value("--keep-m")?)?,
            "--workers" => o.workers = num("--workers", value("--workers")?)?.round() as usize,
            "--seed" => {
                let v = value("--seed")?;
                o.seed = v
                    .parse()
                    .map_err(|_| format!("--seed {v}: not an integer"))?;
            }
            "--preset" => o.preset = value("--preset")?,
            "--repeat-mm" => o.repeat_mm = num("--repeat-mm", value("--repeat-mm")?)?,
            "--tolerance" => o.tolerance = num("--tolerance", value("--tolerance")?)?,
            "--save" => o.save = Some(value("--save")?.into()),
            "--part-minutes" => o.part_minutes = num("--part-minutes", value("--part-minutes")?)?,
            "-h" | "--help" => return Err(usage().into()),
            other => return Err(format!("unknown argument `{other}`; {}", usage())),
        }
    }
    if o.minutes == 0 {
        return Err("--minutes: at least 1".into());
    }
    Ok(o)
}

fn main() -> ExitCode {
    // As the binary does.
    flowtwin_pipeline::runtime::limit_malloc_arenas();
    let opts = match parse() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("soak: {e}");
            return ExitCode::FAILURE;
        }
    };
    println!(
        "soak: {} simulated minute(s) of `{}` at 60 fps (material repeating every {} m), keeping {} m, {} worker(s), seed {}",
        opts.minutes,
        opts.preset,
        opts.repeat_mm / 1000.0,
        opts.keep_m,
        opts.workers,
        opts.seed
    );
    println!("minute   frames   RSS MB: peak  median    last   wall s   x real time");
    let report = match soak::run(&opts, |s| {
        println!(
            "{:>6} {:>8} {:>15.1} {:>7.1} {:>7.1} {:>8.1} {:>13.2}",
            s.minute, s.frames, s.peak_mb, s.median_mb, s.rss_mb, s.wall_s, s.realtime_factor
        );
    }) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("soak: {e}");
            return ExitCode::FAILURE;
        }
    };
    let (v, t, bytes) = report.surface;
    println!(
        "{} frames ({:.0} s simulated, {:.1} km of belt, {:.1} m³) in {:.1} s of wall time: {:.2}x real time, {:.0} frames/s; {} warning(s)",
        report.frames,
        report.simulated_s,
        report.belt_travel_m / 1000.0,
        report.volume_m3,
        report.wall_s,
        report.realtime_factor(),
        report.frames as f64 / report.wall_s,
        report.warnings
    );
    println!(
        "peak RSS: {:.1} MB before the scene, {:.1} MB in minute 1, {:.1} MB in minute {} ({:+.1} %); range of all samples {:.1}–{:.1} MB; surface held: {v} vertices, {t} triangles, {:.1} MB",
        report.rss_before_mb,
        report.samples.first().map_or(0.0, |s| s.peak_mb),
        report.samples.last().map_or(0.0, |s| s.peak_mb),
        report.samples.len(),
        100.0 * report.rss_growth(),
        report
            .samples
            .iter()
            .map(|s| s.min_mb)
            .fold(f64::INFINITY, f64::min),
        report.samples.iter().map(|s| s.peak_mb).fold(0.0, f64::max),
        bytes as f64 / 1e6
    );
    if let Some((parts, bytes)) = &report.recorded {
        println!(
            "recorded: {} part(s), {:.1} MB in all, {} … {}",
            parts.len(),
            *bytes as f64 / 1e6,
            parts
                .first()
                .map_or_else(String::new, |p| p.display().to_string()),
            parts
                .last()
                .map_or_else(String::new, |p| p.display().to_string())
        );
    }
    let mut ok = true;
    if report.rss_growth() > opts.tolerance {
        eprintln!(
            "soak: FAILED: the peak resident memory grew {:.1} % from minute 1 to minute {} (at most {:.0} %)",
            100.0 * report.rss_growth(),
            report.samples.len(),
            100.0 * opts.tolerance
        );
        ok = false;
    }
    if report.realtime_factor() < 1.0 {
        eprintln!(
            "soak: FAILED: {:.2}x real time (slower than the camera)",
            report.realtime_factor()
        );
        ok = false;
    }
    if report.frames != opts.minutes * 3600 {
        eprintln!(
            "soak: FAILED: {} frames processed of {}",
            report.frames,
            opts.minutes * 3600
        );
        ok = false;
    }
    if ok {
        println!("soak: ok");
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
