//! The site file's checks on good and bad files.

use super::*;

fn parse(text: &str) -> Result<SiteConfig, ConfigError> {
    let presets = |s: &SourceSpec| match s {
        SourceSpec::Sim { preset, .. } => flowtwin_sim::SceneConfig::preset(preset)
            .map(|_| ())
            .map_err(|e| e.to_string()),
        _ => Ok(()),
    };
    SiteConfig::parse(text, Path::new("/plant/site.toml"), &presets)
}

const GOOD: &str = r#"[site]
name = "quarry-a"
state_dir = "state"

[mqtt]
url = "mqtt://127.0.0.1:1883"
publish_every_s = 0.5

[[shift]]
start = "14:00"
[[shift]]
start = "06:00"

[[conveyor]]
name = "c1"
source = "sim:high-speed@7"
density_t_m3 = 1.6
[conveyor.limits]
volume_flow_high_m3_h = 900.0

[[conveyor]]
name = "c2"
source = "sim:low-speed"
"#;

#[test]
fn a_good_site_file_is_read_with_its_defaults_and_paths() {
    let c = parse(GOOD).expect("good");
    assert_eq!(c.site.name.get_ref(), "quarry-a");
    assert_eq!(c.site.state_dir, PathBuf::from("/plant/state"));
    assert_eq!(c.conveyor.len(), 2);
    assert_eq!(c.conveyor[0].limits.volume_flow_high_m3_h, Some(900.0));
    let l = c.conveyor[1].limits;
    assert_eq!(
        (l.empty_area_mm2, l.stopped_speed_m_s, l.line_coverage_low),
        (1000.0, 0.05, 0.6)
    );
    assert_eq!(l.volume_flow_high_m3_h, None);
    assert_eq!(
        SourceSpec::parse(c.conveyor[0].source.get_ref()),
        Ok(SourceSpec::Sim {
            preset: "high-speed".into(),
            seed: 7
        })
    );
    assert_eq!(c.shift_starts(), vec![(6, 0), (14, 0)]);
    assert_eq!(c.topic("c1", "status"), "flowtwin/quarry-a/c1/status");
    assert_eq!(c.mqtt.publish_every_s, 0.5);
    assert!(SiteConfig::demo().conveyor.len() == 1);
}

#[test]
fn bad_site_files_name_the_line_and_the_key() {
    let conveyor = "[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n";
    let opcua_port =
        format!("[site]\nname = \"a\"\n[opcua]\nendpoint = \"opc.tcp://127.0.0.1\"\n{conveyor}");
    let opcua_user = format!(
        "[site]\nname = \"a\"\n[opcua]\n[[opcua.user]]\nname = \"op\"\npassword = \"short\"\n{conveyor}"
    );
    let modbus = format!("[site]\nname = \"a\"\n[modbus]\nlisten = \"127.0.0.1\"\n{conveyor}");
    let cases: [(&str, &str, Option<usize>, &str); 10] = [
        (
            &opcua_port,
            "opcua.endpoint",
            Some(4),
            "the port is missing",
        ),
        (&opcua_user, "opcua.user.password", Some(6), "at least 8"),
        (&modbus, "modbus.listen", Some(4), "not an address"),
        (
            "[site]\nname = \"a\"\nstat_dir = \"x\"\n",
            "stat_dir",
            Some(3),
            "unknown field",
        ),
        (
            "[site]\nname = \"a\"\n",
            "conveyor",
            None,
            "no [[conveyor]]",
        ),
        (
            "[site]\nname = \"a\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:low-speed\"\n",
            "conveyor.name",
            Some(7),
            "names two conveyors",
        ),
        (
            "[site]\nname = \"a\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:nowhere\"\n",
            "conveyor `c1`: source",
            Some(5),
            "nowhere",
        ),
        (
            "[site]\nname = \"a\"\n[[conveyor]]\nname = \"c1\"\nsource = \"cam.mkv\"\n",
            "conveyor `c1`: calibration",
            Some(4),
            "calibration",
        ),
        (
            "[site]\nname = \"a\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n[conveyor.limits]\nvolume_flow_high_m3_h = -5\n",
            "conveyor `c1`: limits.volume_flow_high_m3_h",
            Some(7),
            "positive",
        ),
        (
            "[site]\nname = \"a\"\n[[shift]]\nstart = \"25:00\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n",
            "shift.start",
            Some(4),
            "HH:MM",
        ),
    ];
    for (text, key, line, reason) in cases {
        let e = parse(text).expect_err(text);
        assert_eq!(e.key, key, "{e}");
        assert_eq!(e.line, line, "{e}");
        assert!(e.reason.contains(reason), "{e}");
        assert!(e.to_string().starts_with("/plant/site.toml"), "{e}");
    }
}

