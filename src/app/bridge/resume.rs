//! The [`Bridge`]'s start and its resume after a restart: the restored
//! calibration recorded at start, whether the persisted navigation state may
//! be resumed (and why not), the decision at the first depth, and the state
//! to persist. Split from `bridge.rs` along that seam; the rules are the
//! bridge's (a replay resumes exactly as recorded, through [`Bridge::resume`]).

use super::{Action, Bridge};
use crate::app::state::PersistedNav;
use crate::link::dialect::apm::MavSeverity;
use crate::link::dialect::{self, reckon, AnyMessage, Resume};
use crate::nav::{CalibrationState, SurfaceState};

impl Bridge {
    /// At start, before any input: record the restored calibration (so a
    /// replay installs it too) and consider the persisted navigation state.
    /// A position is resumed only if it was persisted submerged and is at
    /// most `nav.resume_max_age_s` old (UTC); the decision then waits for
    /// the first depth, which must say submerged too. Until then no solution
    /// is made (the navigator has no origin). `host_unix_us` is the host's
    /// wall clock at `time_us` (`None`: not set), the clock on which the
    /// state's age is measured and the state is saved.
    pub fn start(
        &mut self,
        time_us: u64,
        host_unix_us: Option<u64>,
        persisted: Option<PersistedNav>,
        out: &mut Vec<Action>,
    ) {
        self.wall = host_unix_us.map(|u| (time_us, u));
        if let Some(c) = self.restored {
            let mut m = dialect::calibration_data(time_us, &c, false);
            m.adopted = dialect::CALIBRATION_RESTORED;
            out.push(Action::Log {
                time_us,
                msg: AnyMessage::Reckon(reckon::MavMessage::RECKON_CALIBRATION(m)),
            });
        }
        let Some(p) = persisted else {
            return;
        };
        match self.resume_refusal(time_us, &p) {
            Some(why) => {
                tracing::warn!(%why, "position not resumed");
                self.start_note = Some(format!("no resume: {why}"));
            }
            None => {
                tracing::info!(
                    lat_deg = p.lat_deg,
                    lon_deg = p.lon_deg,
                    sigma_m = p.horizontal_sigma_m,
                    "persisted position: resuming at the first depth if submerged"
                );
                self.pending_resume = Some(p);
            }
        }
    }

    /// Why persisted state `p` may not be resumed at `time_us`, if not.
    fn resume_refusal(&self, time_us: u64, p: &PersistedNav) -> Option<String> {
        let max_s = self.nav.config().resume_max_age_s;
        if max_s <= 0.0 {
            return Some("resuming is off".into());
        }
        if p.surface_state != SurfaceState::Submerged {
            return Some("saved at the surface".into());
        }
        if self.mavlink.depth_source == crate::link::config::DepthSource::None {
            // No depth will ever say "still submerged".
            return Some("no depth source".into());
        }
        let Some(now) = self.wall_unix_us(time_us) else {
            return Some("host clock not set".into());
        };
        let age_s = (now as f64 - p.unix_time_us as f64) * 1e-6;
        if !(0.0..=max_s).contains(&age_s) {
            return Some(format!("state {age_s:.0} s old, max {max_s:.0} s"));
        }
        None
    }

    /// The first depth after a start with a resumable state.
    pub(super) fn decide_resume(&mut self, time_us: u64, p: PersistedNav, out: &mut Vec<Action>) {
        let why = if self.nav.surface_state() != SurfaceState::Submerged {
            Some("vehicle at the surface".to_string())
        } else {
            self.resume_refusal(time_us, &p)
        };
        if let Some(why) = why {
            tracing::warn!(%why, "position not resumed");
            self.text(
                out,
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("no resume: {why}"),
            );
            return;
        }
        let Some(now) = self.wall_unix_us(time_us) else {
            return;
        };
        let r = Resume {
            time_us,
            lat_deg: p.lat_deg,
            lon_deg: p.lon_deg,
            sigma_m: p.horizontal_sigma_m,
            outage_s: now.saturating_sub(p.unix_time_us) as f64 * 1e-6,
            reset_counter: p.reset_counter,
        };
        // Exactly as recorded, so the replay resumes identically.
        let m = reckon::RECKON_RESUME_DATA::from(&r);
        out.push(Action::Log {
            time_us,
            msg: AnyMessage::Reckon(reckon::MavMessage::RECKON_RESUME(m.clone())),
        });
        if self.resume(&Resume::from(&m)) {
            self.origin_known = true;
            let sigma_m = r
                .sigma_m
                .hypot(self.nav.config().lost_lock_speed_m_s * r.outage_s);
            tracing::warn!(
                outage_s = r.outage_s,
                sigma_m,
                lat_deg = r.lat_deg,
                lon_deg = r.lon_deg,
                "dead reckoning resumed from the persisted state"
            );
            self.text(
                out,
                MavSeverity::MAV_SEVERITY_WARNING,
                format!(
                    "position resumed after {:.0} s, sigma {sigma_m:.0} m",
                    r.outage_s
                ),
            );
        }
    }

    /// Resume dead reckoning as a `RECKON_RESUME` says (live: just decided;
    /// replay: as recorded).
    pub fn resume(&mut self, r: &Resume) -> bool {
        self.nav.resume(
            r.time_us,
            r.lat_deg,
            r.lon_deg,
            r.sigma_m,
            r.outage_s,
            r.reset_counter,
        )
    }

    /// Install a restored calibration as a recorded `RECKON_CALIBRATION`
    /// (`adopted` = restored) says (replay).
    pub fn restore_calibration(&mut self, c: CalibrationState) {
        self.nav.set_calibration(c);
        self.restored = Some(c).filter(|c| self.nav.calibration() == *c);
    }

    /// The host's wall clock (as read at start) at host time `time_us`.
    fn wall_unix_us(&self, time_us: u64) -> Option<u64> {
        let (t0, u0) = self.wall?;
        u64::try_from(u0 as i128 + (time_us as i128 - t0 as i128)).ok()
    }

    /// A resume is waiting for the first depth.
    pub fn resume_pending(&self) -> bool {
        self.pending_resume.is_some()
    }

    /// The navigation state to persist: the latest solution with its UTC.
    pub fn persisted_nav(&self) -> Option<PersistedNav> {
        let s = self.nav.solution()?;
        Some(PersistedNav {
            unix_time_us: self.wall_unix_us(s.time_us)?,
            lat_deg: s.lat_deg,
            lon_deg: s.lon_deg,
            horizontal_sigma_m: s.horizontal_sigma_m,
            surface_state: s.surface_state,
            reset_counter: s.reset_counter,
        })
        .filter(|p| {
            p.lat_deg.is_finite() && p.lon_deg.is_finite() && p.horizontal_sigma_m.is_finite()
        })
    }
}
