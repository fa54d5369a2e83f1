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
        (&opcua_user, "opcua.user.password", Some(5), "at least 8"),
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
            Some(4),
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
