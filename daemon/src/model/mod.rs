//! Physical models of one finger: pure functions and plain structs, SI units, no I/O.

pub mod angle_map;
pub mod chamber;
pub mod finger;
pub mod leak;
pub mod sensor;
pub mod valve_actuator;
pub mod valve_flow;
