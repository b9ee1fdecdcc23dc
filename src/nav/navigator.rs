//! The navigator: samples in, navigation events out.
//!
//! This file holds the [`Navigator`] state, its constructor and accessors,
//! the input dispatch ([`Navigator::push`]) and the heading and depth
//! inputs. The aiding steps live beside it, each an `impl Navigator` block:
//! `dvl_aid` (DVL integration: coasting, holding, gap bridging),
//! `gps_aid` (surface fixes: gating, GPS filter, origin reset),
//! `baselines` (baseline formation, identification, adoption rule) and
//! `solution` (the σ model and [`NavSolution`] assembly). The configuration
//! is in `config`, the warnings in `warning`.

use crate::geo::{Ellipsoid, GeoPoint};
use crate::nav::baselines::{CalibrationState, FixSnapshot};
use crate::nav::calib::{Baseline, RecursiveCalibration};
use crate::nav::chain::BaselineChain;
use crate::nav::config::{CalibrationMethod, HeadingModel, NavConfig, NavConfigError};
use crate::nav::deviation::DeviationModel;
use crate::nav::dr::{DeadReckoner, HeadingBuffer};
use crate::nav::dvl_aid::PrevDvl;
use crate::nav::gps_aid::DR_GATE_OVERRIDE_FIXES;
use crate::nav::gps_filter::GpsFilter;
use crate::nav::level::{AttitudeBuffer, AttitudeUsed};
use crate::nav::solution::{Blend, NavSolution};
use crate::nav::surfacing::SurfacingMachine;
use crate::nav::warning::NavWarning;
use crate::nav::SurfaceState;
use crate::sample::{DepthSample, HeadingSample, Input};
use serde::{Deserialize, Serialize};

// A solution per DVL sample is the common event: boxing it would allocate
// on every sample to save space on the rare ones.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum NavEvent {
    /// A new solution: one per DVL sample (valid or not) taken in time
    /// order once an origin exists.
    Solution(NavSolution),
    /// The surfacing state changed.
    SurfaceState { time_us: u64, state: SurfaceState },
    /// The DR origin was reset to the filtered GPS position.
    OriginReset {
        time_us: u64,
        lat_deg: f64,
        lon_deg: f64,
        reset_counter: u8,
        /// Distance between the DR position just before the reset and the fix (m);
        /// `None` for the first origin.
        dr_error_m: Option<f64>,
        /// Distance travelled since the previous reset (m).
        distance_m: f64,
    },
    /// k and β were re-identified.
    Calibration {
        time_us: u64,
        estimate: CalibrationState,
        /// Whether the estimate replaced the one in use.
        adopted: bool,
        /// Why (adopted, or why not).
        reason: String,
    },
    /// A warning for a human (bad sample, rejected fix, …); its `Display`
    /// is the log / STATUSTEXT text.
    Warning { time_us: u64, warning: NavWarning },
}

/// Heading samples kept for interpolation.
const HEADING_BUFFER: usize = 256;

/// Heading rate (Hz) up to which the heading history covers a whole
/// bridgeable gap (`bridge_max_s`) for the heading-aided bridge.
const BRIDGE_HEADING_RATE_HZ: f64 = 200.0;

/// The heading history: enough for interpolation and, with the heading
/// bridge, for every sample of a gap up to `bridge_max_s` at
/// [`BRIDGE_HEADING_RATE_HZ`] (at 60 s: 12 256 samples, 196 kB).
fn heading_history(cfg: &NavConfig) -> usize {
    match cfg.bridge_model {
        crate::nav::BridgeModel::Trapezoid => HEADING_BUFFER,
        crate::nav::BridgeModel::Heading => {
            HEADING_BUFFER + (cfg.bridge_max_s.max(0.0) * BRIDGE_HEADING_RATE_HZ).ceil() as usize
        }
    }
}

