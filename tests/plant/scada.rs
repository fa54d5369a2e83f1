//! `flowtwin serve` with its OPC UA and Modbus TCP servers beside MQTT, read by the crates' own
//! clients (async-opcua's and tokio-modbus's) while a simulated conveyor runs, and checked against
//! the MQTT messages of the same periods (the embedded broker, read by rumqttc). Bad clients (garbage
//! bytes, unknown nodes, writes, oversized reads) get protocol errors while the others go on.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::brokers::Subscriber;
use crate::support::child::{Guarded, SpawnGuarded};
use crate::support::net::{free_port, wait_for_port};
use opcua::client::{ClientBuilder, DataChangeCallback, IdentityToken, Session};
use opcua::crypto::SecurityPolicy;
use opcua::types::{
    AttributeId, BrowseDescription, BrowseDirection, BrowseResultMask, CallMethodRequest,
    DataValue, EUInformation, MessageSecurityMode, MonitoredItemCreateRequest, MonitoringMode,
    MonitoringParameters, NodeClassMask, NodeId, ObjectId, ReadValueId, ReferenceTypeId,
    StatusCode, TimestampsToReturn, Variant, WriteValue,
};

pub(crate) struct Ports {
    pub(crate) mqtt: u16,
    pub(crate) opcua: u16,
    pub(crate) modbus: u16,
}

/// A site with one simulated conveyor (density 1.6), the embedded broker, OPC UA with the user
/// `operator`, and Modbus, all on free ports; periods of 0.5 s.
pub(crate) fn site_file(dir: &Path) -> (PathBuf, Ports) {
    let ports = Ports {
        mqtt: free_port(),
        opcua: free_port(),
        modbus: free_port(),
    };
    let p = dir.join("site.toml");
    std::fs::write(
        &p,
        format!(
            "[site]\nname = \"test\"\nstate_dir = \"state\"\n\n\
             [mqtt]\nlisten = \"127.0.0.1:{}\"\npublish_every_s = 0.5\n\n\
             [opcua]\nendpoint = \"opc.tcp://127.0.0.1:{}\"\ntrust_client_certs = true\n\
             [[opcua.user]]\nname = \"operator\"\npassword = \"belt-scale-7\"\n\n\
             [modbus]\nlisten = \"127.0.0.1:{}\"\n\n\
             [[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed@11\"\ndensity_t_m3 = 1.6\n",
            ports.mqtt, ports.opcua, ports.modbus
        ),
    )
    .expect("site file");
    (p, ports)
}

/// The service, stopped with SIGTERM when dropped; its stderr is kept for the failure messages.
pub(crate) struct Serve {
    /// Killed when dropped (a failed test), stopped with SIGTERM by [`Serve::stop`].
    child: Guarded,
    stderr: Arc<Mutex<String>>,
}

impl Serve {
    pub(crate) fn start(site: &Path, ports: &Ports) -> Serve {
        let mut child = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
            .arg("serve")
            .arg("--config")
            .arg(site)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn_guarded()
            .expect("flowtwin serve");
        let stderr = Arc::new(Mutex::new(String::new()));
        if let Some(mut e) = child.stderr.take() {
            let s = stderr.clone();
            std::thread::spawn(move || {
                let mut buf = [0u8; 4096];
                while let Ok(n) = e.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    s.lock()
                        .expect("stderr")
                        .push_str(&String::from_utf8_lossy(&buf[..n]));
                }
            });
        }
        let serve = Serve { child, stderr };
        for port in [ports.mqtt, ports.opcua, ports.modbus] {
            assert!(
                wait_for_port(port, Duration::from_secs(60)),
                "port {port} never opened; stderr:\n{}",
                serve.stderr()
            );
        }
        serve
    }

    fn stderr(&self) -> String {
        self.stderr.lock().expect("stderr").clone()
    }

    /// SIGTERM, and the exit status 128 + 15 a clean stop gives.
    pub(crate) fn stop(mut self) -> String {
        let _ = Command::new("kill")
            .arg("-TERM")
            .arg(self.child.id().to_string())
            .status();
        let status = self.child.wait().expect("serve ends");
        std::thread::sleep(Duration::from_millis(200));
        let err = self.stderr();
        assert_eq!(status.code(), Some(143), "stderr:\n{err}");
        err
    }
}

