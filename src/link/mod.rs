//! MAVLink link: inbound decoding, outbound encoders, the project dialect,
//! the sans-IO link protocol and the tokio link task.

pub mod config;
pub mod dialect;
pub mod framing;
pub mod gps_time;
pub mod inbound;
pub mod outbound;
pub mod protocol;
pub mod task;
pub mod url;

pub use dialect::AnyMessage;
