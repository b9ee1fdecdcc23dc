//! The navigator: samples in, navigation events out.

use crate::geo::EllipsoidName;
use crate::nav::SurfaceState;
use crate::sample::Input;
use serde::{Deserialize, Serialize};

/// Navigator configuration (the `[nav]` table of the TOML configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavConfig {
    pub ellipsoid: EllipsoidName,
}

impl Default for NavConfig {
    fn default() -> Self {
        NavConfig {
            ellipsoid: EllipsoidName::Wgs84,
        }
    }
}

/// The dead-reckoned solution after one DVL step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavSolution {
    pub time_us: u64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub surface_state: SurfaceState,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum NavEvent {
    Solution(NavSolution),
}

pub struct Navigator {
    cfg: NavConfig,
}

impl Navigator {
    pub fn new(cfg: NavConfig) -> Self {
        Navigator { cfg }
    }
    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }
    pub fn push(&mut self, _input: &Input) -> Vec<NavEvent> {
        Vec::new()
    }
}
