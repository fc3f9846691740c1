//! The valves through the GPIO character device (gpio-cdev, v1 uAPI). Every finger's K1 (fill) and
//! K2 (vent) are two output lines of one gpiochip; all valve lines of a chip are requested once, at
//! start, as one multi-line handle, and each cycle sets them with one ioctl per chip from a shadow
//! of the values, without allocating. Both lines of a finger are on one chip, so one ioctl changes
//! them together, and a `ValveCommand` has no both-open value: the K1/K2 interlock holds at this
//! layer too. The lines are requested at their shutdown values; when a write fails the bank tries
//! to leave them at their shutdown values, and when it is dropped (a normal exit or a panic
//! unwinding the loop thread) it writes them again and keeps the lines, so that they stay there
//! until the process ends and the kernel releases them.

use std::sync::{Arc, Mutex};

use gpio_cdev::{Chip, LineRequestFlags, MultiLineHandle};

use crate::hw::error::HwError;
use crate::interface::ValveCommand;
use crate::interface::{EmergencyStop, HardwareError, ValveBank};

/// A line of a chip, by offset or by the name the device tree (or gpio-sim) gives it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(untagged)]
pub enum LineId {
    Offset(u32),
    Name(String),
}

impl std::fmt::Display for LineId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Offset(offset) => write!(f, "line {offset}"),
            Self::Name(name) => write!(f, "line {name:?}"),
        }
    }
}

/// Where one finger's valves are wired.
#[derive(Debug, Clone, PartialEq)]
pub struct FingerValveLines {
    pub finger: String,
    /// `/dev/gpiochipN`, `gpiochipN`, or the chip's label (`pinctrl-bcm2711`).
    pub chip: String,
    pub k1: LineId,
    pub k2: LineId,
}

struct ChipLines {
    /// Shared with the emergency stop, which writes it from the supervisor's thread (the kernel
    /// serialises the ioctls of one line handle).
    handle: Arc<MultiLineHandle>,
    values: Vec<u8>,
}

#[derive(Debug, Clone, Copy)]
struct FingerSlots {
    chip: usize,
    k1: usize,
    k2: usize,
}

/// The valve lines of a hand.
pub struct GpioValveBank {
    chips: Vec<ChipLines>,
    fingers: Vec<FingerSlots>,
    shutdown: ValveCommand,
}

/// Lines of dropped banks, held at their shutdown values until the process exits.
static HELD_AT_SHUTDOWN: Mutex<Vec<Arc<MultiLineHandle>>> = Mutex::new(Vec::new());

/// Releases the lines that dropped banks keep (tests that request the same lines again).
pub fn release_held_lines() {
    HELD_AT_SHUTDOWN.lock().unwrap_or_else(|e| e.into_inner()).clear();
}

/// The path of a chip given as a path, a device name or a label.
fn chip_path(chip: &str) -> Result<String, HwError> {
    if chip.starts_with('/') {
        return Ok(chip.to_owned());
    }
    if chip.starts_with("gpiochip") && chip[8..].chars().all(|c| c.is_ascii_digit()) && chip.len() > 8 {
        return Ok(format!("/dev/{chip}"));
    }
    let chips = chips_here();
    chips
        .iter()
        .find(|c| c.label() == chip)
        .map(|c| c.path().display().to_string())
        .ok_or_else(|| HwError::NoChipLabelled { label: chip.to_owned(), chips: describe_chips(&chips) })
}

/// The GPIO chips this machine has (none when /dev has none).
fn chips_here() -> Vec<Chip> {
    gpio_cdev::chips().map(|it| it.filter_map(Result::ok).collect()).unwrap_or_default()
}

fn describe_chips(chips: &[Chip]) -> String {
    if chips.is_empty() {
        return "none (no /dev/gpiochip*)".into();
    }
    let names: Vec<String> =
        chips.iter().map(|c| format!("{} [{}, {} lines]", c.path().display(), c.label(), c.num_lines())).collect();
    names.join(", ")
}

