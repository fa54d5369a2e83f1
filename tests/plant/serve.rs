//! `flowtwin serve` against real brokers: the embedded one and Mosquitto (Debian's `mosquitto`, started
//! here on a free port; `.ci/run` installs it). A subscriber (rumqttc) records every message; the
//! tests stop the broker mid-run, `kill -9` the service, and hand it bad site files.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::brokers::{Mosquitto, Subscriber, make_certificates};
use crate::support::child::{Guarded, SpawnGuarded};
use crate::support::net::{free_port, wait_for_port};
use rumqttc::QoS;

pub(crate) fn flowtwin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_flowtwin"))
}

pub(crate) fn site_file(dir: &Path, mqtt: &str, conveyor: &str) -> PathBuf {
    let p = dir.join("site.toml");
    std::fs::write(
        &p,
        format!(
            "[site]\nname = \"test\"\nstate_dir = \"state\"\n\n[mqtt]\n{mqtt}\npublish_every_s = 0.5\n\n\
             [[conveyor]]\nname = \"c1\"\n{conveyor}\n"
        ),
    )
    .expect("site file");
    p
}

pub(crate) fn spawn_serve(site: &Path, duration: Option<f64>) -> Guarded {
    let mut cmd = flowtwin();
    cmd.arg("serve").arg("--config").arg(site);
    if let Some(d) = duration {
        cmd.arg("--duration").arg(d.to_string());
    }
    cmd.stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("flowtwin serve")
}

pub(crate) fn finish(child: Guarded) -> (bool, String, String) {
    let out = child.wait_with_output().expect("serve ends");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The times of the whole periods (not the first and last, shorter ones).
fn times(ms: &[serde_json::Value]) -> Vec<String> {
    ms.iter()
        .filter(|m| m["period_s"].as_f64() == Some(0.5))
        .filter_map(|m| m["time"].as_str().map(str::to_owned))
        .collect()
}

/// The period times from the first to the last one seen, with none missing (0.5 s apart).
fn assert_every_period(ms: &[serde_json::Value]) {
    let mut t: Vec<chrono::DateTime<chrono::Utc>> = times(ms)
        .iter()
        .map(|s| {
            chrono::DateTime::parse_from_rfc3339(s)
                .expect("RFC 3339")
                .with_timezone(&chrono::Utc)
        })
        .collect();
    t.sort();
    t.dedup();
    assert!(t.len() >= 4, "periods: {t:?}");
    for w in t.windows(2) {
        let gap = (w[1] - w[0]).num_milliseconds();
        assert_eq!(
            gap, 500,
            "a period is missing between {} and {}",
            w[0], w[1]
        );
    }
}

#[test]
fn the_embedded_broker_gets_every_period_with_totals_that_add_up() {
    let dir = tempfile::tempdir().expect("tmp");
    let port = free_port();
    let site = site_file(
        dir.path(),
        &format!("listen = \"127.0.0.1:{port}\""),
        "source = \"sim:high-speed@11\"\ndensity_t_m3 = 1.6",
    );
    let serve = spawn_serve(&site, Some(9.0));
    assert!(wait_for_port(port, Duration::from_secs(10)), "no broker");
    let sub = Subscriber::start(port, "t-embedded");
    let (ok, stdout, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    let ms = sub.of("/c1/measurements");
    assert!(ms.len() >= 10, "{} measurements\n{stderr}", ms.len());
    assert_every_period(&ms);
    // Flow and totals agree: each period adds its flow × 0.5 s; mass is volume × 1.6 t/m³.
    let mut prev: Option<&serde_json::Value> = None;
    let mut moved = 0.0;
    for m in &ms {
        let f = m["volume_flow_m3_h"].as_f64().expect("flow");
        let mass = m["mass_flow_t_h"].as_f64().expect("mass flow");
        assert!((mass - 1.6 * f).abs() < 1e-6 * f.max(1.0), "{m}");
        if let Some(p) = prev {
            let added =
                m["total_m3"].as_f64().expect("total") - p["total_m3"].as_f64().expect("total");
            let len = m["period_s"].as_f64().expect("period");
            assert!((added - f * len / 3600.0).abs() < 1e-9, "{p} → {m}");
            moved += added;
        }
        assert_eq!(
            m["shift_total_m3"], m["total_m3"],
            "no shifts: the same count"
        );
        prev = Some(m);
    }
    assert!(moved > 0.05, "material passed: {moved} m³");
    // A whole period at 60 fps holds 30 frames.
    let whole = ms
        .iter()
        .rev()
        .find(|m| m["period_s"].as_f64() == Some(0.5))
        .expect("a whole period");
    assert_eq!(whole["belt_speed_m_s"].as_f64(), Some(6.0));
    assert!(
        whole["frames"]
            .as_u64()
            .is_some_and(|n| (27..=33).contains(&n)),
        "{whole}"
    );
    let last = ms.last().expect("a measurement");
    // The totals file holds what was published last (and maybe the final partial period).
    let file: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.path().join("state/c1.totals.json")).expect("totals file"),
    )
    .expect("json");
    let saved = file["total_m3"].as_f64().expect("saved");
    let published = last["total_m3"].as_f64().expect("published");
    assert!(
        saved >= published - 1e-12,
        "saved {saved} < published {published}"
    );
    // The status: retained, ok while running, offline at the clean stop.
    let status = sub.of("/c1/status");
    assert_eq!(
        status.last().map(|s| s["state"].clone()),
        Some("offline".into()),
        "{status:?}"
    );
    assert!(status.iter().any(|s| s["state"] == "ok"), "{status:?}");
    assert!(stdout.contains("c1:") && stdout.contains("m³"), "{stdout}");
}

