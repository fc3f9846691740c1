//! The experiment that commissioning runs on one finger, period by period: a sequence of steps
//! (vent, hold, open a valve until a pressure, pulse a valve for a few periods), every period's
//! measurement and command recorded with the step it belongs to. It starts vented, ends vented,
//! and never lets the pressure pass its ceiling: a reading above it vents the finger and stops.
//! Below the ceiling lies a guard that no opening of K1 is let pass: a fill ends at its target, or
//! earlier once its reading plus what the pressure will still gain while K1 closes (its rise per
//! period times a lead, which starts at twice the configured valve delay and grows to what the
//! fills overshot) reaches the guard, as a high supply fills faster than any fixed margin allows;
//! a pulse of K1 that could pass the guard vents back to K1's restart first, as one of K2 that
//! could empty the chamber below the floor fills back to K2's (a pulse that could pass even from
//! there is left out).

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
    /// One valve open until the pressure passes `until_pa` (up for K1, which closes ahead of it
    /// by the experiment's lead; down for K2), at most `max_periods`.
    Open { valve: Valve, until_pa: f64, max_periods: u32 },
    /// As `Open`, to bring a pulse series back into its room before a pulse; not one of the
    /// openings the analysis fits (it is inserted only where a pulse could pass its bound).
    Return { valve: Valve, until_pa: f64, max_periods: u32 },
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

/// What an experiment runs: its steps, and the pressures it keeps to.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub steps: Vec<Step>,
    /// A reading above it stops the experiment, Pa.
    pub ceiling_pa: f64,
    /// No opening of K1 is let run where it could pass this, Pa.
    pub guard_pa: f64,
    /// No pulse of K2 starts where it could go below this, Pa.
    pub floor_pa: f64,
    /// Where a pulse of K1 that could pass the guard vents back to first, and where one of K2 that
    /// could pass the floor fills back to, Pa.
    pub restart_pa: [f64; 2],
    /// The lead of the first fill, periods of rise.
    pub lead_periods: f64,
    /// How long the vent back to the restart may last, and the hold after it, periods.
    pub restart_periods: (u32, u32),
}

/// An experiment in progress.
#[derive(Debug, Clone)]
pub struct Experiment {
    steps: Vec<Step>,
    current: usize,
    in_step: u32,
    ceiling_pa: f64,
    guard_pa: f64,
    floor_pa: f64,
    restart_pa: [f64; 2],
    restart_periods: (u32, u32),
    /// The fastest change per period an opening of K1 (a rise) and of K2 (a fall) showed, Pa.
    fastest_pa: [f64; 2],
    /// The pulse (its index in `steps`) that the last move back to a restart was for.
    moved_back_for: Option<usize>,
    /// Periods of rise a fill ends ahead of its target.
    lead_periods: f64,
    /// The last readings, the newest last, Pa.
    recent_pa: std::collections::VecDeque<f64>,
    /// The last fill that ended: the reading and the rise per period then, and the highest reading
    /// of the hold after it (how far the pressure went on rising while K1 closed).
    closing: Option<Closing>,
    record: Record,
}

#[derive(Debug, Clone, Copy)]
struct Closing {
    at_pa: f64,
    rise_pa: f64,
    peak_pa: f64,
}

/// How much more lead than a fill's overshoot showed the next fill takes.
const LEAD_MARGIN: f64 = 1.5;
/// Periods over which a rise or a fall per period is measured (one period's is mostly noise).
const RATE_PERIODS: usize = 4;

impl Experiment {
    /// Runs the plan's steps in order, at `period_s`.
    pub fn new(plan: Plan, period_s: f64) -> Self {
        let capacity = plan.steps.iter().map(|s| max_periods(*s) as usize).sum::<usize>().min(1 << 22);
        let record = Record { measured_pa: Vec::with_capacity(capacity), segments: Vec::new(), period_s };
        Self {
            steps: plan.steps,
            current: 0,
            in_step: 0,
            ceiling_pa: plan.ceiling_pa,
            guard_pa: plan.guard_pa,
            floor_pa: plan.floor_pa,
            restart_pa: plan.restart_pa,
            restart_periods: plan.restart_periods,
            fastest_pa: [0.0; 2],
            moved_back_for: None,
            lead_periods: plan.lead_periods,
            recent_pa: std::collections::VecDeque::with_capacity(RATE_PERIODS + 1),
            closing: None,
            record,
        }
    }

