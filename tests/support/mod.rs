//! What the integration tests share: running the binary (`runs`), free ports (`net`), reading
//! recordings (`rrd`), driving the simulator through the pipeline (`sim_frames`), OPC UA lookups
//! (`opcua`). Each test binary uses some of them.
#![allow(dead_code)]

pub mod net;
pub mod opcua;
pub mod rrd;
pub mod runs;
pub mod sim_frames;
