//! `flowtwin tare` and `flowtwin run --belt` through the binary, on small simulated sequences on disk.

use std::path::Path;
use std::process::{Command, Output};

use flowtwin_core::geometry::measure::BeltProfile;

fn flowtwin(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(args)
        .output()
        .expect("the binary runs");
    eprintln!(
        "flowtwin {}\n{}{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn ok(args: &[&str]) -> String {
    let out = flowtwin(args);
    assert!(out.status.success(), "flowtwin {args:?} failed");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The `column` of a metrics CSV's last row.
fn last_metric(path: &Path, column: &str) -> f64 {
    let text = std::fs::read_to_string(path).expect("metrics written");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let i = header
        .iter()
        .position(|h| *h == column)
        .unwrap_or_else(|| panic!("no column {column} in {header:?}"));
    let last = lines.last().expect("rows");
    last.split(',')
        .nth(i)
        .expect("field")
        .parse()
        .expect("number")
}

fn metric_column(path: &Path, column: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(path).expect("metrics written");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let i = header.iter().position(|h| *h == column).expect("column");
    lines
        .map(|l| l.split(',').nth(i).expect("field").parse().expect("number"))
        .collect()
}

#[test]
fn tare_from_an_empty_belt_recording_then_run_measures_above_it() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (empty, scene) = (tmp.path().join("empty"), tmp.path().join("scene"));
    let (empty_s, scene_s) = (
        empty.to_str().expect("utf-8"),
        scene.to_str().expect("utf-8"),
    );
    ok(&[
        "simulate",
        "--out",
        empty_s,
        "--preset",
        "empty-belt",
        "--frames",
        "12",
        "--seed",
        "417",
        "--quiet",
    ]);
    ok(&[
        "simulate",
        "--out",
        scene_s,
        "--preset",
        "low-speed",
        "--frames",
        "90",
        "--seed",
        "418",
        "--quiet",
    ]);

    // The tare from the recording: the flat simulated belt is y = 0 across its 800 mm.
    let belt_path = tmp.path().join("belt.toml");
    let belt_s = belt_path.to_str().expect("utf-8");
    let stdout = ok(&[
        "tare", "--frames", empty_s, "--out", belt_s, "--method", "subpixel",
    ]);
    assert!(stdout.contains("12 of 12 frames"), "{stdout}");
    let belt = BeltProfile::load(&belt_path).expect("belt.toml parses");
    let (first, last) = (belt.points()[0], belt.points()[belt.points().len() - 1]);
    assert!(
        first.x < -350.0 && last.x > 350.0,
        "belt spans {first:?} … {last:?}"
    );
    assert!(
        belt.points().iter().all(|p| p.y.abs() < 1.0),
        "a flat belt at y = 0: {:?}",
        belt.points()
    );

    // run --belt measures the load above it; without a belt a recording has no areas.
    let with = tmp.path().join("with.csv");
    let without = tmp.path().join("without.csv");
    ok(&[
        "run",
        "--frames",
        scene_s,
        "--method",
        "subpixel",
        "--belt",
        belt_s,
        "--metrics",
        with.to_str().expect("utf-8"),
        "--quiet",
        "--no-save",
    ]);
    ok(&[
        "run",
        "--frames",
        scene_s,
        "--method",
        "subpixel",
        "--metrics",
        without.to_str().expect("utf-8"),
        "--quiet",
        "--no-save",
    ]);
    assert!(
        metric_column(&without, "area_mm2")
            .iter()
            .all(|&a| a == 0.0)
    );
    let areas = metric_column(&with, "area_mm2");
    assert!(areas.iter().any(|&a| a > 1000.0), "{areas:?}");

    // The volume above the tared belt against the truth of the scene.
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(scene.join("truth.json")).expect("truth.json"),
    )
    .expect("json");
    let true_m3 = truth["total_volume_m3"].as_f64().expect("total volume");
    let measured = last_metric(&with, "cumulative_volume_m3");
    assert!(true_m3 > 1e-3, "{true_m3}");
    assert!(
        (measured - true_m3).abs() <= 0.03 * true_m3,
        "volume {measured} m³ vs truth {true_m3} m³"
    );

    // The simulated empty belt directly, and its help.
    let preset_belt = tmp.path().join("preset.toml");
    let stdout = ok(&[
        "tare",
        "--preset",
        "empty-belt",
        "--frames",
        "6",
        "--seed",
        "419",
        "--out",
        preset_belt.to_str().expect("utf-8"),
    ]);
    assert!(stdout.contains("6 of 6 frames"), "{stdout}");
    BeltProfile::load(&preset_belt).expect("parses");
}

