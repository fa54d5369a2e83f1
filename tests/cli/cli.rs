//! The command line end to end on a small simulated sequence: `simulate` → `features`, `run`, `bench`.

use std::path::Path;

use crate::support::runs::flowtwin;

/// `flowtwin simulate` of `frames` PNG frames (seed 41).
fn simulate(dir: &Path, preset: &str, frames: usize) {
    crate::support::runs::simulate(dir, preset, frames, "png");
}

/// 12 frames (240 mm of belt at 1.2 m/s) across a 110 mm heap: the line is loaded in every frame.
const HEAP_SCENE: &str = r#"
name = "heap"
frames = 12
[motion]
fps = 60.0
speed_m_s = 1.2
[[material.heaps]]
z_mm = 120.0
mass_kg = 14.0
height_mm = 110.0
width_mm = 420.0
"#;

#[test]
fn features_prints_table_one_for_every_method() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("heap.toml");
    std::fs::write(&scene, HEAP_SCENE).expect("scene");
    let frames = dir.path().join("frames");
    let out = flowtwin(&[
        "simulate",
        "--out",
        frames.to_str().unwrap(),
        "--scene",
        scene.to_str().unwrap(),
        "--seed",
        "41",
        "-q",
    ]);
    assert!(
        out.status.success(),
        "{}",
        crate::support::runs::stderr(&out)
    );
    let out = flowtwin(&["features", "--frames", frames.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let rows = json["methods"].as_array().expect("rows");
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["method"].as_str().unwrap_or(""))
        .collect();
    assert_eq!(
        names,
        [
            "paper",
            "paper-adjacent",
            "harris",
            "fast",
            "simplify",
            "subpixel"
        ]
    );
    for r in rows {
        assert_eq!(r["frames"], 12);
        // The same skeleton for every method on it; `subpixel` chooses its line among the stripe's runs,
        // which thinning has not shortened at the line's ends. Features fewer than line pixels; mm² known.
        let (px, skeleton_px) = (&r["skeleton_px"]["mean"], &rows[0]["skeleton_px"]["mean"]);
        if r["method"] == "subpixel" {
            assert!(px.as_f64() >= skeleton_px.as_f64(), "{px} vs {skeleton_px}");
        } else {
            assert_eq!(px, skeleton_px);
        }
        let (f, s) = (
            r["features"]["mean"].as_f64().unwrap(),
            r["skeleton_px"]["mean"].as_f64().unwrap(),
        );
        assert!(f > 0.0 && f < s, "{r}");
        assert!(r["error_area_mm2"]["mean"].as_f64().is_some(), "{r}");
    }
    // The project's detector beats Algorithm 1 on this scene: fewer points, smaller error area.
    let by = |m: &str| rows.iter().find(|r| r["method"] == m).expect("row");
    let (paper, mine) = (by("paper"), by("simplify"));
    assert!(mine["features"]["mean"].as_f64() <= paper["features"]["mean"].as_f64());
    assert!(mine["error_area_px2"]["mean"].as_f64() < paper["error_area_px2"]["mean"].as_f64());
    // Step 2 on adjacent points hands every staircase step to step 3: more points, a smaller area.
    let adjacent = by("paper-adjacent");
    assert!(adjacent["features"]["mean"].as_f64() > paper["features"]["mean"].as_f64());
    assert!(adjacent["error_area_px2"]["mean"].as_f64() < paper["error_area_px2"]["mean"].as_f64());
}