#[test]
fn opc_ua_endpoints_give_the_url_host_and_the_address_to_bind() {
    let (host, addr) = parse_opcua_endpoint("opc.tcp://127.0.0.1:4841/").expect("endpoint");
    assert_eq!(
        (host.as_str(), addr.to_string().as_str()),
        ("127.0.0.1", "127.0.0.1:4841")
    );
    let (host, addr) = parse_opcua_endpoint("opc.tcp://0.0.0.0:4840").expect("endpoint");
    assert_eq!(host, "0.0.0.0");
    assert!(addr.ip().is_unspecified());
    assert!(matches!(
        parse_opcua_endpoint("tcp://127.0.0.1:4840"),
        Err(EndpointError::Scheme(_))
    ));
    assert!(matches!(
        parse_opcua_endpoint("opc.tcp://127.0.0.1"),
        Err(EndpointError::NoPort(_))
    ));
    assert!(matches!(
        parse_opcua_endpoint("opc.tcp://127.0.0.1:99999"),
        Err(EndpointError::Port(_))
    ));
    assert!(matches!(
        listen_addr("127.0.0.1"),
        Err(ListenError::Resolve(_))
    ));
    let c = parse(&format!("{GOOD}\n[opcua]\n[modbus]\n")).expect("defaults");
    let o = c.opcua.expect("[opcua]");
    assert_eq!(o.endpoint.get_ref(), "opc.tcp://127.0.0.1:4840");
    assert_eq!(
        (o.trust_client_certs, o.max_sessions, o.user.len()),
        (false, 100, 0)
    );
    assert_eq!(
        c.modbus.expect("[modbus]").listen.get_ref(),
        "127.0.0.1:5020"
    );
}

#[test]
fn shift_times_and_live_sources() {
    assert_eq!(parse_hhmm("06:30"), Some((6, 30)));
    assert_eq!(parse_hhmm("6:30"), None);
    assert_eq!(parse_hhmm("06:60"), None);
    assert!(SourceSpec::parse("rtsp://cam/1").expect("url").is_live());
    assert!(SourceSpec::parse("/dev/video0").expect("dev").is_live());
    assert!(!SourceSpec::parse("belt.mkv").expect("file").is_live());
    assert_eq!(
        SourceSpec::parse("sim:high-speed@x"),
        Err(SourceSpecError::Seed("sim:high-speed@x".into()))
    );
    assert_eq!(
        SourceSpec::parse("sim:"),
        Err(SourceSpecError::NoPreset("sim:".into()))
    );
    assert_eq!(SourceSpec::parse("  "), Err(SourceSpecError::Empty));
}

/// A site with `top` after `[site]` (more keys or sections) and one conveyor `c1` on
/// `sim:high-speed` with `conveyor` after its source.
fn site(top: &str, conveyor: &str) -> String {
    format!(
        "[site]\nname = \"a\"\n{top}\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n{conveyor}\n"
    )
}

/// The line (1-based) of the first line of `text` holding `needle`.
fn line_with(text: &str, needle: &str) -> Option<usize> {
    text.lines().position(|l| l.contains(needle)).map(|i| i + 1)
}

/// `text` is refused for `key`, on the line holding `at`, with a reason holding `reason`.
#[track_caller]
fn refused(text: &str, key: &str, at: &str, reason: &str) -> ConfigError {
    let e = parse(text).expect_err(text);
    assert_eq!(e.key, key, "{e}\n{text}");
    assert_eq!(e.line, line_with(text, at), "{e}\n{text}");
    assert!(e.reason.contains(reason), "`{reason}` missing: {e}");
    assert!(!e.to_string().contains('\n'), "{e}");
    e
}