#[test]
fn a_broker_restart_loses_no_period_and_no_event() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut broker = Mosquitto::start(dir.path());
    // A low flow limit flips with the heaps passing by: events during the outage too.
    let site = site_file(
        dir.path(),
        &format!("url = \"mqtt://127.0.0.1:{}\"", broker.port),
        "source = \"sim:high-speed@5\"\ndensity_t_m3 = 1.6\n[conveyor.limits]\nvolume_flow_high_m3_h = 300.0",
    );
    std::fs::write(
        &site,
        std::fs::read_to_string(&site).expect("site") + "\n[alarms]\nmin_duration_s = 0.5\n",
    )
    .expect("alarms");
    let sub = Subscriber::start(broker.port, "t-restart");
    assert!(sub.wait_until(Duration::from_secs(5), |_| true));
    std::thread::sleep(Duration::from_millis(500));
    let serve = spawn_serve(&site, Some(16.0));
    std::thread::sleep(Duration::from_secs(5));
    broker.stop();
    std::thread::sleep(Duration::from_secs(5));
    broker.restart();
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    // Every period arrived, late or not.
    let ms = sub.of("/c1/measurements");
    assert_every_period(&ms);
    assert!(ms.len() >= 25, "{} periods\n{stderr}", ms.len());
    // Every event the service logged arrived.
    let logged: Vec<String> = stderr
        .lines()
        .filter(|l| l.contains(": alarm "))
        .map(|l| {
            let rest = l.split(": alarm ").nth(1).expect("alarm line");
            let mut w = rest.split_whitespace();
            format!(
                "{} {}",
                w.next().expect("name"),
                w.next().expect("raised").trim_end_matches(':')
            )
        })
        .collect();
    let got: Vec<String> = sub
        .of("/c1/events")
        .iter()
        .map(|e| {
            format!(
                "{} {}",
                e["alarm"].as_str().expect("alarm"),
                if e["raised"] == true {
                    "raised"
                } else {
                    "cleared"
                }
            )
        })
        .collect();
    assert!(
        logged.iter().any(|l| l.starts_with("flow_high")),
        "no flow event to test with:\n{stderr}"
    );
    for l in &logged {
        let n_logged = logged.iter().filter(|x| *x == l).count();
        let n_got = got.iter().filter(|x| *x == l).count();
        assert!(
            n_got >= n_logged,
            "event `{l}`: {n_logged} logged, {n_got} received\n{stderr}"
        );
    }
    assert!(stderr.contains("connected again"), "{stderr}");
}

