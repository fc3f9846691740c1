//! softfinger: control of soft pneumatic fingers through pressure.
//!
//! - [`model`]: the physics of a finger (angle map, valves, chamber, bending, sensor, leaks).
//! - [`control`]: the pure control core (reference shaping, ASMC-ESO, hysteresis baseline, valves).
//! - [`interface`]: the traits that the hardware drivers and the simulated plant implement;
//!   [`hw`]: the Raspberry Pi's drivers.
//! - [`rt`]: the real-time loop's clock, schedule and hand loop; [`daemon`]: the daemon's core,
//!   its comms thread on iceoryx2 and `fingerd run`.
//! - [`sim`]: the plant-in-the-loop backend, scenarios, the offline simulator and its metrics.
//! - [`config`]: the configuration file; [`calibrate`]: fitting a finger's angle map;
//!   [`calibrate_angle`]: the procedure that measures it on the rig; [`commission`]: identifying a
//!   finger's valves and chamber on its backend; [`fit_dynamics`]: fitting its bending to a
//!   measured angle.

pub mod assemble;
pub mod calibrate;
pub mod calibrate_angle;
pub mod commission;
pub mod config;
pub mod control;
pub mod daemon;
pub mod fit_dynamics;
pub mod hw;
pub mod interface;
pub mod model;
pub mod rt;
pub mod sim;
pub mod toml_input;
pub mod units;
