//! The valve commands a finger issued over its last periods, each with how long it had then been
//! issued, and what of them reaches the chamber now: the command of one valve delay ago, once the
//! coil has picked up. The pressure law and the diagnosis read the same history.

use crate::control::valve_learning::delivers;
use crate::interface::ValveCommand;

/// The longest valve delay the history covers, in control periods.
pub const MAX_DELAY_PERIODS: usize = 64;

/// A ring of the last `MAX_DELAY_PERIODS + 1` commands.
#[derive(Clone, Debug)]
pub struct CommandHistory {
    /// Each command with for how many periods (itself included) it had then been issued.
    entries: [(ValveCommand, u32); MAX_DELAY_PERIODS + 1],
    newest: usize,
}

impl Default for CommandHistory {
    fn default() -> Self {
        Self { entries: [(ValveCommand::Hold, 0); MAX_DELAY_PERIODS + 1], newest: 0 }
    }
}

impl CommandHistory {
    /// Forgets every command: both valves closed for as long as the history reaches.
    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// The command issued this period.
    pub fn push(&mut self, command: ValveCommand) {
        let (last, run) = self.entries[self.newest];
        self.newest = (self.newest + 1) % (MAX_DELAY_PERIODS + 1);
        self.entries[self.newest] = (command, if command == last { run.saturating_add(1) } else { 1 });
    }

    /// What the command issued `age` periods ago (0: the newest; at most `MAX_DELAY_PERIODS`) does
    /// once its delay has passed: an opening commanded for no longer than the coil's opening lag
    /// has not let air through yet.
    pub fn delivered(&self, age: usize, opening_lag_periods: u32) -> ValveCommand {
        let age = age.min(MAX_DELAY_PERIODS);
        let (command, run) = self.entries[(self.newest + MAX_DELAY_PERIODS + 1 - age) % (MAX_DELAY_PERIODS + 1)];
        if command == ValveCommand::Hold || delivers(run, opening_lag_periods) { command } else { ValveCommand::Hold }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_opening_reaches_the_chamber_one_delay_late_and_past_its_lag() {
        let mut history = CommandHistory::default();
        for _ in 0..3 {
            history.push(ValveCommand::Fill);
        }
        history.push(ValveCommand::Hold);
        assert_eq!(history.delivered(0, 0), ValveCommand::Hold);
        assert_eq!(history.delivered(1, 0), ValveCommand::Fill, "the last of three fill periods");
        assert_eq!(history.delivered(1, 2), ValveCommand::Fill, "its third period is past a lag of two");
        assert_eq!(history.delivered(2, 2), ValveCommand::Hold, "the second is not");
        assert_eq!(history.delivered(10, 0), ValveCommand::Hold, "before the first command: closed");
        history.clear();
        assert_eq!(history.delivered(1, 0), ValveCommand::Hold);
    }
}
