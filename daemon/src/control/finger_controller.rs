//! The whole controller of one finger: reference shaping, the pressure law (ASMC-ESO or the
//! hysteresis baseline), valve realisation, and the safety overrides that no law can bypass: a
//! measurement that is not a finite number, lies below `LOWEST_READING_PA` or jumped
//! (`reading_check`), or a pressure above the finger's limit, vents the finger; K1 stays shut while
//! a reading is suspect, and the fill guard closes it once an opening has lasted as long as the
//! model allows to reach the limit. Every period, whatever the finger does, the
//! diagnosis reads the pressure against the command.

use crate::control::asmc_eso::{AsmcEso, AsmcEsoState};
use crate::control::diagnosis::{Diagnosis, Findings};
use crate::control::fill_guard::FillGuard;
use crate::control::hysteresis::Hysteresis;
use crate::control::reading_check::{Reading, ReadingCheck};
use crate::control::reference::{Reference, ReferenceShaper};
use crate::control::valve_learning::LearnedValves;
use crate::control::valve_realiser::ValveRealiser;
use crate::interface::ValveCommand;
use crate::model::angle_map::AngleMap;

/// A period that comes more than this many periods after the last is a late wake-up of the loop.
const LATE_WAKE_UP_PERIODS: f64 = 1.5;
/// A gauge reading below this is no chamber's (it takes air only from the supply and the
/// atmosphere, so it cannot fall much below 0 gauge): the sensor is invalid, Pa.
pub const LOWEST_READING_PA: f64 = -20e3;

/// The pressure law of a finger.
#[derive(Clone, Debug)]
pub enum PressureLaw {
    AsmcEso(Box<AsmcEso>),
    Hysteresis(Hysteresis),
}

/// Why the safety override acted in a period.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Override {
    #[default]
    None,
    /// The measurement was NaN or infinite, below `LOWEST_READING_PA`, or jumped.
    InvalidMeasurement,
    /// The measured pressure exceeded the finger's limit.
    OverPressure,
}

/// What one control period produced.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ControlOutput {
    pub command: ValveCommand,
    pub reference: Reference,
    /// The angle the controller believes the finger has, θ(p̂), rad.
    pub estimated_angle: f64,
    /// Observer and adaptation state (zero for the hysteresis law).
    pub law: AsmcEsoState,
    pub safety: Override,
    /// What the diagnosis finds of valves, supply and leak.
    pub diagnosis: Findings,
}

#[derive(Clone, Debug)]
pub struct FingerController {
    map: AngleMap,
    shaper: ReferenceShaper,
    law: PressureLaw,
    realiser: ValveRealiser,
    pressure_limit_pa: f64,
    period_s: f64,
    diagnosis: Diagnosis,
    guard: FillGuard,
    reading: ReadingCheck,
    /// What the model says of the valves, for the diagnosis of a law that does not learn them.
    valves_prior: LearnedValves,
    /// Set while the finger is vented by an override or on request: the next tracking period plans
    /// again from where the finger is.
    replan: bool,
}

impl FingerController {
    pub fn new(
        map: AngleMap,
        shaper: ReferenceShaper,
        law: PressureLaw,
        realiser: ValveRealiser,
        (pressure_limit_pa, period_s): (f64, f64),
        (diagnosis, guard, reading, valves_prior): (Diagnosis, FillGuard, ReadingCheck, LearnedValves),
    ) -> Self {
        Self {
            map,
            shaper,
            law,
            realiser,
            pressure_limit_pa,
            period_s,
            diagnosis,
            guard,
            reading,
            valves_prior,
            replan: false,
        }
    }

    /// The time since the last period, s, as the loop measured it: the reading check and the fill
    /// guard count the periods it covers. After a late wake-up the
    /// pressure's change covers periods of commands counted as one: the valve learning forgets its
    /// measurements (keeping what it learned), lest it learn the valves' flow as many times theirs,
    /// and the diagnosis takes no evidence from it.
    pub fn elapsed(&mut self, elapsed_s: f64) {
        let periods = elapsed_s / self.period_s;
        self.reading.elapsed(periods);
        self.guard.elapsed(periods);
        if elapsed_s > LATE_WAKE_UP_PERIODS * self.period_s {
            self.diagnosis.skip_next_step();
            if let PressureLaw::AsmcEso(law) = &mut self.law {
                law.late_wake_up();
            }
        }
    }

    /// Forgets the diagnosis's evidence and the verdicts of the fill guard and the reading check
    /// (their faults were cleared: they test again).
    pub fn restart_diagnosis(&mut self) {
        self.diagnosis.restart();
        self.guard.restart();
        self.reading.restart();
    }

    /// What the reading check makes of this period's reading (a non-finite one is the caller's).
    /// A reading not to be believed is no evidence for the diagnosis either.
    fn check_reading(&mut self, measured_pa: f64) -> Reading {
        if !measured_pa.is_finite() {
            return Reading::Believable;
        }
        let noise_pa = self.valves_known().unwrap_or(self.valves_prior).noise_pa;
        let reading = self.reading.step(measured_pa, noise_pa);
        if reading != Reading::Believable {
            self.diagnosis.skip_next_step();
        }
        reading
    }

