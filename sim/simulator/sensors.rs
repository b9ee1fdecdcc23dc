//! The sensor error models of the [`Simulator`]: the DVL (k, β, noise,
//! dropouts, bursts, outliers, latency; `wrz` or PD6 bytes), the heading
//! sensor (bias, random walk, deviation harmonics, white noise), the GNSS
//! (Gauss–Markov error, time to fix, outages, multipath) and the depth
//! sensor with the autopilot's UTC, each sampled from the truth on its own
//! schedule and its own random stream.

use super::{
    frd_from_ned_level, utc_fields, DvlTruthRecord, HeadingTruthRecord, Output, Port, Simulator,
};
use crate::geo::wrap_360;
use crate::sample::{DepthSample, GpsSample, Input, UtcSample};
use crate::sim::scenario::{DvlFormat, GpsOutput, HeadingErrors, HeadingFormat};
use crate::sim::truth::{interpolate, TruthState};
use crate::sim::wire;
use geographiclib_rs::DirectGeodesic;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp, StandardNormal};

pub(super) fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

pub(super) fn exp_time_s(rng: &mut ChaCha8Rng, rate_per_hour: f64) -> f64 {
    if rate_per_hour <= 0.0 {
        f64::INFINITY
    } else {
        Exp::new(rate_per_hour / 3600.0)
            .map(|d| d.sample(rng))
            .unwrap_or(f64::INFINITY)
    }
}

pub(super) fn period_us(rate_hz: f64) -> u64 {
    (1e6 / rate_hz).round().max(1.0) as u64
}

/// Body FRD velocity over ground from the truth (heading, speed, current),
/// rotated into the tilted body frame by the truth's roll and pitch
/// (`nav::level::ned_to_frd`, C_nbᵀ·v_ned) when the vehicle is not level.
fn true_velocity_frd(t: &TruthState, current_ne: [f64; 2]) -> [f64; 3] {
    let h = t.heading_deg.to_radians();
    let (s, c) = h.sin_cos();
    let vn = t.speed_through_water_m_s * c + current_ne[0];
    let ve = t.speed_through_water_m_s * s + current_ne[1];
    if t.roll_deg != 0.0 || t.pitch_deg != 0.0 {
        let att = crate::nav::level::Attitude::from_degrees(t.roll_deg, t.pitch_deg);
        return crate::nav::level::ned_to_frd([vn, ve, t.velocity_ned_m_s[2]], att, h);
    }
    [vn * c + ve * s, -vn * s + ve * c, t.velocity_ned_m_s[2]]
}

pub(super) struct DvlModel {
    pub(super) rng: ChaCha8Rng,
    pub(super) next_us: u64,
    pub(super) period_us: u64,
    pub(super) burst_until_us: u64,
    pub(super) next_burst_us: u64,
    pub(super) last_good_us: u64,
    pub(super) last_emit_us: Option<u64>,
}

pub(super) struct HeadingModel {
    pub(super) rng: ChaCha8Rng,
    pub(super) next_us: u64,
    pub(super) period_us: u64,
    pub(super) errors: HeadingErrors,
    pub(super) random_walk_deg: f64,
}

pub(super) struct GpsModel {
    pub(super) rng: ChaCha8Rng,
    pub(super) next_us: u64,
    pub(super) period_us: u64,
    pub(super) gm_ne_m: [f64; 2],
    pub(super) surfaced_since_us: Option<u64>,
    pub(super) outage_until_us: u64,
    pub(super) next_outage_us: u64,
    pub(super) multipath_until_us: u64,
    pub(super) multipath_ne_m: [f64; 2],
    pub(super) last_fix: Option<GpsSample>,
}

pub(super) struct DepthModel {
    pub(super) rng: ChaCha8Rng,
    pub(super) next_us: u64,
    pub(super) period_us: u64,
    pub(super) next_utc_us: u64,
    pub(super) utc_period_us: u64,
}

