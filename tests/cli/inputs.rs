//! The real inputs end to end: a frame-sequence directory, a directory of images with `--fps` and
//! `--speed`, a video through ffmpeg (made here from simulator frames, losslessly), a belt speed log;
//! and invalid configuration, which stops at start-up with one line.
//!
//! The video tests need `ffmpeg` and `ffprobe` on PATH (`apt-get install -y ffmpeg`; `.ci/run` does it).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::runs::{
    RunOutputs, assert_warned, flowtwin, run_with_outputs, simulate, stderr,
};

const FRAMES: usize = 30;

/// A high-speed scene in gray PGM (the gray values ffmpeg's `gray` pixel format carries unchanged).
fn scene(root: &Path) -> PathBuf {
    let dir = root.join("seq");
    simulate(&dir, "high-speed", FRAMES, "pgm");
    dir
}

/// Encodes the scene's frames losslessly (FFV1, gray) into `root/NAME`.
fn encode(dir: &Path, root: &Path, name: &str, codec: &[&str]) -> PathBuf {
    let video = root.join(name);
    let out = Command::new("ffmpeg")
        .args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-y",
            "-framerate",
            "60",
            "-i",
        ])
        .arg(dir.join("frame_%05d.pgm"))
        .args(codec)
        .arg(&video)
        .output()
        .expect("ffmpeg must be installed for the video tests: apt-get install -y ffmpeg");
    assert!(out.status.success(), "{}", stderr(&out));
    video
}

fn ffv1(dir: &Path, root: &Path) -> PathBuf {
    encode(dir, root, "belt.mkv", &["-c:v", "ffv1", "-pix_fmt", "gray"])
}

/// The columns that do not depend on timing.
const SAME: [&str; 10] = [
    "frame",
    "timestamp_s",
    "z_mm",
    "skeleton_px",
    "features",
    "interpolated",
    "triangles",
    "area_mm2",
    "volume_flow_m3_h",
    "cumulative_volume_m3",
];

/// `flowtwin run` on `video` at 6 m/s with the scene `dir`'s calibration, and `extra` arguments.
fn run_video(root: &Path, name: &str, video: &Path, dir: &Path, extra: &[&str]) -> RunOutputs {
    let calib = dir.join("calibration.toml");
    let mut args = vec![
        "--video",
        video.to_str().unwrap(),
        "--speed",
        "6",
        "--calib",
        calib.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run_with_outputs(root, name, &args)
}

fn assert_same_run(a: &RunOutputs, b: &RunOutputs) {
    assert_eq!(a.metrics.rows.len(), b.metrics.rows.len());
    for (ra, rb) in a.metrics.rows.iter().zip(&b.metrics.rows) {
        for c in SAME {
            assert!((ra[c] - rb[c]).abs() < 1e-9, "{c}: {} vs {}", ra[c], rb[c]);
        }
    }
    assert_eq!(a.features_csv, b.features_csv);
    assert_eq!(a.mesh, b.mesh);
    assert_eq!(a.rrd.frames, b.rrd.frames);
    assert_eq!(a.rrd.mesh_triangles, b.rrd.mesh_triangles);
}

#[test]
fn a_video_gives_the_frame_sequence_run() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path());
    let video = ffv1(&dir, tmp.path());
    let v = run_video(tmp.path(), "video", &video, &dir, &[]);
    // ffprobe's rate is used and said so.
    assert!(
        v.stderr.contains("1280x720 at 60.000 frames/s"),
        "{}",
        v.stderr
    );
    // The same images without frames.csv, at --fps 60 --speed 6: frame k at exactly k/60 s, as the
    // video's; everything but the timings is the same.
    let bare = tmp.path().join("bare");
    std::fs::create_dir(&bare).unwrap();
    for k in 0..FRAMES {
        let name = format!("frame_{k:05}.pgm");
        std::fs::copy(dir.join(&name), bare.join(&name)).unwrap();
    }
    std::fs::copy(dir.join("calibration.toml"), bare.join("calibration.toml")).unwrap();
    let i = run_with_outputs(
        tmp.path(),
        "images",
        &[
            "--frames",
            bare.to_str().unwrap(),
            "--fps",
            "60",
            "--speed",
            "6",
        ],
    );
    assert_same_run(&v, &i);
    // And the documented sequence (frames.csv with timestamps to the microsecond): the same features,
    // z within the rounding of the logged timestamps.
    let s = run_with_outputs(tmp.path(), "seq", &["--frames", dir.to_str().unwrap()]);
    assert_eq!(s.metrics.col("features"), v.metrics.col("features"));
    assert_eq!(s.metrics.col("skeleton_px"), v.metrics.col("skeleton_px"));
    for (a, b) in s.metrics.col("z_mm").iter().zip(v.metrics.col("z_mm")) {
        assert!((a - b).abs() < 0.01, "{a} vs {b}");
    }
    assert!(v.mesh.1 > 0 && v.metrics.col("features").iter().all(|f| *f >= 2.0));
}

