//! A hostile user against the release binary: each test is one way a run used to lose or corrupt
//! something, or to accept what it should refuse (inputs that hang or flood the run, clocks that
//! jump, paths that leave the sequence, a server listening beyond this machine), and checks what
//! happens now. The outputs' side (colliding, half-written, on a full disk, into closed pipes) is in
//! `hostile_outputs`; both use the helpers here.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use crate::support::child::{Guarded, SpawnGuarded};
use std::time::{Duration, Instant};

use crate::support::runs::{Metrics, flowtwin, simulate, stderr};
use flowtwin_io::output::temp_path;

pub(crate) const FRAMES: usize = 30;

/// A high-speed scene of gray PGM frames in `root/name`.
pub(crate) fn scene(root: &Path, name: &str) -> PathBuf {
    let dir = root.join(name);
    simulate(&dir, "high-speed", FRAMES, "pgm");
    dir
}

pub(crate) fn s(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 path")
}

/// `flowtwin run --frames DIR --no-save --metrics M EXTRA -q`.
pub(crate) fn run_into(dir: &Path, metrics: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "run",
        "--frames",
        s(dir),
        "--no-save",
        "--metrics",
        s(metrics),
    ];
    args.extend_from_slice(extra);
    args.push("-q");
    flowtwin(&args)
}

/// A run of a simulated preset that lasts a few seconds (played at its capture rate).
pub(crate) fn long_run(extra: &[&str]) -> Guarded {
    spawn_run("1200", &[&["--realtime", "-q"], extra].concat())
}

/// `flowtwin run --preset high-speed --frames FRAMES` with `extra`, its output piped.
pub(crate) fn spawn_run(frames: &str, extra: &[&str]) -> Guarded {
    Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(["run", "--preset", "high-speed", "--frames", frames])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("flowtwin starts")
}

/// Waits for `child` to end; kills it and gives `None` when it is still running after `limit`.
pub(crate) fn wait_within(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let t = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("status") {
            return Some(status);
        }
        if t.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits until `file` (being written beside its path) has grown, or the child ended.
pub(crate) fn wait_for_bytes(child: &mut Child, file: &Path, bytes: u64) {
    let t = Instant::now();
    let writing = temp_path(file);
    while std::fs::metadata(&writing).map_or(0, |m| m.len()) < bytes {
        if let Some(status) = child.try_wait().expect("status") {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = e.read_to_string(&mut err);
            }
            panic!("flowtwin ended ({status}) too early: {err}");
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "no output after a minute"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub(crate) fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(ok.success());
}

pub(crate) fn finish(child: Guarded) -> (Option<i32>, String) {
    let out = child.wait_with_output().expect("waits");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Runs `cmd` to its end like `Command::output`, but kills it and fails the test when it is not done
/// within `limit`: a run that hangs fails here rather than stalling the whole test suite.
pub(crate) fn output_within(
    mut cmd: Command,
    limit: Duration,
) -> std::io::Result<std::process::Output> {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()?;
    // Read both pipes while waiting, so a chatty child cannot block on a full pipe.
    let pipe = |r: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            if let Some(mut r) = r {
                let _ = r.read_to_end(&mut buf);
            }
            buf
        })
    };
    let out = pipe(child.stdout.take().map(|p| Box::new(p) as _));
    let err = pipe(child.stderr.take().map(|p| Box::new(p) as _));
    let Some(status) = wait_within(&mut child, limit) else {
        let err = err.join().unwrap_or_default();
        panic!(
            "still running after {limit:?}, killed: {}",
            String::from_utf8_lossy(&err)
        );
    };
    Ok(std::process::Output {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
    })
}

/// Row 4: a run in which no frame could be used fails, with a summary saying why.
#[test]
fn a_run_where_no_frame_decodes_fails() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "seq");
    for k in 0..FRAMES {
        std::fs::write(dir.join(format!("frame_{k:05}.pgm")), b"GIF89a not a frame").unwrap();
    }
    let out = flowtwin(&["run", "--frames", s(&dir), "--no-save", "-q"]);
    let err = stderr(&out);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains(&format!("none of the {FRAMES} frames could be used")),
        "{err}"
    );
}