    /// The lead fills end with now, periods of rise.
    pub fn lead_periods(&self) -> f64 {
        self.lead_periods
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
        if self.recent_pa.len() > RATE_PERIODS {
            self.recent_pa.pop_front();
        }
        self.recent_pa.push_back(measured_pa);
        let change = match (self.recent_pa.front(), self.recent_pa.len()) {
            (Some(&oldest), n) if n > 1 => (measured_pa - oldest) / (n - 1) as f64,
            _ => 0.0,
        };
        let (rise_pa, fall_pa) = (change.max(0.0), (-change).max(0.0));
        if let Some(closing) = &mut self.closing {
            closing.peak_pa = closing.peak_pa.max(measured_pa);
        }
        loop {
            let Some(&step) = self.steps.get(self.current) else { return Ok(None) };
            if self.in_step == 0 {
                if let Step::Pulse { valve, periods } = step
                    && self.could_pass_its_bound(valve, periods, measured_pa)
                {
                    if self.moved_back_for == Some(self.current) {
                        // Even from the restart it could pass: the pulse is left out.
                        self.current += 1;
                        continue;
                    }
                    let (most, hold) = self.restart_periods;
                    let other = if valve == Valve::Fill { Valve::Vent } else { Valve::Fill };
                    let until_pa = self.restart_pa[valve as usize];
                    let back = Step::Return { valve: other, until_pa, max_periods: most };
                    self.steps.splice(self.current..self.current, [back, Step::Hold { periods: hold }]);
                    self.moved_back_for = Some(self.current + 2);
                    continue;
                }
                let at = self.record.measured_pa.len();
                self.record.segments.push(Segment { step, start: at, end: at });
            }
            let done = match step {
                Step::Vent { periods } | Step::Hold { periods } | Step::Pulse { periods, .. } => {
                    self.in_step >= periods
                }
                Step::Open { valve, until_pa, max_periods } | Step::Return { valve, until_pa, max_periods } => {
                    if self.in_step > 0 {
                        let change = if valve == Valve::Fill { rise_pa } else { fall_pa };
                        self.fastest_pa[valve as usize] = self.fastest_pa[valve as usize].max(change);
                    }
                    let reached = match valve {
                        Valve::Fill => {
                            measured_pa >= until_pa || measured_pa + self.lead_periods * rise_pa >= self.guard_pa
                        }
                        Valve::Vent => measured_pa <= until_pa,
                    };
                    let done = self.in_step >= max_periods || (self.in_step > 0 && reached);
                    if done && valve == Valve::Fill && rise_pa > 0.0 {
                        self.closing = Some(Closing { at_pa: measured_pa, rise_pa, peak_pa: measured_pa });
                    }
                    done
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
                Step::Open { valve, .. } | Step::Return { valve, .. } | Step::Pulse { valve, .. } => valve.command(),
            };
            if command != ValveCommand::Hold {
                // The hold after the last fill, if any, has ended: it showed that fill's overshoot.
                self.learn_lead();
            }
            self.in_step += 1;
            self.record.measured_pa.push(measured_pa);
            if let Some(segment) = self.record.segments.last_mut() {
                segment.end = self.record.measured_pa.len();
            }
            return Ok(Some(command));
        }
    }

    /// Whether a pulse of `valve` for `periods`, from `measured_pa`, could pass its bound (K1's guard,
    /// K2's floor) at the fastest change its openings showed, the lead included.
    fn could_pass_its_bound(&self, valve: Valve, periods: u32, measured_pa: f64) -> bool {
        let reach = (f64::from(periods) + self.lead_periods) * self.fastest_pa[valve as usize];
        match valve {
            Valve::Fill => measured_pa + reach > self.guard_pa,
            Valve::Vent => measured_pa - reach < self.floor_pa,
        }
    }

    /// Takes the lead the last fill's overshoot asked for, with a margin, if it is longer.
    fn learn_lead(&mut self) {
        if let Some(closing) = self.closing.take() {
            let overshoot_periods = (closing.peak_pa - closing.at_pa) / closing.rise_pa;
            self.lead_periods = self.lead_periods.max(LEAD_MARGIN * overshoot_periods);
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
        Step::Open { max_periods, .. } | Step::Return { max_periods, .. } => max_periods,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plan of `steps` whose guard is its ceiling.
    fn plan(steps: Vec<Step>, ceiling_pa: f64, lead_periods: f64) -> Plan {
        Plan {
            steps,
            ceiling_pa,
            guard_pa: ceiling_pa,
            floor_pa: f64::NEG_INFINITY,
            restart_pa: [0.0; 2],
            lead_periods,
            restart_periods: (100, 5),
        }
    }

    #[test]
    fn a_pulse_of_k1_that_could_pass_the_top_vents_back_first() {
        // Fills rise 10 Pa a period; pulses of 5 periods from 50 Pa, a guard at 100 Pa, a restart
        // at 40; a pulse of 7 periods could pass the guard even from there, and is left out.
        let fill = Step::Open { valve: Valve::Fill, until_pa: 50.0, max_periods: 100 };
        let pulse = Step::Pulse { valve: Valve::Fill, periods: 5 };
        let long = Step::Pulse { valve: Valve::Fill, periods: 7 };
        let hold = Step::Hold { periods: 2 };
        let steps = vec![fill, hold, pulse, hold, pulse, hold, long, hold];
        let plan = Plan { guard_pa: 100.0, restart_pa: [40.0, 0.0], ..plan(steps, 1e3, 0.0) };
        let mut e = Experiment::new(plan, 1e-3);
        let mut pressure = 0.0_f64;
        let mut highest = 0.0_f64;
        while let Some(command) = e.step(pressure).unwrap() {
            match command {
                ValveCommand::Fill => pressure += 10.0,
                ValveCommand::Vent => pressure -= 10.0,
                _ => {}
            }
            highest = highest.max(pressure);
        }
        assert!(highest <= 100.0, "the pressure stayed under the guard: {highest}");
        let kinds: Vec<&str> = e
            .record()
            .segments
            .iter()
            .map(|s| match s.step {
                Step::Open { valve: Valve::Fill, .. } => "fill",
                Step::Return { .. } => "back",
                Step::Pulse { .. } => "pulse",
                _ => "hold",
            })
            .collect();
        assert_eq!(kinds, ["fill", "hold", "pulse", "hold", "back", "hold", "pulse", "hold", "back", "hold", "hold"]);
    }

    #[test]
    fn runs_its_steps_in_order_and_records_them() {
        let steps = vec![
            Step::Vent { periods: 2 },
            Step::Open { valve: Valve::Fill, until_pa: 10.0, max_periods: 100 },
            Step::Pulse { valve: Valve::Vent, periods: 1 },
        ];
        let mut e = Experiment::new(plan(steps, 1e3, 0.0), 1e-3);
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
        let mut e = Experiment::new(plan(vec![Step::Hold { periods: 10 }], 1e3, 0.0), 1e-3);
        assert!(e.step(500.0).unwrap().is_some());
        assert!(matches!(e.step(1500.0), Err(ExperimentError::OverPressure { .. })));
        assert!(matches!(e.step(f64::NAN), Err(ExperimentError::InvalidReading(_))));
    }

    /// A valve that closes 3 periods after it is told, on a chamber that rises 10 Pa a period,
    /// fills aimed past a guard of 100 Pa: the first, led by 1 period, overshoots the guard by
    /// 20 Pa; the next ones end 4.5 periods of rise ahead of it and stay below.
    #[test]
    fn a_fill_ends_ahead_of_the_guard_by_what_the_last_one_overshot() {
        let fill = Step::Open { valve: Valve::Fill, until_pa: 150.0, max_periods: 1000 };
        let vent = Step::Open { valve: Valve::Vent, until_pa: 0.0, max_periods: 1000 };
        let hold = Step::Hold { periods: 5 };
        let steps = vec![fill, hold, vent, fill, hold, vent, fill, hold];
        let mut e = Experiment::new(Plan { guard_pa: 100.0, ..plan(steps, 1e3, 1.0) }, 1e-3);
        let (mut pressure, mut told) = (0.0_f64, std::collections::VecDeque::from([ValveCommand::Hold; 3]));
        // The highest pressure after each fill began.
        let (mut peaks, mut previous) = (Vec::<f64>::new(), ValveCommand::Hold);
        while let Some(command) = e.step(pressure).unwrap() {
            if command == ValveCommand::Fill && previous != ValveCommand::Fill {
                peaks.push(0.0);
            }
            previous = command;
            told.push_back(command);
            match told.pop_front().unwrap() {
                ValveCommand::Fill => pressure += 10.0,
                ValveCommand::Vent => pressure = (pressure - 25.0).max(0.0),
                _ => {}
            }
            if let Some(peak) = peaks.last_mut() {
                *peak = peak.max(pressure);
            }
        }
        assert_eq!(peaks.len(), 3);
        assert_eq!(peaks.first().copied(), Some(120.0), "the first fill, led by one period, overshoots");
        assert!((e.lead_periods() - 4.5).abs() < 1e-9, "lead {}", e.lead_periods());
        assert!(peaks[1..].iter().all(|&p| p <= 100.0), "the later fills stay below the guard: {peaks:?}");
    }
}
