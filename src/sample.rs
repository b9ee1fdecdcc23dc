//! Timestamped samples: the only things the navigation core ever sees.
//!
//! Every sample carries `time_us`, the host's injected clock in microseconds
//! (monotonic in a live run, simulated time in `reckon sim`, recorded time in
//! replay). The core never reads a clock.
//!
//! Conventions (written once, kept everywhere):
//! * body frame FRD: x forward, y starboard, z down;
//! * navigation frame NED;
//! * headings in degrees clockwise from true north at the edges, radians inside;
//! * units and frames in names: `_m`, `_m_s`, `_deg`, `_rad`, `_us`, `_frd`, `_ned`.

use serde::{Deserialize, Serialize};

/// One DVL bottom-track velocity report, normalised to the vehicle FRD frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DvlSample {
    /// Host receive time (µs): when the report arrived (parsers, the
    /// simulator and replay all fill in the receive time). The time of
    /// validity is computed by the navigator as `time_us − nav.dvl_latency_ms`
    /// (`src/nav/dvl_aid.rs`); the heading is interpolated to that time.
    pub time_us: u64,
    /// Velocity of the vehicle over the seabed, FRD (m/s).
    pub velocity_frd_m_s: [f64; 3],
    /// Bottom lock / velocity valid as reported by the device.
    pub valid: bool,
    /// Figure of merit (m/s, 1-sigma-like) when the device gives one.
    pub fom_m_s: Option<f64>,
    /// Row-major 3×3 velocity covariance (m²/s²) when the device gives one.
    pub covariance_frd: Option<[f64; 9]>,
    /// Altitude above the seabed (m) when given (negative values mean unknown).
    pub altitude_m: Option<f64>,
    /// The device's own time of validity (µs since the Unix epoch) when given.
    pub device_time_of_validity_us: Option<u64>,
}

/// One heading report (true heading).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadingSample {
    /// Host receive time (µs), used as the time of validity (no latency is
    /// subtracted for headings).
    pub time_us: u64,
    /// True heading, degrees clockwise from north, in [0, 360).
    pub heading_deg: f64,
    pub roll_deg: Option<f64>,
    pub pitch_deg: Option<f64>,
    /// False when the device flags the heading invalid (e.g. THS mode V).
    pub valid: bool,
}

/// Roll and pitch from the autopilot's attitude estimate (MAVLink
/// ATTITUDE), for levelling the DVL velocity (`src/nav/level.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AttitudeSample {
    /// Host receive time (µs), used as the time of validity.
    pub time_us: u64,
    /// Roll, degrees, positive starboard side down.
    pub roll_deg: f64,
    /// Pitch, degrees, positive nose up.
    pub pitch_deg: f64,
}

/// One GNSS fix (from the autopilot's real receiver or a serial NMEA GNSS).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GpsSample {
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    /// MAVLink GPS_FIX_TYPE numbering: 0/1 no fix, 2 2D, 3 3D, 4 DGPS, 5 RTK float, 6 RTK fixed.
    pub fix_type: u8,
    /// Horizontal accuracy (1-sigma, m) when known.
    pub h_acc_m: Option<f64>,
    pub hdop: Option<f64>,
    pub satellites: Option<u8>,
}

/// Vehicle depth below the surface (m, positive down).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DepthSample {
    pub time_us: u64,
    pub depth_m: f64,
}

/// A UTC time reference: at host time `time_us`, UTC was `unix_time_us`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UtcSample {
    pub time_us: u64,
    pub unix_time_us: u64,
}

/// Everything the navigator can be fed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Input {
    Dvl(DvlSample),
    Heading(HeadingSample),
    Gps(GpsSample),
    Depth(DepthSample),
    Utc(UtcSample),
    /// The autopilot's roll and pitch.
    Attitude(AttitudeSample),
}

impl Input {
    pub fn time_us(&self) -> u64 {
        match self {
            Input::Dvl(s) => s.time_us,
            Input::Heading(s) => s.time_us,
            Input::Gps(s) => s.time_us,
            Input::Depth(s) => s.time_us,
            Input::Utc(s) => s.time_us,
            Input::Attitude(s) => s.time_us,
        }
    }
}
