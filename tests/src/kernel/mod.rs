//! What the kernel-device tests (`tests/kernel/tests`) and their helper programs (`src/bin/kernel-*`)
//! share: the guest's devices as `tests/kernel/run.sh` creates them, the hand they wire, and how a
//! test starts a helper program in the guest.

pub mod devices;

use softfinger::hw::gpio_valves::{FingerValveLines, LineId};

/// The three-finger hand of the guest (tests/kernel/kernel-hand.toml).
pub const KERNEL_HAND: &str = include_str!("../../kernel/kernel-hand.toml");

/// ADC volts for a gauge pressure on the sensors of kernel-hand.toml: 0.5–4.5 V over 1 MPa
/// through a 0.667 divider.
pub fn adc_volts(pressure_pa: f64) -> f64 {
    (0.5 + 4.0 * pressure_pa / 1e6) * 0.667
}

/// The fingers of the valve tests.
pub const FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];

/// Five fingers on lines 0–9: finger i's K1 on 2i, K2 on 2i + 1.
pub fn five_fingers() -> Vec<FingerValveLines> {
    FINGERS
        .iter()
        .enumerate()
        .map(|(i, name)| FingerValveLines {
            finger: (*name).into(),
            chip: devices::GPIO_CHIP.into(),
            k1: LineId::Offset(2 * i as u32),
            k2: LineId::Offset(2 * i as u32 + 1),
        })
        .collect()
}

/// A helper program of the tests, `/bin/<name>` in the guest (`SOFTFINGER_KERNEL_HELPERS` names
/// another folder), its stdout piped.
pub fn helper(name: &str) -> std::process::Command {
    let dir = std::env::var("SOFTFINGER_KERNEL_HELPERS").unwrap_or_else(|_| "/bin".into());
    let mut command = std::process::Command::new(std::path::Path::new(&dir).join(name));
    command.stdout(std::process::Stdio::piped());
    command
}