/// The MQTT message of the period that ended at `time` (RFC 3339, ms), once it has arrived.
pub(crate) fn measurement_at(mqtt: &Subscriber, time: &str) -> Option<serde_json::Value> {
    mqtt.of("/measurements")
        .into_iter()
        .find(|m| m["time"] == time)
}

pub(crate) fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime")
}

/// A session on the server's endpoint: the `None` one, or `Basic256Sha256` with a password.
async fn session(
    pki: &Path,
    port: u16,
    secure: bool,
    user: IdentityToken,
) -> Result<Arc<Session>, String> {
    let mut client = ClientBuilder::new()
        .application_name("flowtwin test client")
        .application_uri("urn:flowtwin-test-client")
        .pki_dir(pki)
        .create_sample_keypair(true)
        .trust_server_certs(true)
        .session_retry_limit(3)
        .client()
        .map_err(|e| format!("client: {e:?}"))?;
    let (policy, mode) = if secure {
        (
            SecurityPolicy::Basic256Sha256,
            MessageSecurityMode::SignAndEncrypt,
        )
    } else {
        (SecurityPolicy::None, MessageSecurityMode::None)
    };
    let url = format!("opc.tcp://127.0.0.1:{port}/");
    let (session, event_loop) = client
        .connect_to_matching_endpoint((url.as_str(), policy.to_str(), mode), user)
        .await
        .map_err(|e| format!("connect: {e}"))?;
    event_loop.spawn();
    tokio::time::timeout(Duration::from_secs(20), session.wait_for_connection())
        .await
        .map_err(|_| "the session never connected".to_string())?;
    Ok(session)
}

fn ns_node(ns: u16, path: &str) -> NodeId {
    NodeId::new(ns, path.to_owned())
}

async fn namespace_index(s: &Session) -> u16 {
    crate::support::opcua::namespace_index(s)
        .await
        .expect("flowtwin's namespace")
}

/// The browse names below a node (forward hierarchical references).
async fn children(s: &Session, node: NodeId) -> Vec<String> {
    let r = s
        .browse(
            &[BrowseDescription {
                node_id: node,
                browse_direction: BrowseDirection::Forward,
                reference_type_id: ReferenceTypeId::HierarchicalReferences.into(),
                include_subtypes: true,
                node_class_mask: NodeClassMask::all().bits(),
                result_mask: BrowseResultMask::All as u32,
            }],
            1000,
            None,
        )
        .await
        .expect("browse");
    r[0].references
        .iter()
        .flatten()
        .map(|r| r.browse_name.name.as_ref().to_owned())
        .collect()
}

async fn read_values(s: &Session, ids: &[NodeId]) -> Vec<DataValue> {
    s.read(
        &ids.iter()
            .map(|id| ReadValueId {
                node_id: id.clone(),
                attribute_id: AttributeId::Value as u32,
                ..Default::default()
            })
            .collect::<Vec<_>>(),
        TimestampsToReturn::Both,
        0.0,
    )
    .await
    .expect("read")
}

fn double(v: &DataValue) -> f64 {
    match &v.value {
        Some(Variant::Double(d)) => *d,
        other => panic!("not a Double: {other:?} ({:?})", v.status),
    }
}

const VARIABLES: [&str; 10] = [
    "VolumeFlow",
    "MassFlow",
    "CrossSection",
    "LoadOffset",
    "PeakHeight",
    "BeltSpeed",
    "Totalizer",
    "MasterTotalizer",
    "VolumeTotalizer",
    "MasterVolumeTotalizer",
];