/// `flowtwin run --preset` on a troughed belt (`harsh`, 20°) tares on an empty recording of that belt, not
/// on the flat `empty-belt` preset: measured above a flat tare its volume read 0.243 m³ for 0.113 m³.
#[test]
fn a_simulated_troughed_belt_is_tared_on_its_own_trough() {
    let out = flowtwin(&[
        "run",
        "--preset",
        "harsh",
        "--frames",
        "200",
        "-q",
        "--no-save",
    ]);
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    // "…, volume 0.0622 m³, …" and "simulator truth: volume 0.0622 m³ over the same belt travel".
    let volumes: Vec<f64> = stdout
        .split("volume ")
        .skip(1)
        .filter_map(|rest| rest.split(' ').next()?.parse().ok())
        .collect();
    let [measured, truth] = volumes[..] else {
        panic!("two volumes in {stdout}");
    };
    assert!(truth > 0.01, "{stdout}");
    assert!(
        (measured - truth).abs() <= 0.03 * truth,
        "volume {measured} m³ vs truth {truth} m³"
    );
}

#[test]
fn tare_errors_name_the_file_and_the_reason() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("rec");
    let dir_s = dir.to_str().expect("utf-8");
    ok(&[
        "simulate",
        "--out",
        dir_s,
        "--preset",
        "empty-belt",
        "--frames",
        "2",
        "--seed",
        "420",
        "--quiet",
    ]);
    // Every listed frame is missing: nothing to average, and the message names the file.
    std::fs::write(
        dir.join("frames.csv"),
        "file,timestamp_s,belt_speed_m_s\nmissing_0.png,0.0,1.2\nmissing_1.png,0.016667,1.2\n",
    )
    .expect("write");
    let out_path = tmp.path().join("belt.toml");
    let out = flowtwin(&[
        "tare",
        "--frames",
        dir_s,
        "--out",
        out_path.to_str().expect("utf-8"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("missing_0.png") && stderr.contains("none of the 2 frames"),
        "{stderr}"
    );
    assert!(!out_path.exists());

    // A frame without a line (all dark) is skipped with a warning naming it; an unwritable output is an error.
    let dark = tmp.path().join("dark");
    ok(&[
        "simulate",
        "--out",
        dark.to_str().expect("utf-8"),
        "--preset",
        "empty-belt",
        "--frames",
        "3",
        "--seed",
        "421",
        "--quiet",
    ]);
    let black = image::RgbImage::new(1280, 720);
    black
        .save(dark.join("frame_00001.png"))
        .expect("overwrite frame 1");
    let out = flowtwin(&[
        "tare",
        "--frames",
        dark.to_str().expect("utf-8"),
        "--out",
        out_path.to_str().expect("utf-8"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("frame 1: no laser line"), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("2 of 3 frames"), "{stdout}");

    let out = flowtwin(&[
        "tare",
        "--preset",
        "empty-belt",
        "--frames",
        "2",
        "--out",
        tmp.path()
            .join("no/such/dir/belt.toml")
            .to_str()
            .expect("utf-8"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("no/such/dir/belt.toml"),
        "{stderr}"
    );

    let help = flowtwin(&["tare", "--help"]);
    let help = String::from_utf8_lossy(&help.stdout);
    for flag in [
        "--frames",
        "--preset",
        "--seed",
        "--out",
        "--method",
        "--threshold",
        "--step",
    ] {
        assert!(help.contains(flag), "--help lacks {flag}: {help}");
    }
}
