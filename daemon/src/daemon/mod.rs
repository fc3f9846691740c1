//! The daemon's non-real-time side: setpoint arbitration, the daemon's core (commands, leases,
//! telemetry, status; given its time), and the comms thread that speaks it on iceoryx2.

pub mod arbiter;
pub mod comms;
pub mod core;
pub mod files;
pub mod gate;
pub mod housekeeping;
pub mod run;
pub mod supervisor;
