//! The plant service as a hostile tester and a careless plant engineer try it: a connection cut
//! without a goodbye, a broker restart, wall-clock steps (libfaketime, Debian `faketime`), a second
//! service on one state directory, a state directory that cannot be written, Ctrl-C twice, a site too
//! big for the machine, totals that cannot be saved, a silent speed topic, a shift from the future and
//! the embedded broker's user. Real Mosquitto, real signals, the real binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::brokers::{Mosquitto, Subscriber};
use crate::serve::{finish, flowtwin, site_file, spawn_serve};
use crate::support::child::{Guarded, SpawnGuarded};
use crate::support::net::{Relay, free_port, wait_for_port};
use rumqttc::QoS;

/// A site of one conveyor (`conveyor`'s lines) on the embedded broker at a free port, `extra`
/// appended (sections after the conveyor): the file and the broker's port.
fn embedded_site(dir: &Path, mqtt: &str, conveyor: &str, extra: &str) -> (PathBuf, u16) {
    let port = free_port();
    let site = site_file(
        dir,
        &format!("listen = \"127.0.0.1:{port}\"\n{mqtt}"),
        conveyor,
    );
    append(&site, extra);
    (site, port)
}

/// Appends `text` to the site file.
fn append(site: &Path, text: &str) {
    let mut all = std::fs::read_to_string(site).expect("site");
    all.push('\n');
    all.push_str(text);
    std::fs::write(site, all).expect("site");
}

/// `serve` of `site` for `duration` s, once its embedded broker listens on `port`, and a
/// subscriber to it (as `user`).
fn serve_and_watch(
    site: &Path,
    port: u16,
    duration: f64,
    id: &str,
    user: Option<(&str, &str)>,
) -> (Guarded, Subscriber) {
    let serve = spawn_serve(site, Some(duration));
    assert!(wait_for_port(port, Duration::from_secs(10)), "no broker");
    (serve, Subscriber::start_as(port, id, user))
}

/// The states of `c1`'s status messages from the `from`-th message seen on, in order.
fn states_from(seen: &[crate::brokers::Seen], from: usize) -> Vec<(String, bool)> {
    seen[from.min(seen.len())..]
        .iter()
        .filter(|m| m.topic.ends_with("/c1/status"))
        .map(|m| {
            (
                m.json["state"].as_str().unwrap_or("").to_owned(),
                m.json["time"].is_null(),
            )
        })
        .collect()
}

#[test]
fn status_is_ok_again_after_a_cut_connection_and_a_broker_restart() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut broker = Mosquitto::start(dir.path());
    // The service reaches the broker through a relay that can drop its connection without an
    // MQTT goodbye: the broker then publishes the service's last will.
    let relay = Relay::start(broker.port);
    let site = site_file(
        dir.path(),
        &format!("url = \"mqtt://127.0.0.1:{}\"", relay.port),
        "source = \"sim:high-speed@5\"",
    );
    let sub = Subscriber::start(broker.port, "t-status");
    assert!(sub.wait_until(Duration::from_secs(5), |_| true));
    let serve = spawn_serve(&site, Some(14.0));
    let is_ok = |seen: &[crate::brokers::Seen], from: usize| {
        states_from(seen, from)
            .last()
            .is_some_and(|(state, _)| state == "ok")
    };
    assert!(
        sub.wait_until(Duration::from_secs(20), |s| is_ok(s, 0)),
        "no ok status at the start"
    );
    std::thread::sleep(Duration::from_secs(1));
    let before = sub.seen().len();
    relay.cut();
    assert!(
        sub.wait_until(Duration::from_secs(10), |s| states_from(s, before)
            .iter()
            .any(|(state, timeless)| state == "offline" && *timeless)),
        "the broker did not publish the last will (offline, time null) after the cut: {:?}",
        states_from(&sub.seen(), before)
    );
    let will_seen = std::time::Instant::now();
    let will_at = sub.seen().len();
    assert!(
        sub.wait_until(Duration::from_secs(5), |s| is_ok(s, will_at)),
        "status stayed {:?} after the reconnect",
        states_from(&sub.seen(), before)
    );
    let restated_after = will_seen.elapsed();
    // The status came back before any measurement of the new connection.
    let seen = sub.seen();
    let first = seen[will_at..]
        .iter()
        .find(|m| m.topic.contains("/c1/"))
        .expect("a message after the will");
    assert!(
        first.topic.ends_with("/c1/status") && first.json["state"] == "ok",
        "first after the will: {} {}",
        first.topic,
        first.json
    );
    assert!(
        restated_after < Duration::from_millis(1500),
        "ok again only {restated_after:?} after the will (the period is 0.5 s)"
    );

    // A broker restart: a client that connects afterwards reads `ok` from the retained status.
    broker.stop();
    std::thread::sleep(Duration::from_secs(1));
    broker.restart();
    std::thread::sleep(Duration::from_secs(3));
    let fresh = Subscriber::start(broker.port, "t-status-fresh");
    assert!(
        fresh.wait_until(Duration::from_secs(5), |s| is_ok(s, 0)),
        "a client connecting after the restart reads {:?}",
        states_from(&fresh.seen(), 0)
    );
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    eprintln!("status restated {restated_after:?} after the will");
}