    /// The diagnosis and the fill guard's verdict of the period that issued `command`.
    fn diagnose(&mut self, measured_pa: f64, command: ValveCommand) -> Findings {
        let known = self.valves_known().unwrap_or(self.valves_prior);
        let mut findings = self.diagnosis.step(measured_pa, command, &known);
        if measured_pa.is_finite() {
            findings.faults |= self.guard.step(measured_pa, command, &known);
        }
        findings.faults |= self.reading.faults();
        findings
    }

    /// The angle setpoint (rad), computed by its source at `stamp_s`. Limits are checked where
    /// setpoints enter (config, IPC).
    pub fn set_setpoint(&mut self, angle: f64, stamp_s: f64) {
        self.shaper.set_setpoint(angle, stamp_s);
    }

    /// A pressure setpoint (gauge Pa) instead of an angle: it is planned as the angle the map gives
    /// it and mapped back, so the pressure reference settles on exactly this pressure whether the
    /// map is right or not.
    pub fn set_pressure_setpoint(&mut self, pressure_pa: f64, stamp_s: f64) {
        self.shaper.set_setpoint(self.map.angle(pressure_pa), stamp_s);
    }

    /// The calibrated angle map the controller plans with.
    pub fn angle_map(&self) -> &AngleMap {
        &self.map
    }

    /// While K1 is open, how long the chamber takes to reach the limit at the model's fill, at
    /// least, s: a stalled loop's deadline (`FillGuard::seconds_to_limit`).
    pub fn fill_seconds_to_limit(&self) -> Option<f64> {
        self.guard.seconds_to_limit()
    }

    pub fn realiser(&self) -> &ValveRealiser {
        &self.realiser
    }

    /// What the pressure law believes of its valves (learned online, or the model's), if it models
    /// them at all.
    pub fn valves_known(&self) -> Option<LearnedValves> {
        match &self.law {
            PressureLaw::AsmcEso(law) => Some(law.valves_known()),
            PressureLaw::Hysteresis(_) => None,
        }
    }

    /// One period vented on request (no setpoint, a lapsed lease, a latched fault): K2 opens at once.
    pub fn vent(&mut self, measured_pa: f64) -> ControlOutput {
        self.check_reading(measured_pa);
        self.vented(measured_pa)
    }

    fn vented(&mut self, measured_pa: f64) -> ControlOutput {
        self.replan = true;
        let command = self.realiser.force(ValveCommand::Vent);
        let estimated_angle = if measured_pa.is_finite() { self.map.angle(measured_pa) } else { f64::NAN };
        let reference = Reference::default();
        let diagnosis = self.diagnose(measured_pa, command);
        ControlOutput { command, reference, estimated_angle, diagnosis, ..ControlOutput::default() }
    }

    /// One period holding the chamber's air (both valves closed) on request.
    pub fn hold(&mut self, measured_pa: f64) -> ControlOutput {
        self.check_reading(measured_pa);
        self.replan = true;
        let command = self.realiser.force(ValveCommand::Hold);
        let diagnosis = self.diagnose(measured_pa, command);
        ControlOutput { command, estimated_angle: self.map.angle(measured_pa), diagnosis, ..ControlOutput::default() }
    }

    /// One control period with the measured gauge pressure (Pa).
    pub fn step(&mut self, measured_pa: f64) -> ControlOutput {
        let reading = self.check_reading(measured_pa);
        let safety = if !measured_pa.is_finite() || measured_pa < LOWEST_READING_PA || reading == Reading::Jumped {
            Override::InvalidMeasurement
        } else if measured_pa > self.pressure_limit_pa {
            Override::OverPressure
        } else {
            Override::None
        };
        if safety != Override::None {
            return ControlOutput { safety, ..self.vented(measured_pa) };
        }
        if self.replan {
            // Back from venting: plan again from where the finger is now.
            self.replan = false;
            self.shaper.restart_at(self.map.angle(measured_pa));
            if let PressureLaw::AsmcEso(law) = &mut self.law {
                law.reset();
            }
        }
        if let PressureLaw::AsmcEso(law) = &self.law {
            self.shaper.set_flow_gains(law.valves_known().gain);
        }
        let reference = self.shaper.step();
        self.realiser.bar_fill(!self.guard.fill_allowed() || reading == Reading::Suspect);
        let (command, law, estimate_pa) = match &mut self.law {
            PressureLaw::AsmcEso(law) => {
                let command = law.step(measured_pa, &reference, &mut self.realiser);
                let state = law.state();
                (command, state, state.z1)
            }
            PressureLaw::Hysteresis(law) => {
                let command = self.realiser.apply(law.step(measured_pa, reference.pressure));
                (command, AsmcEsoState::default(), measured_pa)
            }
        };
        let diagnosis = self.diagnose(measured_pa, command);
        ControlOutput { command, reference, estimated_angle: self.map.angle(estimate_pa), law, safety, diagnosis }
    }
}