#[test]
fn density_is_t_m3_or_kg_m3_and_a_unit_mistake_is_named() {
    let c = "conveyor `c1`: ";
    refused(
        &site("", "density_t_m3 = 1600"),
        &format!("{c}density_t_m3"),
        "density_t_m3",
        "`1600` t/m³ is not a bulk density (rock is 1.2–3): it looks like kg/m³; write \
         density_t_m3 = 1.6 or density_kg_m3 = 1600",
    );
    for bad in ["25.0", "0.01", "30000"] {
        refused(
            &site("", &format!("density_t_m3 = {bad}")),
            &format!("{c}density_t_m3"),
            "density_t_m3",
            "a bulk density in t/m³ from 0.05 to 20",
        );
    }
    refused(
        &site("", "density_kg_m3 = 1.6"),
        &format!("{c}density_kg_m3"),
        "density_kg_m3",
        "it looks like t/m³; write density_kg_m3 = 1600 or density_t_m3 = 1.6",
    );
    refused(
        &site("", "density_kg_m3 = 25000"),
        &format!("{c}density_kg_m3"),
        "density_kg_m3",
        "from 50 to 20000",
    );
    refused(
        &site("", "density_t_m3 = 1.6\ndensity_kg_m3 = 1600"),
        &format!("{c}density_kg_m3"),
        "density_kg_m3",
        "not both",
    );
    // kg/m³ is kept as t/m³, the one unit inside.
    let cfg = parse(&site("", "density_kg_m3 = 1650")).expect("kg/m³");
    assert_eq!(cfg.conveyor[0].density_t_m3, Some(1.65));
    assert_eq!(cfg.conveyor[0].density_kg_m3, None);
    let cfg = parse(&site("", "density_t_m3 = 0.8")).expect("t/m³");
    assert_eq!(cfg.conveyor[0].density_t_m3, Some(0.8));
}

#[test]
fn topics_brokers_refuse_are_refused_with_the_rule() {
    let long = "p".repeat(201);
    for bad in [
        "",
        "$SYS/flowtwin",
        "plant/+",
        "plant/#",
        "pla\\u0000nt",
        long.as_str(),
        "/plant",
        "plant/",
        "plant//north",
    ] {
        refused(
            &site(&format!("[mqtt]\ntopic_prefix = \"{bad}\""), ""),
            "mqtt.topic_prefix",
            "topic_prefix",
            "a topic here is 1 to 200 characters of levels joined by `/`",
        );
    }
    let cam = "[[conveyor]]\nname = \"c2\"\nsource = \"cam.mkv\"\ncalibration = \"cal.toml\"\n";
    for bad in [
        "",
        "$SYS/broker/speed",
        "plc/+/speed",
        "plc/#",
        "plc/c2/",
        "/plc",
    ] {
        let text = format!("{}{cam}speed_topic = \"{bad}\"\n", site("", ""));
        refused(
            &text,
            "conveyor `c2`: speed_topic",
            "speed_topic",
            "none empty, without `+`, `#`",
        );
    }
    let good = format!(
        "{}{cam}speed_topic = \"plc/c2/belt_speed\"\n",
        site("[mqtt]\ntopic_prefix = \"acme/plant-1\"", "")
    );
    let cfg = parse(&good).expect("good topics");
    assert_eq!(cfg.topic("c1", "status"), "acme/plant-1/a/c1/status");
}

