//! The one harness for reckon's process-level tests. Both test binaries
//! (`tests/offline/main.rs`, `tests/process/main.rs`) include it with
//! `#[path = "../common/mod.rs"] mod common;`; a test module imports it with
//! `use crate::common;` and the parts it uses, e.g.
//! `use common::{process::*, pty::*, wire::*};`:
//!
//! * [`pty`]: `PtyDevice`, a fake serial device — the master side of a raw
//!   pseudo-terminal, non-blocking (a full buffer drops bytes, never stalls
//!   the writer) and close-on-exec (so a later child never keeps it open and
//!   dropping it is an unplug). reckon opens the slave directly or through a
//!   `/dev/serial/by-id`-style symlink (`link_as`); `into_async` gives a
//!   tokio-readable master (`AsyncPtyDevice::read_exactly`).
//! * [`wire`]: the sentences the devices write (Water Linked `wrz` with its
//!   CRC-8, NMEA `$HEHDT`), computed independently of reckon's decoders.
//! * [`process`]: `reckon()` (a `Command` for the binary) and `Reckon`, a
//!   spawned reckon whose stderr goes to a log file: `log_text`,
//!   `wait_log_line` (polled, with a deadline), `assert_alive`, `rss_kb`,
//!   `stop` (SIGTERM, then at most `SIGTERM_DEADLINE` = 30 s) and `kill`
//!   (SIGKILL); killed and reaped on drop however the test ends. `Reaped`
//!   does the same for any other child, `wait_stdout_line` waits for a
//!   child's "ready" line, `stderr_on_terminal` runs a command with its
//!   stderr on a pty.
//! * [`frames`]: `wait_frames` — wait, woken by every frame and bounded by a
//!   deadline, until a predicate holds over what the simulated autopilot
//!   (`reckon::sim::autopilot`) received, failing with the STATUSTEXTs and
//!   reckon's log — and `typed` / `statustext` to pick messages out.
//! * [`mission`]: `Straight`, a straight-line mission (truth for the
//!   simulated autopilot, paced pty sensors) for tests that fly `reckon run`.
//! * [`rig`]: `Rig::builder()` — the set-up of a test that runs reckon
//!   against the simulated autopilot: the autopilot serving a truth, a
//!   temporary directory, the sensors' ptys (optionally behind symlinks),
//!   autopilot parameters and reckon's configuration from a template
//!   (`{url}`, `{dvl}`, `{hdg}`, `{dir}`, and `var`s); `rig.reckon()`
//!   starts `reckon run` with it.
//! * [`tlog`]: the tlogs and raw captures reckon recorded (`find_tlog`,
//!   `tlog_records`, `tlog_counts`, `raw_capture_text`).
//! * [`python`]: the interpreter with pymavlink (`$RECKON_PYTHON`, else
//!   `.venv/bin/python`; missing pymavlink fails, never skips), decoding
//!   with bindings pymavlink's mavgen makes from `dialects/reckon.xml`.
//!
//! No sleep synchronises anything: every wait is on a condition, with a deadline;
//! the only sleeps pace simulated sensors. Each test binary compiles this
//! module and uses part of it, hence the `dead_code` allowance.

#![allow(dead_code)]

pub mod frames;
pub mod mission;
pub mod process;
pub mod pty;
pub mod python;
pub mod rig;
pub mod tlog;
pub mod wire;
