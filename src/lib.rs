//! reckon: calibrated DVL dead reckoning for ArduSub / PX4 underwater vehicles.
//!
//! The crate is one pure navigation core ([`geo`], [`nav`]) fed the same
//! timestamped [`sample`]s by every way of running: the live bridge
//! ([`app`]), the fast simulator ([`sim`]) and the replay of a log.

pub mod app;
pub mod cli;
pub mod geo;
pub mod link;
pub mod nav;
pub mod record;
pub mod replay;
pub mod sample;
pub mod sensors;
#[path = "../sim/mod.rs"]
pub mod sim;
pub mod web;
