//! What `reckon sim --live --truth-from` prints at the end: the error
//! against SIM_STATE of what the autopilot received from reckon (GPS2_RAW)
//! and of what its EKF made of it (GLOBAL_POSITION_INT), while the SITL's
//! GPS1 was off and while it was on, and the handover times around the GPS
//! switches. Each position is paired with the latest SIM_STATE by arrival
//! (SIM_STATE comes at 20 Hz: at 1.5 m/s that pairing is within 8 cm).
//! Pure: the caller feeds the messages with their arrival time.

use crate::geo::{EllipsoidName, GeoPoint};

#[derive(Debug, Clone, Copy)]
struct TruthNow {
    lat_deg: f64,
    lon_deg: f64,
}

/// Errors of one source (m), split by the GPS1 state at arrival.
#[derive(Debug, Default, Clone)]
struct Errors {
    gps1_off_m: Vec<f64>,
    gps1_on_m: Vec<f64>,
}

/// The figures of one column (m).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stats {
    pub n: usize,
    pub median_m: f64,
    pub p95_m: f64,
    pub max_m: f64,
}

/// Median, 95th percentile and maximum; `None` when empty.
pub fn stats(values: &[f64]) -> Option<Stats> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Some(Stats {
        n: v.len(),
        median_m: at(0.5),
        p95_m: at(0.95),
        max_m: v[v.len() - 1],
    })
}

/// One GPS1 switch and what followed it.
#[derive(Debug, Clone, Copy, Default)]
struct Switch {
    at_s: f64,
    on: bool,
    /// GPS_RAW_INT: first 3D fix or better (on) / first below 3D (off).
    gps1_s: Option<f64>,
    /// GPS2_RAW: first fix below 3D (on: reckon yields) / first 3D (off).
    gps2_s: Option<f64>,
}

/// The scoring of one run.
#[derive(Debug, Default)]
pub struct Report {
    truth: Option<TruthNow>,
    sim_states: u64,
    gps1_on: bool,
    gps2: Errors,
    ekf: Errors,
    switches: Vec<Switch>,
    gps1_fix: Option<u8>,
    gps2_fix: Option<u8>,
}

fn distance_m(a: (f64, f64), b: (f64, f64)) -> f64 {
    EllipsoidName::Wgs84.ellipsoid().distance_m(
        GeoPoint::from_degrees(a.0, a.1),
        GeoPoint::from_degrees(b.0, b.1),
    )
}

impl Report {
    pub fn new() -> Report {
        Report {
            gps1_on: true,
            ..Default::default()
        }
    }

    pub fn on_sim_state(&mut self, lat_deg: f64, lon_deg: f64) {
        self.sim_states += 1;
        self.truth = Some(TruthNow { lat_deg, lon_deg });
    }

    /// `SIM_GPS1_ENABLE` was set at `t_s`.
    pub fn on_gps1_switch(&mut self, t_s: f64, on: bool) {
        self.gps1_on = on;
        self.switches.push(Switch {
            at_s: t_s,
            on,
            ..Default::default()
        });
    }

    fn error_m(&self, lat_e7: i32, lon_e7: i32) -> Option<f64> {
        let t = self.truth?;
        (lat_e7 != 0 || lon_e7 != 0).then(|| {
            distance_m(
                (lat_e7 as f64 * 1e-7, lon_e7 as f64 * 1e-7),
                (t.lat_deg, t.lon_deg),
            )
        })
    }

    fn push(errors: &mut Errors, gps1_on: bool, e: f64) {
        if gps1_on {
            errors.gps1_on_m.push(e);
        } else {
            errors.gps1_off_m.push(e);
        }
    }

    /// GPS_RAW_INT (GPS1) with its fix type.
    pub fn on_gps_raw(&mut self, t_s: f64, fix_type: u8) {
        self.gps1_fix = Some(fix_type);
        if let Some(s) = self.switches.last_mut() {
            let reached = if s.on { fix_type >= 3 } else { fix_type < 3 };
            if s.gps1_s.is_none() && reached {
                s.gps1_s = Some(t_s);
            }
        }
    }

    /// GPS2_RAW (reckon's GPS_INPUT as the autopilot decoded it). Only a
    /// 3D fix or better is scored (reckon's "no fix" while yielding carries
    /// a position the EKF does not use).
    pub fn on_gps2_raw(&mut self, t_s: f64, fix_type: u8, lat_e7: i32, lon_e7: i32) {
        self.gps2_fix = Some(fix_type);
        if let Some(s) = self.switches.last_mut() {
            // Reckon's answer to GPS1's: it yields once GPS1 has held its fix.
            let reached = if s.on {
                s.gps1_s.is_some() && fix_type < 3
            } else {
                fix_type >= 3
            };
            if s.gps2_s.is_none() && reached {
                s.gps2_s = Some(t_s);
            }
        }
        if fix_type >= 3 {
            if let Some(e) = self.error_m(lat_e7, lon_e7) {
                Self::push(&mut self.gps2, self.gps1_on, e);
            }
        }
    }

    /// GLOBAL_POSITION_INT (the EKF's position).
    pub fn on_global_position(&mut self, lat_e7: i32, lon_e7: i32) {
        if let Some(e) = self.error_m(lat_e7, lon_e7) {
            Self::push(&mut self.ekf, self.gps1_on, e);
        }
    }