/// Waits for a period with frames (the simulated belt is tared first) after material has passed:
/// `BeltSpeed` and `MasterTotalizer` Good and above 0.
async fn first_period(s: &Session, ns: u16) {
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        let v = read_values(
            s,
            &[
                ns_node(ns, "Conveyors/c1/BeltSpeed"),
                ns_node(ns, "Conveyors/c1/MasterTotalizer"),
            ],
        )
        .await;
        let above_0 = |d: &DataValue| {
            d.status.is_some_and(|st| st.is_good())
                && matches!(d.value, Some(Variant::Double(x)) if x > 0.0)
        };
        if v.iter().all(above_0) {
            return;
        }
        assert!(
            Instant::now() < until,
            "no period with frames and material after 60 s: {v:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[test]
fn opc_ua_clients_browse_read_subscribe_and_only_a_user_resets_the_totalizer() {
    let dir = tempfile::tempdir().expect("tmp");
    let (site, ports) = site_file(dir.path());
    let pki = dir.path().join("client-pki");
    let serve = Serve::start(&site, &ports);
    let mqtt = Subscriber::start(ports.mqtt, "scada-test");
    let rt = runtime();
    let (before_reset, master_at_reset) = rt.block_on(async {
        let anon = session(&pki, ports.opcua, false, IdentityToken::Anonymous)
            .await
            .unwrap_or_else(|e| panic!("anonymous session: {e}\n{}", serve.stderr()));
        let ns = namespace_index(&anon).await;
        browse_the_address_space(&anon, ns).await;
        first_period(&anon, ns).await;
        let ids = every_variable_as_the_mqtt_message(&anon, ns, &mqtt).await;
        let got = subscribe_to_the_master_totalizer(&anon, ns).await;
        send_garbage_to(ports.opcua);
        tokio::time::sleep(Duration::from_secs(4)).await;
        let seen = got.lock().expect("got").clone();
        assert!(
            seen.len() >= 5,
            "notifications in 4 s at 0.5 s periods: {seen:?}"
        );
        assert!(
            seen.windows(2).all(|w| w[1] >= w[0]) && seen.last() > seen.first(),
            "MasterTotalizer grows: {seen:?}"
        );
        bad_requests_are_refused(&anon, ns, &ids).await;
        let reset = only_the_operator_resets(&anon, ns, &ids, &pki, ports.opcua, &serve).await;
        let _ = anon.disconnect().await;
        reset
    });
    let log = serve.stop();
    assert!(
        log.contains("c1: the shift totaliser was reset by OPC UA user operator"),
        "{log}"
    );
    // The refused login was told, and its answer held back.
    assert!(
        log.contains("OPC UA: login as \"operator\" refused (1 in a row); answered after 250 ms"),
        "{log}"
    );
    let reset_event = mqtt
        .of("/c1/events")
        .into_iter()
        .find(|e| e["alarm"] == "totalizer_reset")
        .expect("the reset's event");
    assert_eq!(
        reset_event["detail"], "the shift totaliser was reset by OPC UA user operator",
        "{reset_event}"
    );
    let shift = the_reset_is_persisted(dir.path(), before_reset, master_at_reset);
    // After a restart the reset holds: the shift total goes on from the reset, not from before it.
    let serve = Serve::start(&site, &ports);
    rt.block_on(the_reset_holds_after_a_restart(
        &pki,
        ports.opcua,
        shift,
        before_reset,
    ));
    serve.stop();
}

#[test]
fn with_anonymous_off_only_a_configured_user_opens_a_session() {
    let dir = tempfile::tempdir().expect("tmp");
    let (site, ports) = site_file(dir.path());
    let text = std::fs::read_to_string(&site).expect("site");
    std::fs::write(
        &site,
        text.replace(
            "trust_client_certs = true\n",
            "trust_client_certs = true\nanonymous = false\n",
        ),
    )
    .expect("site");
    let pki = dir.path().join("client-pki");
    let serve = Serve::start(&site, &ports);
    let rt = runtime();
    rt.block_on(async {
        for secure in [false, true] {
            let anon = session(&pki, ports.opcua, secure, IdentityToken::Anonymous).await;
            assert!(
                anon.is_err(),
                "an anonymous session (secure: {secure}) was let in"
            );
        }
        let operator = session(
            &pki,
            ports.opcua,
            true,
            IdentityToken::UserName("operator".into(), "belt-scale-7".into()),
        )
        .await
        .unwrap_or_else(|e| panic!("the operator's session: {e}\n{}", serve.stderr()));
        let ns = namespace_index(&operator).await;
        first_period(&operator, ns).await;
        let _ = operator.disconnect().await;
    });
    serve.stop();
}

/// Every node of docs/formats.md by its browse path from Objects, each level named in flowtwin's
/// namespace (`2:Conveyors/2:c1/2:VolumeFlow`), as a SCADA package binds its tags; the node it
/// resolves to is the documented node id.
async fn every_documented_path_resolves_by_browse_name(s: &Session, ns: u16, alarms: &[String]) {
    use opcua::types::{BrowsePath, QualifiedName, RelativePath, RelativePathElement};
    let leaves: Vec<String> = VARIABLES
        .iter()
        .chain(&["State", "Alarms", "ResetTotalizer"])
        .map(|v| v.to_string())
        .chain(alarms.iter().map(|a| format!("Alarms/{a}")))
        .collect();
    let paths: Vec<BrowsePath> = leaves
        .iter()
        .map(|leaf| BrowsePath {
            starting_node: ObjectId::ObjectsFolder.into(),
            relative_path: RelativePath {
                elements: Some(
                    ["Conveyors", "c1"]
                        .into_iter()
                        .chain(leaf.split('/'))
                        .map(|name| RelativePathElement {
                            reference_type_id: ReferenceTypeId::HierarchicalReferences.into(),
                            is_inverse: false,
                            include_subtypes: true,
                            target_name: QualifiedName::new(ns, name),
                        })
                        .collect(),
                ),
            },
        })
        .collect();
    let results = s
        .translate_browse_paths_to_node_ids(&paths)
        .await
        .expect("TranslateBrowsePathsToNodeIds answered");
    assert_eq!(results.len(), leaves.len());
    for (leaf, r) in leaves.iter().zip(&results) {
        assert_eq!(
            r.status_code,
            StatusCode::Good,
            "{ns}:Conveyors/{ns}:c1/…/{leaf}"
        );
        let targets = r.targets.as_deref().unwrap_or_default();
        assert_eq!(targets.len(), 1, "{leaf}: {targets:?}");
        assert_eq!(
            targets[0].target_id.node_id,
            ns_node(ns, &format!("Conveyors/c1/{leaf}")),
            "{leaf}"
        );
    }
    // The same path in namespace 0 names nothing of flowtwin's.
    let wrong = BrowsePath {
        starting_node: ObjectId::ObjectsFolder.into(),
        relative_path: RelativePath {
            elements: Some(vec![RelativePathElement {
                reference_type_id: ReferenceTypeId::HierarchicalReferences.into(),
                is_inverse: false,
                include_subtypes: true,
                target_name: QualifiedName::new(0, "Conveyors"),
            }]),
        },
    };
    let r = s
        .translate_browse_paths_to_node_ids(&[wrong])
        .await
        .expect("answered");
    assert_eq!(r[0].status_code, StatusCode::BadNoMatch, "{r:?}");
}

/// Objects → Conveyors → c1 with every variable, the alarms and the method; engineering units as
/// UNECE codes.
async fn browse_the_address_space(anon: &Session, ns: u16) {
    let objects = children(anon, ObjectId::ObjectsFolder.into()).await;
    assert!(objects.contains(&"Conveyors".to_string()), "{objects:?}");
    assert_eq!(children(anon, ns_node(ns, "Conveyors")).await, vec!["c1"]);
    let c1 = children(anon, ns_node(ns, "Conveyors/c1")).await;
    for name in VARIABLES
        .iter()
        .chain(&["State", "Alarms", "ResetTotalizer"])
    {
        assert!(c1.contains(&name.to_string()), "{name} missing in {c1:?}");
    }
    let alarms = children(anon, ns_node(ns, "Conveyors/c1/Alarms")).await;
    assert!(alarms.contains(&"camera_lost".to_string()), "{alarms:?}");
    every_documented_path_resolves_by_browse_name(anon, ns, &alarms).await;
    assert_eq!(alarms.len(), 13, "{alarms:?}");
    assert!(
        alarms.contains(&"totals_not_saved".to_string())
            && alarms.contains(&"speed_missing".to_string()),
        "{alarms:?}"
    );

    // Engineering units: UNECE codes as unitId.
    let eu = read_values(
        anon,
        &[ns_node(ns, "Conveyors/c1/VolumeFlow/EngineeringUnits")],
    )
    .await;
    let Some(Variant::ExtensionObject(o)) = &eu[0].value else {
        panic!("EngineeringUnits: {eu:?}")
    };
    let eu = o.inner_as::<EUInformation>().expect("an EUInformation");
    assert_eq!(eu.unit_id, 0x4D5148, "MQH (m³/h)");
    assert_eq!(eu.display_name.text.as_ref(), "m³/h");
}

/// Every variable once the first period has closed: good, finite, freshly stamped, and equal to the
/// MQTT message of the same period. Returns the variables' ids (with `State` last).
async fn every_variable_as_the_mqtt_message(
    anon: &Session,
    ns: u16,
    mqtt: &Subscriber,
) -> Vec<NodeId> {
    let ids: Vec<NodeId> = VARIABLES
        .iter()
        .map(|v| ns_node(ns, &format!("Conveyors/c1/{v}")))
        .chain([ns_node(ns, "Conveyors/c1/State")])
        .collect();
    let first = read_values(anon, &ids).await;
    for (name, v) in VARIABLES.iter().zip(&first) {
        assert!(v.status.is_some_and(|s| s.is_good()), "{name}: {v:?}");
        assert!(double(v).is_finite(), "{name}: {v:?}");
        let ts = v.source_timestamp.expect("a source timestamp").as_chrono();
        let age = (chrono::Utc::now() - ts).num_milliseconds();
        assert!(
            (-100..3000).contains(&age),
            "{name}: source time {ts}, {age} ms old"
        );
    }
    assert!(
        (double(&first[5]) - 6.0).abs() < 0.1,
        "high-speed: 6 m/s, got {:?}",
        first[5]
    );
    let Some(Variant::String(state)) = &first[10].value else {
        panic!("State: {:?}", first[10])
    };
    assert!(
        ["ok", "warning", "fault"].contains(&state.as_ref()),
        "{state}"
    );
    // The values are those of the MQTT message of the same period.
    let time = opcua_time(&first[0]);
    let m = wait_for_message(mqtt, &time).await;
    for (name, key, v) in [
        ("VolumeFlow", "volume_flow_m3_h", &first[0]),
        ("MassFlow", "mass_flow_t_h", &first[1]),
        ("CrossSection", "area_mm2", &first[2]),
        ("BeltSpeed", "belt_speed_m_s", &first[5]),
        ("MasterTotalizer", "total_t", &first[7]),
    ] {
        if opcua_time(v) == time {
            let want = m[key].as_f64().expect(key);
            assert!(
                (double(v) - want).abs() <= 1e-9 * want.abs().max(1.0),
                "{name}: {v:?} vs {key} {want}"
            );
        }
    }
    ids
}

/// A subscription to MasterTotalizer; the values it is notified of.
async fn subscribe_to_the_master_totalizer(anon: &Session, ns: u16) -> Arc<Mutex<Vec<f64>>> {
    // A subscription sees MasterTotalizer grow, period after period.
    let got = Arc::new(Mutex::new(Vec::<f64>::new()));
    let g = got.clone();
    let sub = anon
        .create_subscription(
            Duration::from_millis(100),
            100,
            20,
            1000,
            0,
            true,
            DataChangeCallback::new(move |v, _| {
                if let Some(Variant::Double(d)) = v.value {
                    g.lock().expect("got").push(d);
                }
            }),
        )
        .await
        .expect("subscription");
    let made = anon
        .create_monitored_items(
            sub,
            TimestampsToReturn::Both,
            vec![MonitoredItemCreateRequest {
                item_to_monitor: ReadValueId {
                    node_id: ns_node(ns, "Conveyors/c1/MasterTotalizer"),
                    attribute_id: AttributeId::Value as u32,
                    ..Default::default()
                },
                monitoring_mode: MonitoringMode::Reporting,
                requested_parameters: MonitoringParameters {
                    sampling_interval: 0.0,
                    queue_size: 10,
                    discard_oldest: true,
                    ..Default::default()
                },
            }],
        )
        .await
        .expect("monitored item");
    assert!(made[0].result.status_code.is_good(), "{made:?}");
    got
}

/// A client that sends garbage to the OPC UA port loses only its own connection.
fn send_garbage_to(port: u16) {
    let mut junk = std::net::TcpStream::connect(("127.0.0.1", port)).expect("connect");
    let _ = junk.write_all(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n\x00\xff\x13\x37");
    junk.set_read_timeout(Some(Duration::from_secs(5))).ok();
    let mut buf = [0u8; 256];
    let _ = junk.read(&mut buf);
}

/// An unknown node, a write to a read-only one and an anonymous method call are refused, and the
/// session is still served.
async fn bad_requests_are_refused(anon: &Session, ns: u16, ids: &[NodeId]) {
    let unknown = read_values(anon, &[ns_node(ns, "Conveyors/c9/VolumeFlow")]).await;
    assert_eq!(
        unknown[0].status,
        Some(StatusCode::BadNodeIdUnknown),
        "{unknown:?}"
    );
    let written = anon
        .write(&[WriteValue {
            node_id: ns_node(ns, "Conveyors/c1/VolumeFlow"),
            attribute_id: AttributeId::Value as u32,
            index_range: Default::default(),
            value: DataValue::new_now(Variant::Double(0.0)),
        }])
        .await
        .expect("write answered");
    assert!(
        [StatusCode::BadNotWritable, StatusCode::BadUserAccessDenied].contains(&written[0]),
        "{written:?}"
    );
    let reset = CallMethodRequest {
        object_id: ns_node(ns, "Conveyors/c1"),
        method_id: ns_node(ns, "Conveyors/c1/ResetTotalizer"),
        input_arguments: None,
    };
    let refused = anon.call_one(reset.clone()).await.expect("call answered");
    assert_eq!(refused.status_code, StatusCode::BadUserAccessDenied);
    let still = read_values(anon, ids).await;
    assert!(
        still[0].status.is_some_and(|s| s.is_good()),
        "still served: {still:?}"
    );
}

/// A wrong password is refused; the configured user resets the shift totaliser, never the master.
/// Returns the shift total before the reset and the master total after it.
async fn only_the_operator_resets(
    anon: &Session,
    ns: u16,
    ids: &[NodeId],
    pki: &Path,
    port: u16,
    serve: &Serve,
) -> (f64, f64) {
    let reset = CallMethodRequest {
        object_id: ns_node(ns, "Conveyors/c1"),
        method_id: ns_node(ns, "Conveyors/c1/ResetTotalizer"),
        input_arguments: None,
    };
    let t = std::time::Instant::now();
    let wrong = session(
        pki,
        port,
        true,
        IdentityToken::UserName("operator".into(), "not-the-password".into()),
    )
    .await;
    assert!(wrong.is_err(), "a wrong password was let in");
    assert!(
        t.elapsed() >= Duration::from_millis(250),
        "refused in {:?}: a password guess is not slowed",
        t.elapsed()
    );
    let operator = session(
        pki,
        port,
        true,
        IdentityToken::UserName("operator".into(), "belt-scale-7".into()),
    )
    .await
    .unwrap_or_else(|e| panic!("the operator's session: {e}\n{}", serve.stderr()));
    let v = read_values(&operator, ids).await;
    let before = double(&v[6]);
    assert!(before > 0.0, "a shift total before the reset: {v:?}");
    let done = operator.call_one(reset).await.expect("call answered");
    assert_eq!(done.status_code, StatusCode::Good, "{done:?}");
    // The next period carries the reset.
    tokio::time::sleep(Duration::from_millis(1200)).await;
    let after = read_values(anon, ids).await;
    assert!(
        double(&after[6]) < before / 2.0,
        "Totalizer {before} → {:?}",
        after[6]
    );
    assert!(
        double(&after[7]) >= double(&v[7]),
        "MasterTotalizer is never reset"
    );
    let _ = operator.disconnect().await;
    (before, double(&after[7]))
}

/// The server's key is private to it, and the totals file holds the reset; returns the persisted
/// shift total.
fn the_reset_is_persisted(dir: &Path, before_reset: f64, master_at_reset: f64) -> f64 {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let key = dir.join("state/opcua-pki/private/private.pem");
        let mode = std::fs::metadata(&key)
            .expect("the server's key")
            .permissions()
            .mode();
        assert_eq!(mode & 0o077, 0, "{}: mode {mode:o}", key.display());
    }
    let totals: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.join("state/c1.totals.json")).expect("totals file"),
    )
    .expect("totals json");
    let shift = totals["shift_total_t"].as_f64().expect("shift total");
    let master = totals["total_t"].as_f64().expect("total");
    assert!(
        shift < before_reset / 2.0,
        "persisted: shift {shift}, before the reset {before_reset}"
    );
    assert!(master >= master_at_reset, "{master} < {master_at_reset}");
    shift
}

