//! The pure navigation core: dead reckoning, calibration of k and β,
//! fading-memory RLS, the surfacing state machine and the [`Navigator`]
//! that ties them together. No tokio, no I/O, no clock.
//!
//! The navigator is split along its seams: `config` (the `[nav]` table),
//! `navigator` (state, dispatch, events), `dvl_aid` (DVL integration),
//! `gps_aid` (surface fixes and origin resets), `baselines` (calibration
//! baselines and adoption), `solution` (σ model and [`NavSolution`]) and
//! `warning` ([`NavWarning`]); `deviation` is the heading-deviation model
//! for magnetic headings (`[nav.calibration] heading_model`); `bridge` is
//! how a DVL gap is bridged (`[nav] bridge_model`), for the navigator and
//! the dive smoother alike.

pub mod baselines;
pub mod bridge;
pub mod calib;
pub mod chain;
pub mod config;
pub mod deviation;
pub mod dr;
mod dvl_aid;
mod gps_aid;
pub mod gps_filter;
pub mod level;
pub mod metrics;
pub mod navigator;
pub mod rls;
pub mod smoother;
pub mod solution;
pub mod surfacing;
#[cfg(test)]
mod test_world;
pub mod warning;

pub use baselines::CalibrationState;
pub use bridge::BridgeModel;
pub use config::{
    AttitudeSource, BaselineWeighting, CalibrationConfig, CalibrationMethod, HeadingModel,
    LostLockPolicy, NavConfig, NavConfigError, SurfacingConfig,
};
pub use navigator::{NavEvent, Navigator};
pub use solution::NavSolution;
pub use surfacing::SurfaceState;
pub use warning::NavWarning;