    /// The table printed at the end.
    pub fn table(&self) -> String {
        let mut s = format!(
            "reckon sim --live --truth-from: the autopilot against SIM_STATE ({} SIM_STATE)\n\
             {:<40} {:>6} {:>9} {:>9} {:>9}\n",
            self.sim_states, "position", "n", "median m", "p95 m", "max m"
        );
        let rows = [
            ("GPS2_RAW (reckon), GPS1 off", &self.gps2.gps1_off_m),
            ("GPS2_RAW (reckon, 3D fix), GPS1 on", &self.gps2.gps1_on_m),
            ("GLOBAL_POSITION_INT (EKF), GPS1 off", &self.ekf.gps1_off_m),
            ("GLOBAL_POSITION_INT (EKF), GPS1 on", &self.ekf.gps1_on_m),
        ];
        for (name, v) in rows {
            match stats(v) {
                Some(st) => s.push_str(&format!(
                    "{name:<40} {:>6} {:>9.2} {:>9.2} {:>9.2}\n",
                    st.n, st.median_m, st.p95_m, st.max_m
                )),
                None => s.push_str(&format!(
                    "{name:<40} {:>6} {:>9} {:>9} {:>9}\n",
                    0, "-", "-", "-"
                )),
            }
        }
        if self.gps2.gps1_off_m.is_empty() && self.gps2.gps1_on_m.is_empty() {
            s.push_str("no GPS2_RAW with a fix: is `reckon run` attached, and GPS2_TYPE 14?\n");
        }
        for sw in &self.switches {
            let after = |t: Option<f64>| {
                t.map_or("never".to_string(), |t| format!("+{:.2} s", t - sw.at_s))
            };
            if sw.on {
                s.push_str(&format!(
                    "SIM_GPS1_ENABLE = 1 at {:.1} s: GPS_RAW_INT 3D fix {}, reckon yields (GPS2_RAW no fix) {}{}\n",
                    sw.at_s,
                    after(sw.gps1_s),
                    after(sw.gps2_s),
                    match (sw.gps1_s, sw.gps2_s) {
                        (Some(a), Some(b)) => format!(" ({:.2} s after GPS1's fix)", b - a),
                        _ => String::new(),
                    }
                ));
            } else {
                s.push_str(&format!(
                    "SIM_GPS1_ENABLE = 0 at {:.1} s: GPS_RAW_INT below 3D {}, GPS2_RAW 3D fix {}\n",
                    sw.at_s,
                    after(sw.gps1_s),
                    after(sw.gps2_s)
                ));
            }
        }
        s
    }

    /// The medians (m) of GPS2_RAW and GLOBAL_POSITION_INT while GPS1 was off.
    pub fn gps1_off_medians_m(&self) -> (Option<f64>, Option<f64>) {
        (
            stats(&self.gps2.gps1_off_m).map(|s| s.median_m),
            stats(&self.ekf.gps1_off_m).map(|s| s.median_m),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_known_values() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        let s = stats(&v).unwrap();
        assert_eq!(s.n, 100);
        assert_eq!(s.max_m, 100.0);
        assert!((s.median_m - 50.0).abs() <= 1.0, "{s:?}");
        assert!((s.p95_m - 95.0).abs() <= 1.0, "{s:?}");
        assert!(stats(&[]).is_none());
        assert!(stats(&[f64::NAN]).is_none());
    }

    #[test]
    fn positions_are_scored_against_the_latest_sim_state_by_gps1_state() {
        let mut r = Report::new();
        // Nothing scored before the first SIM_STATE.
        r.on_global_position(476_000_000, -1_223_000_000);
        r.on_sim_state(47.6, -122.3);
        // 1e-5° of latitude ≈ 1.11 m.
        r.on_global_position(476_000_100, -1_223_000_000);
        r.on_gps1_switch(10.0, false);
        r.on_gps_raw(10.4, 1);
        r.on_gps2_raw(10.5, 3, 476_000_200, -1_223_000_000);
        r.on_global_position(476_000_000, -1_223_000_000);
        r.on_gps1_switch(50.0, true);
        r.on_gps_raw(50.3, 3);
        // Reckon's no-fix while it waits is not scored, and it yields 2.2 s after.
        r.on_gps2_raw(50.4, 3, 476_000_000, -1_223_000_000);
        r.on_gps2_raw(52.5, 1, 476_009_000, -1_223_000_000);
        let (g2, ekf) = r.gps1_off_medians_m();
        assert!((g2.unwrap() - 2.22).abs() < 0.02, "{g2:?}");
        assert!(ekf.unwrap() < 1e-6);
        assert_eq!(r.gps2.gps1_on_m.len(), 1);
        assert!((r.ekf.gps1_on_m[0] - 1.11).abs() < 0.01);
        let t = r.table();
        assert!(t.contains("(1 SIM_STATE)"), "{t}");
        assert!(t.contains("SIM_GPS1_ENABLE = 0 at 10.0 s: GPS_RAW_INT below 3D +0.40 s, GPS2_RAW 3D fix +0.50 s"), "{t}");
        assert!(t.contains("GPS_RAW_INT 3D fix +0.30 s, reckon yields (GPS2_RAW no fix) +2.50 s (2.20 s after GPS1's fix)"), "{t}");
    }
}
