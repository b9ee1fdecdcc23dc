//! The mapping between the host clock of the samples (`time_us`) and the
//! tlog's Unix timestamps.
//!
//! reckon stamps each record with `time_unix_us = unix_offset_us + time_us`,
//! `unix_offset_us` being fixed for the whole run (wall clock minus host
//! clock, read once at start). Within a reckon tlog the host time of any
//! record is therefore exactly `time_unix_us − unix_offset_us`, and every
//! reckon sample message carries its `time_usec`, from which the replay
//! recovers the offset (see `replay::TimeMap`).

use std::time::{SystemTime, UNIX_EPOCH};

/// Fixed offset from host time to Unix time for one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimeBase {
    pub unix_offset_us: i64,
}

impl TimeBase {
    /// Offset such that host time `host_now_us` maps to the wall clock now.
    pub fn from_wall_clock(host_now_us: u64) -> Self {
        TimeBase {
            unix_offset_us: unix_now_us() as i64 - host_now_us as i64,
        }
    }
    pub fn to_unix_us(&self, time_us: u64) -> u64 {
        (time_us as i64).saturating_add(self.unix_offset_us).max(0) as u64
    }
    pub fn to_host_us(&self, time_unix_us: u64) -> u64 {
        (time_unix_us as i64)
            .saturating_sub(self.unix_offset_us)
            .max(0) as u64
    }
}

/// Wall clock, µs since the Unix epoch.
pub fn unix_now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// `YYYYMMDDTHHMMSSZ` of a Unix time in µs (for file names).
pub fn format_utc_compact(time_unix_us: u64) -> String {
    let secs = i64::try_from(time_unix_us / 1_000_000).unwrap_or(i64::MAX);
    let t =
        time::OffsetDateTime::from_unix_timestamp(secs).unwrap_or(time::OffsetDateTime::UNIX_EPOCH);
    format!(
        "{:04}{:02}{:02}T{:02}{:02}{:02}Z",
        t.year(),
        u8::from(t.month()),
        t.day(),
        t.hour(),
        t.minute(),
        t.second()
    )
}

/// The live run's smoothed-dive file name, `dive-YYYYMMDDTHHMMSSZ.csv`,
/// from the Unix time (µs) of the dive's start fix. The replay names a dive
/// with the same function, from its time map.
pub fn dive_file_name(start_fix_unix_us: u64) -> String {
    format!("dive-{}.csv", format_utc_compact(start_fix_unix_us))
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn utc_stamp() {
        assert_eq!(format_utc_compact(0), "19700101T000000Z");
        // 2026-12-12 22:15:34 UTC
        assert_eq!(
            format_utc_compact(1_797_113_734_000_000),
            "20261212T221534Z"
        );
        assert_eq!(
            dive_file_name(1_797_113_734_999_999),
            "dive-20261212T221534Z.csv"
        );
        let tb = TimeBase {
            unix_offset_us: 1_000_000,
        };
        assert_eq!(tb.to_host_us(tb.to_unix_us(42)), 42);
    }
}
