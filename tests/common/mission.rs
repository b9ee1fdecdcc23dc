//! A straight-line mission for the process-level tests that fly the real
//! `reckon run`: the truth the simulated autopilot serves (surfaced, then a
//! dive to 3 m, then surfaced again) and the sensors on pseudo-terminals
//! (Water Linked `wrz` reading speed / k and `$HEHDT`, each at its rate).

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
    /// Sample rates of the DVL and the heading sensor (Hz).
    pub dvl_hz: f64,
    pub heading_hz: f64,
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

    /// The DVL and the heading at their rates, paced by the mission clock
    /// from `t0`, until `stop` or `end_s` (a heading first when both are
    /// due at once); the thread hands the devices back.
    pub fn spawn_sensors(
        self,
        t0: Instant,
        dvl: PtyDevice,
        hdg: PtyDevice,
        stop: Arc<AtomicBool>,
    ) -> std::thread::JoinHandle<(PtyDevice, PtyDevice)> {
        std::thread::spawn(move || {
            let (mut n_dvl, mut n_hdg) = (0u64, 0u64);
            while !stop.load(Ordering::Relaxed) {
                let t_dvl = n_dvl as f64 / self.dvl_hz;
                let t_hdg = n_hdg as f64 / self.heading_hz;
                let t = t_dvl.min(t_hdg);
                if t > self.end_s {
                    break;
                }
                if let Some(wait) = Duration::from_secs_f64(t).checked_sub(t0.elapsed()) {
                    std::thread::sleep(wait); // pacing the simulated sensors, not synchronisation
                }
                if t_hdg <= t_dvl {
                    hdg.send(hehdt(self.heading_deg).as_bytes());
                    n_hdg += 1;
                } else {
                    let v = [self.speed_m_s / self.k_true, 0.0, 0.0];
                    dvl.send(wrz(v, true, 10.0, self.unix0_us + (t * 1e6) as u64).as_bytes());
                    n_dvl += 1;
                }
            }
            (dvl, hdg)
        })
    }
}
