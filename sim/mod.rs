//! Simulator: ground truth, sensor error models writing the real wire
//! formats, and the fast in-process run behind `reckon sim`.
//!
//! * [`scenario`]: the TOML scenario format (mission, environment, sensors).
//! * [`truth`]: the vehicle on the WGS-84 ellipsoid, integrated with
//!   geodesic direct steps (independent of the dead-reckoning code).
//! * [`simulator`]: [`Simulator`] — truth + sensor models, stepped by the
//!   caller with [`Simulator::step_until`]; returns byte chunks per serial
//!   [`Port`] and autopilot samples, in time order. Deterministic per seed.
//! * [`wire`]: byte-exact emitters (`wrz`, PD6, `$HEHDT`, `$HETHS`, `$GNGGA`).
//! * [`decode`]: bytes → samples for the fast run.
//! * [`run`]: the fast run (two navigators fed identical samples), scoring
//!   against truth, the Table-1 report, Monte Carlo.
//! * [`plot`]: SVG plots like the paper's Fig. 4–7.
//! * [`autopilot`]: the simulated MAVLink autopilot endpoint for loopback
//!   runs (the link engineer's).
//! * [`gps_primary`]: ArduPilot's primary-GPS selection (`AP_GPS::update_primary`),
//!   which the simulated ArduSub applies to its GPS and reckon's GPS_INPUT.
//! * [`lost_lock`]: the lost-bottom-lock policies compared by Monte Carlo.
//! * [`body_frame`]: the body-frame outputs read as ArduPilot and PX4 read
//!   them (true attitude), before and after issue 23.4, by Monte Carlo.
//! * [`px4_ev`]: what PX4 (mavlink_receiver + EKF2 external vision) does
//!   with an ODOMETRY: position fused or not, resets, unannounced jumps.
//!
//! Conventions: NED navigation frame, FRD body frame, headings in degrees
//! clockwise from true north, time in µs of simulated time. β follows the
//! paper's eq. 5: the navigator computes the course as gyro heading + β, so
//! the DVL measures `R(−β)·(v_true_frd / k)`.

pub mod autopilot;
pub mod body_frame;
pub mod decode;
pub mod gps_primary;
pub mod lost_lock;
pub mod monte_carlo;
pub mod plot;
pub mod px4_ev;
pub mod run;
pub mod scenario;
pub mod simulator;
pub mod truth;
pub mod wire;

pub use monte_carlo::{monte_carlo, MonteCarloReport};
pub use run::{run, RunError, RunResult, SimReport};
pub use scenario::{Scenario, ScenarioError};
pub use simulator::{Emission, Output, Port, Simulator, Step};
pub use truth::TruthState;