/// The offset of `line` on `chip`, checked to exist and to be free.
fn resolve_line(chip: &mut Chip, path: &str, line: &LineId) -> Result<u32, HwError> {
    let offset = match line {
        LineId::Offset(offset) => {
            if *offset >= chip.num_lines() {
                return Err(HwError::NoLineAt { path: path.to_owned(), offset: *offset, lines: chip.num_lines() });
            }
            *offset
        }
        LineId::Name(name) => chip
            .lines()
            .find(|l| l.info().is_ok_and(|info| info.name() == Some(name.as_str())))
            .map(|l| l.offset())
            .ok_or_else(|| HwError::NoLineNamed { path: path.to_owned(), name: name.clone() })?,
    };
    let info = chip.get_line(offset).and_then(|l| l.info()).map_err(|source| HwError::LineInfo {
        path: path.to_owned(),
        offset,
        source,
    })?;
    // The v1 uAPI flags every requested line "kernel", whoever holds it; the consumer names it.
    if info.is_kernel() {
        let consumer = info.consumer().unwrap_or("an unnamed consumer").to_owned();
        return Err(HwError::LineBusy { path: path.to_owned(), offset, consumer });
    }
    Ok(offset)
}

fn line_values(command: ValveCommand) -> (u8, u8) {
    (u8::from(command.k1()), u8::from(command.k2()))
}

impl FingerSlots {
    /// Puts `command` into the shadow `values` of this finger's chip.
    fn set(&self, values: &mut [u8], command: ValveCommand) {
        (values[self.k1], values[self.k2]) = line_values(command);
    }
}

impl GpioValveBank {
    /// Requests every finger's lines, set to `shutdown`. Errors name the finger, the chip and the line.
    pub fn open(fingers: &[FingerValveLines], shutdown: ValveCommand, consumer: &str) -> Result<Self, HwError> {
        struct Pending {
            path: String,
            chip: Chip,
            offsets: Vec<u32>,
        }
        let mut pending: Vec<Pending> = Vec::new();
        let mut slots = Vec::with_capacity(fingers.len());
        for finger in fingers {
            let path = chip_path(&finger.chip).map_err(|e| e.of_finger(&finger.finger))?;
            let index = match pending.iter().position(|p| p.path == path) {
                Some(index) => index,
                None => {
                    let chip = Chip::new(&path).map_err(|source| {
                        HwError::OpenChip { path: path.clone(), chips: describe_chips(&chips_here()), source }
                            .of_finger(&finger.finger)
                    })?;
                    pending.push(Pending { path: path.clone(), chip, offsets: Vec::new() });
                    pending.len() - 1
                }
            };
            let p = &mut pending[index];
            let mut slot = |line: &LineId, valve: &'static str| -> Result<usize, HwError> {
                let offset = resolve_line(&mut p.chip, &p.path, line).map_err(|e| e.of_valve(&finger.finger, valve))?;
                if p.offsets.contains(&offset) {
                    let taken = HwError::LineTaken { path: p.path.clone(), offset };
                    return Err(taken.of_valve(&finger.finger, valve));
                }
                p.offsets.push(offset);
                Ok(p.offsets.len() - 1)
            };
            let k1 = slot(&finger.k1, "K1")?;
            let k2 = slot(&finger.k2, "K2")?;
            slots.push(FingerSlots { chip: index, k1, k2 });
        }
        let mut chips = Vec::with_capacity(pending.len());
        for (index, mut p) in pending.into_iter().enumerate() {
            let mut values = vec![0u8; p.offsets.len()];
            for slot in slots.iter().filter(|s| s.chip == index) {
                slot.set(&mut values, shutdown);
            }
            let handle = p
                .chip
                .get_lines(&p.offsets)
                .and_then(|lines| lines.request(LineRequestFlags::OUTPUT, &values, consumer))
                .map_err(|source| HwError::RequestLines { path: p.path.clone(), offsets: p.offsets.clone(), source })?;
            chips.push(ChipLines { handle: Arc::new(handle), values });
        }
        Ok(Self { chips, fingers: slots, shutdown })
    }

    /// Writes every line's shutdown value from any thread, without the bank.
    pub fn emergency_stop(&self) -> GpioEmergencyStop {
        let mut chips: Vec<(Arc<MultiLineHandle>, Vec<u8>)> =
            self.chips.iter().map(|c| (Arc::clone(&c.handle), c.values.clone())).collect();
        for slot in &self.fingers {
            slot.set(&mut chips[slot.chip].1, self.shutdown);
        }
        GpioEmergencyStop { chips }
    }

    /// Line values as last written, per finger: (K1, K2).
    pub fn shadow(&self, finger: usize) -> Option<(u8, u8)> {
        let slot = self.fingers.get(finger)?;
        let values = &self.chips[slot.chip].values;
        Some((values[slot.k1], values[slot.k2]))
    }

    fn set_shutdown_values(&mut self) {
        for slot in &self.fingers {
            slot.set(&mut self.chips[slot.chip].values, self.shutdown);
        }
    }

    /// One ioctl per chip. It runs on the loop thread, so a failure allocates nothing: the shadow
    /// always has the handle's length, so the only failure is the ioctl's, whose errno is still set.
    fn write_shadow(&mut self) -> Result<(), HardwareError> {
        let mut result = Ok(());
        for chip in &self.chips {
            if chip.handle.set_values(&chip.values).is_err() {
                result = Err(HardwareError::Io(std::io::Error::last_os_error()));
            }
        }
        result
    }
}