#[test]
fn every_value_error_names_its_line_and_its_whole_key() {
    let c = "conveyor `c1`: ";
    for (top, conveyor, key, at, reason) in [
        (
            "[mqtt]\npublish_every_s = 0",
            "",
            "mqtt.publish_every_s",
            "publish_every_s",
            "0.05",
        ),
        (
            "[mqtt]\nqueue_messages = 0",
            "",
            "mqtt.queue_messages",
            "queue_messages",
            "at least 1",
        ),
        (
            "[mqtt]\nusername = \"u\"",
            "",
            "mqtt.username",
            "username",
            "go together",
        ),
        (
            "[mqtt]\npassword = \"p\"",
            "",
            "mqtt.password",
            "password",
            "go together",
        ),
        (
            "[mqtt]\nurl = \"mqtt://\"",
            "",
            "mqtt.url",
            "url",
            "no host",
        ),
        (
            "[mqtt]\nurl = \"mqtt://h:99999\"",
            "",
            "mqtt.url",
            "url",
            "port",
        ),
        (
            "[mqtt]\nurl = \"http://h\"",
            "",
            "mqtt.url",
            "url",
            "mqtt://HOST:PORT",
        ),
        (
            "[opcua]\nmax_sessions = 0",
            "",
            "opcua.max_sessions",
            "max_sessions",
            "1 to 10000",
        ),
        (
            "[alarms]\nmin_duration_s = -1.0",
            "",
            "alarms.min_duration_s",
            "min_duration_s",
            "between",
        ),
        (
            "[alarms]\nhysteresis = 0.9",
            "",
            "alarms.hysteresis",
            "hysteresis",
            "between 0 and 0.5",
        ),
        (
            "[alarms]\ncamera_timeout_s = 0.0",
            "",
            "alarms.camera_timeout_s",
            "camera_timeout_s",
            "between",
        ),
        (
            "",
            "workers = 0",
            "conveyor `c1`: workers",
            "workers",
            "1 to 64",
        ),
        ("", "fps = -60.0", "conveyor `c1`: fps", "fps", "positive"),
        (
            "",
            "conveyor_m = 0.0",
            "conveyor `c1`: conveyor_m",
            "conveyor_m",
            "positive",
        ),
        (
            "",
            "[conveyor.limits]\nempty_area_mm2 = -1.0",
            "conveyor `c1`: limits.empty_area_mm2",
            "empty_area_mm2",
            "positive",
        ),
        (
            "",
            "limits = { line_coverage_low = 1.5 }",
            "conveyor `c1`: limits.line_coverage_low",
            "line_coverage_low",
            "between 0 and 1",
        ),
        (
            "",
            "[conveyor.limits]\nvolume_flow_high_m3_h = 100.0\nvolume_flow_low_m3_h = 200.0",
            "conveyor `c1`: limits.volume_flow_low_m3_h",
            "volume_flow_low_m3_h",
            "not below",
        ),
    ] {
        let text = site(top, conveyor);
        let e = refused(&text, key, at, reason);
        assert!(e.line.is_some(), "{e}");
        assert!(
            !key.starts_with(c) || e.line > line_with(&text, "name = \"c1\""),
            "{e}"
        );
    }
    // The second conveyor's value, not the first's.
    let two = format!(
        "{}[[conveyor]]\nname = \"c2\"\nsource = \"sim:low-speed\"\nworkers = 100\n",
        site("", "workers = 2")
    );
    refused(&two, "conveyor `c2`: workers", "workers = 100", "1 to 64");
}

#[test]
fn long_values_are_cut_in_one_short_line() {
    let huge = "x".repeat(70_000);
    for (text, key) in [
        (
            site(&format!("[mqtt]\ntopic_prefix = \"{huge}\""), ""),
            "mqtt.topic_prefix",
        ),
        (
            site(&format!("[rerun]\nconnect = \"{huge}\""), ""),
            "rerun.connect",
        ),
        (site(&format!("[mqtt]\nurl = \"{huge}\""), ""), "mqtt.url"),
        (
            site(
                "",
                &format!("[[conveyor]]\nname = \"{huge}\"\nsource = \"sim:x\""),
            ),
            "conveyor.name",
        ),
        (
            site("", "").replace("sim:high-speed", &format!("sim:{huge}")),
            "conveyor `c1`: source",
        ),
        (
            site(&format!("[[shift]]\nstart = \"{huge}\""), ""),
            "shift.start",
        ),
        (
            site("[mqtt]\npublish_every_s = 1e308", ""),
            "mqtt.publish_every_s",
        ),
        (
            site("", "density_t_m3 = 1e308"),
            "conveyor `c1`: density_t_m3",
        ),
        (
            site("", "[conveyor.limits]\nlump_height_mm = -1e300"),
            "conveyor `c1`: limits.lump_height_mm",
        ),
        (
            site(&format!("[mqtt]\npublish_every_s = \"{huge}\""), ""),
            "mqtt.publish_every_s",
        ),
        (
            site(&format!("{huge} = 1"), ""),
            &format!("{}…", "x".repeat(59)),
        ),
    ] {
        let e = parse(&text).expect_err(key);
        let shown = e.to_string();
        assert_eq!(e.key, key, "{}", cut(&shown));
        assert!(
            shown.chars().count() < 250,
            "{} characters: {}",
            shown.len(),
            cut(&shown)
        );
        assert!(!shown.contains('\n'), "{shown}");
        assert!(e.line.is_some(), "{shown}");
    }
    assert_eq!(cut("short"), "short");
    assert_eq!(cut(&"y".repeat(60)), "y".repeat(60));
    assert_eq!(cut(&"y".repeat(61)), format!("{}…", "y".repeat(59)));
    assert_eq!(cut("a\nb\0"), "a\\nb\\u{0}");
}

