//! OPC UA (`[opcua]` in the site file): each conveyor's last period as variables a control room
//! browses and subscribes to, and the `ResetTotalizer` method.
//!
//! Namespace `urn:flowtwin`; under Objects, `Conveyors/<name>/` holds the variables of
//! [`VARIABLES`] (Double, with `EngineeringUnits` as UNECE codes and the period's end as source
//! timestamp), `State`, the alarms as Booleans under `Alarms/`, and the method. Every value is set
//! from the [`Board`] when a period closes, so it is the period the MQTT message carries.
//!
//! Access: the `None` endpoint lets anonymous clients read and subscribe (`anonymous = false` takes
//! it and anonymous sessions away); the `Basic256Sha256` (sign and encrypt) endpoint, with the
//! certificate made on first start, also takes the configured users' passwords. Only a configured
//! user may call a method ([`SiteAuth`]), and the reset's event names them; no variable is
//! writable. A refused login is logged and its answer delayed, doubling with each failure for that
//! user name, so passwords cannot be tried at the network's pace. Node ids and the layout:
//! docs/formats.md, "OPC UA".

use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_trait::async_trait;
use opcua::crypto::SecurityPolicy;
use opcua::server::address_space::{
    AccessLevel, AddressSpace, MethodBuilder, ObjectBuilder, VariableBuilder,
};
use opcua::server::authenticator::{
    AuthManager, CoreServerPermissions, DefaultAuthenticator, Password, UserToken,
};
use opcua::server::diagnostics::NamespaceMetadata;
use opcua::server::node_manager::memory::{SimpleNodeManager, simple_node_manager};
use opcua::server::{
    ANONYMOUS_USER_TOKEN_ID, ServerBuilder, ServerEndpoint, ServerUserToken, SubscriptionCache,
};
use opcua::types::{
    DataTypeId, DataValue, DateTime, EUInformation, Error, ExtensionObject, LocalizedText,
    MessageSecurityMode, NodeId, ObjectId, ObjectTypeId, QualifiedName, StatusCode, UAString,
    UserTokenPolicy, VariableTypeId, Variant,
};
use tokio::sync::watch;
use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;

use crate::alarms::Alarm;
use crate::board::{Board, Reading};
use crate::log::Log;

/// The namespace of every flowtwin node.
pub const NAMESPACE: &str = "urn:flowtwin";

/// `[opcua]`, checked.
#[derive(Debug, Clone)]
pub struct OpcUaPlan {
    /// Where it listens (`endpoint`'s host and port).
    pub listen: SocketAddr,
    /// The host name the endpoint URLs carry (`endpoint`'s host).
    pub host: String,
    /// Users who may call methods: (name, password).
    pub users: Vec<(String, String)>,
    /// Accept every client certificate on the secure endpoint (else a new client's certificate
    /// waits in `pki_dir/rejected` until moved to `pki_dir/trusted`).
    pub trust_client_certs: bool,
    /// The server's certificate, its key and the client certificates it knows.
    pub pki_dir: PathBuf,
    /// Sessions at a time.
    pub max_sessions: usize,
    /// Anonymous sessions (and the `None` endpoint) allowed.
    pub anonymous: bool,
    /// The site's name (the application's name and URI).
    pub site: String,
}

/// The delay before a refused login is answered: this after the first failure of a user name,
/// doubling with each one after it up to [`LOGIN_DELAY_MAX`]; a login that succeeds starts it over.
const LOGIN_DELAY: Duration = Duration::from_millis(250);
const LOGIN_DELAY_MAX: Duration = Duration::from_secs(8);

/// A numeric variable of a conveyor: its browse name, what it shows, its unit (UNECE common code,
/// its symbol).
pub struct Quantity {
    pub name: &'static str,
    pub unit: (&'static str, &'static str),
    value: fn(&Reading) -> Option<f64>,
}

