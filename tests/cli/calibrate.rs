//! `flowtwin calibrate` end to end: correspondences in, calibration.toml out, the RMS printed.

use std::path::Path;
use std::process::{Command, Output};

use flowtwin_core::geometry::calibration::{Calibration, apply_homography};
use nalgebra::Matrix3;

/// `flowtwin calibrate --points POINTS --out OUT EXTRA`.
fn calibrate(points: &Path, out: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(["calibrate", "--points"])
        .arg(points)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("runs")
}

#[test]
fn calibrate_writes_a_calibration_that_reproduces_the_points() {
    let dir = tempfile::tempdir().expect("tempdir");
    let truth = Matrix3::new(0.9, 0.01, -576.0, 0.002, -1.1, 420.0, 1e-6, 2e-5, 1.0);
    let mut csv = String::from("u,v,x_mm,y_mm\n");
    for &(u, v) in &[
        (100.0, 200.0),
        (1100.0, 180.0),
        (1150.0, 650.0),
        (150.0, 640.0),
        (640.0, 400.0),
    ] {
        let (x, y) = apply_homography(&truth, u, v).expect("finite");
        csv.push_str(&format!("{u},{v},{x},{y}\n"));
    }
    let points = dir.path().join("points.csv");
    std::fs::write(&points, csv).expect("write");
    let out = dir.path().join("calibration.toml");
    let run = calibrate(&points, &out, &["--roi", "200,100,900,550"]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout} {}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("reprojection RMS 0.000 mm"), "{stdout}");
    let cal = Calibration::load(&out).expect("loads");
    assert_eq!((cal.roi.x, cal.roi.width), (200, 900));
    assert!((cal.image_to_plane - truth).norm() < 1e-9 * truth.norm());
    assert_eq!(cal.readout, None, "a global shutter by default");

    // A rolling shutter's line time goes into [readout]; a timestamp row needs a line time.
    let rolling = calibrate(
        &points,
        &out,
        &["--line-time", "4e-6", "--timestamp-row", "100"],
    );
    assert!(
        rolling.status.success(),
        "{}",
        String::from_utf8_lossy(&rolling.stderr)
    );
    let readout = Calibration::load(&out)
        .expect("loads")
        .readout
        .expect("a readout");
    assert_eq!(
        (readout.line_time_s, readout.timestamp_row),
        (4e-6, Some(100.0))
    );
    let lone_row = calibrate(&points, &out, &["--timestamp-row", "100"]);
    assert!(!lone_row.status.success());
    assert!(String::from_utf8_lossy(&lone_row.stderr).contains("--line-time"));
}

#[test]
fn calibrate_errors_name_the_file_and_line_or_the_point_count() {
    let dir = tempfile::tempdir().expect("tempdir");
    let points = dir.path().join("bad.csv");
    std::fs::write(&points, "u,v,x_mm,y_mm\n1,2,3,4\n5,6,seven,8\n").expect("write");
    let run = |p: &Path| calibrate(p, &dir.path().join("c.toml"), &[]);
    let r = run(&points);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(
        err.contains("bad.csv:3: `x_mm` = `seven` is not a finite number"),
        "{err}"
    );
    std::fs::write(&points, "u,v,x_mm,y_mm\n1,2,3,4\n5,6,7,8\n9,1,2,3\n").expect("write");
    let r = run(&points);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("at least 4 point correspondences, got 3"),
        "{err}"
    );
}
