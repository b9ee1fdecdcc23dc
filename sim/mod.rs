//! Simulator: truth, sensor error models writing real wire formats, simulated autopilot.
pub mod autopilot;
