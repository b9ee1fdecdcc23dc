//! GPS time from UTC: GPS = UTC + leap seconds, epoch 1980-01-06T00:00:00Z.

/// GPS − UTC (s), valid since 2017-01-01 (no leap second announced since).
pub const GPS_UTC_LEAP_SECONDS: u64 = 18;
/// Unix time (s) of the GPS epoch, 1980-01-06T00:00:00Z.
pub const GPS_EPOCH_UNIX_S: u64 = 315_964_800;
const WEEK_S: u64 = 7 * 86_400;

/// GPS week number and milliseconds into the week.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GpsWeekTime {
    pub week: u16,
    pub week_ms: u32,
}

/// GPS week / ms for a UTC instant given in µs since the Unix epoch.
/// `None` before the GPS epoch or past week 65535.
pub fn gps_week_time_from_unix_us(unix_time_us: u64) -> Option<GpsWeekTime> {
    let gps_us = unix_time_us
        .checked_add(GPS_UTC_LEAP_SECONDS * 1_000_000)?
        .checked_sub(GPS_EPOCH_UNIX_S * 1_000_000)?;
    let gps_ms = gps_us / 1000;
    let week = gps_ms / (WEEK_S * 1000);
    let week_ms = gps_ms % (WEEK_S * 1000);
    Some(GpsWeekTime {
        week: u16::try_from(week).ok()?,
        week_ms: u32::try_from(week_ms).ok()?,
    })
}

/// Maps host time to UTC from the latest reference (SYSTEM_TIME or host clock).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UtcClock {
    reference: Option<crate::sample::UtcSample>,
}

impl UtcClock {
    pub fn update(&mut self, s: crate::sample::UtcSample) {
        self.reference = Some(s);
    }
    pub fn is_set(&self) -> bool {
        self.reference.is_some()
    }
    /// UTC (µs since the Unix epoch) at host time `time_us`.
    pub fn unix_us_at(&self, time_us: u64) -> Option<u64> {
        let r = self.reference?;
        let d = time_us as i128 - r.time_us as i128;
        u64::try_from(r.unix_time_us as i128 + d).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gps_epoch_is_week_zero_minus_leap_seconds() {
        // At the GPS epoch UTC and GPS agreed; today's offset makes UTC epoch − 18 s week 0 ms 0.
        let t = gps_week_time_from_unix_us((GPS_EPOCH_UNIX_S - 18) * 1_000_000).unwrap();
        assert_eq!(
            t,
            GpsWeekTime {
                week: 0,
                week_ms: 0
            }
        );
        assert_eq!(gps_week_time_from_unix_us(0), None);
    }

    #[test]
    fn known_instant_2026_01_01() {
        // 2026-01-01T00:00:00Z is a Thursday: 4 days into GPS week 2399, plus 18 leap seconds.
        let unix_s = 1_767_225_600u64;
        let t = gps_week_time_from_unix_us(unix_s * 1_000_000 + 250_000).unwrap();
        assert_eq!(t.week, 2399);
        assert_eq!(t.week_ms, (4 * 86_400 + 18) * 1000 + 250);
    }

    #[test]
    fn known_instant_week_rollover() {
        // GPS week 2238 started at 2022-11-27T00:00:00 GPS = 2022-11-26T23:59:42 UTC.
        let unix_s = 1_669_507_200u64 - 18; // 2022-11-27T00:00:00Z minus 18 s
        let t = gps_week_time_from_unix_us(unix_s * 1_000_000).unwrap();
        assert_eq!(
            t,
            GpsWeekTime {
                week: 2238,
                week_ms: 0
            }
        );
        let before = gps_week_time_from_unix_us(unix_s * 1_000_000 - 1000).unwrap();
        assert_eq!(
            before,
            GpsWeekTime {
                week: 2237,
                week_ms: 604_800_000 - 1
            }
        );
    }

    #[test]
    fn utc_clock_extrapolates() {
        let mut c = UtcClock::default();
        assert_eq!(c.unix_us_at(5), None);
        c.update(crate::sample::UtcSample {
            time_us: 1_000_000,
            unix_time_us: 1_700_000_000_000_000,
        });
        assert_eq!(c.unix_us_at(1_500_000), Some(1_700_000_000_500_000));
        assert_eq!(c.unix_us_at(500_000), Some(1_699_999_999_500_000));
    }
}