/// libfaketime's multithreaded preload (Debian package `faketime`).
fn libfaketime() -> PathBuf {
    let candidates = [
        "/usr/lib/x86_64-linux-gnu/faketime/libfaketimeMT.so.1",
        "/usr/lib/aarch64-linux-gnu/faketime/libfaketimeMT.so.1",
        "/usr/lib/faketime/libfaketimeMT.so.1",
    ];
    candidates
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists())
        .expect("libfaketime (Debian package `faketime`; ./test installs it)")
}

#[test]
fn wall_clock_steps_change_no_period_flow_or_total_and_close_a_shift_once() {
    use chrono::{Local, Timelike};
    let dir = tempfile::tempdir().expect("tmp");
    // A shift that starts half an hour from now: the step forward crosses it, the step back
    // crosses it again backwards.
    let start = Local::now() + chrono::TimeDelta::minutes(30);
    let (site, port) = embedded_site(
        dir.path(),
        "",
        "source = \"sim:high-speed@11\"\ndensity_t_m3 = 1.6",
        &format!(
            "[[shift]]\nstart = \"{:02}:{:02}\"\n",
            start.hour(),
            start.minute()
        ),
    );
    // The offset libfaketime applies to the wall clock, read again at every call; the monotonic
    // clock is left alone, as NTP leaves it.
    let offset = dir.path().join("offset");
    std::fs::write(&offset, "+0").expect("offset");
    let mut cmd = flowtwin();
    cmd.arg("serve")
        .arg("--config")
        .arg(&site)
        .args(["--duration", "12"])
        .env("LD_PRELOAD", libfaketime())
        .env("FAKETIME_TIMESTAMP_FILE", &offset)
        .env("FAKETIME_NO_CACHE", "1")
        .env("FAKETIME_DONT_FAKE_MONOTONIC", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let serve = cmd.spawn_guarded().expect("flowtwin serve");
    assert!(wait_for_port(port, Duration::from_secs(10)), "no broker");
    let sub = Subscriber::start(port, "t-clock");
    std::thread::sleep(Duration::from_secs(4));
    std::fs::write(&offset, "+3600").expect("offset");
    std::thread::sleep(Duration::from_secs(3));
    std::fs::write(&offset, "+0").expect("offset");
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    let ms = sub.of("/c1/measurements");
    assert!(ms.len() >= 16, "{} measurements\n{stderr}", ms.len());
    // From the first whole period with frames (the pipeline starts within the first second) to
    // the last whole one.
    let first = ms
        .iter()
        .position(|m| m["frames"].as_u64() > Some(0))
        .expect("frames");
    let inner = &ms[first + 1..ms.len() - 1];
    assert!(inner.len() >= 14, "{} whole periods", inner.len());
    for m in inner {
        // Every period keeps its length and its frames (60 fps): no hour-long or empty period.
        let len = m["period_s"].as_f64().expect("period_s");
        let frames = m["frames"].as_u64().expect("frames");
        assert!((len - 0.5).abs() < 1e-3, "{m}");
        assert!((26..=34).contains(&frames), "{m}");
        assert!(
            m["volume_flow_m3_h"].as_f64().expect("flow") < 1500.0,
            "a flow no belt carries: {m}"
        );
    }
    // The totals add each period's flow × length.
    for w in inner.windows(2) {
        let added =
            w[1]["total_m3"].as_f64().expect("total") - w[0]["total_m3"].as_f64().expect("total");
        let f = w[1]["volume_flow_m3_h"].as_f64().expect("flow");
        let len = w[1]["period_s"].as_f64().expect("len");
        assert!(
            (added - f * len / 3600.0).abs() < 1e-9,
            "{} → {}",
            w[0],
            w[1]
        );
    }
    // The stamps follow the wall clock: an hour ahead while it was.
    let times: Vec<chrono::DateTime<chrono::Utc>> = ms
        .iter()
        .map(|m| {
            chrono::DateTime::parse_from_rfc3339(m["time"].as_str().expect("time"))
                .expect("RFC 3339")
                .with_timezone(&chrono::Utc)
        })
        .collect();
    let ahead = times
        .iter()
        .filter(|t| (**t - chrono::Utc::now()).num_minutes() > 50)
        .count();
    assert!(
        (4..=8).contains(&ahead),
        "{ahead} periods stamped an hour ahead"
    );
    // Each step is an event, with its size.
    let steps: Vec<String> = sub
        .of("/c1/events")
        .iter()
        .filter(|e| e["alarm"] == "clock_step")
        .map(|e| e["detail"].as_str().unwrap_or("").to_owned())
        .collect();
    assert_eq!(steps.len(), 2, "{steps:?}");
    assert!(
        steps[0].contains("+3600.0") && steps[1].contains("-3600.0"),
        "{steps:?}"
    );
    assert_eq!(
        stderr.matches("the wall clock stepped by").count(),
        2,
        "{stderr}"
    );
    // The step forward crossed the shift's start: the shift closed once, and not again when the
    // clock came back across it.
    let resets = inner
        .windows(2)
        .filter(|w| {
            w[1]["shift_total_m3"].as_f64().expect("shift")
                < w[0]["shift_total_m3"].as_f64().expect("shift")
        })
        .count();
    assert_eq!(resets, 1, "{stderr}");
    // The closed shift is published with its final figures: those of the period before the
    // reset plus the period that closed at the shift's start.
    let closed: Vec<serde_json::Value> = sub
        .of("/c1/events")
        .into_iter()
        .filter(|e| e["alarm"] == "shift_closed")
        .collect();
    assert_eq!(closed.len(), 1, "{closed:?}");
    let w = inner
        .windows(2)
        .find(|w| w[1]["shift_total_m3"].as_f64() < w[0]["shift_total_m3"].as_f64())
        .expect("the reset");
    let expected = w[0]["shift_total_m3"].as_f64().expect("shift")
        + w[1]["volume_flow_m3_h"].as_f64().expect("flow")
            * w[1]["period_s"].as_f64().expect("len")
            / 3600.0
        - w[1]["shift_total_m3"].as_f64().expect("shift");
    let got = closed[0]["shift"]["total_m3"]
        .as_f64()
        .expect("the shift's total");
    assert!(
        (got - expected).abs() < 1e-9,
        "closed at {got}, expected {expected}"
    );
    let last = ms.last().expect("a measurement");
    assert!(
        last["total_m3"].as_f64() > last["shift_total_m3"].as_f64(),
        "{last}"
    );
}

#[test]
fn a_second_service_on_one_state_dir_stops_at_once_and_check_starts_nothing() {
    let dir = tempfile::tempdir().expect("tmp");
    let (site, port) = embedded_site(dir.path(), "", "source = \"sim:high-speed@11\"", "");
    let (first, sub) = serve_and_watch(&site, port, 8.0, "t-lock", None);
    assert!(sub.wait_until(Duration::from_secs(10), |s| {
        s.iter().any(|m| m.topic.ends_with("/c1/measurements"))
    }));
    let pid = first.id();
    // The second one is refused before it binds or publishes anything.
    let t = std::time::Instant::now();
    let (ok, _, err) = finish(spawn_serve(&site, Some(5.0)));
    assert!(!ok && t.elapsed() < Duration::from_secs(4), "{err}");
    assert!(
        err.contains("in use by another flowtwin serve") && err.contains(&format!("pid {pid}")),
        "{err}"
    );
    assert!(err.contains("state"), "names the directory: {err}");
    // `--check` checks and says the directory is held; it starts nothing.
    let out = flowtwin()
        .arg("serve")
        .arg("--config")
        .arg(&site)
        .arg("--check")
        .output()
        .expect("serve --check");
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        said.contains("can be used") && said.contains("conveyor c1: sim:high-speed@11"),
        "{said}"
    );
    assert!(
        said.contains(&format!("in use by a running flowtwin serve (pid {pid})")),
        "{said}"
    );
    let (ok, _, err) = finish(first);
    assert!(ok, "{err}");
    // One writer: every period once, no `offline` before the first one's own stop.
    let ms = sub.of("/c1/measurements");
    let mut stamps: Vec<&str> = ms.iter().filter_map(|m| m["time"].as_str()).collect();
    let n = stamps.len();
    stamps.sort_unstable();
    stamps.dedup();
    assert_eq!(stamps.len(), n, "a period published twice");
    let states: Vec<String> = sub
        .of("/c1/status")
        .iter()
        .map(|m| m["state"].as_str().unwrap_or("").to_owned())
        .collect();
    assert_eq!(
        states.iter().filter(|s| *s == "offline").count(),
        1,
        "{states:?}"
    );
    // The check of a bad file fails the same way as the service would.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[site]\nname = \"a b\"\n").expect("bad");
    let out = flowtwin()
        .args(["serve", "--check", "--config"])
        .arg(&bad)
        .output()
        .expect("serve --check");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad.toml:2: site.name"));
}

