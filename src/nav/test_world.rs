//! Test-only: a tiny independent world (truth stepped with geodesic
//! `direct`, DVL measuring R(−β)·v/k, a perfect gyro, GPS at the surface)
//! and the missions the navigator tests share.

use crate::geo::{wrap_360, Ellipsoid, GeoPoint};
use crate::nav::{NavConfig, NavEvent, Navigator};
use crate::sample::{DepthSample, DvlSample, GpsSample, HeadingSample, Input};

pub(super) const K_TRUE: f64 = 1.035;
pub(super) const BETA_TRUE_DEG: f64 = 2.5;

/// A tiny independent world: truth stepped with geodesic `direct`, the
/// DVL measuring R(−β)·v/k, a perfect gyro, GPS at the surface.
pub(super) struct World {
    pub(super) ell: Ellipsoid,
    pub(super) t_us: u64,
    pub(super) pos: GeoPoint,
    pub(super) heading_deg: f64,
    pub(super) depth_m: f64,
    pub(super) inputs: Vec<Input>,
}

impl World {
    pub(super) fn new() -> Self {
        World {
            ell: Ellipsoid::WGS84,
            t_us: 1_000_000,
            pos: GeoPoint::from_degrees(-36.8, 174.7),
            heading_deg: 0.0,
            depth_m: 0.0,
            inputs: Vec::new(),
        }
    }
    /// Run for `secs` at `speed` with yaw rate `rate_deg_s`, DVL at 5 Hz.
    pub(super) fn run(&mut self, secs: f64, speed: f64, rate_deg_s: f64, gps: bool) {
        let dt_us = 200_000u64;
        let steps = (secs * 5.0) as usize;
        for i in 0..steps {
            // Truth: 20 sub-steps per DVL period.
            for _ in 0..20 {
                self.pos = self.ell.direct(self.pos, self.heading_deg, speed * 0.01);
                self.heading_deg = wrap_360(self.heading_deg + rate_deg_s * 0.01);
            }
            self.t_us += dt_us;
            self.inputs.push(Input::Heading(HeadingSample {
                time_us: self.t_us,
                heading_deg: self.heading_deg,
                roll_deg: None,
                pitch_deg: None,
                valid: true,
            }));
            let b = -BETA_TRUE_DEG.to_radians();
            self.inputs.push(Input::Dvl(DvlSample {
                time_us: self.t_us,
                velocity_frd_m_s: [b.cos() * speed / K_TRUE, b.sin() * speed / K_TRUE, 0.0],
                valid: true,
                fom_m_s: None,
                covariance_frd: None,
                altitude_m: Some(10.0),
                device_time_of_validity_us: None,
            }));
            if i % 5 == 0 {
                self.inputs.push(Input::Depth(DepthSample {
                    time_us: self.t_us,
                    depth_m: self.depth_m,
                }));
                if gps {
                    self.inputs.push(Input::Gps(GpsSample {
                        time_us: self.t_us,
                        lat_deg: self.pos.lat_deg(),
                        lon_deg: self.pos.lon_deg(),
                        alt_m: 0.0,
                        fix_type: 3,
                        h_acc_m: Some(1.0),
                        hdop: Some(0.8),
                        satellites: Some(12),
                    }));
                }
            }
        }
    }
}

pub(super) fn run_mission(cfg: NavConfig) -> (Vec<NavEvent>, Navigator, World) {
    let mut w = World::new();
    w.run(400.0, 1.5, 0.0, true); // 600 m surface leg north
    w.depth_m = 10.0;
    w.run(600.0, 1.5, 0.15, false); // dive with a slow turn
    w.run(400.0, 1.5, 0.0, false);
    w.depth_m = 0.0;
    w.run(30.0, 0.5, 0.0, true); // resurface, dwell
    let mut nav = Navigator::new(cfg).unwrap();
    let mut events = Vec::new();
    for i in &w.inputs {
        events.extend(nav.push(i));
    }
    (events, nav, w)
}

pub(super) fn glitch_world(
    jump_s: Option<(f64, f64)>,
    lose_fix: Option<(f64, f64)>,
) -> (Vec<NavEvent>, Navigator, World) {
    let mut w = World::new();
    w.run(300.0, 1.5, 0.0, true);
    let n0 = w.inputs.len();
    w.run(200.0, 1.5, 0.0, true);
    // Corrupt the second part of the surface leg.
    let t0 = match w.inputs[n0] {
        Input::Heading(h) => h.time_us,
        _ => 0,
    };
    let ell = w.ell;
    w.inputs.retain_mut(|i| {
        if let Input::Gps(g) = i {
            let t_s = (g.time_us.saturating_sub(t0)) as f64 * 1e-6;
            if let Some((a, b)) = lose_fix {
                if t_s >= a && t_s < b {
                    return false;
                }
            }
            if let Some((a, b)) = jump_s {
                if t_s >= a && t_s < b {
                    let p = ell
                        .offset(GeoPoint::from_degrees(g.lat_deg, g.lon_deg), 50.0, 0.0)
                        .unwrap();
                    g.lat_deg = p.lat_deg();
                    g.lon_deg = p.lon_deg();
                }
            }
        }
        true
    });
    let mut nav = Navigator::new(NavConfig::default()).unwrap();
    let mut events = Vec::new();
    for i in &w.inputs {
        events.extend(nav.push(i));
    }
    (events, nav, w)
}