/// CRC-32 as PNG chunks carry it.
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A PNG of a few dozen bytes whose header claims `w × h` pixels (its data would take gigabytes).
fn huge_png_header(w: u32, h: u32) -> Vec<u8> {
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 0, 0, 0, 0]);
    png.extend(13u32.to_be_bytes());
    png.extend(&ihdr);
    png.extend(crc32(&ihdr).to_be_bytes());
    for empty in [b"IDAT", b"IEND"] {
        png.extend(0u32.to_be_bytes());
        png.extend(empty);
        png.extend(crc32(empty).to_be_bytes());
    }
    png
}

/// Row 5: one odd image at the start does not decide the sequence's size; an image claiming 20000²
/// pixels is refused from its header.
#[test]
fn an_odd_first_frame_does_not_decide_the_sequence_size() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "seq");
    std::fs::write(dir.join("frame_00000.pgm"), huge_png_header(20000, 20000)).unwrap();
    let m = tmp.path().join("m.csv");
    let out = run_into(&dir, &m, &[]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("larger than the 16384x16384"), "{err}");
    let metrics = Metrics::read(&m);
    assert_eq!(metrics.status_of(0), "skipped: unreadable");
    assert!(
        (1..FRAMES).all(|k| metrics.status_of(k) == "ok"),
        "{:?}",
        metrics.status
    );
}

/// Rewrites a column of `frames.csv`.
fn set_field(dir: &Path, row: usize, col: usize, value: &str) {
    let path = dir.join("frames.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut fields: Vec<String> = lines[row + 1].split(',').map(str::to_owned).collect();
    fields[col] = value.to_owned();
    lines[row + 1] = fields.join(",");
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

/// Rows 6 and 17: one absurd timestamp is refused and the time goes on; no absurd number is written.
#[test]
fn one_absurd_timestamp_does_not_stop_the_time() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "seq");
    set_field(&dir, 10, 1, "1e300");
    let m = tmp.path().join("m.csv");
    let out = run_into(&dir, &m, &[]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    let metrics = Metrics::read(&m);
    assert!(
        metrics.status_of(10).starts_with("rejected"),
        "{}",
        metrics.status_of(10)
    );
    for k in 11..FRAMES {
        assert_eq!(metrics.status_of(k), "ok", "frame {k}");
    }
    let z = metrics.col("z_mm");
    assert!(
        (z[FRAMES - 1] - 100.0 * (FRAMES - 1) as f64).abs() < 0.5,
        "{z:?}"
    );
    let text = std::fs::read_to_string(&m).unwrap();
    assert!(
        text.lines().all(|l| l.len() < 200),
        "an absurd number was written"
    );
    // `--fps 1e308` is refused.
    let out = flowtwin(&["run", "--frames", s(&dir), "--fps", "1e308", "--speed", "1"]);
    assert!(!out.status.success() && stderr(&out).contains("--fps 1e308"));
}

/// Row 7: a skipped frame's measurement fields are empty, the cumulative volume carries on.
#[test]
fn a_skipped_frames_metrics_are_empty_not_zero() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "seq");
    std::fs::write(dir.join("frame_00012.pgm"), b"").unwrap();
    let m = tmp.path().join("m.csv");
    let out = run_into(&dir, &m, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = std::fs::read_to_string(&m).unwrap();
    let row: Vec<&str> = text.lines().nth(13).unwrap().split(',').collect();
    assert_eq!(row[0], "12");
    assert!(row[3..9].iter().all(|f| f.is_empty()), "{row:?}");
    assert!(!row[9].is_empty(), "the cumulative volume carries on");
    assert_eq!(row[12], "skipped: unreadable");
}

/// The local address (hex, as /proc/net/tcp has it) of the socket listening on `port`.
fn listening_on(port: u16) -> Option<String> {
    let table = std::fs::read_to_string("/proc/net/tcp").ok()?;
    table.lines().skip(1).find_map(|l| {
        let f: Vec<&str> = l.split_whitespace().collect();
        let (addr, p) = f.get(1)?.split_once(':')?;
        (u16::from_str_radix(p, 16).ok()? == port && f.get(3) == Some(&"0A"))
            .then(|| addr.to_owned())
    })
}