#[test]
fn kill_9_leaves_offline_and_the_totals_resume() {
    let dir = tempfile::tempdir().expect("tmp");
    let broker = Mosquitto::start(dir.path());
    let site = site_file(
        dir.path(),
        &format!("url = \"mqtt://127.0.0.1:{}\"", broker.port),
        "source = \"sim:high-speed@21\"\ndensity_t_m3 = 1.6",
    );
    let sub = Subscriber::start(broker.port, "t-kill");
    let mut serve = spawn_serve(&site, None);
    // 8 s of material, then SIGKILL.
    assert!(
        sub.wait_until(Duration::from_secs(30), |s| s
            .iter()
            .filter(|m| m.topic.ends_with("measurements") && m.json["frames"].as_u64() > Some(0))
            .count()
            >= 16),
        "no measurements"
    );
    serve.kill().expect("kill -9");
    let _ = serve.wait();
    let before = sub.of("/c1/measurements");
    let last_total = before
        .iter()
        .filter_map(|m| m["total_m3"].as_f64())
        .fold(0.0, f64::max);
    let max_flow = before
        .iter()
        .filter_map(|m| m["volume_flow_m3_h"].as_f64())
        .fold(0.0, f64::max);
    // The broker tells the last will.
    assert!(
        sub.wait_until(Duration::from_secs(15), |s| s
            .iter()
            .rev()
            .find(|m| m.topic.ends_with("/c1/status"))
            .is_some_and(|m| m.json["state"] == "offline")),
        "no offline status after kill -9"
    );
    let n_before = sub.of("/c1/measurements").len();
    let serve = spawn_serve(&site, Some(4.0));
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    assert!(stderr.contains("totals resumed"), "{stderr}");
    let after = sub.of("/c1/measurements");
    let first_after = after[n_before..]
        .first()
        .and_then(|m| m["total_m3"].as_f64())
        .expect("a measurement after the restart");
    // At most 10 s of material lost (the totals are written every 5 s).
    assert!(
        first_after >= last_total - max_flow * 10.0 / 3600.0 - 1e-9,
        "resumed at {first_after} m³, {last_total} m³ before the kill (max flow {max_flow} m³/h)"
    );
    assert!(first_after > 0.0 && first_after <= last_total + 1e-9 + max_flow * 2.0 / 3600.0);
}

#[test]
fn a_source_that_cannot_be_opened_is_retried_and_raises_camera_lost() {
    let dir = tempfile::tempdir().expect("tmp");
    let port = free_port();
    std::fs::write(
        dir.path().join("calibration.toml"),
        "image_to_plane = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n[roi]\nx = 0\ny = 0\nwidth = 64\nheight = 64\n",
    )
    .expect("calibration");
    let site = site_file(
        dir.path(),
        &format!("listen = \"127.0.0.1:{port}\""),
        "source = \"rtsp://127.0.0.1:1/nothing\"\ncalibration = \"calibration.toml\"\nspeed_m_s = 2.0",
    );
    let serve = spawn_serve(&site, Some(7.0));
    assert!(wait_for_port(port, Duration::from_secs(10)), "no broker");
    let sub = Subscriber::start(port, "t-lost");
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "not fatal:\n{stderr}");
    assert!(stderr.contains("cannot open the source"), "{stderr}");
    let events = sub.of("/c1/events");
    let lost = events
        .iter()
        .find(|e| e["alarm"] == "camera_lost" && e["raised"] == true)
        .unwrap_or_else(|| panic!("no camera_lost event: {events:?}\n{stderr}"));
    assert!(
        lost["detail"].as_str().is_some_and(|d| !d.is_empty()),
        "{lost}"
    );
    let ms = sub.of("/c1/measurements");
    assert!(ms.iter().all(|m| m["frames"] == 0), "{ms:?}");
    assert!(ms.iter().any(|m| m["state"] == "fault"), "{ms:?}");
}

#[test]
fn a_replayed_directory_takes_its_speed_from_a_topic_through_a_broker_with_a_password() {
    let dir = tempfile::tempdir().expect("tmp");
    let user = ("scanner", "s3cret pass");
    let broker = Mosquitto::start_with(dir.path(), Some(user));
    let seq = dir.path().join("seq");
    let made = flowtwin()
        .args([
            "simulate",
            "--preset",
            "high-speed",
            "--frames",
            "90",
            "--out",
        ])
        .arg(&seq)
        .output()
        .expect("simulate");
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let site = site_file(
        dir.path(),
        &format!(
            "url = \"mqtt://127.0.0.1:{}\"\nusername = \"{}\"\npassword = \"{}\"",
            broker.port, user.0, user.1
        ),
        "source = \"seq\"\ncalibration = \"seq/calibration.toml\"\nspeed_topic = \"plc/c1/speed\"",
    );
    // The PLC's speed, retained: the service finds it when it subscribes.
    let plc = Subscriber::start_as(broker.port, "t-plc", Some(user));
    assert!(plc.wait_until(Duration::from_secs(5), |_| true));
    plc.client
        .publish("plc/c1/speed", QoS::AtLeastOnce, true, "3.5")
        .expect("publish the speed");
    let sub = Subscriber::start_as(broker.port, "t-speed", Some(user));
    let serve = spawn_serve(&site, Some(8.0));
    assert!(
        sub.wait_until(Duration::from_secs(20), |s| s
            .iter()
            .any(|m| m.topic.ends_with("measurements")
                && m.json["belt_speed_m_s"].as_f64() == Some(3.5))),
        "the topic's speed never showed"
    );
    plc.client
        .publish(
            "plc/c1/speed",
            QoS::AtLeastOnce,
            true,
            r#"{"speed_m_s": 2.0}"#,
        )
        .expect("publish the speed");
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    let speeds: Vec<f64> = sub
        .of("/c1/measurements")
        .iter()
        .filter(|m| m["frames"].as_u64() > Some(0))
        .filter_map(|m| m["belt_speed_m_s"].as_f64())
        .collect();
    assert!(
        speeds.iter().any(|v| (v - 2.0).abs() < 1e-9),
        "{speeds:?}\n{stderr}"
    );
    // 90 frames are 1.5 s at 60 fps: replayed again and again.
    assert!(stderr.contains("again from the start"), "{stderr}");
    // A wrong password is refused by the broker: the service says so and keeps trying.
    let bad = dir.path().join("bad-pass.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&site)
            .expect("site")
            .replace(user.1, "wrong"),
    )
    .expect("bad site");
    let (ok, _, stderr) = finish(spawn_serve(&bad, Some(3.0)));
    assert!(ok, "{stderr}");
    assert!(stderr.contains("refused"), "{stderr}");
}