/// The numeric variables under `Conveyors/<name>/`.
pub const VARIABLES: [Quantity; 10] = [
    Quantity {
        name: "VolumeFlow",
        unit: ("MQH", "m³/h"),
        value: |r| Some(r.measurement.volume_flow_m3_h),
    },
    Quantity {
        name: "MassFlow",
        unit: ("E18", "t/h"),
        value: |r| r.measurement.mass_flow_t_h,
    },
    Quantity {
        name: "CrossSection",
        unit: ("MMK", "mm²"),
        value: |r| Some(r.measurement.area_mm2),
    },
    Quantity {
        name: "LoadOffset",
        unit: ("MMT", "mm"),
        value: |r| Some(r.measurement.load_offset_mm),
    },
    Quantity {
        name: "PeakHeight",
        unit: ("MMT", "mm"),
        value: |r| Some(r.measurement.peak_height_mm),
    },
    Quantity {
        name: "BeltSpeed",
        unit: ("MTS", "m/s"),
        value: |r| Some(r.measurement.belt_speed_m_s),
    },
    Quantity {
        name: "Totalizer",
        unit: ("TNE", "t"),
        value: |r| Some(r.measurement.shift_total_t),
    },
    Quantity {
        name: "MasterTotalizer",
        unit: ("TNE", "t"),
        value: |r| Some(r.measurement.total_t),
    },
    Quantity {
        name: "VolumeTotalizer",
        unit: ("MTQ", "m³"),
        value: |r| Some(r.measurement.shift_total_m3),
    },
    Quantity {
        name: "MasterVolumeTotalizer",
        unit: ("MTQ", "m³"),
        value: |r| Some(r.measurement.total_m3),
    },
];

/// The name an endpoint listening on every address puts in its URLs and certificate: this machine's
/// host name (`localhost` when it has none).
pub fn this_host() -> String {
    opcua::crypto::X509Data::computer_hostnames()
        .into_iter()
        .next()
        .unwrap_or_else(|| "localhost".into())
}

/// The unitId of a UNECE common code (OPC UA Part 8: its ASCII bytes, big-endian).
pub fn unece_unit_id(code: &str) -> i32 {
    code.bytes().fold(0i32, |id, b| (id << 8) | b as i32)
}

/// The string node id of a conveyor's node (`Conveyors/c1/VolumeFlow`).
pub fn node_path(conveyor: &str, leaf: &str) -> String {
    if leaf.is_empty() {
        format!("Conveyors/{conveyor}")
    } else {
        format!("Conveyors/{conveyor}/{leaf}")
    }
}

/// An alarm's Boolean under `Alarms/` (`Alarms/camera_lost`).
fn alarm_leaf(a: Alarm) -> String {
    format!("Alarms/{}", a.name())
}

/// The site's access rules: anonymous sessions read and subscribe; writes and method calls need a
/// configured user.
struct SiteAuth {
    users: DefaultAuthenticator,
    /// Failed logins in a row, by user name.
    failures: Mutex<HashMap<String, u32>>,
    /// The user last let call each method (the call's callback is not told who calls).
    callers: Arc<Mutex<HashMap<NodeId, String>>>,
    log: Log,
}

impl SiteAuth {
    /// The user name behind a token (`user-NAME`).
    fn user_of(token: &UserToken) -> &str {
        token.0.strip_prefix("user-").unwrap_or(&token.0)
    }
}

#[async_trait]
impl AuthManager for SiteAuth {
    async fn authenticate_anonymous_token(&self, endpoint: &ServerEndpoint) -> Result<(), Error> {
        self.users.authenticate_anonymous_token(endpoint).await
    }

    async fn authenticate_username_identity_token(
        &self,
        endpoint: &ServerEndpoint,
        username: &str,
        password: &Password,
    ) -> Result<UserToken, Error> {
        let answer = self
            .users
            .authenticate_username_identity_token(endpoint, username, password)
            .await;
        // The name as logged: a client chooses it, so it is cut and quoted.
        let shown: String = username.chars().take(40).collect();
        let failed = {
            let mut f = self.failures.lock().unwrap_or_else(|p| p.into_inner());
            if answer.is_ok() {
                f.remove(&shown);
                None
            } else {
                if f.len() > 10_000 {
                    // Names that are tried once each are not kept for ever.
                    f.clear();
                }
                let n = f.entry(shown.clone()).or_insert(0);
                *n = n.saturating_add(1);
                Some(*n)
            }
        };
        if let Some(n) = failed {
            let wait = LOGIN_DELAY
                .saturating_mul(1 << (n - 1).min(6))
                .min(LOGIN_DELAY_MAX);
            self.log.warn(format_args!(
                "OPC UA: login as {shown:?} refused ({n} in a row); answered after {} ms",
                wait.as_millis()
            ));
            tokio::time::sleep(wait).await;
        }
        answer
    }