/// A video that lost frames 10–12 (they are cut out, the others keep their timestamps): the gap shows
/// as in a frame sequence, from the presentation timestamps ffmpeg reports.
#[test]
fn a_video_with_lost_frames_shows_the_gap() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path());
    let video = encode(
        &dir,
        tmp.path(),
        "lost.mkv",
        &[
            "-vf",
            "select='not(between(n\\,10\\,12))'",
            "-fps_mode",
            "passthrough",
            "-c:v",
            "ffv1",
            "-pix_fmt",
            "gray",
        ],
    );
    let v = run_video(tmp.path(), "lost", &video, &dir, &[]);
    let (t, z) = (v.metrics.col("timestamp_s"), v.metrics.col("z_mm"));
    assert_eq!(t.len(), FRAMES - 3, "{}", v.stderr);
    // Record 10 is frame 13 (the metrics file has timestamps to the microsecond): 4 intervals after record 9, 400 mm of belt at 6 m/s.
    assert!(
        (t[9] - 9.0 / 60.0).abs() < 1e-6 && (t[10] - 13.0 / 60.0).abs() < 1e-6,
        "{t:?}"
    );
    assert!((z[10] - z[9] - 400.0).abs() < 1e-3, "{z:?}");
    assert_warned(
        &v,
        &["frame 10: a gap of 0.0667 s", "about 3 frames missing"],
    );
    // The other intervals are exact despite Matroska's millisecond timestamps.
    for (k, tk) in t.iter().enumerate().skip(11) {
        assert!((tk - (k + 3) as f64 / 60.0).abs() < 1e-6, "frame {k}: {tk}");
    }
}

#[test]
fn a_png_video_and_a_frame_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path());
    let video = encode(
        &dir,
        tmp.path(),
        "belt.avi",
        &["-c:v", "png", "-pix_fmt", "gray"],
    );
    let r = run_video(tmp.path(), "avi", &video, &dir, &["--frames", "12"]);
    assert_eq!(r.metrics.frames(), (0..12).collect::<Vec<_>>());
    let s = run_with_outputs(tmp.path(), "seq", &["--frames", dir.to_str().unwrap()]);
    assert_eq!(r.metrics.col("features"), s.metrics.col("features")[..12]);
}

#[test]
fn a_speed_log_is_interpolated_to_the_frame_times() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path());
    let video = ffv1(&dir, tmp.path());
    // 3 m/s at 0 s rising to 6 m/s at 0.25 s, then held; a bad row is skipped with a warning.
    let log = tmp.path().join("speed.csv");
    std::fs::write(
        &log,
        "timestamp_s,belt_speed_m_s\n0.0,3.0\n0.1,oops\n0.25,6.0\n",
    )
    .unwrap();
    let calib = dir.join("calibration.toml");
    let r = run_with_outputs(
        tmp.path(),
        "log",
        &[
            "--video",
            video.to_str().unwrap(),
            "--speed-csv",
            log.to_str().unwrap(),
            "--calib",
            calib.to_str().unwrap(),
        ],
    );
    assert_warned(&r, &["speed.csv:3: row skipped", "`oops`"]);
    assert_warned(&r, &["after the last sample of", "6 m/s is held"]);
    // Worked: z_k = z_{k-1} + 1000 v(t_k) / 60 with v(t) = 3 + 12 t up to 0.25 s, 6 after.
    let v = |t: f64| if t <= 0.25 { 3.0 + 12.0 * t } else { 6.0 };
    let mut z = 0.0;
    for (k, got) in r.metrics.col("z_mm").into_iter().enumerate() {
        if k > 0 {
            z += 1000.0 * v(k as f64 / 60.0) / 60.0;
        }
        assert!((got - z).abs() < 1e-3, "frame {k}: {got} vs {z}");
    }
    // The same log overrides the speeds of frames.csv.
    let s = run_with_outputs(
        tmp.path(),
        "seq",
        &[
            "--frames",
            dir.to_str().unwrap(),
            "--speed-csv",
            log.to_str().unwrap(),
        ],
    );
    for (a, b) in s.metrics.col("z_mm").iter().zip(r.metrics.col("z_mm")) {
        assert!((a - b).abs() < 0.01, "{a} vs {b}");
    }
}

