//! The `flowtwin` commands end to end, one test binary: `calibrate`, `simulate`/`features`/`run`/`bench`
//! (`cli`), `eval`, bad inputs and faults (`faults`, `hostile`, `inputs`), the recording (`recording`)
//! and `tare`.

#[path = "../support/mod.rs"]
mod support;

mod calibrate;
mod cli;
mod eval;
mod family;
mod faults;
mod hostile;
mod hostile_outputs;
mod inputs;
mod recording;
mod tare;