/// After a restart the shift total goes on from the reset, and the master total still holds what
/// the reset took from the shift.
async fn the_reset_holds_after_a_restart(pki: &Path, port: u16, shift: f64, before_reset: f64) {
    let anon = session(pki, port, false, IdentityToken::Anonymous)
        .await
        .expect("session after the restart");
    let ns = namespace_index(&anon).await;
    first_period(&anon, ns).await;
    let v = read_values(
        &anon,
        &[
            ns_node(ns, "Conveyors/c1/Totalizer"),
            ns_node(ns, "Conveyors/c1/MasterTotalizer"),
        ],
    )
    .await;
    assert!(double(&v[0]) >= shift, "{v:?}");
    assert!(
        double(&v[1]) - double(&v[0]) >= before_reset * 0.99,
        "the master total keeps what the reset took from the shift: {v:?}, before {before_reset}"
    );
    let _ = anon.disconnect().await;
}

/// A value's source timestamp as the MQTT `time` writes it.
pub(crate) fn opcua_time(v: &DataValue) -> String {
    v.source_timestamp
        .map(|t| {
            t.as_chrono()
                .to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
        })
        .unwrap_or_default()
}

pub(crate) async fn wait_for_message(mqtt: &Subscriber, time: &str) -> serde_json::Value {
    let until = Instant::now() + Duration::from_secs(5);
    loop {
        if let Some(m) = measurement_at(mqtt, time) {
            return m;
        }
        assert!(
            Instant::now() < until,
            "no MQTT message of the period ending {time}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