#[test]
fn measurements_go_over_tls_to_a_broker_whose_certificate_authority_is_configured() {
    let dir = tempfile::tempdir().expect("tmp");
    make_certificates(dir.path());
    let port = free_port();
    let conf = dir.path().join("tls.conf");
    std::fs::write(
        &conf,
        format!(
            "listener {port} 127.0.0.1\nallow_anonymous true\ncafile {d}/ca.pem\ncertfile {d}/server.pem\nkeyfile {d}/server.key\n",
            d = dir.path().display()
        ),
    )
    .expect("conf");
    let broker = Mosquitto::with_conf(conf.clone(), port);
    let sub = Command::new("mosquitto_sub")
        .args(["-h", "127.0.0.1", "-p", &port.to_string(), "--cafile"])
        .arg(dir.path().join("ca.pem"))
        .args(["-t", "flowtwin/test/c1/measurements", "-C", "4", "-W", "20"])
        .stdout(Stdio::piped())
        .spawn_guarded()
        .expect("mosquitto_sub (Debian package `mosquitto-clients`)");
    std::thread::sleep(Duration::from_millis(300));
    let site = site_file(
        dir.path(),
        &format!("url = \"mqtts://127.0.0.1:{port}\"\nca_file = \"ca.pem\""),
        "source = \"sim:high-speed\"",
    );
    let (ok, _, stderr) = finish(spawn_serve(&site, Some(5.0)));
    let got = sub.wait_with_output().expect("mosquitto_sub ends");
    drop(broker);
    assert!(ok, "{stderr}");
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&got.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    assert_eq!(lines.len(), 4, "{lines:?}\n{stderr}");
    assert!(
        lines
            .iter()
            .all(|m| m["time"].is_string() && m["total_m3"].is_number())
    );
    // Without the site's certificate authority the broker is not trusted.
    let port2 = free_port();
    std::fs::write(
        &conf,
        std::fs::read_to_string(&conf)
            .expect("conf")
            .replace(&format!("listener {port} "), &format!("listener {port2} ")),
    )
    .expect("conf");
    let untrusted = dir.path().join("untrusted.toml");
    std::fs::write(
        &untrusted,
        std::fs::read_to_string(&site)
            .expect("site")
            .replace("ca_file = \"ca.pem\"\n", "")
            .replace(&format!(":{port}"), &format!(":{port2}")),
    )
    .expect("site");
    let broker = Mosquitto::with_conf(conf.clone(), port2);
    let (ok, _, stderr) = finish(spawn_serve(&untrusted, Some(3.0)));
    drop(broker);
    assert!(ok, "{stderr}");
    assert!(!stderr.contains("connected"), "{stderr}");
    assert!(
        stderr.to_lowercase().contains("certificate")
            || stderr.contains("tls")
            || stderr.contains("TLS"),
        "{stderr}"
    );
}

