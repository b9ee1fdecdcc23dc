//! The one harness for reckon's process-level tests. Each integration test
//! crate includes it with `mod common;` and takes what it needs:
//!
//! * [`pty`]: [`PtyDevice`], a fake serial device — the master side of a raw
//!   pseudo-terminal (non-blocking, close-on-exec), reckon opens the slave,
//!   directly or through a `/dev/serial/by-id`-style symlink
//!   ([`PtyDevice::link_as`]); dropping it is an unplug.
//!   [`PtyDevice::into_async`] gives a tokio-readable master.
//! * [`wire`]: the sensor sentences the devices write (Water Linked `wrz`
//!   with its CRC-8, NMEA `$HEHDT`), computed independently of reckon.
//! * [`process`]: [`reckon`] (a `Command` for the binary) and [`Reckon`], a
//!   spawned `reckon` whose stderr goes to a log file: read it
//!   ([`Reckon::log_text`]), wait for a line ([`Reckon::wait_log_line`]),
//!   stop it with SIGTERM and one deadline ([`SIGTERM_DEADLINE`], 30 s) or
//!   SIGKILL; killed and reaped on drop however the test ends. [`Reaped`]
//!   does the same for any other child (the pymavlink autopilot).
//! * [`frames`]: waiting (with a deadline, never a sleep) for what the
//!   simulated autopilot (`reckon::sim::autopilot`) received, and picking
//!   typed messages and STATUSTEXTs out of it.
//! * [`tlog`]: finding and reading the tlogs and raw captures reckon wrote.
//! * [`python`]: the interpreter with pymavlink (`$RECKON_PYTHON`, else
//!   `.venv/bin/python`; a missing pymavlink fails, never skips) and
//!   decoding with pymavlink-generated bindings of `dialects/reckon.xml`.
//!
//! Every test crate compiles this module separately and uses only part of
//! it, hence the crate-wide `dead_code` allowance below.

#![allow(dead_code)]

pub mod frames;
pub mod process;
pub mod pty;
pub mod python;
pub mod tlog;
pub mod wire;
