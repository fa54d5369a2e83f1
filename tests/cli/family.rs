//! `flowtwin eval --family`: scenes drawn from the simulator's family, measured beside the reference
//! centroid. The drawn scenes it writes reproduce its figures through the library (the same scene
//! file, the same seed, `evaluate_scene`), its summary is the median and the worst decile of its
//! scenes, and bad settings are one clear line.

use std::path::Path;
use std::process::Command;

use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::ImageParams;
use flowtwin_eval::{EvalOptions, evaluate_scene};
use flowtwin_sim::SceneConfig;
use serde_json::Value;

fn flowtwin(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(args)
        .output()
        .expect("flowtwin runs")
}

fn number(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

#[test]
fn drawn_scenes_reproduce_their_figures_and_the_summary_is_their_median() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("family");
    let o = flowtwin(&[
        "eval",
        "--family",
        "3",
        "--settings",
        "clean-low",
        "--frames",
        "60",
        "--seed",
        "31",
        "--out",
        out.to_str().expect("utf-8"),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: Value =
        serde_json::from_slice(&std::fs::read(out.join("family.json")).expect("json"))
            .expect("JSON");
    let scenes = report["scenes"].as_array().expect("scenes");
    assert_eq!(scenes.len(), 3);
    let seeds: Vec<u64> = scenes
        .iter()
        .map(|s| s["seed"].as_u64().expect("seed"))
        .collect();
    assert_eq!(seeds, vec![31, 32, 33]);

    // Each drawn scene, read back from its file and evaluated with the same seed, gives the same
    // figures: the file is the whole scene.
    let first = &scenes[0];
    let file = out.join("scenes").join("clean-low-31.toml");
    let scene = SceneConfig::from_toml(&std::fs::read_to_string(&file).expect("scene file"))
        .expect("a valid scene");
    assert_eq!(scene.frames, 60);
    let again = evaluate_scene(
        &scene,
        31,
        ImageParams::default(),
        GeometryParams::default(),
        &EvalOptions::default(),
    )
    .expect("evaluates");
    assert_eq!(again.method, first["method"].as_str().expect("method"));
    assert!((again.row_rmse_mm() - number(first, "rows_mm")).abs() < 1e-9);
    assert!((again.reference_rmse_mm() - number(first, "reference_mm")).abs() < 1e-9);
    assert!((again.volume_error_pct() - number(first, "volume_pct")).abs() < 1e-9);
    // The reference reads clean rows to within a couple of millimetres where it finds the line.
    for s in scenes {
        let r = number(s, "reference_mm");
        assert!(r > 0.05 && r < 2.0, "reference {r} in {s}");
        let lost = number(s, "reference_lost");
        assert!((0.0..0.5).contains(&lost), "lost {lost}");
        assert!(number(s, "rows_ratio") > 0.0);
    }

    // The summary: with three scenes the median is the middle one, the worst decile the largest.
    let summary = &report["summaries"].as_array().expect("summaries")[0];
    assert_eq!(summary["scenes"].as_u64(), Some(3));
    let mut rows: Vec<f64> = scenes.iter().map(|s| number(s, "rows_mm")).collect();
    rows.sort_by(f64::total_cmp);
    assert_eq!(number(&summary["median"], "rows_mm"), rows[1]);
    assert_eq!(number(&summary["worst_decile"], "rows_mm"), rows[2]);
    let md = std::fs::read_to_string(out.join("family.md")).expect("markdown");
    assert!(
        md.contains("| clean-low | `subpixel` | 3 (31–33; 0) |"),
        "{md}"
    );
}

#[test]
fn an_unknown_setting_is_one_clear_line() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("x");
    let o = flowtwin(&[
        "eval",
        "--family",
        "1",
        "--settings",
        "clean-low,muddy",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--settings muddy: unknown setting"), "{err}");
    assert!(!Path::new(&out).join("family.json").exists());
}