#[test]
fn a_state_dir_that_cannot_be_written_stops_the_start() {
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::write(
        dir.path().join("state"),
        "a file where the directory should be",
    )
    .expect("file");
    let site = site_file(dir.path(), "enabled = false", "source = \"sim:high-speed\"");
    let t = std::time::Instant::now();
    let (ok, _, err) = finish(spawn_serve(&site, Some(5.0)));
    assert!(!ok && t.elapsed() < Duration::from_secs(4), "{err}");
    assert!(
        err.contains("the state directory cannot be written"),
        "{err}"
    );
}

#[test]
fn a_second_ctrl_c_during_the_stop_still_writes_the_totals() {
    let dir = tempfile::tempdir().expect("tmp");
    let site = site_file(
        dir.path(),
        "enabled = false",
        "source = \"sim:high-speed@4\"",
    );
    let serve = spawn_serve(&site, None);
    // Material flows for a while, less than the 5 s between two saves: only the stop writes them.
    std::thread::sleep(Duration::from_secs(3));
    for _ in 0..2 {
        let ok = Command::new("kill")
            .args(["-INT", &serve.id().to_string()])
            .status()
            .expect("kill");
        assert!(ok.success());
        std::thread::sleep(Duration::from_millis(30));
    }
    let out = serve.wait_with_output().expect("serve ends");
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    );
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("stopping already"), "{stderr}");
    let file: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.path().join("state/c1.totals.json")).expect("the totals were written"),
    )
    .expect("json");
    let saved = file["total_m3"].as_f64().expect("total");
    // The summary printed at the end is what was saved.
    let said: f64 = stdout
        .split("total ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("a summary: {stdout}\n{stderr}"));
    assert!(
        saved > 0.0 && (saved - said).abs() < 1e-3,
        "{saved} saved, {said} said"
    );
}