impl Simulator {
    pub(super) fn sample_sensors(&mut self, cur: &TruthState) {
        let prev = self.prev;
        while self.dvl.next_us <= cur.time_us {
            let t = self.dvl.next_us;
            self.dvl.next_us += self.dvl.period_us;
            let s = interpolate(&prev, cur, t);
            self.dvl_ping(&s);
        }
        while self.heading.next_us <= cur.time_us {
            let t = self.heading.next_us;
            self.heading.next_us += self.heading.period_us;
            let s = interpolate(&prev, cur, t);
            self.heading_report(&s);
        }
        while self.gps.next_us <= cur.time_us {
            let t = self.gps.next_us;
            self.gps.next_us += self.gps.period_us;
            let s = interpolate(&prev, cur, t);
            self.gps_epoch(&s);
        }
        while self.depth.next_us <= cur.time_us {
            let t = self.depth.next_us;
            self.depth.next_us += self.depth.period_us;
            let s = interpolate(&prev, cur, t);
            let c = &self.scenario.depth;
            let d = s.depth_m + c.bias_m + c.noise_sigma_m * gauss(&mut self.depth.rng);
            self.push(
                t,
                Output::Autopilot(Input::Depth(DepthSample {
                    time_us: t,
                    depth_m: d,
                })),
            );
        }
        while self.depth.next_utc_us <= cur.time_us {
            let t = self.depth.next_utc_us;
            self.depth.next_utc_us += self.depth.utc_period_us;
            let unix = self.unix_time_us(t);
            self.push(
                t,
                Output::Autopilot(Input::Utc(UtcSample {
                    time_us: t,
                    unix_time_us: unix,
                })),
            );
        }
    }

    fn dvl_ping(&mut self, s: &TruthState) {
        let c = self.scenario.dvl.clone();
        let t = s.time_us;
        let m = &mut self.dvl;
        while t >= m.next_burst_us {
            let len_s = m.rng.gen_range(c.burst_min_s..=c.burst_max_s);
            m.burst_until_us = m.next_burst_us + (len_s * 1e6) as u64;
            let gap = exp_time_s(&mut m.rng, c.burst_rate_per_hour);
            m.next_burst_us = if gap.is_finite() {
                m.burst_until_us + (gap * 1e6) as u64
            } else {
                u64::MAX
            };
        }
        let altitude = self.scenario.environment.water_depth_m - s.depth_m;
        let drop: f64 = m.rng.gen();
        let valid = altitude <= c.max_altitude_m
            && t >= m.burst_until_us
            && drop >= c.ping_dropout_probability
            && !c
                .dropout_windows_s
                .iter()
                .any(|w| t >= (w[0] * 1e6) as u64 && t < (w[1] * 1e6) as u64);
        let v_true = if self.external.is_some() {
            frd_from_ned_level(s.heading_deg, s.velocity_ned_m_s)
        } else {
            true_velocity_frd(s, self.truth.current_ne_m_s())
        };
        // measured = R(−β)·(v_true / k) + noise
        let (sb, cb) = c.beta_deg.to_radians().sin_cos();
        let x = v_true[0] / c.k;
        let y = v_true[1] / c.k;
        let mut v = [x * cb + y * sb, -x * sb + y * cb, v_true[2] / c.k];
        for vi in v.iter_mut() {
            *vi += c.noise_sigma_m_s * gauss(&mut m.rng);
        }
        let outlier_draw: f64 = m.rng.gen();
        let outlier = valid && outlier_draw < c.outlier_probability;
        if outlier {
            for vi in v.iter_mut().take(2) {
                *vi += c.outlier_sigma_m_s * gauss(&mut m.rng);
            }
        }
        if valid {
            m.last_good_us = t;
        }
        let emit_us = t + (c.latency_ms * 1000.0).round() as u64;
        let since_ms = m.last_emit_us.map(|p| (t - p) as f64 * 1e-3).unwrap_or(0.0);
        m.last_emit_us = Some(t);
        let since_good_s = (t - m.last_good_us) as f64 * 1e-6;
        if let Some(r) = self.dvl_records.as_mut() {
            r.push(DvlTruthRecord {
                time_us: t,
                true_velocity_frd_m_s: v_true,
                measured_velocity_frd_m_s: v,
                valid,
                outlier,
            });
        }
        let bytes = match c.format {
            DvlFormat::Wrz => {
                let sig = c.noise_sigma_m_s.max(0.001);
                let var = sig * sig;
                wire::wrz(&wire::WrzReport {
                    velocity_frd_m_s: if valid { v } else { [0.0; 3] },
                    valid,
                    altitude_m: if valid { altitude } else { -1.0 },
                    fom_m_s: if valid { sig } else { 2.707 },
                    covariance: if valid {
                        [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var]
                    } else {
                        [0.0; 9]
                    },
                    time_of_validity_unix_us: self.unix_start_us + t,
                    time_of_transmission_unix_us: self.unix_start_us + emit_us,
                    time_since_last_ms: since_ms,
                    status: 0,
                })
            }
            DvlFormat::Pd6 => {
                let unix_s = (self.unix_start_us + t) as f64 * 1e-6;
                wire::pd6(&wire::Pd6Report {
                    velocity_frd_m_s: valid.then_some(v),
                    heading_deg: wrap_360(s.heading_deg),
                    pitch_deg: s.pitch_deg,
                    roll_deg: s.roll_deg,
                    depth_m: s.depth_m,
                    range_m: if valid { altitude } else { 0.0 },
                    seconds_since_good: since_good_s,
                    utc: utc_fields(unix_s),
                })
            }
        };
        self.push(
            emit_us,
            Output::Serial {
                port: Port::Dvl,
                bytes,
            },
        );
    }

