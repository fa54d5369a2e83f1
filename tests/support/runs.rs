//! Running the `flowtwin` binary on scenes written by `flowtwin simulate`, and reading its outputs
//! back (metrics CSV, PLY header, the `.rrd` through rerun's decoder).

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use super::rrd::{self, Rrd};

pub fn flowtwin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(args)
        .output()
        .expect("flowtwin runs")
}

pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// `flowtwin simulate --out DIR --preset P --frames N --seed 41 --format F`.
pub fn simulate(dir: &Path, preset: &str, frames: usize, format: &str) {
    let out = flowtwin(&[
        "simulate",
        "--out",
        dir.to_str().unwrap(),
        "--preset",
        preset,
        "--frames",
        &frames.to_string(),
        "--seed",
        "41",
        "--format",
        format,
        "-q",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// The `--metrics` CSV: one map column → value per row (an empty field, a skipped frame's
/// measurement, is NaN), and each row's `status`.
#[derive(Debug, Default)]
pub struct Metrics {
    pub rows: Vec<BTreeMap<String, f64>>,
    pub status: Vec<String>,
}

impl Metrics {
    pub fn read(path: &Path) -> Metrics {
        let text = std::fs::read_to_string(path).expect("metrics file");
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
        assert_eq!(
            header.join(","),
            flowtwin_io::export::METRICS_HEADER,
            "the documented header"
        );
        assert_eq!(header.last(), Some(&"status"), "status is the last column");
        let mut m = Metrics::default();
        for l in lines {
            let fields: Vec<&str> = l.split(',').collect();
            assert_eq!(fields.len(), header.len(), "a full row: {l}");
            let (status, numbers) = fields.split_last().expect("fields");
            let v: Vec<f64> = numbers
                .iter()
                .map(|f| match *f {
                    "" => f64::NAN,
                    f => f
                        .parse()
                        .unwrap_or_else(|_| panic!("a number: `{f}` in `{l}`")),
                })
                .collect();
            m.rows
                .push(header.iter().map(|h| h.to_string()).zip(v).collect());
            m.status.push(status.to_string());
        }
        m
    }

    /// The status of frame `k`.
    pub fn status_of(&self, k: usize) -> &str {
        let i = self
            .rows
            .iter()
            .position(|r| r["frame"] == k as f64)
            .unwrap_or_else(|| panic!("no row for frame {k}"));
        &self.status[i]
    }

    pub fn col(&self, name: &str) -> Vec<f64> {
        self.rows.iter().map(|r| r[name]).collect()
    }

    /// The row of frame `k`.
    pub fn frame(&self, k: usize) -> &BTreeMap<String, f64> {
        self.rows
            .iter()
            .find(|r| r["frame"] == k as f64)
            .unwrap_or_else(|| panic!("no row for frame {k}"))
    }

    pub fn frames(&self) -> Vec<usize> {
        self.col("frame").into_iter().map(|f| f as usize).collect()
    }
}

/// `(vertices, faces)` from a binary PLY's header, after checking the header's shape and that the
/// file is as long as the header says.
pub fn ply_counts(path: &Path) -> (usize, usize) {
    let bytes = std::fs::read(path).expect("mesh file");
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .expect("a PLY header")
        + 11;
    let header = std::str::from_utf8(&bytes[..end]).expect("ASCII header");
    assert!(
        header.starts_with("ply\nformat binary_little_endian 1.0\n"),
        "{header}"
    );
    let count = |name: &str| -> usize {
        header
            .lines()
            .find_map(|l| l.strip_prefix(&format!("element {name} ")))
            .and_then(|n| n.trim().parse().ok())
            .unwrap_or_else(|| panic!("element {name} in {header}"))
    };
    let (v, f) = (count("vertex"), count("face"));
    // 3 floats + 3 colour bytes per vertex, a count byte + 3 ints per face.
    assert_eq!(bytes.len() - end, v * 15 + f * 13, "the body's length");
    (v, f)
}

/// What one `flowtwin run` left behind.
pub struct RunOutputs {
    pub out: Output,
    pub stderr: String,
    pub metrics: Metrics,
    pub rrd: Rrd,
    pub rrd_path: PathBuf,
    pub mesh: (usize, usize),
    pub features_csv: String,
}

/// `flowtwin run ARGS --save --metrics --features --export-mesh` into `out_dir/NAME.*`; asserts
/// success and that every output is readable.
pub fn run_with_outputs(out_dir: &Path, name: &str, args: &[&str]) -> RunOutputs {
    let p = |ext: &str| out_dir.join(format!("{name}.{ext}"));
    let (rrd, metrics, mesh, features) = (p("rrd"), p("csv"), p("ply"), p("features.csv"));
    let mut all: Vec<&str> = vec!["run"];
    all.extend_from_slice(args);
    all.extend_from_slice(&[
        "--save",
        rrd.to_str().unwrap(),
        "--metrics",
        metrics.to_str().unwrap(),
        "--features",
        features.to_str().unwrap(),
        "--export-mesh",
        mesh.to_str().unwrap(),
        "--workers",
        "2",
        "-q",
    ]);
    let out = flowtwin(&all);
    let err = stderr(&out);
    assert!(out.status.success(), "flowtwin {all:?} failed:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(rrd::has_footer(&rrd), "the recording is not finalised");
    RunOutputs {
        stderr: err,
        metrics: Metrics::read(&metrics),
        rrd: rrd::read(&rrd),
        rrd_path: rrd,
        mesh: ply_counts(&mesh),
        features_csv: std::fs::read_to_string(&features).expect("features file"),
        out,
    }
}

/// Lines of the console's warnings.
pub fn warnings(stderr: &str) -> Vec<&str> {
    stderr
        .lines()
        .filter_map(|l| l.strip_prefix("flowtwin run: warning: "))
        .collect()
}

/// Asserts that a warning containing every needle is on the console and in the recording's log.
pub fn assert_warned(r: &RunOutputs, needles: &[&str]) {
    let hit = |l: &str| needles.iter().all(|n| l.contains(n));
    assert!(
        warnings(&r.stderr).into_iter().any(hit),
        "no console warning with {needles:?}:\n{}",
        r.stderr
    );
    assert!(
        r.rrd.log.iter().any(|l| hit(l)),
        "no log entry with {needles:?} in the recording: {:#?}",
        r.rrd.log
    );
}