/// The pure navigator. Feed it every sample in time order with [`Navigator::push`].
///
/// Fields are `pub(super)` so the aiding steps in the sibling files of
/// `src/nav/` can share the state; nothing outside `nav` sees them.
pub struct Navigator {
    pub(super) cfg: NavConfig,
    pub(super) ell: Ellipsoid,
    pub(super) surf: SurfacingMachine,
    pub(super) headings: HeadingBuffer,
    pub(super) roll_pitch_deg: (Option<f64>, Option<f64>),
    /// Roll/pitch carried by heading samples, and the autopilot's (ATTITUDE).
    pub(super) att_sensor: AttitudeBuffer,
    pub(super) att_autopilot: AttitudeBuffer,
    /// The attitude source used at the last DVL sample (announced on change).
    pub(super) attitude_used: Option<AttitudeUsed>,
    pub(super) gps: GpsFilter,
    pub(super) dr: Option<DeadReckoner>,
    pub(super) origin: Option<GeoPoint>,
    /// Altitude (m, MSL) of the GPS fix the origin was set from; `None`
    /// for an origin set by hand or a fix without a finite altitude.
    pub(super) origin_alt_m: Option<f64>,
    pub(super) reset_counter: u8,
    pub(super) depth_m: Option<f64>,
    /// The last valid DVL step.
    pub(super) prev: Option<PrevDvl>,
    /// Time of the last DVL sample, valid or not.
    pub(super) last_dvl_us: Option<u64>,
    /// The dead reckoner as it was at the last valid sample, while coasting.
    pub(super) dr_at_gap: Option<DeadReckoner>,
    /// Time of the last origin reset or slave to GPS.
    pub(super) last_reset_us: u64,
    pub(super) breaks: u32,
    pub(super) last_solution: Option<NavSolution>,
    pub(super) cal: CalibrationState,
    pub(super) baselines: Vec<Baseline>,
    /// Baselines sharing fixes, for their joint weighting.
    pub(super) chain: BaselineChain,
    pub(super) recursive: Option<RecursiveCalibration>,
    /// ∫ R(H)·v_measured dt and the lever-arm part since start, (north, east).
    pub(super) u_total_ne_m: [f64; 2],
    pub(super) lever_total_ne_m: [f64; 2],
    /// ∫ f_j(H)·R(H)·v_measured dt for f_j = cos H, sin H, cos 2H, sin 2H
    /// (the deviation model's regressors), (north, east).
    pub(super) u_basis_total_ne_m: [[f64; 2]; 4],
    /// The heading-deviation model in use (`heading_model = "deviation"`),
    /// applied per sample instead of the constant k, β.
    pub(super) deviation: Option<DeviationModel>,
    pub(super) last_clean_fix: Option<FixSnapshot>,
    pub(super) leg_start: Option<FixSnapshot>,
    pub(super) dive_start: Option<FixSnapshot>,
    /// Dive start waiting for a clean fix after resurfacing.
    pub(super) pending_dive: Option<FixSnapshot>,
    pub(super) lock_gap_open: bool,
    /// A bridged correction still being blended into the published position.
    pub(super) blend: Option<Blend>,
    /// Recent fixes refused by the DR glitch gate (bounded).
    pub(super) dr_gate_rejects: Vec<(u64, GeoPoint)>,
    /// While surface fixes are refused: their distance from our position (m).
    /// Reported uncertainty covers it, whichever side is right.
    pub(super) gps_disagreement_m: f64,
    /// Time of the last fix that passed the surfacing gates while surfaced.
    pub(super) last_gated_fix_us: Option<u64>,
    /// The last DVL sample's velocity was usable (a warning on each change).
    pub(super) velocity_valid: bool,
    /// A heading existed at the last DVL sample's time of validity.
    pub(super) heading_ok: bool,
    /// A usable DVL velocity has been seen: until then the samples wait
    /// for the heading and attitude they need (not integrated, counted in
    /// `rejected_dvl`), and nothing is warned (a quiet start).
    pub(super) dvl_started: bool,
    pub(super) rejected_dvl: u64,
}

