//! The live application: configuration, the pure [`bridge::Bridge`]
//! (inputs → navigator → outputs), persisted state, the run loop.

pub mod bridge;
pub mod config;
pub mod run;
pub mod state;
