//! What the integration tests share: children killed when a test fails (`child`), running the
//! binary (`runs`), free ports and a TCP relay that can cut its connections (`net`), reading
//! recordings (`rrd`), driving the simulator through the pipeline (`sim_frames`), OPC UA lookups
//! (`opcua`). Each test binary uses some of them.
#![allow(dead_code)]

pub mod child;
pub mod net;
pub mod opcua;
pub mod rrd;
pub mod runs;
pub mod sim_frames;