    fn effective_user_access_level(
        &self,
        token: &UserToken,
        user_access_level: AccessLevel,
        _node_id: &NodeId,
    ) -> AccessLevel {
        if token.is_anonymous() {
            user_access_level
                - (AccessLevel::CURRENT_WRITE
                    | AccessLevel::HISTORY_WRITE
                    | AccessLevel::SEMANTIC_CHANGE
                    | AccessLevel::STATUS_WRITE
                    | AccessLevel::TIMESTAMP_WRITE)
        } else {
            user_access_level
        }
    }

    fn is_user_executable(&self, token: &UserToken, method_id: &NodeId) -> bool {
        if token.is_anonymous() {
            return false;
        }
        self.callers
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(method_id.clone(), Self::user_of(token).to_owned());
        true
    }

    fn user_token_policies(&self, endpoint: &ServerEndpoint) -> Vec<UserTokenPolicy> {
        self.users.user_token_policies(endpoint)
    }

    fn core_permissions(&self, token: &UserToken) -> CoreServerPermissions {
        self.users.core_permissions(token)
    }
}

/// Why the OPC UA server cannot start.
#[derive(Debug, thiserror::Error)]
pub enum OpcUaError {
    #[error("[opcua] endpoint: cannot listen on {addr}: {source}")]
    Listen {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("[opcua]: the server cannot be built ({reason}); its certificate is kept in {}", pki_dir.display())]
    Build { reason: String, pki_dir: PathBuf },
    #[error("[opcua]: the server has no node manager of flowtwin's")]
    NoNodeManager,
    #[error("[opcua]: the namespace was not registered")]
    NoNamespace,
}

/// Builds the server, binds `[opcua] endpoint` and serves until `shutdown`, its tasks in `tasks`;
/// returns the endpoint URL.
pub async fn start(
    plan: &OpcUaPlan,
    board: Arc<Board>,
    log: Log,
    shutdown: CancellationToken,
    tasks: &mut JoinSet<()>,
) -> Result<String, OpcUaError> {
    let listen = |source| OpcUaError::Listen {
        addr: plan.listen,
        source,
    };
    let listener = tokio::net::TcpListener::bind(plan.listen)
        .await
        .map_err(listen)?;
    let port = listener.local_addr().map_err(listen)?.port();
    let url = format!("opc.tcp://{}:{port}/", plan.host);
    let callers: Arc<Mutex<HashMap<NodeId, String>>> = Arc::default();
    let (server, handle) = builder(plan, port, &url, callers.clone(), log.clone())
        .token(shutdown.clone())
        .build()
        .map_err(|reason| OpcUaError::Build {
            reason,
            pki_dir: plan.pki_dir.clone(),
        })?;
    warn_of_certificate_end(&plan.pki_dir, &log);
    protect_private_key(&plan.pki_dir, &log);
    let nm = handle
        .node_managers()
        .get_of_type::<SimpleNodeManager>()
        .ok_or(OpcUaError::NoNodeManager)?;
    let ns = handle
        .get_namespace_index(NAMESPACE)
        .ok_or(OpcUaError::NoNamespace)?;
    let names: Vec<String> = (0..board.len()).map(|i| board.name(i).to_owned()).collect();
    build_address_space(&nm, ns, &names);
    let subscriptions = handle.subscriptions().clone();
    // Until the first period every value waits for its data.
    let waiting = names.iter().flat_map(|n| value_nodes(ns, n)).map(|id| {
        let v = DataValue {
            value: None,
            status: Some(StatusCode::BadWaitingForInitialData),
            source_timestamp: Some(DateTime::now()),
            server_timestamp: Some(DateTime::now()),
            ..Default::default()
        };
        (id, v)
    });
    set_values(&nm, &subscriptions, waiting.collect(), &log);
    for (i, name) in names.into_iter().enumerate() {
        add_reset_method(&nm, ns, &board, i, callers.clone(), log.of(&name));
        if let Some(periods) = board.watch(i) {
            let (nm, subscriptions) = (nm.clone(), subscriptions.clone());
            let (log, stop) = (log.clone(), shutdown.clone());
            tasks.spawn(async move {
                tokio::select! {
                    _ = stop.cancelled() => {}
                    _ = follow(periods, ns, name, nm, subscriptions, log) => {}
                }
            });
        }
    }
    tasks.spawn(async move {
        if let Err(e) = server.run_with(listener).await {
            log.warn(format_args!("OPC UA: the server stopped: {e}"));
        }
    });
    Ok(url)
}

