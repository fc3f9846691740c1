//! The hardware seen by the control loop: a bank of valve pairs and a set of pressure inputs, one per
//! finger. The Raspberry Pi drivers and the simulated plant implement the same two traits, so the
//! loop cannot tell them apart.

pub mod adc;
pub mod ads1x15_i2c;
pub mod gpio_valves;
pub mod hardware_hand;
pub mod mcp320x_spi;
pub mod pressure_sensor;
pub mod sampler;

use crate::control::valve_command::ValveCommand;

/// Why a hardware access failed.
#[derive(Debug, thiserror::Error)]
pub enum HardwareError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("{count} values given for {fingers} fingers")]
    WrongCount { count: usize, fingers: usize },
}

/// The valves of a hand: one K1/K2 pair per finger, written together once per loop period.
pub trait ValveBank {
    fn write(&mut self, commands: &[ValveCommand]) -> Result<(), HardwareError>;
}

/// The pressure sensors of a hand: one gauge pressure (Pa) per finger, read once per loop period.
/// A channel that could not be read is reported as NaN, which the controller treats as a fault.
pub trait PressureInputs {
    fn read(&mut self, gauge_pa: &mut [f64]) -> Result<(), HardwareError>;

    /// Why `finger`'s last reading was NaN, as `softfinger_shared::fault` bits (0: not known).
    fn faults(&self, _finger: usize) -> u32 {
        0
    }
}
