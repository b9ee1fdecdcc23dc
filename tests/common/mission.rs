//! A straight-line mission for the process-level tests that fly the real
//! `reckon run`: the truth the simulated autopilot serves (surfaced, then a
//! dive to 3 m, then surfaced again) and the sensors on pseudo-terminals
//! (Water Linked `wrz` at 5 Hz reading speed / k, `$HEHDT` at 10 Hz).

use super::pty::PtyDevice;
use super::wire::{hehdt, wrz};
use reckon::geo::{EllipsoidName, GeoPoint};
use reckon::sim::autopilot::TruthState;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy)]
pub struct Straight {
    pub lat0_deg: f64,
    pub lon0_deg: f64,
    pub heading_deg: f64,
    pub speed_m_s: f64,
    /// The DVL reads speed / `k_true`.
    pub k_true: f64,
    /// Submerged (3 m) for `dive_from_s ≤ t < dive_until_s`.
    pub dive_from_s: f64,
    pub dive_until_s: f64,
    /// UTC at t = 0.
    pub unix0_us: u64,
    /// The sensors stop after this (s).
    pub end_s: f64,
}

impl Straight {
    /// The truth at mission time `t` (s).
    pub fn truth(&self, t: f64) -> TruthState {
        let p = EllipsoidName::Wgs84.ellipsoid().direct(
            GeoPoint::from_degrees(self.lat0_deg, self.lon0_deg),
            self.heading_deg,
            self.speed_m_s * t,
        );
        TruthState {
            lat_deg: p.lat_deg(),
            lon_deg: p.lon_deg(),
            depth_m: if (self.dive_from_s..self.dive_until_s).contains(&t) {
                3.0
            } else {
                0.0
            },
            heading_deg: self.heading_deg,
            roll_deg: 0.0,
            pitch_deg: 0.0,
            unix_time_us: self.unix0_us + (t * 1e6) as u64,
        }
    }

    /// DVL at 5 Hz, heading at 10 Hz, paced by the mission clock from `t0`,
    /// until `stop` or `end_s`; the thread hands the devices back.
    pub fn spawn_sensors(
        self,
        t0: Instant,
        dvl: PtyDevice,
        hdg: PtyDevice,
        stop: Arc<AtomicBool>,
    ) -> std::thread::JoinHandle<(PtyDevice, PtyDevice)> {
        std::thread::spawn(move || {
            let mut i = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let t = i as f64 * 0.1;
                if t > self.end_s {
                    break;
                }
                if let Some(wait) = Duration::from_secs_f64(t).checked_sub(t0.elapsed()) {
                    std::thread::sleep(wait); // pacing the simulated sensors, not synchronisation
                }
                hdg.send(hehdt(self.heading_deg).as_bytes());
                if i.is_multiple_of(2) {
                    let v = [self.speed_m_s / self.k_true, 0.0, 0.0];
                    dvl.send(wrz(v, true, 10.0, self.unix0_us + (t * 1e6) as u64).as_bytes());
                }
                i += 1;
            }
            (dvl, hdg)
        })
    }
}