/// The server as `[opcua]` has it: two endpoints on `port` (`None` for anonymous reading,
/// Basic256Sha256 for the users too), flowtwin's namespace, the site's access rules.
fn builder(
    plan: &OpcUaPlan,
    port: u16,
    url: &str,
    callers: Arc<Mutex<HashMap<NodeId, String>>>,
    log: Log,
) -> ServerBuilder {
    let user_ids: Vec<String> = plan
        .users
        .iter()
        .map(|(name, _)| format!("user-{name}"))
        .collect();
    let mut users = BTreeMap::new();
    for ((name, password), id) in plan.users.iter().zip(&user_ids) {
        users.insert(id.clone(), ServerUserToken::user_pass(name, password));
    }
    let anonymous: Vec<&str> = vec![ANONYMOUS_USER_TOKEN_ID];
    let mut secure: Vec<&str> = Vec::new();
    if plan.anonymous {
        secure.push(ANONYMOUS_USER_TOKEN_ID);
    }
    secure.extend(user_ids.iter().map(String::as_str));
    let mut builder = ServerBuilder::new()
        .application_name(format!("flowtwin {}", plan.site))
        .application_uri(format!("urn:flowtwin:{}", plan.site))
        .product_uri("urn:flowtwin")
        .host(plan.host.clone())
        .port(port)
        .discovery_urls(vec![url.to_owned()])
        .pki_dir(plan.pki_dir.clone())
        .create_sample_keypair(true)
        .trust_client_certs(plan.trust_client_certs)
        .max_sessions(plan.max_sessions)
        .diagnostics_enabled(false)
        .add_endpoint(
            "basic256sha256",
            (
                "/",
                SecurityPolicy::Basic256Sha256,
                MessageSecurityMode::SignAndEncrypt,
                &secure as &[&str],
            ),
        )
        .with_node_manager(simple_node_manager(
            NamespaceMetadata {
                namespace_uri: NAMESPACE.to_owned(),
                ..Default::default()
            },
            "flowtwin",
        ))
        .with_authenticator(Arc::new(SiteAuth {
            users: DefaultAuthenticator::new(users.clone()),
            failures: Mutex::default(),
            callers,
            log,
        }));
    builder = if plan.anonymous {
        builder
            .add_endpoint(
                "none",
                (
                    "/",
                    SecurityPolicy::None,
                    MessageSecurityMode::None,
                    &anonymous as &[&str],
                ),
            )
            .default_endpoint("none")
    } else {
        builder.default_endpoint("basic256sha256")
    };
    for (id, token) in users {
        builder = builder.add_user_token(id, token);
    }
    builder
}

/// `ResetTotalizer` of conveyor `i`: resets its shift totaliser and writes it before answering.
fn add_reset_method(
    nm: &SimpleNodeManager,
    ns: u16,
    board: &Arc<Board>,
    i: usize,
    callers: Arc<Mutex<HashMap<NodeId, String>>>,
    log: Log,
) {
    let board = board.clone();
    let id = NodeId::new(ns, node_path(board.name(i), "ResetTotalizer"));
    nm.inner().add_method_callback(id.clone(), move |_args| {
        let who = callers
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(&id)
            .map_or_else(
                || "an OPC UA user".to_owned(),
                |u| format!("OPC UA user {u}"),
            );
        match board.reset_totalizer(i, &who) {
            Ok(_) => Ok(Vec::new()),
            Err(e) => {
                log.warn(format_args!(
                    "ResetTotalizer: the totals were not written: {e}"
                ));
                Err(StatusCode::BadInternalError)
            }
        }
    });
}

