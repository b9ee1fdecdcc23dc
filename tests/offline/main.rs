//! The integration tests that run no real-time process: pure computations,
//! the simulator, decoding, replays and the fixtures, and short one-shot
//! runs of the binary (`reckon decode`, `reckon replay`, `reckon sim`). One
//! test binary (issue 21: fewer binaries to build and link); each module is
//! one former `tests/<name>.rs`.

#[path = "../common/mod.rs"]
mod common;
#[path = "../support/synth.rs"]
mod synth;

mod announce;
mod cli_log;
mod core;
mod decode;
mod px4;
mod px4_tilted;
mod replay;
mod sim;
mod sitl_fixture;
mod smoothed_golden;
