//! The daemon's non-real-time side: setpoint arbitration (and, with the comms thread, iceoryx2).

pub mod arbiter;
pub mod comms;
pub mod housekeeping;
pub mod run;
pub mod supervisor;
