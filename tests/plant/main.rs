//! `flowtwin serve` end to end, one test binary: against real MQTT brokers (`serve`) and read by the
//! SCADA protocols' own clients, OPC UA and Modbus TCP (`scada`).

#[path = "../support/mod.rs"]
mod support;

mod brokers;
mod scada;
mod serve;
