//! Faulty inputs end to end: a simulated sequence (`flowtwin simulate`) is corrupted the way a plant
//! corrupts it, `flowtwin run` processes it with every output, and each test checks the warning (on
//! the console and in the recording's `log`), the frames processed after the fault (metrics rows) and
//! that the outputs are readable (the `.rrd` decodes and is finalised, the CSV parses, the PLY is whole).

use crate::support::child::SpawnGuarded;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::runs::{
    Metrics, RunOutputs, assert_warned, flowtwin, ply_counts, run_with_outputs, simulate, stderr,
    warnings,
};

const FRAMES: usize = 40;

/// A fresh high-speed scene (gray PGM, 1280×720, 100 mm between frames) in `root/name`.
fn scene(root: &Path, name: &str) -> PathBuf {
    let dir = root.join(name);
    simulate(&dir, "high-speed", FRAMES, "pgm");
    dir
}

fn frame_path(dir: &Path, k: usize) -> PathBuf {
    dir.join(format!("frame_{k:05}.pgm"))
}

/// Rewrites `frames.csv` row by row (`rows[k]` is frame k's fields; the header is kept).
fn edit_csv(dir: &Path, edit: impl FnOnce(&mut Vec<Vec<String>>)) {
    let path = dir.join("frames.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_owned();
    let mut rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    edit(&mut rows);
    let mut out = header + "\n";
    for r in rows {
        out.push_str(&r.join(","));
        out.push('\n');
    }
    std::fs::write(path, out).unwrap();
}

fn run(dir: &Path, out: &Path, name: &str, extra: &[&str]) -> RunOutputs {
    let mut args = vec!["--frames", dir.to_str().unwrap()];
    args.extend_from_slice(extra);
    run_with_outputs(out, name, &args)
}

/// Every output has a row / frame for each frame the input listed, and the recording decoded.
fn assert_complete(r: &RunOutputs, frames: usize) {
    assert_eq!(r.metrics.frames(), (0..frames).collect::<Vec<_>>());
    assert_eq!(r.rrd.frames, (0..frames as i64).collect());
    assert!(r.mesh.0 > 0 && r.mesh.1 > 0, "an empty mesh: {:?}", r.mesh);
    assert!(r.rrd.mesh_triangles > 0);
}

fn features(r: &RunOutputs, k: usize) -> f64 {
    r.metrics.frame(k)["features"]
}

#[test]
fn unreadable_truncated_zero_byte_and_missing_images() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "s");
    std::fs::write(frame_path(&dir, 5), b"").unwrap();
    let bytes = std::fs::read(frame_path(&dir, 12)).unwrap();
    std::fs::write(frame_path(&dir, 12), &bytes[..bytes.len() * 6 / 10]).unwrap();
    std::fs::write(frame_path(&dir, 20), b"P5 this is not an image").unwrap();
    std::fs::remove_file(frame_path(&dir, 28)).unwrap();
    let r = run(&dir, tmp.path(), "bad", &[]);
    assert_warned(
        &r,
        &["frame 5:", "frame_00005.pgm", "empty (0 bytes)", "skipped"],
    );
    assert_warned(&r, &["frame 12:", "frame_00012.pgm", "cannot decode"]);
    assert_warned(&r, &["frame 20:", "frame_00020.pgm", "cannot decode"]);
    assert_warned(&r, &["frame 28:", "frame_00028.pgm", "cannot read"]);
    assert_complete(&r, FRAMES);
    for k in [5, 12, 20, 28] {
        // A skipped frame measured nothing: its fields are empty, not 0; the totals carry on.
        assert!(features(&r, k).is_nan(), "frame {k}");
        assert_eq!(r.metrics.status_of(k), "skipped: unreadable", "frame {k}");
        let total = |k: usize| r.metrics.frame(k)["cumulative_volume_m3"];
        assert!(total(k) >= total(k - 1), "frame {k}: the total carries on");
        // Measured again: at least its row's two ends.
        assert!(
            features(&r, k + 1) >= 2.0,
            "frame {} after the fault",
            k + 1
        );
        assert_eq!(r.metrics.status_of(k + 1), "ok");
    }
    // The belt still moved under the skipped frames: z keeps its 100 mm steps.
    let z = r.metrics.col("z_mm");
    assert!(
        (z[FRAMES - 1] - 100.0 * (FRAMES - 1) as f64).abs() < 0.1,
        "{z:?}"
    );
}