    fn heading_report(&mut self, s: &TruthState) {
        let c = &self.scenario.heading;
        let m = &mut self.heading;
        let e = m.errors;
        let dt_h = m.period_us as f64 * 1e-6 / 3600.0;
        m.random_walk_deg += e.random_walk_deg_per_sqrt_h * dt_h.sqrt() * gauss(&mut m.rng);
        let psi = s.heading_deg.to_radians();
        let deviation = e.a1_deg * (psi + e.phi1_deg.to_radians()).sin()
            + e.a2_deg * (2.0 * psi + e.phi2_deg.to_radians()).sin();
        let h = wrap_360(
            s.heading_deg
                + e.bias_deg
                + m.random_walk_deg
                + deviation
                + e.white_sigma_deg * gauss(&mut m.rng),
        );
        // Round to what the sentence carries so the record matches the bytes.
        let bytes = match c.format {
            HeadingFormat::Hdt => wire::hdt(&c.talker, h),
            HeadingFormat::Ths => wire::ths(&c.talker, h, 'A'),
            HeadingFormat::Pashr => {
                let sigma = self.scenario.attitude.sensor_sigma_deg;
                let roll = s.roll_deg + sigma * gauss(&mut m.rng);
                let pitch = s.pitch_deg + sigma * gauss(&mut m.rng);
                let sod = ((self.unix_start_us + s.time_us) as f64 * 1e-6).rem_euclid(86_400.0);
                wire::pashr(sod, h, roll, pitch)
            }
        };
        if let Some(r) = self.heading_records.as_mut() {
            r.push(HeadingTruthRecord {
                time_us: s.time_us,
                true_heading_deg: s.heading_deg,
                reported_heading_deg: h,
            });
        }
        self.push(
            s.time_us,
            Output::Serial {
                port: Port::Heading,
                bytes,
            },
        );
    }

