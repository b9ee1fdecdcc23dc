//! The pure navigation core: dead reckoning, calibration of k and β,
//! fading-memory RLS, the surfacing state machine and the [`Navigator`]
//! that ties them together. No tokio, no I/O, no clock.

pub mod calib;
pub mod dr;
pub mod gps_filter;
pub mod metrics;
pub mod navigator;
pub mod rls;
pub mod smoother;
pub mod surfacing;

pub use navigator::{
    CalibrationConfig, CalibrationMethod, CalibrationState, NavConfig, NavConfigError, NavEvent,
    NavSolution, Navigator, SurfacingConfig,
};
pub use surfacing::SurfaceState;
