//! The experiment that commissioning runs on one finger, period by period: a sequence of steps
//! (vent, hold, open a valve until a pressure, pulse a valve for a few periods), every period's
//! measurement and command recorded with the step it belongs to. It starts vented, ends vented,
//! and never lets the pressure pass its ceiling: a reading above it vents the finger and stops.

use crate::interface::ValveCommand;

/// One valve of the pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Valve {
    /// K1, the supply.
    Fill,
    /// K2, the vent.
    Vent,
}

impl Valve {
    pub fn command(self) -> ValveCommand {
        match self {
            Self::Fill => ValveCommand::Fill,
            Self::Vent => ValveCommand::Vent,
        }
    }
}

/// What one step of the experiment does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// K2 open for this many periods.
    Vent { periods: u32 },
    /// Both valves closed for this many periods.
    Hold { periods: u32 },
    /// One valve open until the pressure passes `until_pa` (up for K1, down for K2), at most
    /// `max_periods`.
    Open { valve: Valve, until_pa: f64, max_periods: u32 },
    /// One valve open for exactly this many periods.
    Pulse { valve: Valve, periods: u32 },
}

/// A step as it ran: where its periods are in the record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub step: Step,
    /// Index of its first period in the record.
    pub start: usize,
    /// One past its last period.
    pub end: usize,
}

/// Everything an experiment measured.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    /// The measured gauge pressure of every period, Pa.
    pub measured_pa: Vec<f64>,
    pub segments: Vec<Segment>,
    pub period_s: f64,
}

/// Why an experiment stopped early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExperimentError {
    #[error(
        "the pressure reached {measured_kpa:.1} kPa, above the ceiling of {ceiling_kpa:.1} kPa: vented and stopped"
    )]
    OverPressure { measured_kpa: f64, ceiling_kpa: f64 },
    #[error("the sensor read {0} (not a number): vented and stopped")]
    InvalidReading(f64),
}

/// An experiment in progress.
#[derive(Debug, Clone)]
pub struct Experiment {
    steps: Vec<Step>,
    current: usize,
    in_step: u32,
    ceiling_pa: f64,
    record: Record,
}

impl Experiment {
    /// Runs `steps` in order; a reading above `ceiling_pa` stops it.
    pub fn new(steps: Vec<Step>, ceiling_pa: f64, period_s: f64) -> Self {
        let capacity = steps.iter().map(|s| max_periods(*s) as usize).sum::<usize>().min(1 << 22);
        let record = Record { measured_pa: Vec::with_capacity(capacity), segments: Vec::new(), period_s };
        Self { steps, current: 0, in_step: 0, ceiling_pa, record }
    }

    /// One period: the measurement in, the command out (None once every step has run).
    pub fn step(&mut self, measured_pa: f64) -> Result<Option<ValveCommand>, ExperimentError> {
        if !measured_pa.is_finite() {
            return Err(ExperimentError::InvalidReading(measured_pa));
        }
        if measured_pa > self.ceiling_pa {
            return Err(ExperimentError::OverPressure {
                measured_kpa: measured_pa * 1e-3,
                ceiling_kpa: self.ceiling_pa * 1e-3,
            });
        }
        loop {
            let Some(&step) = self.steps.get(self.current) else { return Ok(None) };
            if self.in_step == 0 {
                let at = self.record.measured_pa.len();
                self.record.segments.push(Segment { step, start: at, end: at });
            }
            let done = match step {
                Step::Vent { periods } | Step::Hold { periods } | Step::Pulse { periods, .. } => {
                    self.in_step >= periods
                }
                Step::Open { valve, until_pa, max_periods } => {
                    let reached = match valve {
                        Valve::Fill => measured_pa >= until_pa,
                        Valve::Vent => measured_pa <= until_pa,
                    };
                    self.in_step >= max_periods || (self.in_step > 0 && reached)
                }
            };
            if done {
                self.current += 1;
                self.in_step = 0;
                continue;
            }
            let command = match step {
                Step::Vent { .. } => ValveCommand::Vent,
                Step::Hold { .. } => ValveCommand::Hold,
                Step::Open { valve, .. } | Step::Pulse { valve, .. } => valve.command(),
            };
            self.in_step += 1;
            self.record.measured_pa.push(measured_pa);
            if let Some(segment) = self.record.segments.last_mut() {
                segment.end = self.record.measured_pa.len();
            }
            return Ok(Some(command));
        }
    }

    /// What was measured so far.
    pub fn record(&self) -> &Record {
        &self.record
    }

    pub fn into_record(self) -> Record {
        self.record
    }
}

fn max_periods(step: Step) -> u32 {
    match step {
        Step::Vent { periods } | Step::Hold { periods } | Step::Pulse { periods, .. } => periods,
        Step::Open { max_periods, .. } => max_periods,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_its_steps_in_order_and_records_them() {
        let steps = vec![
            Step::Vent { periods: 2 },
            Step::Open { valve: Valve::Fill, until_pa: 10.0, max_periods: 100 },
            Step::Pulse { valve: Valve::Vent, periods: 1 },
        ];
        let mut e = Experiment::new(steps, 1e3, 1e-3);
        let mut pressure = 0.0;
        let mut commands = Vec::new();
        while let Some(command) = e.step(pressure).unwrap() {
            commands.push(command);
            if command == ValveCommand::Fill {
                pressure += 4.0;
            }
        }
        use ValveCommand::*;
        assert_eq!(commands, [Vent, Vent, Fill, Fill, Fill, Vent]);
        let ends: Vec<(usize, usize)> = e.record().segments.iter().map(|s| (s.start, s.end)).collect();
        assert_eq!(ends, [(0, 2), (2, 5), (5, 6)]);
    }

    #[test]
    fn a_reading_above_the_ceiling_stops_it() {
        let mut e = Experiment::new(vec![Step::Hold { periods: 10 }], 1e3, 1e-3);
        assert!(e.step(500.0).unwrap().is_some());
        assert!(matches!(e.step(1500.0), Err(ExperimentError::OverPressure { .. })));
        assert!(matches!(e.step(f64::NAN), Err(ExperimentError::InvalidReading(_))));
    }
}