/// What the broker on `port` answers a connection as `user` (none: anonymous).
fn connect_answer(port: u16, user: Option<(&str, &str)>) -> Result<(), String> {
    let mut o = rumqttc::MqttOptions::new("t-probe", "127.0.0.1", port);
    if let Some((u, p)) = user {
        o.set_credentials(u, p);
    }
    let (_client, mut conn) = rumqttc::Client::new(o, 10);
    for event in conn.iter().take(5) {
        match event {
            Ok(rumqttc::Event::Incoming(rumqttc::Packet::ConnAck(_))) => return Ok(()),
            Ok(_) => {}
            Err(e) => return Err(e.to_string()),
        }
    }
    Err("no answer".into())
}

#[test]
fn the_embedded_broker_lets_in_only_the_configured_user() {
    let dir = tempfile::tempdir().expect("tmp");
    let (site, port) = embedded_site(
        dir.path(),
        "username = \"scada\"\npassword = \"s3cret-belt\"",
        "source = \"sim:high-speed@11\"",
        "",
    );
    let (serve, sub) = serve_and_watch(&site, port, 6.0, "t-user", Some(("scada", "s3cret-belt")));
    assert!(
        sub.wait_until(Duration::from_secs(10), |s| s
            .iter()
            .any(|m| m.topic.ends_with("/c1/measurements"))),
        "the configured user reads the measurements"
    );
    assert!(connect_answer(port, None).is_err(), "anonymous let in");
    assert!(
        connect_answer(port, Some(("scada", "guess"))).is_err(),
        "a wrong password let in"
    );
    assert_eq!(connect_answer(port, Some(("scada", "s3cret-belt"))), Ok(()));
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    assert!(
        stderr.contains("is for a single box")
            && stderr.contains("only [mqtt] username may connect"),
        "{stderr}"
    );
}