/// Row 8: `--serve` listens on this machine only unless told otherwise, and prints what it binds.
#[test]
fn serve_binds_this_machine_only() {
    let port = crate::support::net::free_port();
    let mut child = spawn_run(
        "600",
        &[
            "--realtime",
            "--no-save",
            "--serve",
            "--serve-port",
            &port.to_string(),
            "-q",
        ],
    );
    let t = Instant::now();
    let addr = loop {
        if let Some(a) = listening_on(port) {
            break a;
        }
        assert!(child.try_wait().unwrap().is_none(), "flowtwin ended");
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "nothing listens on {port}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    signal(&child, "-INT");
    let (_, err) = finish(child);
    assert_eq!(addr, "0100007F", "bound to 127.0.0.1");
    assert!(
        err.contains(&format!("live at rerun+http://127.0.0.1:{port}/proxy")),
        "{err}"
    );
}

/// Row 9: a frame that is a device, a FIFO, a huge file or an image of absurd size is refused before
/// it is read or decoded; the run goes on.
#[test]
fn devices_fifos_and_huge_files_are_not_read() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "seq");
    let path = |k: usize| dir.join(format!("frame_{k:05}.pgm"));
    std::fs::remove_file(path(3)).unwrap();
    std::os::unix::fs::symlink("/dev/zero", path(3)).unwrap();
    std::fs::remove_file(path(5)).unwrap();
    let fifo = Command::new("mkfifo")
        .arg(path(5))
        .status()
        .expect("mkfifo");
    assert!(fifo.success());
    std::fs::File::create(path(7))
        .unwrap()
        .set_len(3 << 30)
        .unwrap();
    std::fs::write(path(9), huge_png_header(20000, 20000)).unwrap();
    let m = tmp.path().join("m.csv");
    let t = Instant::now();
    let out = run_into(&dir, &m, &[]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        t.elapsed() < Duration::from_secs(30),
        "took {:?}",
        t.elapsed()
    );
    assert!(err.contains("frame_00003.pgm: not a regular file"), "{err}");
    assert!(err.contains("frame_00005.pgm: not a regular file"), "{err}");
    assert!(
        err.contains("frame_00007.pgm: 3221225472 bytes, more than"),
        "{err}"
    );
    assert!(
        err.contains("frame_00009.pgm") && err.contains("larger than the 16384x16384"),
        "{err}"
    );
    let metrics = Metrics::read(&m);
    for k in [3, 5, 7, 9] {
        assert_eq!(metrics.status_of(k), "skipped: unreadable", "frame {k}");
    }
    assert_eq!(metrics.status_of(10), "ok");
}

/// Row 11: a belt profile narrower than the ROI and a tare of a loaded belt are warned about.
#[test]
fn narrow_belt_profiles_and_loaded_tares_are_warned_about() {
    let tmp = tempfile::tempdir().unwrap();
    let narrow = tmp.path().join("narrow.toml");
    std::fs::write(
        &narrow,
        "x_mm = [-200.0, 0.0, 200.0]\ny_mm = [0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let out = flowtwin(&[
        "run",
        "--preset",
        "high-speed",
        "--frames",
        "40",
        "--belt",
        s(&narrow),
        "--no-save",
        "-q",
    ]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("narrow.toml covers x -200 … 200 mm, but the line reaches"),
        "{err}"
    );
    let loaded = tmp.path().join("loaded.toml");
    let out = flowtwin(&[
        "tare",
        "--preset",
        "high-speed",
        "--frames",
        "60",
        "--out",
        s(&loaded),
        "-q",
    ]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("the belt does not look empty"), "{err}");
    let empty = tmp.path().join("empty.toml");
    let out = flowtwin(&["tare", "--preset", "empty-belt", "--out", s(&empty), "-q"]);
    assert!(
        !stderr(&out).contains("does not look empty"),
        "{}",
        stderr(&out)
    );
}