#[test]
fn shift_starts_are_two_digits_a_colon_two_digits() {
    for bad in [
        "+6:00",
        "+06:0",
        "6:00 ",
        " 6:00",
        "06:+0",
        "٠٦:٠٠",
        "24:00",
        "06-00",
    ] {
        assert_eq!(parse_hhmm(bad), None, "{bad}");
        refused(
            &site(&format!("[[shift]]\nstart = \"{bad}\""), ""),
            "shift.start",
            "start",
            "HH:MM",
        );
    }
    assert_eq!(parse_hhmm("23:59"), Some((23, 59)));
    assert_eq!(parse_hhmm("00:00"), Some((0, 0)));
}

#[test]
fn conveyor_names_equal_but_for_case_are_refused() {
    let text = format!(
        "{}[[conveyor]]\nname = \"C1\"\nsource = \"sim:low-speed\"\n",
        site("", "")
    );
    refused(&text, "conveyor.name", "\"C1\"", "differ only in case");
}

#[test]
fn an_empty_state_dir_is_refused() {
    let text = "[site]\nname = \"a\"\nstate_dir = \"\"\n[[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed\"\n";
    refused(text, "site.state_dir", "state_dir", "empty");
}

#[test]
fn a_ca_file_goes_with_a_tls_broker_and_is_a_pem_certificate() {
    let dir = tempfile::tempdir().expect("tmp");
    let pem = dir.path().join("ca.pem");
    std::fs::write(
        &pem,
        "-----BEGIN CERTIFICATE-----\nMIIB\n-----END CERTIFICATE-----\n",
    )
    .expect("pem");
    let der = dir.path().join("ca.der");
    std::fs::write(&der, [0x30, 0x82, 0x01, 0x0a]).expect("der");
    let mqtt = |url: &str, ca: &Path| {
        site(
            &format!("[mqtt]\n{url}\nca_file = \"{}\"", ca.display()),
            "",
        )
    };
    refused(
        &mqtt("url = \"mqtt://broker:1883\"", &pem),
        "mqtt.ca_file",
        "ca_file",
        "is plain MQTT",
    );
    refused(
        &mqtt("url = \"tcp://broker:1883\"", &pem),
        "mqtt.ca_file",
        "ca_file",
        "mqtts://",
    );
    refused(
        &mqtt("", &pem),
        "mqtt.ca_file",
        "ca_file",
        "embedded broker",
    );
    let e = refused(
        &mqtt("url = \"mqtts://broker:8883\"", &der),
        "mqtt.ca_file",
        "ca_file",
        "not a PEM certificate",
    );
    assert!(e.reason.contains("ca.der"), "{e}");
    let e = refused(
        &mqtt(
            "url = \"mqtts://broker:8883\"",
            &dir.path().join("none.pem"),
        ),
        "mqtt.ca_file",
        "ca_file",
        "cannot read",
    );
    assert!(e.reason.contains("none.pem"), "{e}");
    // Relative: from the site file's directory.
    let e = refused(
        &site("[mqtt]\nurl = \"mqtts://broker\"\nca_file = \"ca.pem\"", ""),
        "mqtt.ca_file",
        "ca_file",
        "cannot read",
    );
    assert!(e.reason.contains("/plant/ca.pem"), "{e}");
    let cfg = parse(&mqtt("url = \"ssl://broker:8883\"", &pem)).expect("TLS with a PEM");
    assert_eq!(cfg.mqtt.ca_file.as_deref(), Some(pem.as_path()));
}

#[test]
fn rerun_connect_is_a_proxy_url_or_host_port() {
    for bad in [
        "garbage",
        "",
        "http://127.0.0.1:9876/proxy",
        "rerun+http://127.0.0.1:9876",
        "rerun+http://127.0.0.1:9876/other",
        "rerun+http://:9876/proxy",
        "127.0.0.1:port",
        "rerun+http://h:99999/proxy",
    ] {
        refused(
            &site(&format!("[rerun]\nconnect = \"{bad}\""), ""),
            "rerun.connect",
            "connect",
            "rerun+http://HOST:PORT/proxy",
        );
    }
    for good in [
        "rerun+http://127.0.0.1:9876/proxy",
        "rerun+https://viewer.example:443/proxy",
        "rerun://viewer.example/proxy",
        "127.0.0.1:9876",
        "viewer:9876",
        "[::1]:9876",
    ] {
        let cfg = parse(&site(&format!("[rerun]\nconnect = \"{good}\""), "")).expect(good);
        assert_eq!(cfg.rerun.map(|r| r.connect).as_deref(), Some(good));
    }
}