/// The alarms `c1`'s status lists in its last status message.
fn alarms_now(sub: &Subscriber) -> Vec<String> {
    sub.of("/c1/status")
        .last()
        .and_then(|s| s["alarms"].as_array().cloned())
        .unwrap_or_default()
        .iter()
        .filter_map(|a| a.as_str().map(str::to_owned))
        .collect()
}

#[test]
fn totals_that_cannot_be_saved_raise_an_alarm_until_they_are_saved_again() {
    let dir = tempfile::tempdir().expect("tmp");
    let (site, port) = embedded_site(dir.path(), "", "source = \"sim:high-speed@11\"", "");
    let (serve, sub) = serve_and_watch(&site, port, 17.0, "t-save", None);
    assert!(
        sub.wait_until(Duration::from_secs(10), |_| alarms_now(&sub).is_empty()
            && !sub.of("/c1/status").is_empty())
    );
    // A directory where the totals' temporary file goes: every save fails (even as root).
    let blocker = dir.path().join("state/.c1.totals.json.tmp");
    std::fs::create_dir_all(blocker.join("held")).expect("blocker");
    assert!(
        sub.wait_until(Duration::from_secs(8), |_| alarms_now(&sub)
            .contains(&"totals_not_saved".to_owned())),
        "status: {:?}",
        sub.of("/c1/status")
    );
    // Two more failed saves: told once, not every 5 s.
    std::thread::sleep(Duration::from_secs(6));
    std::fs::remove_dir_all(&blocker).expect("unblock");
    assert!(
        sub.wait_until(Duration::from_secs(8), |_| !alarms_now(&sub)
            .contains(&"totals_not_saved".to_owned())),
        "still raised: {:?}",
        sub.of("/c1/status")
    );
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    assert_eq!(
        stderr.matches("warning: the totals were not saved").count(),
        1,
        "{stderr}"
    );
    assert!(stderr.contains("the totals are saved again"), "{stderr}");
    let events: Vec<(String, bool)> = sub
        .of("/c1/events")
        .iter()
        .filter(|e| e["alarm"] == "totals_not_saved")
        .map(|e| {
            (
                e["detail"].as_str().unwrap_or("").to_owned(),
                e["raised"] == true,
            )
        })
        .collect();
    assert_eq!(events.len(), 2, "{events:?}");
    assert!(
        events[0].1 && events[0].0.contains("not saved") && !events[1].1,
        "{events:?}"
    );
}