#[test]
fn run_writes_the_documented_outputs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let frames = dir.path().join("frames");
    simulate(&frames, "high-speed", 10);
    let (metrics, features, mesh) = (
        dir.path().join("m.csv"),
        dir.path().join("f.csv"),
        dir.path().join("s.ply"),
    );
    let rrd = dir.path().join("r.rrd");
    let out = flowtwin(&[
        "run",
        "--frames",
        frames.to_str().unwrap(),
        "--metrics",
        metrics.to_str().unwrap(),
        "--features",
        features.to_str().unwrap(),
        "--export-mesh",
        mesh.to_str().unwrap(),
        "--save",
        rrd.to_str().unwrap(),
        "-q",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m = std::fs::read_to_string(&metrics).expect("metrics");
    let lines: Vec<&str> = m.lines().collect();
    assert_eq!(lines[0], flowtwin_io::export::METRICS_HEADER);
    assert_eq!(lines.len(), 11, "a header and one row per frame");
    // z grows by 100 mm a frame at 6 m/s and 60 fps.
    let z: Vec<f64> = lines[1..]
        .iter()
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect();
    assert!(
        z.windows(2).all(|w| (w[1] - w[0] - 100.0).abs() < 0.01),
        "{z:?}"
    );
    let f = std::fs::read_to_string(&features).expect("features");
    assert_eq!(f.lines().next(), Some("frame,u,v,x_mm,y_mm"));
    // At least a row's two ends a frame (the empty belt before the bed is one straight segment).
    assert!(f.lines().count() > 10 * 2);
    let ply = std::fs::read(&mesh).expect("mesh");
    assert!(ply.starts_with(b"ply\nformat binary_little_endian 1.0"));
    // The Rerun recording is written and finished (the recording tests decode its contents).
    assert!(std::fs::metadata(&rrd).expect("recording").len() > 10_000);
}

#[test]
fn bench_prints_the_documented_json() {
    let out = flowtwin(&["bench", "--preset", "high-speed", "--frames", "8", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    for key in [
        "frames",
        "image_stage_ms",
        "geometry_stage_ms",
        "frame_ms",
        "features_per_frame",
        "skeleton_px_per_frame",
        "triangles",
    ] {
        assert!(json.get(key).is_some(), "missing {key}: {json}");
    }
    assert_eq!(json["frames"], 8);
    assert!(json["triangles"].as_u64().unwrap() > 0);
}

#[test]
fn bad_input_is_one_clear_line_not_a_panic() {
    let dir = tempfile::tempdir().expect("tempdir");
    let missing = dir.path().join("nothing-here");
    let out = flowtwin(&["run", "--frames", missing.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("frames.csv") && err.contains("No such file"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let out = flowtwin(&["run", "--preset", "no-such-preset"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("low-speed"), "{err}");
    let out = flowtwin(&["run", "--frames", "5", "--zd", "-3"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--zd -3"), "{err}");
}

/// The `--long` flags a `--help` text lists.
fn flags(help: &str) -> Vec<String> {
    let mut out: Vec<String> = help
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|w| w.starts_with("--") && w.len() > 2)
        .map(|w| {
            w.trim_end_matches(|c: char| !c.is_ascii_alphanumeric())
                .to_string()
        })
        .filter(|w| w.len() > 2 && w[2..].chars().all(|c| c.is_ascii_lowercase() || c == '-'))
        .collect();
    out.sort();
    out.dedup();
    out
}

#[test]
fn every_flag_of_every_command_is_documented() {
    let formats = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/formats.md"))
        .expect("docs/formats.md");
    for command in [
        "run",
        "bench",
        "features",
        "simulate",
        "calibrate",
        "tare",
        "eval",
        "serve",
    ] {
        let out = flowtwin(&[command, "--help"]);
        assert!(out.status.success(), "{command} --help");
        let help = String::from_utf8_lossy(&out.stdout).into_owned();
        let listed = flags(&help);
        assert!(listed.len() > 2, "{command}: {listed:?}");
        for flag in listed {
            if flag == "--help" || flag == "--version" {
                continue;
            }
            assert!(
                formats.contains(&format!("`{flag}")),
                "`flowtwin {command} {flag}` is not in docs/formats.md"
            );
        }
        // `-h` is the short help: shorter, and it points to the long one.
        let short = String::from_utf8_lossy(&flowtwin(&[command, "-h"]).stdout).into_owned();
        assert!(short.len() <= help.len(), "{command} -h");
    }
}

#[test]
fn short_help_leaves_the_tuning_knobs_to_long_help() {
    let short = String::from_utf8_lossy(&flowtwin(&["run", "-h"]).stdout).into_owned();
    let long = String::from_utf8_lossy(&flowtwin(&["run", "--help"]).stdout).into_owned();
    for heading in ["Input:", "Detector:", "Geometry:", "Outputs:", "Viewer:"] {
        assert!(
            short.contains(heading) && long.contains(heading),
            "{heading}"
        );
    }
    for knob in ["--c31", "--continuity-piece", "--zd", "--video-format"] {
        assert!(!short.contains(knob) && long.contains(knob), "{knob}");
    }
    for everyday in [
        "--preset", "--frames", "--method", "--save", "--spawn", "--belt",
    ] {
        assert!(short.contains(everyday), "{everyday}");
    }
}

/// `run --scene FILE` simulates the file's scene (its frame count, its material), and a scene file
/// that does not parse is one error naming the file.
#[test]
fn run_takes_a_scene_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("heap.toml");
    std::fs::write(&scene, HEAP_SCENE).expect("scene");
    let out = flowtwin(&[
        "run",
        "--scene",
        scene.to_str().unwrap(),
        "--no-save",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        crate::support::runs::stderr(&out)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(json["frames"], 12);
    assert!(
        json["cumulative_volume_m3"].as_f64().unwrap_or(0.0) > 0.001,
        "{json}"
    );

    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "frames = \"twelve\"\n").expect("scene");
    let out = flowtwin(&["run", "--scene", bad.to_str().unwrap(), "--no-save"]);
    assert!(!out.status.success());
    let err = crate::support::runs::stderr(&out);
    assert!(err.contains("bad.toml") && err.contains("frames"), "{err}");
}
