//! The control core: plain structs with `step()` methods. No I/O, no clock, no allocation, no
//! logging; time and measurements come in as arguments.

pub mod asmc_eso;
pub mod command_history;
pub mod diagnosis;
pub mod eso;
pub mod fill_guard;
pub mod finger_controller;
pub mod hysteresis;
pub mod input_shaper;
pub mod reading_check;
pub mod reference;
pub mod setpoint_stream;
pub mod valve_learning;
pub mod valve_realiser;
