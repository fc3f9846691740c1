//! The hardware interface: what the control loop asks of a hand's hardware, and nothing else. The
//! valve command (the K1/K2 interlock), the bank of valve pairs, the pressure inputs (given the
//! cycle's time, never reading a clock), the backend that bundles them, and their errors. The Raspberry Pi drivers (`hw`) and the simulated plant
//! (`sim`) implement it; the loop (`rt`) and the controllers (`control`) see only this. It imports
//! nothing of the crate (only the shared crate's fault bits): every other layer may use it.

mod valve_command;

use softfinger_shared::Faults;

pub use valve_command::ValveCommand;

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

/// When a loop cycle runs, as the loop's clock tells it (ros2_control's `read(time, period)`): a
/// backend is given the time, it never reads a clock of its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleTime {
    /// The loop's clock at the cycle's wake-up, ns.
    pub now_ns: u64,
    /// Since the previous cycle's wake-up, s: one period, or more after a late wake-up.
    pub elapsed_s: f64,
}

/// The pressure sensors of a hand: one gauge pressure (Pa) per finger, read once per loop period.
/// A channel that could not be read is reported as NaN, which the controller treats as a fault.
pub trait PressureInputs {
    /// The readings of the cycle at `time`.
    fn read(&mut self, time: &CycleTime, gauge_pa: &mut [f64]) -> Result<(), HardwareError>;

    /// Why `finger`'s last reading was NaN (empty: not known).
    fn faults(&self, _finger: usize) -> Faults {
        Faults::empty()
    }
}

/// A way to bring a hand's valves to their shutdown values from another thread than the loop's,
/// while the loop does not run (a stalled loop thread): the supervisor's last resort.
pub trait EmergencyStop: Send + Sync {
    fn stop_valves(&self);
}

/// The hardware of a hand: valves and sensors, their emergency stop and the end of their lifecycle.
pub trait Backend: ValveBank + PressureInputs {
    /// The emergency stop of these valves, for the supervisor.
    fn emergency_stop(&self) -> std::sync::Arc<dyn EmergencyStop>;

    /// The end of the backend's lifecycle: every finger vents for `vent`, then the valves go to
    /// their shutdown values and the hardware is let go.
    fn deactivate(self, vent: std::time::Duration)
    where
        Self: Sized;
}
