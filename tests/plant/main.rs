//! `flowtwin serve` end to end, one test binary: against real MQTT brokers (`serve`) and read by the
//! SCADA protocols' own clients, OPC UA (`scada`) and Modbus TCP (`modbus`).

#[path = "../support/mod.rs"]
mod support;

mod brokers;
mod modbus;
mod scada;
mod serve;