impl Navigator {
    pub fn new(cfg: NavConfig) -> Result<Self, NavConfigError> {
        cfg.validate()?;
        let recursive = match cfg.calibration.method {
            CalibrationMethod::Recursive => Some(
                RecursiveCalibration::new(
                    cfg.calibration.forgetting_factor,
                    cfg.calibration.min_baseline_m,
                )
                .map_err(|e| NavConfigError {
                    key: "calibration.forgetting_factor".into(),
                    reason: e.to_string(),
                })?,
            ),
            CalibrationMethod::Batch => None,
        };
        let ell = cfg.ellipsoid.ellipsoid();
        Ok(Navigator {
            ell,
            surf: SurfacingMachine::new(cfg.surfacing.clone()),
            headings: HeadingBuffer::new(
                heading_history(&cfg),
                (cfg.heading_max_age_ms * 1000.0) as u64,
            ),
            roll_pitch_deg: (None, None),
            att_sensor: AttitudeBuffer::new(
                HEADING_BUFFER,
                (cfg.heading_max_age_ms * 1000.0) as u64,
            ),
            att_autopilot: AttitudeBuffer::new(
                HEADING_BUFFER,
                (cfg.heading_max_age_ms * 1000.0) as u64,
            ),
            attitude_used: None,
            gps: GpsFilter::new(ell, cfg.gps_forgetting_factor, cfg.gps_gate_m),
            dr: None,
            origin: None,
            origin_alt_m: None,
            reset_counter: 0,
            depth_m: None,
            prev: None,
            last_dvl_us: None,
            dr_at_gap: None,
            last_reset_us: 0,
            breaks: 0,
            last_solution: None,
            cal: CalibrationState {
                k: cfg.calibration.k,
                beta_deg: cfg.calibration.beta_deg,
                k_sigma: cfg.calibration.k_sigma,
                beta_sigma_deg: cfg.calibration.beta_sigma_deg,
                baselines: 0,
            },
            baselines: Vec::new(),
            chain: BaselineChain::new(cfg.calibration.gps_error_correlation_s),
            recursive,
            u_total_ne_m: [0.0; 2],
            lever_total_ne_m: [0.0; 2],
            u_basis_total_ne_m: [[0.0; 2]; 4],
            deviation: match cfg.calibration.resolved_heading_model() {
                HeadingModel::Deviation => cfg.calibration.deviation,
                HeadingModel::Constant => None,
            },
            last_clean_fix: None,
            leg_start: None,
            dive_start: None,
            pending_dive: None,
            blend: None,
            lock_gap_open: false,
            dr_gate_rejects: Vec::with_capacity(DR_GATE_OVERRIDE_FIXES),
            gps_disagreement_m: 0.0,
            last_gated_fix_us: None,
            velocity_valid: false,
            heading_ok: true,
            dvl_started: false,
            rejected_dvl: 0,
            cfg,
        })
    }

    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }

    /// The latest solution, if an origin exists and a DVL step was made.
    pub fn solution(&self) -> Option<&NavSolution> {
        self.last_solution.as_ref()
    }

    /// The calibration in use.
    pub fn calibration(&self) -> CalibrationState {
        self.cal
    }

    /// The heading-deviation model in use, if any (`heading_model =
    /// "deviation"` and one identified or configured).
    pub fn deviation(&self) -> Option<&DeviationModel> {
        self.deviation.as_ref()
    }

    /// Install a deviation model (e.g. persisted from an earlier run);
    /// ignored unless `heading_model = "deviation"` or when implausible.
    pub fn set_deviation(&mut self, model: DeviationModel) -> bool {
        let ok = self.cfg.calibration.resolved_heading_model() == HeadingModel::Deviation
            && model.validate().is_ok();
        if ok {
            self.deviation = Some(model);
        }
        ok
    }

    /// Baselines collected so far (for offline identification).
    pub fn baselines(&self) -> &[Baseline] {
        &self.baselines
    }

    /// DVL samples rejected as invalid, absurd, without heading, or out of
    /// time order (duplicates).
    pub fn rejected_dvl(&self) -> u64 {
        self.rejected_dvl
    }

    /// Install a calibration (e.g. persisted from an earlier run).
    pub fn set_calibration(&mut self, cal: CalibrationState) {
        if cal.k.is_finite() && (0.5..=1.5).contains(&cal.k) && cal.beta_deg.is_finite() {
            self.cal = cal;
        }
    }

    /// Set the DR origin by hand (vehicles that start submerged), with its 1σ (m).
    pub fn set_origin(&mut self, time_us: u64, lat_deg: f64, lon_deg: f64, sigma_m: f64) -> bool {
        let p = GeoPoint::from_degrees(lat_deg, lon_deg);
        if !p.is_finite() || lat_deg.abs() > 90.0 || !(sigma_m.is_finite() && sigma_m >= 0.0) {
            return false;
        }
        self.origin = Some(p);
        self.origin_alt_m = None;
        self.dr = Some(DeadReckoner::new(
            self.ell,
            p,
            sigma_m,
            self.cfg.unmodelled_error_fraction,
        ));
        self.dr_at_gap = None;
        self.blend = None;
        self.last_reset_us = time_us;
        self.reset_counter = self.reset_counter.wrapping_add(1);
        true
    }

    /// Resume dead reckoning after a restart from a persisted solution
    /// (`lat_deg`, `lon_deg`, 1σ `sigma_m`, its `reset_counter`) that is
    /// `outage_s` old at `time_us`: the position holds, σ grows by
    /// `lost_lock_speed_m_s` × the outage, and the reset counter is bumped
    /// past the persisted one (the autopilot sees a reset). The caller
    /// decides whether to resume (age, surface state); refused (false) for
    /// a non-finite position, σ or outage.
    pub fn resume(
        &mut self,
        time_us: u64,
        lat_deg: f64,
        lon_deg: f64,
        sigma_m: f64,
        outage_s: f64,
        reset_counter: u8,
    ) -> bool {
        if !(outage_s.is_finite() && outage_s >= 0.0) {
            return false;
        }
        let before = self.reset_counter;
        self.reset_counter = reset_counter;
        if !self.set_origin(time_us, lat_deg, lon_deg, sigma_m) {
            self.reset_counter = before;
            return false;
        }
        if let Some(dr) = self.dr.as_mut() {
            dr.grow_unmeasured_sigma(outage_s, self.cfg.lost_lock_speed_m_s);
        }
        true
    }

    /// The latest solution held to `time_us` without a DVL sample (the DVL
    /// silent): same position, no velocity (`velocity_valid = false`, NaN
    /// velocities, no delta), σ grown linearly by `lost_lock_speed_m_s` ×
    /// the time since it (an upper bound of the coasting σ). Output only:
    /// the navigator's state does not change. `None` without a solution or
    /// for a time not after it.
    pub fn held_solution(&self, time_us: u64) -> Option<NavSolution> {
        let last = self.last_solution.as_ref()?;
        if time_us <= last.time_us {
            return None;
        }
        let dt_s = (time_us - last.time_us) as f64 * 1e-6;
        let mut s = *last;
        s.time_us = time_us;
        s.horizontal_sigma_m = last.horizontal_sigma_m + self.cfg.lost_lock_speed_m_s * dt_s;
        s.velocity_valid = false;
        s.velocity_ned_m_s = [f64::NAN; 3];
        s.velocity_frd_m_s = [f64::NAN; 3];
        s.delta_position_frd_m = [0.0; 3];
        s.delta_time_us = 0;
        s.delta_yaw_rad = 0.0;
        Some(s)
    }

    pub fn surface_state(&self) -> SurfaceState {
        self.surf.state()
    }

    /// Feed one sample; returns what happened because of it.
    pub fn push(&mut self, input: &Input) -> Vec<NavEvent> {
        let mut ev = Vec::new();
        self.push_into(input, &mut ev);
        ev
    }

    /// [`Navigator::push`] into a buffer the caller keeps (cleared first,
    /// then holding what happened): no allocation per sample.
    pub fn push_into(&mut self, input: &Input, ev: &mut Vec<NavEvent>) {
        ev.clear();
        match input {
            Input::Heading(h) => self.on_heading(h),
            Input::Depth(d) => self.on_depth(d, ev),
            Input::Gps(g) => self.on_gps(g, ev),
            Input::Dvl(d) => self.on_dvl(d, ev),
            Input::Utc(_) => {}
            Input::Attitude(a) => {
                self.att_autopilot.push(a.time_us, a.roll_deg, a.pitch_deg);
            }
        }
    }

    fn on_heading(&mut self, h: &HeadingSample) {
        if h.valid && h.heading_deg.is_finite() {
            self.headings.push(h.time_us, h.heading_deg.to_radians());
            self.roll_pitch_deg = (h.roll_deg, h.pitch_deg);
            if let (Some(r), Some(p)) = (h.roll_deg, h.pitch_deg) {
                self.att_sensor.push(h.time_us, r, p);
            }
        }
    }

    fn on_depth(&mut self, d: &DepthSample, ev: &mut Vec<NavEvent>) {
        if !d.depth_m.is_finite() {
            return;
        }
        self.depth_m = Some(d.depth_m);
        let before = self.surf.state();
        if let Some(state) = self.surf.on_depth(d.time_us, d.depth_m) {
            ev.push(NavEvent::SurfaceState {
                time_us: d.time_us,
                state,
            });
            if state == SurfaceState::Submerged && before.is_surfaced() {
                self.on_dive(d.time_us, ev);
            }
        }
    }
}
