//! `flowtwin eval` end to end on a small simulated scene: its counts are those of
//! `flowtwin features` and `flowtwin bench` on the same scene written to disk, and its accuracy figures
//! those of `evaluate_preset` (the reconstruction tests' code path); the report's files are all there and
//! readable (JSON, Markdown with the paper's numbers, PNG histograms, a Rerun recording).

use flowtwin_core::choice::Choice;
use std::collections::BTreeSet;
use std::io::BufReader;
use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

use flowtwin_core::geometry::reconstruct::GeometryParams;
use flowtwin_core::image::stage::{ImageParams, Method};
use flowtwin_eval::{EvalOptions, evaluate_preset};
use rerun::StoreKind;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};
use serde_json::Value;

/// A seed nobody looked at, and few frames (a debug build runs this): the low-speed bed starts at 300 mm
/// (frame 15), so 40 frames measure 500 mm of load.
const SEED: u64 = 4242;
const FRAMES: usize = 40;

fn flowtwin(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(args)
        .output()
        .expect("flowtwin runs")
}

fn ok(out: &std::process::Output) -> &[u8] {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    &out.stdout
}

fn json(out: &std::process::Output) -> Value {
    serde_json::from_slice(ok(out)).expect("JSON")
}

/// The eval run of every test: one low-speed scene, and its output directory.
struct Run {
    dir: tempfile::TempDir,
    out: std::path::PathBuf,
    report: Value,
}

fn eval_run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("report");
        let readme = dir.path().join("README.md");
        std::fs::write(&readme, "# Project\n\nintro\n").expect("readme");
        let o = flowtwin(&[
            "eval",
            "--out",
            out.to_str().unwrap(),
            "--conditions",
            "low-speed",
            "--scenes",
            "1",
            "--frames",
            &FRAMES.to_string(),
            "--seeds",
            &SEED.to_string(),
            "--readme",
            readme.to_str().unwrap(),
            "-q",
        ]);
        ok(&o);
        let text = std::fs::read_to_string(out.join("report.json")).expect("report.json");
        let report = serde_json::from_str(&text).expect("report.json is JSON");
        Run { dir, out, report }
    })
}

fn condition(report: &Value) -> &Value {
    let c = &report["conditions"][0];
    assert_eq!(c["condition"]["preset"], "low-speed");
    assert_eq!(c["seeds"], serde_json::json!([SEED]));
    c
}

/// `a` equals `b`, numbers to a relative 1e-12 (serde_json parses floats to within an ulp, not exactly).
fn assert_close(a: &Value, b: &Value, what: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().expect("number"), y.as_f64().expect("number"));
            assert!(
                (x - y).abs() <= 1e-12 * x.abs().max(y.abs()),
                "{what}: {x} vs {y}"
            );
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{what}"
            );
            for (k, v) in x {
                assert_close(v, &y[k], &format!("{what}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{what}"),
    }
}

fn reconstruction<'a>(c: &'a Value, name: &str) -> &'a Value {
    c["reconstructions"]
        .as_array()
        .expect("reconstructions")
        .iter()
        .find(|r| r["reconstruction"]["name"] == name)
        .unwrap_or_else(|| panic!("no reconstruction {name}"))
}

/// The same scene on disk, as a user would write it.
fn simulated(dir: &Path) {
    ok(&flowtwin(&[
        "simulate",
        "--out",
        dir.to_str().unwrap(),
        "--preset",
        "low-speed",
        "--frames",
        &FRAMES.to_string(),
        "--seed",
        &SEED.to_string(),
        "-q",
    ]));
}

#[test]
fn table_one_counts_are_those_of_flowtwin_features() {
    let run = eval_run();
    let c = condition(&run.report);
    let dir = tempfile::tempdir().expect("tempdir");
    simulated(dir.path());
    let features = json(&flowtwin(&[
        "features",
        "--frames",
        dir.path().to_str().unwrap(),
        "--json",
    ]));
    let theirs = features["methods"].as_array().expect("methods");
    let ours = c["table1"].as_array().expect("table1");
    assert_eq!(ours.len(), Method::ALL.len());
    assert_eq!(theirs.len(), ours.len());
    for (a, b) in ours.iter().zip(theirs) {
        assert_eq!(a["method"], b["method"]);
        assert_eq!(a["frames"], FRAMES);
        for key in [
            "frames",
            "skeleton_px_total",
            "features_total",
            "refining_rate",
        ] {
            assert_eq!(a[key], b[key], "{}: {key}", a["method"]);
        }
        // Error areas are computed from the same pixels through the same calibration (written to
        // calibration.toml and read back): equal to rounding.
        for key in ["error_area_px2", "error_area_mm2"] {
            let (x, y) = (
                a[key]["mean"].as_f64().expect("area"),
                b[key]["mean"].as_f64().expect("area"),
            );
            assert!(
                (x - y).abs() <= 1e-9 * x.abs().max(1.0),
                "{key}: {x} vs {y}"
            );
        }
        assert!(a["features_total"].as_u64().unwrap() > 0);
    }
}