#[test]
fn an_image_of_another_size_or_format() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "s");
    let clean = run(&dir, tmp.path(), "clean", &[]);
    // Frame 7: a 640×480 image. Frame 15: the same picture as an RGB PNG (gray g as (g, g, g), whose
    // BT.601 gray is g again, so its features must be the clean frame's).
    flowtwin_io::frames::save_frame(
        &frame_path(&dir, 7),
        &flowtwin_core::frame::Frame::Gray(::image::GrayImage::from_pixel(
            640,
            480,
            ::image::Luma([20]),
        )),
    )
    .unwrap();
    let gray = image::open(frame_path(&dir, 15)).unwrap().to_luma8();
    let rgb = image::RgbImage::from_fn(gray.width(), gray.height(), |x, y| {
        let g = gray.get_pixel(x, y)[0];
        image::Rgb([g, g, g])
    });
    rgb.save(dir.join("frame_00015.png")).unwrap();
    std::fs::remove_file(frame_path(&dir, 15)).unwrap();
    edit_csv(&dir, |rows| rows[15][0] = "frame_00015.png".into());
    let r = run(&dir, tmp.path(), "mixed", &[]);
    assert_warned(
        &r,
        &[
            "frame 7:",
            "640x480, the sequence's frames are 1280x720",
            "skipped",
        ],
    );
    assert_warned(
        &r,
        &[
            "frame 15:",
            "1280x720 RGB PNG, the sequence's frames are 1280x720 gray PNM",
            "processed",
        ],
    );
    assert_complete(&r, FRAMES);
    assert!(features(&r, 7).is_nan());
    assert_eq!(r.metrics.status_of(7), "skipped: other size");
    assert_eq!(r.metrics.status_of(15), "ok", "another layout is processed");
    let lines = |r: &RunOutputs, k: usize| -> Vec<String> {
        r.features_csv
            .lines()
            .filter(|l| l.split(',').next() == Some(&k.to_string()))
            .map(str::to_owned)
            .collect()
    };
    assert!(!lines(&clean, 15).is_empty());
    assert_eq!(lines(&r, 15), lines(&clean, 15), "frame 15 as RGB PNG");
    assert_eq!(
        lines(&r, 8),
        lines(&clean, 8),
        "the frame after the odd size"
    );
}

#[test]
fn frames_csv_rows_with_missing_or_non_numeric_fields() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "s");
    edit_csv(&dir, |rows| {
        rows[3][1] = String::new();
        rows[9][1] = "12:00:01".into();
        rows[14].truncate(2);
        rows[21][2] = "fast".into();
    });
    let r = run(&dir, tmp.path(), "rows", &[]);
    // Lines count from the header (line 1): frame k is on line k + 2.
    assert_warned(
        &r,
        &["frames.csv:5: row skipped", "missing field `timestamp_s`"],
    );
    assert_warned(&r, &["frames.csv:11: row skipped", "`12:00:01`"]);
    assert_warned(
        &r,
        &[
            "frames.csv:16: row skipped",
            "missing field `belt_speed_m_s`",
        ],
    );
    assert_warned(&r, &["frames.csv:23: row skipped", "`fast`"]);
    // The other 36 frames are processed, each skipped row seen as one frame missing in time.
    assert_complete(&r, FRAMES - 4);
    // (A gap is judged once four intervals are known: the first skipped row is too early.)
    assert_warned(&r, &["frame 8: a gap of 0.0333 s", "about 1 frame missing"]);
    assert_warned(&r, &["frame 12: a gap of 0.0333 s"]);
    assert!(r.metrics.col("features")[30..].iter().all(|f| *f > 5.0));
}

