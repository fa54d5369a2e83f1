//! The plant service (`flowtwin serve`): conveyors measured around the clock, their numbers handed
//! to the plant.
//!
//! One runtime, a task per part, each owning its state and hearing from the others by message:
//!
//! - each conveyor's pipeline runs on a thread of its own ([`flowtwin_pipeline::run`] on a source
//!   that reconnects or replays when it ends), reduces each frame to its [`period::FrameFigures`] and
//!   sends them to the conveyor's task;
//! - the conveyor's task sums them into the open period ([`period`]) and the [`totals`]; the
//!   service's [`clock`] tells it when a period closes, and it judges the [`alarms`], publishes the
//!   [`measurement`] on its MQTT link ([`mqtt`]) and posts it on the [`board`];
//! - the OPC UA ([`opcua`]) and Modbus TCP ([`modbus`]) servers read the board: one measurement
//!   record, three transports.
//!
//! [`ServicePlan::from_site`] turns a checked site file ([`config::SiteConfig`]) into the plan: every
//! conveyor with its source, link and twin, the servers. [`run`] takes the shutdown as a future (the stop flag of Ctrl-C / SIGTERM, or a duration, through
//! [`serve`]); the stop closes the last period, lets the pipelines finish, stops the servers, writes
//! the totals and leaves each link with `offline`. Topics, nodes, registers and payloads:
//! docs/formats.md.

pub mod alarms;
mod backoff;
pub mod board;
pub mod broker;
pub mod capacity;
pub mod clock;
pub mod config;
mod conveyor;
pub mod lock;
pub mod log;
pub mod measurement;
pub mod modbus;
pub mod mqtt;
pub mod opcua;
pub mod period;
mod pipeline;
pub mod plan;
mod service;
pub mod site;
pub mod speed;
pub mod totals;

pub use conveyor::SAVE_EVERY;
pub use log::Log;
pub use measurement::{Measurement, measurement, offline_status};
pub use plan::{
    ConveyorMqtt, ConveyorPlan, OpenError, OpenedSource, ServicePlan, SourceOpener, Topics,
};
pub use service::{ConveyorSummary, ServiceError, ServiceSummary, run, serve};
pub use site::{Links, SiteError};