#[test]
fn a_speed_on_a_sim_source_is_a_warning() {
    // The site file of the program's contract gives `speed_m_s` with `sim:`: taken, and said.
    for (given, key) in [
        ("speed_m_s = 2.0", "speed_m_s"),
        ("speed_csv = \"speed.csv\"", "speed_csv"),
    ] {
        let text = site("", given);
        let cfg = parse(&text).expect("a speed on sim: is taken");
        let line = line_with(&text, key).expect("line");
        assert_eq!(cfg.warnings.len(), 1, "{:?}", cfg.warnings);
        assert!(
            cfg.warnings[0]
                .starts_with(&format!("/plant/site.toml:{line}: conveyor `c1`: {key}: "))
                && cfg.warnings[0].contains("carries its own belt speed"),
            "{:?}",
            cfg.warnings
        );
    }
    refused(
        &site("", "speed_m_s = 2.0\nspeed_topic = \"plc/speed\""),
        "conveyor `c1`: speed_topic",
        "speed_topic",
        "give one of",
    );
    let text = site("", "speed_topic = \"plc/c1/speed\"");
    let cfg = parse(&text).expect("a topic's speed on sim: is taken");
    let line = line_with(&text, "speed_topic").expect("line");
    assert_eq!(cfg.warnings.len(), 1, "{:?}", cfg.warnings);
    assert!(
        cfg.warnings[0].starts_with(&format!(
            "/plant/site.toml:{line}: conveyor `c1`: speed_topic: "
        )),
        "{:?}",
        cfg.warnings
    );
    assert!(parse(GOOD).expect("good").warnings.is_empty());
}

#[test]
fn a_value_of_the_wrong_type_or_a_missing_key_names_its_key() {
    for (text, key, at, reason) in [
        (
            site("[mqtt]\npublish_every_s = \"1\"", ""),
            "mqtt.publish_every_s",
            "publish_every_s",
            "invalid type",
        ),
        (
            site("", "fps = \"60\""),
            "conveyor `c1`: fps",
            "fps",
            "expected f64",
        ),
        (
            site("", "[conveyor.limits]\nempty_area_mm2 = \"1\""),
            "conveyor `c1`: limits.empty_area_mm2",
            "empty_area_mm2",
            "invalid type",
        ),
        (
            site("[[shift]]\nstart = 6", ""),
            "shift.start",
            "start",
            "expected a string",
        ),
        (
            format!("{}[[conveyor]]\nname = \"c2\"\n", site("", "")),
            "conveyor `c2`",
            "[[conveyor]]\n",
            "missing field `source`",
        ),
    ] {
        let e = parse(&text).expect_err(&text);
        assert_eq!(e.key, key, "{e}");
        assert!(e.reason.contains(reason), "{e}");
        if at == "[[conveyor]]\n" {
            assert_eq!(
                e.line,
                text.rfind("[[conveyor]]")
                    .map(|o| text[..o].lines().count() + 1),
                "{e}"
            );
        } else {
            assert_eq!(e.line, line_with(&text, at), "{e}");
        }
    }
}

#[test]
fn too_many_conveyors_for_modbus_names_the_modbus_section() {
    let mut text = site("[modbus]\nlisten = \"127.0.0.1:5020\"", "");
    for i in 2..=crate::modbus::MAX_CONVEYORS + 1 {
        text.push_str(&format!(
            "[[conveyor]]\nname = \"c{i}\"\nsource = \"sim:low-speed\"\n"
        ));
    }
    refused(
        &text,
        "modbus",
        "[modbus]",
        "the register map holds 650 at most",
    );
}

#[test]
fn the_modbus_section_takes_four_word_orders_and_bounded_connections() {
    let text = site(
        "[modbus]\nlisten = \"127.0.0.1:5020\"\nword_order = \"DCBA\"\nmax_connections = 8",
        "",
    );
    let cfg = parse(&text).expect("a good [modbus]");
    let m = cfg.modbus.expect("[modbus]");
    assert_eq!(
        (
            m.word_order.get_ref().as_str(),
            m.max_connections,
            m.idle_timeout_s
        ),
        ("DCBA", 8, 60.0)
    );
    refused(
        &site("[modbus]\nword_order = \"little\"", ""),
        "modbus.word_order",
        "word_order",
        "`little`: one of ABCD, CDAB, BADC, DCBA",
    );
    refused(
        &site("[modbus]\nmax_connections = 0", ""),
        "modbus.max_connections",
        "max_connections",
        "between 1 and 10000",
    );
    refused(
        &site("[opcua]\nanonymous = false", ""),
        "opcua.anonymous",
        "anonymous",
        "no one could open a session",
    );
}