#[test]
fn timestamps_that_repeat_go_backwards_or_leave_a_gap() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "s");
    edit_csv(&dir, |rows| {
        rows[10][1] = rows[9][1].clone();
        rows[20][1] = rows[18][1].clone();
        rows.drain(30..33);
    });
    let r = run(&dir, tmp.path(), "time", &[]);
    assert_complete(&r, FRAMES - 3);
    let z = r.metrics.col("z_mm");
    let tri = r.metrics.col("triangles");
    assert_warned(&r, &["frame 10: timestamp", "repeats the previous frame's"]);
    assert_eq!(z[10], z[9]);
    assert_eq!(tri[10], 0.0);
    assert_warned(
        &r,
        &[
            "frame 20: timestamp",
            "0.016667 s before the previous frame's",
            "no rows",
        ],
    );
    assert_eq!((z[20], tri[20]), (z[19], 0.0));
    // Frame 21 comes two intervals after frame 19, the last one accepted: no gap, 200 mm on.
    assert!((z[21] - z[19] - 200.0).abs() < 0.1, "{z:?}");
    assert!(tri[21] > 0.0);
    // Frames 30–32 are missing: record 30 is frame 33, 400 mm on.
    assert_warned(
        &r,
        &[
            "frame 30: a gap of 0.0667 s",
            "4.0 frame intervals",
            "about 3 frames missing",
        ],
    );
    assert!((z[30] - z[29] - 400.0).abs() < 0.1, "{z:?}");
    // 400 mm is more than --max-span (250 mm): the surface leaves a hole there and goes on after it.
    assert_warned(
        &r,
        &[
            "frame 30: 400 mm of belt since the last meshed row",
            "the surface leaves a hole there",
        ],
    );
    assert!(tri[30] == 0.0 && tri[31] > 0.0, "{tri:?}");
    assert!(!r.stderr.contains("frame 21: a gap"), "{}", r.stderr);
    assert_eq!(r.metrics.status_of(10), "rejected: repeated timestamp");
    assert_eq!(r.metrics.status_of(20), "rejected: back in time");
    assert_eq!(r.metrics.status_of(21), "ok");
    // Nothing else was called a fault.
    assert_eq!(warnings(&r.stderr).len(), 4, "{}", r.stderr);
}

#[test]
fn zero_speed_adds_nothing_and_negative_speed_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "s");
    let belt = tmp.path().join("belt.toml");
    let out = flowtwin(&[
        "tare",
        "--preset",
        "empty-belt",
        "--frames",
        "20",
        "--out",
        belt.to_str().unwrap(),
        "-q",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    edit_csv(&dir, |rows| {
        for r in &mut rows[10..20] {
            r[2] = "0.000000".into();
        }
        for r in &mut rows[25..28] {
            r[2] = "-1.500000".into();
        }
    });
    let r = run(
        &dir,
        tmp.path(),
        "speed",
        &["--belt", belt.to_str().unwrap()],
    );
    assert_complete(&r, FRAMES);
    let (z, tri, vol) = (
        r.metrics.col("z_mm"),
        r.metrics.col("triangles"),
        r.metrics.col("cumulative_volume_m3"),
    );
    assert_warned(
        &r,
        &["frame 10: the belt stands still", "no rows and no volume"],
    );
    assert_warned(&r, &["frames 10–19: 10 frames had the belt standing still"]);
    for k in 10..20 {
        assert_eq!((z[k], tri[k], vol[k]), (z[9], 0.0, vol[9]), "frame {k}");
    }
    // The load comes during the stop (the bed starts at frame 11): it is measured once the belt moves.
    assert!(
        vol[39] > vol[20] && vol[20] > vol[19],
        "the load after the stop was measured: {vol:?}"
    );
    assert_eq!(r.metrics.status_of(10), "stopped");
    assert_eq!(r.metrics.status_of(25), "rejected: negative speed");
    assert_warned(
        &r,
        &["frame 25: negative belt speed -1.5 m/s", "no rows added"],
    );
    assert_warned(&r, &["frames 25–27: 3 frames had a negative belt speed"]);
    for k in 25..28 {
        assert_eq!((z[k], tri[k], vol[k]), (z[24], 0.0, vol[24]), "frame {k}");
    }
    // Frame 28 is four intervals after frame 24, 400 mm of belt at 6 m/s: more than --max-span, so the
    // surface leaves a hole and goes on from frame 29; the volume goes on at once.
    assert_warned(&r, &["frame 28: 400 mm of belt since the last meshed row"]);
    assert!(z[28] > z[24] && tri[28] == 0.0 && tri[29] > 0.0 && vol[39] > vol[28]);
}

/// A frame with `n` bright 6×4 specks well above the laser line (rows 200–260 of the frame; the
/// loaded line lies below row 420).
fn dusty(frame: &Path, n: usize) {
    let mut img = image::open(frame).unwrap().to_luma8();
    for i in 0..n {
        let (u0, v0) = (330 + 50 * i as u32, 200 + (i as u32 * 17) % 60);
        for v in v0..v0 + 4 {
            for u in u0..u0 + 6 {
                img.put_pixel(u, v, image::Luma([250]));
            }
        }
    }
    img.save(frame).unwrap();
}

#[test]
fn no_laser_line_a_saturated_and_a_dusty_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "s");
    let save = |k: usize, v: u8| {
        image::GrayImage::from_pixel(1280, 720, image::Luma([v]))
            .save(frame_path(&dir, k))
            .unwrap()
    };
    for k in 5..10 {
        save(k, 12); // the laser is off
    }
    save(15, 255); // overexposed
    save(17, 248); // nearly so: the background leaves no room for a line
    dusty(&frame_path(&dir, 22), 12);
    let r = run(&dir, tmp.path(), "content", &[]);
    assert_complete(&r, FRAMES);
    for k in 5..8 {
        assert_warned(&r, &[&format!("frame {k}: no laser line found")]);
    }
    assert_warned(&r, &["frame 8: the same again"]);
    assert!(!r.stderr.contains("frame 9: no laser line"), "{}", r.stderr);
    assert_warned(&r, &["frames 5–9: 5 frames showed no laser line (no rows)"]);
    assert_warned(
        &r,
        &[
            "frame 15: saturated: the background is at gray 255",
            "no row",
        ],
    );
    assert_warned(
        &r,
        &[
            "frame 17: saturated: the background is at gray 248 (a laser line needs room above it)",
            "no row",
        ],
    );
    assert_warned(
        &r,
        &["frame 22: dusty: ", "bright specks above the laser line"],
    );
    for k in [5, 9, 15, 17] {
        assert_eq!(
            (features(&r, k), r.metrics.frame(k)["triangles"]),
            (0.0, 0.0)
        );
    }
    assert_eq!(r.metrics.status_of(5), "no-line");
    assert_eq!(r.metrics.status_of(15), "saturated");
    assert_eq!(r.metrics.status_of(17), "saturated");
    assert_eq!(r.metrics.status_of(22), "ok", "a dusty frame is measured");
    for k in [10, 16, 23, 39] {
        assert!(features(&r, k) >= 2.0, "frame {k}");
    }
    // The dusty frame is processed (its specks are in its line).
    assert!(features(&r, 22) >= 2.0);
}