/// Sets a conveyor's variables from each period it closes, for as long as the board posts them.
async fn follow(
    mut periods: watch::Receiver<Option<Reading>>,
    ns: u16,
    conveyor: String,
    nm: Arc<SimpleNodeManager>,
    subscriptions: Arc<SubscriptionCache>,
    log: Log,
) {
    while periods.changed().await.is_ok() {
        let reading = periods.borrow_and_update().clone();
        if let Some(r) = reading {
            set_values(&nm, &subscriptions, reading_values(ns, &conveyor, &r), &log);
        }
    }
}

fn set_values(
    nm: &SimpleNodeManager,
    subscriptions: &SubscriptionCache,
    values: Vec<(NodeId, DataValue)>,
    log: &Log,
) {
    if let Err(e) = nm.set_values(
        subscriptions,
        values.iter().map(|(id, v)| (id, None, v.clone())),
    ) {
        log.warn(format_args!("OPC UA: the values were not set: {e}"));
    }
}

/// The server's certificate is made for a year: a service that runs longer is told at each start
/// within 30 days of its end (and after it), with how to make a new one.
fn warn_of_certificate_end(pki_dir: &std::path::Path, log: &Log) {
    let cert = pki_dir.join("own/cert.der");
    let Some(until) = std::fs::read(&cert)
        .ok()
        .and_then(|der| opcua::crypto::X509::from_der(&der).ok())
        .and_then(|x| x.not_after().ok())
    else {
        log.warn(format!(
            "OPC UA: {}: no readable certificate; the Basic256Sha256 endpoint will refuse clients",
            cert.display()
        ));
        return;
    };
    let left = until - chrono::Utc::now();
    if left < chrono::Duration::days(30) {
        log.warn(format!(
            "OPC UA: the server's certificate {} {} {}; remove it and {} and restart to make a \
             new one (clients then trust the new one)",
            cert.display(),
            if left < chrono::Duration::zero() {
                "expired"
            } else {
                "expires"
            },
            until.format("%Y-%m-%d"),
            pki_dir.join("private/private.pem").display()
        ));
    }
}

/// The server's private key is for this user alone (async-opcua writes it with the default mode).
fn protect_private_key(pki_dir: &std::path::Path, log: &Log) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        for (path, mode) in [
            (pki_dir.join("private"), 0o700),
            (pki_dir.join("private/private.pem"), 0o600),
        ] {
            if let Err(e) = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)) {
                log.warn(format!(
                    "OPC UA: {}: cannot make it private: {e}",
                    path.display()
                ));
            }
        }
    }
    #[cfg(not(unix))]
    let _ = (pki_dir, log);
}

/// Every node whose value a period sets, in the order [`reading_values`] gives them.
fn value_nodes(ns: u16, conveyor: &str) -> Vec<NodeId> {
    VARIABLES
        .iter()
        .map(|q| q.name.to_owned())
        .chain(["State".to_owned()])
        .chain(Alarm::ALL.iter().map(|a| alarm_leaf(*a)))
        .map(|leaf| NodeId::new(ns, node_path(conveyor, &leaf)))
        .collect()
}

