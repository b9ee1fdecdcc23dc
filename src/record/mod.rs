//! The flight recorder: pymavlink-compatible tlogs of everything reckon
//! reads, samples, decides and injects; a robust tlog reader; optional raw
//! serial capture. See `docs/recorder.md` for the formats.
//!
//! * [`TlogWriter`]: synchronous core (rotation, disk budget, flushing);
//! * [`Recorder::spawn`] → [`RecorderHandle`]: a recorder thread behind a
//!   bounded queue, `record()` never blocks;
//! * [`NavLog`]: what the live loop calls so that a replay is exact;
//! * [`TlogReader`]: `(time_unix_us, frame)` records, CRC-checked.

pub mod config;
pub mod frame;
pub mod live;
pub mod navlog;
pub mod raw_capture;
pub mod reader;
pub mod reckon_msgs;
pub mod recorder;
pub mod synth;
pub mod time;
pub mod writer;

pub use config::RecorderConfig;
pub use live::RunRecorder;
pub use navlog::{NavLog, RecordSink};
pub use reader::{ReadStats, Record, RecordRef, TlogReader};
pub use recorder::{Recorder, RecorderHandle, RecorderSummary};
pub use time::TimeBase;
pub use writer::{TlogWriter, WriterStats};