impl ValveBank for GpioValveBank {
    fn write(&mut self, commands: &[ValveCommand]) -> Result<(), HardwareError> {
        if commands.len() != self.fingers.len() {
            return Err(HardwareError::WrongCount { count: commands.len(), fingers: self.fingers.len() });
        }
        for (slot, &command) in self.fingers.iter().zip(commands) {
            slot.set(&mut self.chips[slot.chip].values, command);
        }
        let written = self.write_shadow();
        if written.is_err() {
            // A chip refused its values: try to leave every line at its shutdown value.
            self.set_shutdown_values();
            let _ = self.write_shadow();
        }
        written
    }
}

/// The shutdown values of every chip's lines, written through shared line handles.
pub struct GpioEmergencyStop {
    chips: Vec<(Arc<MultiLineHandle>, Vec<u8>)>,
}

impl EmergencyStop for GpioEmergencyStop {
    fn stop_valves(&self) {
        for (handle, values) in &self.chips {
            // Nothing better can be done here if the ioctl fails; the supervisor reports the stall.
            let _ = handle.set_values(values);
        }
    }
}

impl Drop for GpioValveBank {
    fn drop(&mut self) {
        self.set_shutdown_values();
        // Nothing more can be done if this fails; the kernel releases the lines at exit.
        let _ = self.write_shadow();
        let mut held = HELD_AT_SHUTDOWN.lock().unwrap_or_else(|e| e.into_inner());
        held.extend(self.chips.drain(..).map(|chip| chip.handle));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_values_never_open_both_valves() {
        for command in [ValveCommand::Hold, ValveCommand::Fill, ValveCommand::Vent] {
            let (k1, k2) = line_values(command);
            assert!(k1 + k2 <= 1, "{command:?}");
        }
        assert_eq!(line_values(ValveCommand::Fill), (1, 0));
        assert_eq!(line_values(ValveCommand::Vent), (0, 1));
    }

    #[test]
    fn a_missing_chip_is_named_in_the_error() {
        let lines = [FingerValveLines {
            finger: "thumb".into(),
            chip: "/dev/gpiochip-that-does-not-exist".into(),
            k1: LineId::Offset(0),
            k2: LineId::Offset(1),
        }];
        let error = GpioValveBank::open(&lines, ValveCommand::Vent, "test").err().expect("no such chip").to_string();
        assert!(error.contains("finger thumb") && error.contains("/dev/gpiochip-that-does-not-exist"), "{error}");
    }

    #[test]
    fn chips_are_found_by_path_and_device_name() {
        assert_eq!(chip_path("/dev/gpiochip4").unwrap(), "/dev/gpiochip4");
        assert_eq!(chip_path("gpiochip0").unwrap(), "/dev/gpiochip0");
    }
}