/// The values of one period, stamped with its end.
fn reading_values(ns: u16, conveyor: &str, r: &Reading) -> Vec<(NodeId, DataValue)> {
    let source = DateTime::from(r.end);
    let now = DateTime::now();
    let stamped = |value: Option<Variant>, status| DataValue {
        value,
        status: Some(status),
        source_timestamp: Some(source),
        server_timestamp: Some(now),
        ..Default::default()
    };
    let mut out = Vec::new();
    let ids = value_nodes(ns, conveyor);
    let mut ids = ids.into_iter();
    for q in &VARIABLES {
        let Some(id) = ids.next() else { break };
        let v = match (q.value)(r) {
            Some(v) => stamped(Some(Variant::Double(v)), StatusCode::Good),
            // A mass without a density: the conveyor's configuration leaves it out.
            None => stamped(None, StatusCode::BadConfigurationError),
        };
        out.push((id, v));
    }
    if let Some(id) = ids.next() {
        out.push((
            id,
            stamped(
                Some(Variant::String(UAString::from(r.measurement.state))),
                StatusCode::Good,
            ),
        ));
    }
    for (a, id) in Alarm::ALL.iter().zip(ids) {
        out.push((
            id,
            stamped(
                Some(Variant::Boolean(r.alarms.contains(a))),
                StatusCode::Good,
            ),
        ));
    }
    out
}

fn build_address_space(nm: &SimpleNodeManager, ns: u16, conveyors: &[String]) {
    let space = nm.address_space();
    let mut space = space.write();
    let root = NodeId::new(ns, "Conveyors");
    // Browse names in flowtwin's namespace: clients resolve `2:Conveyors/2:c1/2:VolumeFlow` (how
    // SCADA packages bind tags) with the namespace the path names.
    space.add_folder(
        &root,
        QualifiedName::new(ns, "Conveyors"),
        "Conveyors",
        &NodeId::from(ObjectId::ObjectsFolder),
    );
    for name in conveyors {
        add_conveyor(&mut space, ns, &root, name);
    }
}

/// `Conveyors/<name>/`: its quantities, `State`, `Alarms/` and `ResetTotalizer`.
fn add_conveyor(space: &mut AddressSpace, ns: u16, root: &NodeId, name: &str) {
    let read_only = AccessLevel::CURRENT_READ;
    let conveyor = NodeId::new(ns, node_path(name, ""));
    ObjectBuilder::new(&conveyor, QualifiedName::new(ns, name), name)
        .organized_by(root.clone())
        .has_type_definition(ObjectTypeId::BaseObjectType)
        .insert(space);
    for q in &VARIABLES {
        add_quantity(space, ns, &conveyor, name, q);
    }
    let state = NodeId::new(ns, node_path(name, "State"));
    VariableBuilder::new(&state, QualifiedName::new(ns, "State"), "State")
        .data_type(DataTypeId::String)
        .value(Variant::String(UAString::from("")))
        .access_level(read_only)
        .user_access_level(read_only)
        .component_of(conveyor.clone())
        .has_type_definition(VariableTypeId::BaseDataVariableType)
        .insert(space);
    let alarms = NodeId::new(ns, node_path(name, "Alarms"));
    ObjectBuilder::new(&alarms, QualifiedName::new(ns, "Alarms"), "Alarms")
        .is_folder()
        .component_of(conveyor.clone())
        .insert(space);
    for a in Alarm::ALL {
        let id = NodeId::new(ns, node_path(name, &alarm_leaf(a)));
        VariableBuilder::new(&id, QualifiedName::new(ns, a.name()), a.name())
            .data_type(DataTypeId::Boolean)
            .value(Variant::Boolean(false))
            .access_level(read_only)
            .user_access_level(read_only)
            .component_of(alarms.clone())
            .has_type_definition(VariableTypeId::BaseDataVariableType)
            .insert(space);
    }
    MethodBuilder::new(
        &NodeId::new(ns, node_path(name, "ResetTotalizer")),
        QualifiedName::new(ns, "ResetTotalizer"),
        "ResetTotalizer",
    )
    .component_of(conveyor)
    .executable(true)
    .user_executable(true)
    .insert(space);
}