    fn gps_epoch(&mut self, s: &TruthState) {
        let c = self.scenario.gps.clone();
        let t = s.time_us;
        let m = &mut self.gps;
        // Gauss–Markov error runs all the time (the constellation does not wait).
        let dt = m.period_us as f64 * 1e-6;
        let phi = (-dt / c.tau_s).exp();
        let q = c.sigma_m * (1.0 - phi * phi).sqrt();
        for x in m.gm_ne_m.iter_mut() {
            *x = phi * *x + q * gauss(&mut m.rng);
        }
        let surfaced = s.depth_m <= c.antenna_depth_m;
        if !surfaced {
            m.surfaced_since_us = None;
            m.last_fix = None;
            return;
        }
        let since = *m.surfaced_since_us.get_or_insert(t);
        while t >= m.next_outage_us {
            let len = m.rng.gen_range(c.outage_min_s..=c.outage_max_s);
            m.outage_until_us = m.next_outage_us + (len * 1e6) as u64;
            let gap = exp_time_s(&mut m.rng, c.outage_rate_per_hour);
            m.next_outage_us = if gap.is_finite() {
                m.outage_until_us + (gap * 1e6) as u64
            } else {
                u64::MAX
            };
        }
        if (t - since) as f64 * 1e-6 < c.time_to_fix_s || t < m.outage_until_us {
            m.last_fix = None;
            if c.output == GpsOutput::Nmea {
                let bytes = wire::gga(
                    "GN",
                    &wire::GgaReport {
                        utc_s_of_day: ((self.unix_start_us + t) as f64 * 1e-6).rem_euclid(86_400.0),
                        lat_deg: 0.0,
                        lon_deg: 0.0,
                        quality: 0,
                        satellites: 0,
                        hdop: 99.0,
                        alt_m: 0.0,
                        geoid_sep_m: 0.0,
                    },
                );
                self.push(
                    t,
                    Output::Serial {
                        port: Port::Gnss,
                        bytes,
                    },
                );
            }
            return;
        }
        let u: f64 = m.rng.gen();
        if t >= m.multipath_until_us && u < c.multipath_probability {
            let az: f64 = m.rng.gen_range(0.0..std::f64::consts::TAU);
            m.multipath_ne_m = [c.multipath_jump_m * az.cos(), c.multipath_jump_m * az.sin()];
            m.multipath_until_us = t + (c.multipath_duration_s * 1e6) as u64;
        }
        let mut en = [
            m.gm_ne_m[0] + c.white_sigma_m * gauss(&mut m.rng),
            m.gm_ne_m[1] + c.white_sigma_m * gauss(&mut m.rng),
        ];
        if t < m.multipath_until_us {
            en[0] += m.multipath_ne_m[0];
            en[1] += m.multipath_ne_m[1];
        }
        let d = (en[0] * en[0] + en[1] * en[1]).sqrt();
        let (lat, lon) = if d > 0.0 {
            self.geod
                .direct(s.lat_deg, s.lon_deg, en[1].atan2(en[0]).to_degrees(), d)
        } else {
            (s.lat_deg, s.lon_deg)
        };
        let fix = GpsSample {
            time_us: t,
            lat_deg: lat,
            lon_deg: lon,
            alt_m: 0.0,
            fix_type: c.fix_type,
            h_acc_m: Some((c.sigma_m * c.sigma_m + c.white_sigma_m * c.white_sigma_m).sqrt()),
            hdop: Some(c.hdop),
            satellites: Some(c.satellites),
        };
        m.last_fix = Some(fix);
        match c.output {
            GpsOutput::Mavlink => self.push(t, Output::Autopilot(Input::Gps(fix))),
            GpsOutput::Nmea => {
                let quality = match c.fix_type {
                    0 | 1 => 0,
                    4 => 2,
                    5 => 5,
                    6 => 4,
                    _ => 1,
                };
                let bytes = wire::gga(
                    "GN",
                    &wire::GgaReport {
                        utc_s_of_day: ((self.unix_start_us + t) as f64 * 1e-6).rem_euclid(86_400.0),
                        lat_deg: lat,
                        lon_deg: lon,
                        quality,
                        satellites: c.satellites,
                        hdop: c.hdop,
                        alt_m: 0.0,
                        geoid_sep_m: 0.0,
                    },
                );
                self.push(
                    t,
                    Output::Serial {
                        port: Port::Gnss,
                        bytes,
                    },
                );
            }
        }
    }
}