#[test]
fn a_speed_topic_that_stays_silent_raises_speed_missing() {
    let dir = tempfile::tempdir().expect("tmp");
    let (site, port) = embedded_site(
        dir.path(),
        "",
        "source = \"sim:high-speed@11\"\nspeed_topic = \"plant/belt1/speed\"",
        "[alarms]\nmin_duration_s = 0.5\nspeed_timeout_s = 2.0\n",
    );
    let (serve, sub) = serve_and_watch(&site, port, 12.0, "t-speed", None);
    assert!(
        sub.wait_until(Duration::from_secs(8), |_| alarms_now(&sub)
            .contains(&"speed_missing".to_owned())),
        "status: {:?}",
        sub.of("/c1/status")
    );
    let status = sub.of("/c1/status");
    assert_eq!(status.last().expect("status")["state"], "fault");
    // The PLC starts publishing the speed: the alarm clears.
    for _ in 0..20 {
        sub.client
            .publish("plant/belt1/speed", QoS::AtLeastOnce, false, "2.5")
            .expect("publish");
        std::thread::sleep(Duration::from_millis(200));
        if !alarms_now(&sub).contains(&"speed_missing".to_owned()) {
            break;
        }
    }
    assert!(
        !alarms_now(&sub).contains(&"speed_missing".to_owned()),
        "status: {:?}",
        sub.of("/c1/status")
    );
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    assert!(
        stderr.contains("the topic's replaces it"),
        "the site's warning: {stderr}"
    );
}

#[test]
fn a_shift_that_began_in_the_future_is_closed_at_the_start_and_told() {
    let dir = tempfile::tempdir().expect("tmp");
    // A broker the subscriber is on before the service starts: the start's event reaches it.
    let broker = Mosquitto::start(dir.path());
    let sub = Subscriber::start(broker.port, "t-future");
    assert!(sub.wait_until(Duration::from_secs(5), |_| true));
    std::thread::sleep(Duration::from_millis(500));
    let site = site_file(
        dir.path(),
        &format!("url = \"mqtt://127.0.0.1:{}\"", broker.port),
        "source = \"sim:high-speed@11\"",
    );
    append(
        &site,
        "[[shift]]\nstart = \"06:00\"\n[[shift]]\nstart = \"18:00\"\n",
    );
    // Written by a box whose clock was three hours ahead.
    let ahead = chrono::Utc::now() + chrono::TimeDelta::hours(3);
    let ahead = ahead.to_rfc3339_opts(chrono::SecondsFormat::Millis, true);
    std::fs::create_dir_all(dir.path().join("state")).expect("state");
    std::fs::write(
        dir.path().join("state/c1.totals.json"),
        serde_json::json!({
            "format": "flowtwin-totals/1", "conveyor": "c1",
            "total_m3": 5.0, "total_t": 8.0, "shift_total_m3": 2.0, "shift_total_t": 3.2,
            "shift_started": ahead, "updated": ahead,
        })
        .to_string(),
    )
    .expect("totals");
    let serve = spawn_serve(&site, Some(4.0));
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    assert!(stderr.contains("later than now"), "{stderr}");
    assert!(
        sub.wait_until(Duration::from_secs(3), |s| s
            .iter()
            .any(
                |m| m.topic.ends_with("/c1/status") && m.json["state"] == "offline"
            ))
    );
    let closed: Vec<serde_json::Value> = sub
        .of("/c1/events")
        .into_iter()
        .filter(|e| e["alarm"] == "shift_closed")
        .collect();
    assert_eq!(closed.len(), 1, "{closed:?}");
    assert_eq!(closed[0]["shift"]["started"], ahead.as_str());
    assert_eq!(closed[0]["shift"]["total_m3"], 2.0);
    let ms = sub.of("/c1/measurements");
    let first = ms.first().expect("a measurement");
    assert!(first["shift_total_m3"].as_f64() < Some(2.0), "{first}");
    assert!(first["total_m3"].as_f64() >= Some(5.0), "{first}");
    let file: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.path().join("state/c1.totals.json")).expect("totals"),
    )
    .expect("json");
    assert_eq!(file["closed_shifts"][0]["total_m3"], 2.0, "{file}");
    assert!(
        file["shift_started"].as_str() < Some(ahead.as_str()),
        "{file}"
    );
}