/// A numeric variable with its `EngineeringUnits` property.
fn add_quantity(space: &mut AddressSpace, ns: u16, conveyor: &NodeId, name: &str, q: &Quantity) {
    let read_only = AccessLevel::CURRENT_READ;
    let id = NodeId::new(ns, node_path(name, q.name));
    VariableBuilder::new(&id, QualifiedName::new(ns, q.name), q.name)
        .data_type(DataTypeId::Double)
        .value(Variant::Double(0.0))
        .access_level(read_only)
        .user_access_level(read_only)
        .component_of(conveyor.clone())
        .has_type_definition(VariableTypeId::BaseDataVariableType)
        .insert(space);
    let eu = EUInformation {
        namespace_uri: UAString::from("http://www.opcfoundation.org/UA/units/un/cefact"),
        unit_id: unece_unit_id(q.unit.0),
        display_name: LocalizedText::new("", q.unit.1),
        description: LocalizedText::new("", q.unit.0),
    };
    VariableBuilder::new(
        &NodeId::new(ns, format!("{}/EngineeringUnits", node_path(name, q.name))),
        "EngineeringUnits",
        "EngineeringUnits",
    )
    .data_type(DataTypeId::EUInformation)
    .value(Variant::ExtensionObject(ExtensionObject::from_message(eu)))
    .access_level(read_only)
    .user_access_level(read_only)
    .property_of(id)
    .has_type_definition(VariableTypeId::PropertyType)
    .insert(space);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_ids_are_the_unece_codes_in_ascii() {
        // OPC UA Part 8's own example: "°C" is CEL, 4408652.
        assert_eq!(unece_unit_id("CEL"), 4_408_652);
        assert_eq!(unece_unit_id("MQH"), 0x4D5148);
    }

    fn certificate(dir: &std::path::Path, days: u32) {
        let data = opcua::crypto::X509Data {
            key_size: 2048,
            common_name: "flowtwin test".into(),
            organization: "flowtwin".into(),
            organizational_unit: "flowtwin".into(),
            country: "IE".into(),
            state: "Dublin".into(),
            alt_host_names: vec!["urn:flowtwin:test".to_owned()].into(),
            certificate_duration_days: days,
        };
        let (cert, _) = opcua::crypto::X509::cert_and_pkey(&data).expect("a certificate");
        std::fs::create_dir_all(dir.join("own")).expect("own");
        std::fs::write(dir.join("own/cert.der"), cert.to_der().expect("der")).expect("write");
    }

    #[test]
    fn a_certificate_near_its_end_is_announced_at_the_start() {
        let dir = tempfile::tempdir().expect("tmp");
        let (_guard, said) = crate::log::capture();
        let log = Log::site();
        certificate(dir.path(), 365);
        warn_of_certificate_end(dir.path(), &log);
        assert!(said.lock().expect("log").is_empty(), "{:?}", said.lock());
        certificate(dir.path(), 10);
        warn_of_certificate_end(dir.path(), &log);
        let lines = said.lock().expect("log").clone();
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(
            lines[0].contains("expires") && lines[0].contains("private.pem"),
            "{lines:?}"
        );
        std::fs::remove_file(dir.path().join("own/cert.der")).expect("rm");
        warn_of_certificate_end(dir.path(), &log);
        assert!(said.lock().expect("log")[1].contains("no readable certificate"));
    }

    #[test]
    fn anonymous_sessions_lose_every_write_bit_and_may_call_nothing() {
        let auth = SiteAuth {
            users: DefaultAuthenticator::new(BTreeMap::new()),
            failures: Mutex::default(),
            callers: Arc::default(),
            log: Log::site(),
        };
        let anon = UserToken(ANONYMOUS_USER_TOKEN_ID.to_owned());
        let user = UserToken("user-operator".to_owned());
        let all = AccessLevel::CURRENT_READ | AccessLevel::CURRENT_WRITE;
        let id = NodeId::new(1, "x");
        assert_eq!(
            auth.effective_user_access_level(&anon, all, &id).bits(),
            AccessLevel::CURRENT_READ.bits()
        );
        assert_eq!(
            auth.effective_user_access_level(&user, all, &id).bits(),
            all.bits()
        );
        assert!(!auth.is_user_executable(&anon, &id));
        assert!(auth.callers.lock().expect("callers").is_empty());
        assert!(auth.is_user_executable(&user, &id));
        // The method's callback learns who was let call it.
        assert_eq!(
            auth.callers
                .lock()
                .expect("callers")
                .get(&id)
                .map(String::as_str),
            Some("operator")
        );
    }
}