#[test]
fn reconstruction_counts_are_those_of_flowtwin_bench() {
    let run = eval_run();
    let c = condition(&run.report);
    let dir = tempfile::tempdir().expect("tempdir");
    simulated(dir.path());
    let d = dir.path().to_str().unwrap();
    // The project's geometry is bench's default; the paper's at 1.2 m/s is eqs. 3–8 with no plane
    // between rows 20 mm apart (any z_d above 20 mm) and Delaunay.
    let cases: [(&str, Vec<&str>); 3] = [
        ("subpixel@ours", vec!["--method", "subpixel"]),
        ("paper@ours", vec!["--method", "paper"]),
        (
            "harris@paper",
            vec![
                "--method",
                "harris",
                "--interpolation",
                "paper",
                "--triangulation",
                "delaunay",
                "--zd",
                "1000",
            ],
        ),
    ];
    for (name, extra) in cases {
        let mut args = vec!["bench", "--frames", d, "--json"];
        args.extend(extra);
        let bench = json(&flowtwin(&args));
        let r = reconstruction(c, name);
        let scene = &r["scenes"][0]["bench"];
        for key in [
            "frames",
            "features",
            "skeleton_px",
            "interpolated",
            "triangles",
            "mesh_share_below_2",
            "mesh_share_above_5",
        ] {
            assert_eq!(scene[key], bench[key], "{name}: {key}");
        }
        assert_eq!(bench["frames"], FRAMES);
        assert!(bench["triangles"].as_u64().unwrap() > 0, "{name}");
        // The summary over one scene is that scene.
        for (a, b) in [("triangles", "triangles"), ("features", "features")] {
            assert_eq!(
                r["summary"][a]["mean"].as_f64(),
                scene[b].as_f64(),
                "{name}: {a}"
            );
        }
    }
    // The paper's geometry at low speed does not interpolate; ours does (z_d = 20 mm, rows 20 mm apart).
    assert_eq!(
        reconstruction(c, "harris@paper")["summary"]["interpolated"]["mean"],
        0.0
    );
    assert!(
        reconstruction(c, "subpixel@ours")["summary"]["interpolated"]["mean"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    // Table I and the reconstructions detect the same features.
    let t1 = c["table1"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["method"] == "subpixel")
        .unwrap();
    assert_eq!(
        t1["features_total"],
        reconstruction(c, "subpixel@ours")["scenes"][0]["bench"]["features"]
    );
}

#[test]
fn accuracy_is_that_of_the_reconstruction_tests() {
    let run = eval_run();
    let c = condition(&run.report);
    for (name, method) in [
        ("subpixel@ours", Method::Subpixel),
        ("paper@ours", Method::Paper),
    ] {
        let theirs = evaluate_preset(
            "low-speed",
            SEED,
            Some(FRAMES),
            ImageParams {
                method,
                ..Default::default()
            },
            GeometryParams::default(),
            &EvalOptions::default(),
        )
        .expect("evaluate_preset");
        let ours = &reconstruction(c, name)["scenes"][0]["accuracy"];
        let theirs = serde_json::to_value(&theirs).expect("serialise");
        for key in [
            "frames",
            "rows",
            "rows_whole_belt",
            "dense_rows",
            "area",
            "between",
            "volume",
            "quality",
            "tare_frames",
        ] {
            assert_close(&ours[key], &theirs[key], &format!("{name}: {key}"));
        }
        assert!(ours["rows"]["n"].as_u64().unwrap() > 1000, "{name}");
        let s = &reconstruction(c, name)["summary"];
        let rmse =
            (ours["rows"]["sum_sq"].as_f64().unwrap() / ours["rows"]["n"].as_f64().unwrap()).sqrt();
        assert!((s["rows_rmse_mm"].as_f64().unwrap() - rmse).abs() < 1e-12);
    }
}

#[test]
fn the_report_files_are_complete() {
    let run = eval_run();
    let r = &run.report;
    assert_eq!(r["format"], "flowtwin-eval/1");
    assert!(
        r["command"]
            .as_str()
            .unwrap()
            .starts_with("flowtwin eval --out ")
    );
    let m = &r["machine"];
    assert!(m["cores"].as_u64().unwrap() >= 1);
    assert!(m["rustc"].as_str().unwrap().starts_with("rustc "));
    assert!(m["cpu"].as_str().is_some_and(|s| !s.is_empty()));
    assert!(r["wall_s"].as_f64().unwrap() > 0.0);
    // Histograms: the bins of every reconstruction hold all its triangles.
    let c = condition(r);
    for rec in c["reconstructions"].as_array().unwrap() {
        let s = &rec["summary"];
        let bins: u64 = s["histogram"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .sum();
        assert_eq!(bins, s["triangles_total"].as_u64().unwrap());
        let (lo, hi) = (
            s["below_2"].as_f64().unwrap(),
            s["above_5"].as_f64().unwrap(),
        );
        assert!((0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi) && lo + hi <= 1.0);
    }

    let md = std::fs::read_to_string(run.out.join("report.md")).expect("report.md");
    for needle in [
        "Table I",
        "Table II",
        "Fig. 9",
        "10.55 ± 1.33",      // the paper's Table I time of Algorithm 1
        "23.65 ± 0.44",      // Table II, the paper's method
        "15503.70 ± 870.37", // Table II, Harris feature points
        "Intel Core i9-12900K",
        "aspect_ratio_low-speed.png",
        "ground truth",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle:?}");
    }
    assert!(md.contains(m["cpu"].as_str().unwrap()));
    // Only the condition that ran.
    assert!(!md.contains("Table III"));

    let png = image::open(run.out.join("aspect_ratio_low-speed.png")).expect("a PNG");
    assert!(png.width() >= 800 && png.height() >= 400);
    assert!(!run.out.join("aspect_ratio_high-speed.png").exists());

    let readme = std::fs::read_to_string(run.dir.path().join("README.md")).expect("README");
    assert!(readme.starts_with("# Project\n\nintro\n\n## Results\n"));
    assert!(readme.contains(flowtwin_eval::markdown::README_BEGIN));
    assert!(readme.contains("### `flowtwin eval`") && readme.contains("#### Table I"));
    assert!(
        readme.contains("report/aspect_ratio_low-speed.png"),
        "pictures relative to the README"
    );
}

#[test]
fn the_recording_holds_the_report() {
    let run = eval_run();
    let file = std::fs::File::open(run.out.join("report.rrd")).expect("report.rrd");
    let decoder = DecoderApp::decode_eager(BufReader::new(file)).expect("an rrd");
    let (mut apps, mut entities, mut statics, mut timelines) = (
        BTreeSet::new(),
        BTreeSet::new(),
        BTreeSet::new(),
        BTreeSet::new(),
    );
    for msg in decoder {
        match msg.expect("decodable message") {
            LogMsg::SetStoreInfo(info) if info.info.store_id.kind() == StoreKind::Recording => {
                apps.insert(info.info.application_id().to_string());
            }
            LogMsg::ArrowMsg(store, arrow) if store.kind() == StoreKind::Recording => {
                let chunk = Chunk::from_arrow_msg(&arrow).expect("a chunk");
                let e = chunk
                    .entity_path()
                    .to_string()
                    .trim_start_matches('/')
                    .to_owned();
                if e.starts_with("__") {
                    continue;
                }
                if chunk.is_static() {
                    statics.insert(e.clone());
                }
                for name in chunk.timelines().keys() {
                    timelines.insert(name.to_string());
                }
                entities.insert(e);
            }
            _ => {}
        }
    }
    assert_eq!(apps, BTreeSet::from(["flowtwin".to_string()]));
    assert!(statics.contains("eval/report"), "{statics:?}");
    assert!(
        statics.contains("eval/low-speed/aspect_ratio/paper/paper"),
        "{statics:?}"
    );
    for e in [
        "eval/low-speed/ours/subpixel/time_ms",
        "eval/low-speed/paper/paper/paper_time_ms",
        "eval/low-speed/ours/subpixel/row_rmse_mm",
        "eval/low-speed/table1/harris/features",
        "eval/log",
    ] {
        assert!(entities.contains(e), "{e} missing: {entities:?}");
    }
    assert!(timelines.contains("scene"), "{timelines:?}");
}

#[test]
fn bad_options_are_one_clear_line() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().to_str().unwrap();
    for (args, needle) in [
        (vec!["--scenes", "0"], "--scenes 0"),
        (vec!["--conditions", "medium-speed"], "medium-speed"),
        (vec!["--zd", "-2"], "--zd -2"),
    ] {
        let mut all = vec!["eval", "--out", out];
        all.extend(args);
        let o = flowtwin(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(needle), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
