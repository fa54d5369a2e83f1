//! A hostile user against the release binary's outputs: each test is one way a run used to lose or
//! corrupt what it wrote, or to write what it should refuse (outputs written in place, colliding
//! outputs, two runs on one file, a full disk, closed pipes, signals), and checks what happens now.

use crate::support::child::SpawnGuarded;
use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::hostile::{
    finish, long_run, output_within, s, scene, signal, spawn_run, wait_for_bytes, wait_within,
};
use crate::support::runs::{Metrics, flowtwin, stderr};
use flowtwin_io::output::temp_path;

/// Row 1: the surface and the recorder hold a window, so memory does not grow with the run. The
/// surface kept for an export goes to the file as it leaves that window: the exported mesh holds the
/// whole run all the same.
#[test]
fn memory_holds_a_window_and_the_export_holds_the_whole_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (mesh, short) = (tmp.path().join("long.ply"), tmp.path().join("short.ply"));
    // 60 m of belt, six times the conveyor's 10 m (the window), then a conveyor longer than the run.
    let out = flowtwin(&[
        "run",
        "--preset",
        "high-speed",
        "--frames",
        "600",
        "--no-save",
        "--export-mesh",
        s(&mesh),
        "--json",
        "-q",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let out = flowtwin(&[
        "run",
        "--preset",
        "high-speed",
        "--frames",
        "600",
        "--no-save",
        "--export-mesh",
        s(&short),
        "--conveyor-m",
        "100",
        "-q",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let (a, b) = (
        crate::support::runs::ply_counts(&mesh),
        crate::support::runs::ply_counts(&short),
    );
    assert_eq!(a, b, "the streamed export equals the one kept whole");
    assert_eq!(a.1 as u64, summary["triangles"].as_u64().unwrap());
    assert_eq!(
        std::fs::read(&mesh).unwrap(),
        std::fs::read(&short).unwrap()
    );
}

/// Row 2: the recording is written beside its path: a killed run leaves the previous good file, and
/// SIGHUP finishes every output as Ctrl-C does.
#[test]
fn a_killed_run_leaves_the_previous_recording_and_sighup_finishes_like_ctrl_c() {
    let tmp = tempfile::tempdir().unwrap();
    let rrd = tmp.path().join("k.rrd");
    let out = flowtwin(&[
        "run",
        "--preset",
        "high-speed",
        "--frames",
        "20",
        "--save",
        s(&rrd),
        "-q",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let good = std::fs::read(&rrd).unwrap();
    assert!(crate::support::rrd::has_footer(&rrd));
    let mut child = long_run(&["--save", s(&rrd)]);
    wait_for_bytes(&mut child, &rrd, 100_000);
    signal(&child, "-KILL");
    finish(child);
    assert_eq!(
        std::fs::read(&rrd).unwrap(),
        good,
        "the previous recording is untouched"
    );
    assert!(crate::support::rrd::has_footer(&rrd));
    // The killed run's half-written file is left beside the path, for the next run to reuse.
    assert!(temp_path(&rrd).exists());

    // SIGHUP: the outputs are finished, the status says which signal it was.
    let metrics = tmp.path().join("k.csv");
    let mut child = long_run(&["--save", s(&rrd), "--metrics", s(&metrics)]);
    wait_for_bytes(&mut child, &metrics, 1_000);
    signal(&child, "-HUP");
    let (code, err) = finish(child);
    assert_eq!(code, Some(129), "{err}");
    assert!(err.contains("SIGHUP after"), "{err}");
    assert!(crate::support::rrd::has_footer(&rrd));
    let n = Metrics::read(&metrics).rows.len();
    assert_eq!(crate::support::rrd::read(&rrd).frames.len(), n);
    assert!(!temp_path(&rrd).exists() && !temp_path(&metrics).exists());
}

/// Row 3: outputs that collide with each other or with the input are refused before the first frame.
#[test]
fn colliding_outputs_are_refused_before_the_first_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "seq");
    let index = std::fs::read(dir.join("frames.csv")).unwrap();
    let x = tmp.path().join("x.csv");
    for (args, needle) in [
        (
            vec![
                "--save",
                s(&tmp.path().join("x.rrd")),
                "--metrics",
                s(&tmp.path().join("x.rrd")),
            ],
            "unknown extension",
        ),
        (
            vec!["--metrics", s(&x), "--features", s(&x)],
            "--metrics writes the same file",
        ),
        (
            vec!["--metrics", s(&dir.join("frames.csv"))],
            "inside the input",
        ),
        (vec!["--save", s(&dir.join("frame_00003.pgm"))], "--save"),
        (vec!["--save", s(&dir.join("out.rrd"))], "inside the input"),
    ] {
        let mut all = vec!["run", "--frames", s(&dir)];
        all.extend(args);
        let out = flowtwin(&all);
        let err = stderr(&out);
        assert!(!out.status.success(), "{all:?} succeeded");
        assert!(err.contains(needle), "{all:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
    assert_eq!(
        std::fs::read(dir.join("frames.csv")).unwrap(),
        index,
        "the input is untouched"
    );
    assert!(dir.join("frame_00003.pgm").exists());
}

/// Row 10: a bad output is reported at once, before any frame is processed.
#[test]
fn bad_outputs_are_reported_before_any_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let m = tmp.path().join("m.csv");
    for (args, needle) in [
        (vec!["--export-mesh", "x.stl"], "expected .ply or .obj"),
        (
            vec!["--export-mesh", "/no/such/dir/x.ply"],
            "/no/such/dir does not exist",
        ),
    ] {
        let t = Instant::now();
        let mut all = vec![
            "run",
            "--preset",
            "high-speed",
            "--frames",
            "3000",
            "--metrics",
            s(&m),
        ];
        all.extend(args);
        let out = flowtwin(&all);
        let err = stderr(&out);
        assert!(
            !out.status.success() && err.contains(needle),
            "{all:?}: {err}"
        );
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "reported after {:?}",
            t.elapsed()
        );
        assert!(!m.exists(), "no frame was processed");
    }
    let out = flowtwin(&[
        "tare",
        "--preset",
        "empty-belt",
        "--out",
        "/no/such/dir/belt.toml",
    ]);
    assert!(
        !out.status.success() && stderr(&out).contains("does not exist"),
        "{}",
        stderr(&out)
    );
}

/// Row 12: two runs cannot write one recording; the second run on a default name takes a free one.
#[test]
fn two_runs_cannot_write_one_file() {
    let tmp = tempfile::tempdir().unwrap();
    let rrd = tmp.path().join("one.rrd");
    let mut first = long_run(&["--save", s(&rrd)]);
    wait_for_bytes(&mut first, &rrd, 10_000);
    let out = flowtwin(&[
        "run",
        "--preset",
        "high-speed",
        "--frames",
        "5",
        "--save",
        s(&rrd),
        "-q",
    ]);
    let err = stderr(&out);
    assert!(
        !out.status.success() && err.contains("another run is writing it"),
        "{err}"
    );
    // The default name, busy: a free one beside it.
    let mut second = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .current_dir(tmp.path())
        .args([
            "run",
            "--preset",
            "high-speed",
            "--frames",
            "600",
            "--realtime",
            "-q",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .unwrap();
    wait_for_bytes(
        &mut second,
        &tmp.path().join("recordings/high-speed.rrd"),
        10_000,
    );
    let out = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .current_dir(tmp.path())
        .args(["run", "--preset", "high-speed", "--frames", "5", "-q"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("recordings/high-speed-2.rrd"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    for c in [first, second] {
        signal(&c, "-INT");
        finish(c);
    }
    assert!(crate::support::rrd::has_footer(&rrd));
}

/// Row 13: a full disk stops the run with one clear line naming it, within seconds: the file
/// writer's failure is read at the next frame, and a flush queued behind the failed write is answered
/// (rerun's own file sink left it waiting forever, and the run hung in about one try in twelve on a
/// loaded core).
#[test]
fn a_full_disk_is_named_and_stops_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let small = tmp.path().join("small");
    std::fs::create_dir(&small).unwrap();
    let bin = env!("CARGO_BIN_EXE_flowtwin");
    let script = format!(
        "mount -t tmpfs -o size=200k tmpfs {d} && exec {bin} run --preset high-speed --frames 3000 \
         --save {d}/x.rrd --metrics {d}/m.csv -q",
        d = s(&small)
    );
    let t = Instant::now();
    let mut cmd = Command::new("unshare");
    cmd.args(["-m", "sh", "-c", &script]);
    let out = output_within(cmd, Duration::from_secs(120));
    let Ok(out) = out else {
        eprintln!("skipped: no unshare here");
        return;
    };
    let err = stderr(&out);
    if err.contains("mount:") || err.contains("unshare:") {
        eprintln!("skipped: cannot mount a small file system here: {err}");
        return;
    }
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("no space left on device"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        t.elapsed() < Duration::from_secs(20),
        "ran {:?} before stopping",
        t.elapsed()
    );
}

/// Row 13b: a viewer reading `--stdout` that goes away mid-stream is told about, and the run and its
/// recording go on to the end (the stream's writer answers its flushes after the broken pipe).
#[test]
fn a_stdout_viewer_that_goes_away_does_not_stop_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let rrd = tmp.path().join("s.rrd");
    let mut child = spawn_run("600", &["--stdout", "-q", "--save", s(&rrd)]);
    // Read the stream's first bytes, as a viewer that then closes does.
    let mut first = vec![0u8; 20_000];
    child
        .stdout
        .take()
        .expect("stdout")
        .read_exact(&mut first)
        .expect("the stream starts");
    assert_eq!(&first[..4], b"RRF2", "an rrd stream on stdout");
    if wait_within(&mut child, Duration::from_secs(120)).is_none() {
        panic!("still running two minutes after its viewer went away");
    }
    let (code, err) = finish(child);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.to_lowercase().contains("broken pipe"), "{err}");
    assert!(
        crate::support::rrd::has_footer(&rrd),
        "the recording is finished"
    );
}

/// Row 14: a closed stdout is one line and a clean failure, not a panic.
#[test]
fn a_closed_stdout_is_not_a_panic() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(["bench", "--preset", "high-speed", "--frames", "5", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .unwrap();
    // Read nothing and close the pipe, as `| head -c 0` does.
    drop(child.stdout.take());
    let (code, err) = finish(child);
    assert_eq!(code, Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("broken pipe"), "{err}");
}

/// Row 17: a signal during start-up exits as one mid-run does.
#[test]
fn a_signal_at_start_up_exits_as_one_mid_run() {
    let child = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(["run", "--preset", "harsh", "--no-save", "-q"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .unwrap();
    std::thread::sleep(Duration::from_millis(150));
    signal(&child, "-INT");
    let (code, err) = finish(child);
    assert_eq!(code, Some(130), "{err}");
    assert!(err.contains("SIGINT"), "{err}");
}