/// Row 15: `frames.csv` cannot make a run read files outside its directory, unless asked to.
#[test]
fn frames_csv_paths_stay_inside_the_sequence() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "seq");
    let outside = tmp.path().join("elsewhere.pgm");
    std::fs::rename(dir.join("frame_00004.pgm"), &outside).unwrap();
    set_field(&dir, 4, 0, "../elsewhere.pgm");
    set_field(&dir, 6, 0, "/etc/hostname");
    let m = tmp.path().join("m.csv");
    let out = run_into(&dir, &m, &[]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("`../elsewhere.pgm` is a path out of the sequence directory"),
        "{err}"
    );
    assert!(err.contains("`/etc/hostname` is an absolute path"), "{err}");
    assert_eq!(Metrics::read(&m).rows.len(), FRAMES - 2);
    let out = run_into(&dir, &m, &["--allow-outside-paths"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let metrics = Metrics::read(&m);
    assert_eq!(metrics.rows.len(), FRAMES);
    assert_eq!(metrics.status_of(4), "ok", "read from outside when allowed");
}

/// Row 16: a byte-order mark and quoted fields are read as a spreadsheet writes them.
#[test]
fn a_bom_and_quoted_fields_are_read() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = scene(tmp.path(), "seq");
    let path = dir.join("frames.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let quoted: Vec<String> = text
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            format!("\"{}\",{},\"{}\"", f[0], f[1], f[2])
        })
        .collect();
    std::fs::write(&path, format!("\u{feff}{}\n", quoted.join("\n"))).unwrap();
    let m = tmp.path().join("m.csv");
    let out = run_into(&dir, &m, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let metrics = Metrics::read(&m);
    assert_eq!(metrics.rows.len(), FRAMES);
    assert!(metrics.status.iter().all(|s| s == "ok"));
    // The calibration points too.
    let points = tmp.path().join("points.csv");
    let mut rows = String::from("\u{feff}\"u\",\"v\",\"x_mm\",\"y_mm\"\n");
    for (u, v) in [
        (100.0, 100.0),
        (1100.0, 120.0),
        (1080.0, 600.0),
        (140.0, 580.0),
        (600.0, 350.0),
    ] {
        let (x, y) = (0.8 * u - 500.0, 400.0 - 0.9 * v);
        rows.push_str(&format!("{u},{v},{x},{y}\n"));
    }
    std::fs::write(&points, rows).unwrap();
    let cal = tmp.path().join("cal.toml");
    let out = flowtwin(&["calibrate", "--points", s(&points), "--out", s(&cal)]);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// Row 18: `calibrate` refuses a fit far from its own points and says how far, in mm and px.
#[test]
fn a_bad_calibration_fit_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let points = tmp.path().join("points.csv");
    let mut rows = String::from("u,v,x_mm,y_mm\n");
    for (i, (u, v)) in [
        (100.0, 100.0),
        (1100.0, 120.0),
        (1080.0, 600.0),
        (140.0, 580.0),
        (600.0, 350.0),
        (300.0, 200.0),
    ]
    .into_iter()
    .enumerate()
    {
        let (mut x, y) = (0.8 * u - 500.0, 400.0 - 0.9 * v);
        if i == 4 {
            x += 3000.0; // a mistyped point
        }
        rows.push_str(&format!("{u},{v},{x},{y}\n"));
    }
    std::fs::write(&points, rows).unwrap();
    let cal = tmp.path().join("cal.toml");
    let out = flowtwin(&["calibrate", "--points", s(&points), "--out", s(&cal)]);
    let err = stderr(&out);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("mm RMS") && err.contains(" px;") && err.contains("--max-rms 5 mm"),
        "{err}"
    );
    assert!(!cal.exists(), "nothing written");
}

/// Row 19: over a long stretch of empty belt the volume does not creep up.
#[test]
fn the_volume_does_not_creep_over_an_empty_belt() {
    let tmp = tempfile::tempdir().unwrap();
    let m = tmp.path().join("m.csv");
    // 2400 frames at 1.2 m/s: 48 m of empty belt, tared on another recording of it.
    let out = flowtwin(&[
        "run",
        "--preset",
        "empty-belt",
        "--frames",
        "2400",
        "--no-save",
        "--metrics",
        s(&m),
        "-q",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v = Metrics::read(&m).col("cumulative_volume_m3");
    let last = v.last().copied().unwrap_or(f64::NAN);
    // An 800 mm belt over 48 m: a creep of 1 mm² per frame's cross-section would read 4.8e-5 m³.
    assert!(last < 1e-5, "the empty belt read {last} m³");
}