/// An endless camera stand-in: ffmpeg's `lavfi` source drawing a flat laser line at 60 frames/s
/// (`--video` with the simulator's calibration), so a run lasts until it is stopped.
fn endless_camera(tmp: &Path) -> Vec<String> {
    let sim = tmp.join("sim");
    simulate(&sim, "high-speed", 1, "pgm");
    [
        "--video",
        "color=c=black:s=1280x720:r=60,drawbox=x=0:y=480:w=1280:h=6:color=white:t=fill",
        "--video-format",
        "lavfi",
        "--video-size",
        "1280x720",
        "--fps",
        "60",
        "--speed",
        "2",
        "--calib",
        sim.join("calibration.toml").to_str().unwrap(),
    ]
    .map(str::to_owned)
    .to_vec()
}

/// Waits until `child`'s metrics file holds frames (it fills in 8 KB blocks); a child that ends first
/// (no ffmpeg, a bad argument) fails the test at once with its own message.
fn wait_for_frames(child: &mut std::process::Child, metrics: &Path) {
    let t = Instant::now();
    // Until the run ends, the file is written beside its path.
    let writing = flowtwin_io::output::temp_path(metrics);
    while std::fs::metadata(&writing).map_or(0, |m| m.len()) < 20_000 {
        if let Some(status) = child.try_wait().expect("the child's status") {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            panic!("flowtwin ended ({status}) before frames were flowing: {err}");
        }
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "no frames after 2 minutes"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn ctrl_c_leaves_complete_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let p = |n: &str| tmp.path().join(n);
    let (rrd, metrics, mesh) = (p("c.rrd"), p("c.csv"), p("c.ply"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(["run", "--workers", "2", "-q"])
        .args(endless_camera(tmp.path()))
        .args([
            "--save",
            rrd.to_str().unwrap(),
            "--metrics",
            metrics.to_str().unwrap(),
        ])
        .args(["--export-mesh", mesh.to_str().unwrap()])
        // The recording's mesh as meshed (every row), to compare with the exported surface.
        .args(["--mesh-detail", "full"])
        .stderr(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn_guarded()
        .expect("flowtwin starts");
    // Wait until frames are flowing (the metrics file fills in 8 KB blocks), then press Ctrl-C.
    wait_for_frames(&mut child, &metrics);
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "still running a minute after Ctrl-C"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    // The outputs are finished, and the exit status says Ctrl-C stopped the run (128 + SIGINT).
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("(stopped early)"));
    let m = Metrics::read(&metrics);
    let n = m.rows.len();
    assert!(n > 50, "{n} frames");
    assert!(err.contains(&format!("SIGINT after {n} frames")), "{err}");
    assert!(crate::support::rrd::has_footer(&rrd));
    for f in [&rrd, &metrics, &mesh] {
        assert!(
            !flowtwin_io::output::temp_path(f).exists(),
            "{f:?} left its temporary file"
        );
    }
    let d = crate::support::rrd::read(&rrd);
    assert_eq!(d.frames, (0..n as i64).collect());
    assert!(d.log_contains(&format!("SIGINT after {n} frames")));
    assert_eq!(m.frames(), (0..n).collect::<Vec<_>>());
    let (v, f) = ply_counts(&mesh);
    assert!(v > 0 && f > 0);
    assert_eq!(
        f as u64, d.mesh_triangles,
        "the mesh file and the recording agree"
    );
}

/// Not a test: a Rerun gRPC server in a process of its own, for the test below to kill.
#[test]
#[ignore = "helper process for live_viewer_going_away_mid_stream"]
fn grpc_server_process() {
    let Ok(port) = std::env::var("FLOWTWIN_TEST_GRPC_PORT") else {
        return;
    };
    let port: u16 = port.parse().expect("a port");
    let _server = rerun::grpc_server::GrpcServerSink::new(
        "127.0.0.1",
        port,
        rerun::ServerOptions {
            memory_limit: rerun::MemoryLimit::from_bytes(64 << 20),
            ..Default::default()
        },
    )
    .expect("serves");
    std::thread::sleep(Duration::from_secs(300));
}

#[test]
fn live_viewer_going_away_mid_stream() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let mut server = Command::new(std::env::current_exe().unwrap())
        .args([
            "faults::grpc_server_process",
            "--exact",
            "--ignored",
            "--nocapture",
        ])
        .env("FLOWTWIN_TEST_GRPC_PORT", port.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn_guarded()
        .expect("server process");
    let t = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the server did not come up"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let tmp = tempfile::tempdir().unwrap();
    let (rrd, metrics) = (tmp.path().join("l.rrd"), tmp.path().join("l.csv"));
    let mut run = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(["run", "--frames", "1500", "--workers", "2", "-q"])
        .args(endless_camera(tmp.path()))
        .args(["--connect", &format!("127.0.0.1:{port}")])
        .args([
            "--save",
            rrd.to_str().unwrap(),
            "--metrics",
            metrics.to_str().unwrap(),
        ])
        .stderr(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn_guarded()
        .expect("flowtwin starts");
    // Kill the viewer once frames are flowing.
    wait_for_frames(&mut run, &metrics);
    server.kill().unwrap();
    server.wait().unwrap();
    let t = Instant::now();
    while run.try_wait().unwrap().is_none() {
        assert!(
            t.elapsed() < Duration::from_secs(180),
            "the run hangs after the viewer went away"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = run.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let told = format!("live viewer at {url} went away");
    assert!(err.contains(&told), "{err}");
    assert!(err.contains(&format!("the recording to {} goes on", rrd.display())));
    let d = crate::support::rrd::read(&rrd);
    assert_eq!(d.frames, (0..1500).collect(), "every frame is in the file");
    assert!(d.log_contains(&told), "{:?}", d.log);
    assert_eq!(Metrics::read(&metrics).rows.len(), 1500);
}

/// `--max-span` below the belt's travel between frames (100 mm here): every row is a hole. That is
/// said three times at most (the first hole, then once as a likely setting), the run goes on, and the
/// volume is still measured.
#[test]
fn a_max_span_below_the_frame_spacing_is_reported_once_not_every_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "span");
    let belt = tmp.path().join("belt.toml");
    let tare = flowtwin(&[
        "tare",
        "--preset",
        "empty-belt",
        "--out",
        belt.to_str().unwrap(),
        "-q",
    ]);
    assert!(tare.status.success(), "{}", stderr(&tare));
    let out = flowtwin(&[
        "run",
        "--frames",
        dir.to_str().unwrap(),
        "--belt",
        belt.to_str().unwrap(),
        "--max-span",
        "50",
        "--metrics",
        tmp.path().join("m.csv").to_str().unwrap(),
        // No recording: it would land in the checkout's recordings/.
        "--no-save",
        "-q",
    ]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    let holes: Vec<&str> = warnings(&err)
        .into_iter()
        .filter(|w| w.contains("--max-span 50 mm"))
        .collect();
    assert_eq!(holes.len(), 2, "{err}");
    assert!(
        holes[0].starts_with("frame 1: 100 mm of belt since the last meshed row"),
        "{err}"
    );
    assert!(
        holes[1].contains("3 rows in a row") && holes[1].contains("raise --max-span"),
        "{err}"
    );
    let m = Metrics::read(&tmp.path().join("m.csv"));
    assert!(m.col("triangles").iter().all(|t| *t == 0.0));
    assert!(m.col("cumulative_volume_m3").last().copied().unwrap_or(0.0) > 0.0);
}
