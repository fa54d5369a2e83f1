//! `flowtwin serve` end to end, one test binary: against real MQTT brokers (`serve`), under attack
//! (`hostile`: cut connections, clock steps, a second instance, full disks, signals) and read by the
//! SCADA protocols' own clients, OPC UA (`scada`) and Modbus TCP (`modbus`).

#[path = "../support/mod.rs"]
mod support;

mod brokers;
mod hostile;
mod modbus;
mod scada;
mod serve;
