//! What the service is asked to run: conveyors with their sources, links and limits, and the
//! servers ([`ServicePlan::from_site`] makes it from a site file).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use flowtwin_io::FrameSource;
use flowtwin_pipeline::PipelineConfig;
use flowtwin_viz::RecorderOptions;

use crate::config::{AlarmSettings, Limits};
use crate::modbus::ModbusPlan;
use crate::mqtt::MqttSettings;
use crate::opcua::OpcUaPlan;
use crate::speed::SpeedCell;

/// An opened source with the pipeline settings that go with it.
pub struct OpenedSource {
    pub source: Arc<dyn FrameSource>,
    pub config: PipelineConfig,
    /// Remarks on the input (its index, the stream's rate).
    pub warnings: Vec<String>,
}

/// Why a source cannot be opened now; the service logs it and tries again.
pub type OpenError = Box<dyn std::error::Error + Send + Sync>;

/// Opens a conveyor's source, again after each end or failure. `stop` is set when the service stops
/// (a long open, such as a tare, ends early then).
pub trait SourceOpener: Send {
    fn open(&self, stop: &AtomicBool) -> Result<OpenedSource, OpenError>;
}

/// A conveyor's MQTT topics.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    pub measurements: String,
    pub status: String,
    pub events: String,
}

/// A conveyor's MQTT link: its own connection, so that its `status` topic has its own last will.
#[derive(Debug, Clone)]
pub struct ConveyorMqtt {
    pub settings: MqttSettings,
    pub topics: Topics,
}

/// One conveyor as the service runs it.
pub struct ConveyorPlan {
    pub name: String,
    /// A live source (a stream, a camera): its end is a lost camera, reconnected with back-off. Not
    /// live: a replay, started again from the beginning.
    pub live: bool,
    pub density_t_m3: Option<f64>,
    pub limits: Limits,
    /// Stream or save its twin.
    pub recorder: Option<RecorderOptions>,
    pub opener: Box<dyn SourceOpener>,
    /// Its MQTT link (none without MQTT).
    pub mqtt: Option<ConveyorMqtt>,
    /// The belt speed taken from the link's subscribed topic (`speed_topic`).
    pub speed: Option<SpeedCell>,
}

/// The whole service.
pub struct ServicePlan {
    pub conveyors: Vec<ConveyorPlan>,
    pub state_dir: PathBuf,
    pub shifts: Vec<(u32, u32)>,
    pub publish_every_s: f64,
    pub alarms: AlarmSettings,
    /// The OPC UA server (`[opcua]`).
    pub opcua: Option<OpcUaPlan>,
    /// The Modbus TCP server (`[modbus]`).
    pub modbus: Option<ModbusPlan>,
}