#[test]
fn a_site_this_machine_cannot_run_is_refused_before_anything_starts() {
    let dir = tempfile::tempdir().expect("tmp");
    let conveyors = |n: usize| -> String {
        (0..n)
            .map(|i| format!("[[conveyor]]\nname = \"c{i}\"\nsource = \"sim:high-speed@{i}\"\n"))
            .collect()
    };
    for (text, want) in [
        (
            format!(
                "[site]\nname = \"a\"\n[mqtt]\nenabled = false\n{}",
                conveyors(1000)
            ),
            "1000 conveyors: one service runs at most 64".to_owned(),
        ),
        // Two conveyors whose MQTT queues may each grow to 60 GB while the broker is away.
        (
            format!(
                "[site]\nname = \"a\"\n[mqtt]\nqueue_messages = 100000000\n{}",
                conveyors(2)
            ),
            "the site does not fit this machine: its 2 conveyors need about 0.3 cores and"
                .to_owned(),
        ),
    ] {
        let p = dir.path().join("big.toml");
        std::fs::write(&p, &text).expect("write");
        // Were the site taken, 1000 conveyors would fill the machine's memory within a minute:
        // the guard kills the service if it is not refused within 10 s.
        let mut cmd = flowtwin();
        cmd.args(["serve", "--config"])
            .arg(&p)
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut serve = cmd.spawn_guarded().expect("serve");
        let t = std::time::Instant::now();
        while serve.try_wait().expect("status").is_none() {
            assert!(
                t.elapsed() < Duration::from_secs(10),
                "the site was taken: still running after 10 s"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        let out = serve.wait_with_output().expect("serve");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{stderr}");
        assert!(stderr.contains(&want), "want `{want}` in: {stderr}");
        assert!(stderr.contains("big.toml"), "{stderr}");
        assert!(
            !dir.path().join("state").exists(),
            "something started: the state dir was made"
        );
    }
}

#[test]
fn the_open_files_limit_is_raised_to_the_hard_one() {
    let dir = tempfile::tempdir().expect("tmp");
    let site = site_file(
        dir.path(),
        "enabled = false",
        "source = \"sim:high-speed@2\"",
    );
    // Started with the soft limit a shell often gives (256 here; 1024 is common).
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg(format!(
            "ulimit -Sn 256 && exec '{}' serve --config '{}' --duration 4",
            env!("CARGO_BIN_EXE_flowtwin"),
            site.display()
        ))
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let serve = cmd.spawn_guarded().expect("serve");
    let limits = format!("/proc/{}/limits", serve.id());
    let mut read = None;
    for _ in 0..100 {
        std::thread::sleep(Duration::from_millis(50));
        let text = std::fs::read_to_string(&limits).unwrap_or_default();
        let line = text.lines().find(|l| l.starts_with("Max open files"));
        let numbers: Vec<u64> = line
            .map(|l| {
                l.split_whitespace()
                    .filter_map(|w| match w {
                        "unlimited" => Some(u64::MAX),
                        w => w.parse().ok(),
                    })
                    .collect()
            })
            .unwrap_or_default();
        if let [soft, hard] = numbers[..]
            && soft != 256
        {
            read = Some((soft, hard));
            break;
        }
    }
    let (ok, _, stderr) = finish(serve);
    assert!(ok, "{stderr}");
    let (soft, hard) = read.expect("the limit was never raised from 256");
    assert!(
        soft > 256 && (soft == hard || hard == u64::MAX),
        "raised to the hard limit: {soft} of {hard}"
    );
}
