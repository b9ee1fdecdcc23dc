//! The flight recorder: pymavlink-compatible tlogs of everything reckon
//! reads, samples, decides and injects; a robust tlog reader; optional raw
//! serial capture. See `docs/recorder.md` for the formats.
//!
//! * [`TlogWriter`]: synchronous core (rotation, disk budget, flushing);
//! * [`Recorder::spawn`] → [`RecorderHandle`]: a recorder thread behind a
//!   bounded queue, `record()` never blocks (drops are counted);
//! * [`tap`]: how the link task and the application publish to it — a tap
//!   on what was received and sent, never a stage in the data path;
//! * [`TlogReader`]: `(time_unix_us, frame)` records, CRC-checked with the
//!   link's one framer (`link::framing`).

pub mod config;
pub mod raw_capture;
pub mod reader;
pub mod recorder;
pub mod tap;
pub mod time;
pub mod writer;

pub use config::RecorderConfig;
pub use reader::{ReadStats, Record, RecordRef, TlogReader};
pub use recorder::{Recorder, RecorderHandle, RecorderSummary};
pub use tap::{LinkTap, RecordSink, Tap};
pub use time::TimeBase;
pub use writer::{TlogWriter, WriterStats};