#[test]
fn a_live_stream_that_ends_is_reconnected_with_back_off_and_raises_camera_lost() {
    let dir = tempfile::tempdir().expect("tmp");
    let port = free_port();
    // One second of 60 fps video, read as a URL: a live source, whose end is a lost camera.
    let seq = dir.path().join("seq");
    let made = flowtwin()
        .args([
            "simulate",
            "--preset",
            "high-speed",
            "--frames",
            "60",
            "--format",
            "pgm",
            "--out",
        ])
        .arg(&seq)
        .output()
        .expect("simulate");
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let video = dir.path().join("belt.mkv");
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
        .arg(seq.join("frame_%05d.pgm"))
        .args(["-c:v", "ffv1", "-pix_fmt", "gray"])
        .arg(&video)
        .output()
        .expect("ffmpeg (Debian package `ffmpeg`)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let site = site_file(
        dir.path(),
        &format!("listen = \"127.0.0.1:{port}\""),
        &format!(
            "source = \"file://{}\"\ncalibration = \"seq/calibration.toml\"\nspeed_m_s = 6.0\nfps = 60.0",
            video.display()
        ),
    );
    // A camera silent for 1 s, for 1 s on end, is lost: the 4 s gap raises it whatever the open time.
    std::fs::write(
        &site,
        std::fs::read_to_string(&site).expect("site")
            + "\n[alarms]\ncamera_timeout_s = 1.0\nmin_duration_s = 1.0\n",
    )
    .expect("alarms");
    let serve = spawn_serve(&site, Some(13.0));
    assert!(wait_for_port(port, Duration::from_secs(10)), "no broker");
    let sub = Subscriber::start(port, "t-drop");
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    // Ends after its 60 frames, reconnected after 1 s, 2 s, 4 s.
    let ends: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("the stream ended after 60 frames"))
        .collect();
    assert!(ends.len() >= 3, "{stderr}");
    for wait in [
        "reconnecting in 1 s",
        "reconnecting in 2 s",
        "reconnecting in 4 s",
    ] {
        assert!(
            ends.iter().any(|l| l.contains(wait)),
            "`{wait}` missing:\n{stderr}"
        );
    }
    // The 4 s gap outlasts the camera timeout and the minimum duration: camera_lost.
    let events = sub.of("/c1/events");
    assert!(
        events
            .iter()
            .any(|e| e["alarm"] == "camera_lost" && e["raised"] == true),
        "{events:?}\n{stderr}"
    );
    let busy: usize = sub
        .of("/c1/measurements")
        .iter()
        .filter(|m| m["frames"].as_u64() > Some(0))
        .count();
    assert!(busy >= 6, "{busy} periods with frames\n{stderr}");
}

#[test]
fn bad_site_files_are_refused_with_file_line_and_key() {
    let dir = tempfile::tempdir().expect("tmp");
    for (text, want) in [
        (
            "[site]\nname = \"a\"\n[[conveyor]]\nname = \"c1\"\nsorce = \"sim:high-speed\"\n",
            ":5: sorce: unknown field",
        ),
        (
            "[site]\nname = \"a\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n",
            ":7: conveyor.name: `c1` names two conveyors",
        ),
        (
            "[site]\nname = \"a\"\n[mqtt]\npublish_every_s = 0\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n",
            "mqtt.publish_every_s",
        ),
    ] {
        let p = dir.path().join("bad.toml");
        std::fs::write(&p, text).expect("write");
        let out = flowtwin()
            .args(["serve", "--config"])
            .arg(&p)
            .output()
            .expect("serve");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{text}");
        assert!(
            stderr.contains(&format!("{}", p.display())) && stderr.contains(want),
            "want `{want}` in: {stderr}"
        );
    }
}

#[test]
fn the_json_log_is_one_object_per_line_naming_level_and_conveyor() {
    let dir = tempfile::tempdir().expect("tmp");
    let site = site_file(
        dir.path(),
        "enabled = false",
        "source = \"sim:high-speed@5\"",
    );
    let out = flowtwin()
        .args([
            "serve",
            "--log-format",
            "json",
            "--duration",
            "2",
            "--config",
        ])
        .arg(&site)
        .output()
        .expect("serve");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let lines: Vec<serde_json::Value> = stderr
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    assert!(!lines.is_empty(), "no log lines");
    for l in &lines {
        assert!(
            ["INFO", "WARN", "ERROR"].contains(&l["level"].as_str().unwrap_or("")),
            "{l}"
        );
        assert!(
            l["message"].is_string() && l["timestamp"].is_string(),
            "{l}"
        );
    }
    assert!(
        lines.iter().any(|l| l["conveyor"].is_null()
            && l["message"]
                .as_str()
                .is_some_and(|m| m.starts_with("site test"))),
        "no site line: {stderr}"
    );
    // The conveyor's totals start afresh in the state directory: a line in its name.
    assert!(
        lines.iter().any(|l| l["conveyor"] == "c1"),
        "no line of c1: {stderr}"
    );
}
