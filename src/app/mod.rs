//! The live application: configuration, persisted state, the run loop.

pub mod config;
pub mod run;
pub mod state;
pub mod status;