#[test]
fn numbered_images_without_a_csv_show_their_gaps() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path());
    std::fs::remove_file(dir.join("frames.csv")).unwrap();
    for k in [12, 13] {
        std::fs::remove_file(dir.join(format!("frame_{k:05}.pgm"))).unwrap();
    }
    let r = run_with_outputs(
        tmp.path(),
        "gap",
        &[
            "--frames",
            dir.to_str().unwrap(),
            "--fps",
            "60",
            "--speed",
            "6",
        ],
    );
    // Frame 14 is the 13th image: 3/60 s after frame 11.
    assert_warned(
        &r,
        &["frame 12: a gap of 0.0500 s", "about 2 frames missing"],
    );
    let z = r.metrics.col("z_mm");
    assert_eq!(z.len(), FRAMES - 2);
    assert!((z[12] - z[11] - 300.0).abs() < 1e-6, "{z:?}");
    assert!((z[FRAMES - 3] - 100.0 * (FRAMES - 1) as f64).abs() < 1e-6);
}

/// One line on stderr, failing, naming all of `needles`.
fn assert_one_line_error(args: &[&str], needles: &[&str]) {
    let out = flowtwin(args);
    let err = stderr(&out);
    assert!(!out.status.success(), "{args:?} succeeded");
    assert_eq!(
        err.trim().lines().count(),
        1,
        "{args:?}: not one line:\n{err}"
    );
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` missing from {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn invalid_configuration_stops_at_start_up_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("seq");
    simulate(&dir, "high-speed", 3, "pgm");
    let d = dir.to_str().unwrap();
    assert_one_line_error(
        &["run", "--preset", "gravel-pit"],
        &["gravel-pit", "low-speed"],
    );
    assert_one_line_error(
        &["run", "--frames", d, "--threshold", "-5"],
        &["--threshold -5", "outside 0–255"],
    );
    assert_one_line_error(
        &["run", "--frames", d, "--threshold", "300"],
        &["--threshold 300", "outside 0–255"],
    );
    assert_one_line_error(&["run", "--frames", d, "--c31", "-1"], &["--c31 -1", "≥ 0"]);
    assert_one_line_error(
        &["run", "--frames", d, "--fps", "0"],
        &["--fps 0", "positive"],
    );
    assert_one_line_error(
        &["run", "--frames", d, "--speed", "-2"],
        &["--speed -2", "from 0 to 50 m/s"],
    );
    // A calibration whose ROI leaves the 1280×720 frames, and a singular one.
    let cal = std::fs::read_to_string(dir.join("calibration.toml")).unwrap();
    let wide = tmp.path().join("wide.toml");
    std::fs::write(&wide, cal.replace("width = 850", "width = 1200")).unwrap();
    assert_one_line_error(
        &["run", "--frames", d, "--calib", wide.to_str().unwrap()],
        &[
            "wide.toml",
            "ROI 1200x500+215+150 lies outside the 1280x720 frames",
        ],
    );
    let singular = tmp.path().join("singular.toml");
    let flat: Vec<String> = cal
        .lines()
        .map(|l| {
            if l.starts_with("image_to_plane") {
                "image_to_plane = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]".into()
            } else {
                l.to_owned()
            }
        })
        .collect();
    std::fs::write(&singular, flat.join("\n")).unwrap();
    assert_one_line_error(
        &["run", "--frames", d, "--calib", singular.to_str().unwrap()],
        &["singular.toml", "singular"],
    );
    // Inputs that cannot work.
    assert_one_line_error(
        &["run", "--preset", "high-speed", "--speed", "2"],
        &["--speed", "recorded input"],
    );
    let cal_path = dir.join("calibration.toml");
    let c = cal_path.to_str().unwrap();
    assert_one_line_error(
        &[
            "run",
            "--video",
            "no-such.mkv",
            "--speed",
            "1",
            "--calib",
            c,
        ],
        &["no-such.mkv", "ffprobe"],
    );
    assert_one_line_error(&["run", "--video", "x.mkv", "--calib", c], &["--speed"]);
    assert_one_line_error(&["run", "--video", "x.mkv", "--speed", "1"], &["--calib"]);
    assert_one_line_error(
        &[
            "run",
            "--video",
            "x.mkv",
            "--speed",
            "1",
            "--calib",
            c,
            "--video-size",
            "12x",
        ],
        &["--video-size 12x", "WIDTHxHEIGHT"],
    );
}

#[test]
fn a_truncated_video_ends_the_stream_with_its_frames_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path());
    let video = ffv1(&dir, tmp.path());
    let bytes = std::fs::read(&video).unwrap();
    let cut = tmp.path().join("cut.mkv");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let r = run_video(tmp.path(), "cut", &cut, &dir, &[]);
    let n = r.metrics.rows.len();
    assert!((5..FRAMES).contains(&n), "{n} frames of the first half");
    // ffmpeg's complaint is passed on (on the console and in the log).
    assert_warned(&r, &["cut.mkv: ffmpeg:"]);
    assert_eq!(r.rrd.frames, (0..n as i64).collect());
    let s = run_with_outputs(tmp.path(), "seq", &["--frames", dir.to_str().unwrap()]);
    assert_eq!(
        r.metrics.col("features")[..n - 1],
        s.metrics.col("features")[..n - 1]
    );
}
