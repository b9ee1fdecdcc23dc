//! The integration tests that run real-time processes: `reckon run`,
//! `reckon check` and `reckon sim --live` against the simulated autopilot
//! (or pymavlink's), sensors on pseudo-terminals, sockets, the status page
//! in headless Chromium, Python. One test binary (issue 21: fewer binaries
//! to build and link; cargo-nextest runs its tests concurrently, one
//! process each); each module is one former `tests/<name>.rs`.

#[path = "../common/mod.rs"]
mod common;
#[path = "../support/synth.rs"]
mod synth;

mod blueos;
mod deploy;
mod dive_file;
mod faults;
mod handover;
mod output_clock;
mod pymavlink;
mod quiet_start;
mod record_tap;
mod run_loopback;
mod serial_pty;
mod sim_live;
mod vehicles;
mod web;
