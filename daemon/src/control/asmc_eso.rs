//! The adaptive sliding-mode pressure controller with an extended state observer (paper Eq. 39, 46,
//! with the sign corrected to sign(s) and Ê bounded), in discrete time, for ON/OFF valves with a
//! response delay.
//!
//! Delay handling is a Smith predictor, done once: the observer is fed the flow that actually reached
//! the chamber (the command issued one delay ago, through the ISO 6358 model at the estimated
//! pressure), so z1 estimates the pressure now; the commands still in flight are then integrated to
//! predict the pressure when the new command takes effect, and the sliding variable is taken there.

use crate::control::command_history::CommandHistory;
pub use crate::control::command_history::MAX_DELAY_PERIODS;
use crate::control::eso::Eso;
use crate::control::reference::Reference;
use crate::control::valve_learning::{LearnedValves, LearningLimits, ValveLearning};
use crate::control::valve_realiser::{HoldBand, ValveRealiser};
use crate::interface::ValveCommand;
use crate::model::valve_flow::ValvePair;

/// Gains of the ASMC-ESO law, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AsmcEsoGains {
    /// Observer bandwidth ω0, rad/s.
    pub observer_bandwidth: f64,
    pub beta1: f64,
    pub beta2: f64,
    /// K, 1/s.
    pub sliding_gain: f64,
    /// γ of Ê̇ = γ·|s| − σ·Ê, 1/s².
    pub adaptation_gain: f64,
    /// σ, 1/s.
    pub adaptation_leakage: f64,
    /// Upper bound of Ê, Pa/s.
    pub robust_gain_max: f64,
    /// Hold band, as a fraction of the larger minimum-pulse pressure step of K1 and K2.
    pub hold_band_pulses: f64,
    /// For this long after a valve closes, opening the other one needs half a pulse's worth of
    /// demand (it paces the dither), s.
    pub reverse_rest_s: f64,
    /// An open valve closes when the error left is worth less than this many periods of its flow.
    pub close_periods: f64,
    /// The hold band is at least this many standard deviations of the pressure estimate's noise.
    pub noise_band_sigmas: f64,
    /// How far ahead a pulse aims, s: half the time between pulses while following motion or
    /// making up a leak.
    pub look_ahead_s: f64,
}

/// Diagnostics of one step.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct AsmcEsoState {
    /// Pressure estimate z1, Pa.
    pub z1: f64,
    /// Disturbance estimate z2, Pa/s.
    pub z2: f64,
    /// Adaptive robust gain Ê, Pa/s.
    pub e_hat: f64,
    /// Sliding variable at the predicted pressure, Pa.
    pub sliding: f64,
}

#[derive(Clone, Debug)]
pub struct AsmcEso {
    gains: AsmcEsoGains,
    eso: Eso,
    valves: ValvePair,
    period_s: f64,
    /// What the controller believes of its valves: the model's values, or what it has learned.
    valves_known: LearnedValves,
    learning: Option<ValveLearning>,
    /// The commands of the last periods.
    history: CommandHistory,
    last_measurement: Option<f64>,
    e_hat: f64,
    sliding: f64,
}

impl AsmcEso {
    /// `valves` is the controller's model of the valve pair (nominal C, b, supply); `b_hat` is
    /// k·R·T/V0; `prior` what the model says of the valves' delay and minimum pulse (in control
    /// periods) and of the sensor's noise; `learning` the bounds of online learning, or None to
    /// keep the model.
    pub fn new(
        gains: AsmcEsoGains,
        valves: ValvePair,
        b_hat: f64,
        period_s: f64,
        prior: LearnedValves,
        learning: Option<LearningLimits>,
    ) -> Self {
        let prior = LearnedValves { delay_periods: prior.delay_periods.min(MAX_DELAY_PERIODS), ..prior };
        Self {
            gains,
            eso: Eso::new(gains.observer_bandwidth, gains.beta1, gains.beta2, b_hat),
            valves,
            period_s,
            valves_known: prior,
            learning: learning.map(|limits| ValveLearning::new(prior, limits)),
            history: CommandHistory::default(),
            last_measurement: None,
            e_hat: 0.0,
            sliding: 0.0,
        }
    }

    /// Forgets the past (after a fault or at start): the next measurement restarts the observer.
    /// What was learned of the valves is kept.
    pub fn reset(&mut self) {
        self.last_measurement = None;
        self.history.clear();
        self.e_hat = 0.0;
        if let Some(learning) = self.learning.as_mut() {
            learning.restart();
        }
    }

    /// The next step comes late (the loop woke up late): the valve learning forgets its
    /// measurements, whose next change covers periods of commands it would count as one, and keeps
    /// what it learned.
    pub fn late_wake_up(&mut self) {
        if let Some(learning) = self.learning.as_mut() {
            learning.restart();
        }
    }

    pub fn state(&self) -> AsmcEsoState {
        AsmcEsoState { z1: self.eso.z1, z2: self.eso.z2, e_hat: self.e_hat, sliding: self.sliding }
    }

    /// What the controller believes of its valves now.
    pub fn valves_known(&self) -> LearnedValves {
        self.valves_known
    }

    /// The standard deviation of the pressure estimate z1 due to sensor noise, Pa: the observer
    /// passes about 1.25·ω0·h of the measurement's variance (two poles at −ω0).
    pub fn estimate_noise_pa(&self) -> f64 {
        (1.25 * self.gains.observer_bandwidth * self.period_s).sqrt() * self.valves_known.noise_pa
    }

    /// What the command issued `age` periods ago does once its delay has passed: an opening
    /// commanded for less than the valve's pick-up time beyond its delay has not reached the
    /// chamber yet.
    fn delivered(&self, age: usize) -> ValveCommand {
        self.history.delivered(age, self.valves_known.opening_lag_periods)
    }

    /// Mass flow into the chamber that a command delivers at a gauge pressure, as the controller
    /// believes: the model's times the learned gain of the valve.
    fn flow(&self, command: ValveCommand, pressure_pa: f64) -> f64 {
        let gain = match command {
            ValveCommand::Fill => self.valves_known.gain[0],
            ValveCommand::Vent => self.valves_known.gain[1],
            ValveCommand::Hold => 0.0,
        };
        gain * self.valves.flow(command, pressure_pa)
    }

    /// One control period: a measured gauge pressure and the shaped reference. Returns the command
    /// for the valves, realised through `realiser`.
    pub fn step(&mut self, measured_pa: f64, reference: &Reference, realiser: &mut ValveRealiser) -> ValveCommand {
        let (reference_pa, reference_rate) = (reference.pressure, reference.pressure_rate);
        let h = self.period_s;
        let delay = self.valves_known.delay_periods;
        match self.last_measurement {
            None => self.eso.reset(measured_pa),
            Some(previous) => {
                // The command that reaches the chamber now was issued `delay` periods before the last.
                let delivered = self.delivered(delay);
                let flow = self.flow(delivered, self.eso.z1.max(0.0));
                self.eso.step(previous, flow, h);
            }
        }
        self.last_measurement = Some(measured_pa);

        let predicted = self.predict_ahead();
        let lead_s = delay as f64 * h;
        let s = predicted - (reference_pa + reference_rate * lead_s);
        let g = &self.gains;
        self.e_hat = (self.e_hat + h * (g.adaptation_gain * s.abs() - g.adaptation_leakage * self.e_hat))
            .clamp(0.0, g.robust_gain_max);
        self.sliding = s;
        let rate_wanted = -self.eso.z2 + reference_rate - g.sliding_gain * s - self.e_hat * sign(s);
        let b_hat = self.eso.b_hat();
        let fill_rate = b_hat * self.flow(ValveCommand::Fill, predicted).max(0.0);
        let vent_rate = -b_hat * self.flow(ValveCommand::Vent, predicted).min(0.0);
        let min_on_periods = self.valves_known.min_on_periods;
        realiser.set_min_on_periods(min_on_periods);
        // The smallest pulse lets air through for its length less the opening lag.
        let open_periods = min_on_periods.saturating_sub(self.valves_known.opening_lag_periods);
        let pulse_pa = fill_rate.max(vent_rate) * f64::from(open_periods.max(1)) * h;
        // Where the reference will be, relative to where the chamber drifts by itself (a leak makes
        // a still reference a rising one).
        let lead = reference.pressure_ahead - reference_pa - self.eso.z2 * g.look_ahead_s;
        let band = HoldBand {
            open_pa: (g.hold_band_pulses * pulse_pa).max(g.noise_band_sigmas * self.estimate_noise_pa()),
            reverse_pa: 0.5 * pulse_pa,
            rest_periods: (g.reverse_rest_s / h).round() as u32,
            close_periods: g.close_periods,
            lead_fill_pa: lead.max(0.0),
            lead_vent_pa: (-lead).max(0.0),
        };
        let command = realiser.realise(rate_wanted, g.sliding_gain, fill_rate, vent_rate, band, h);
        self.history.push(command);
        if let Some(learning) = self.learning.as_mut() {
            // The model's increments per period, before any learned gain: the learning measures it.
            let p = self.eso.z1.max(0.0);
            let increments = [
                h * b_hat * self.valves.flow(ValveCommand::Fill, p),
                h * b_hat * self.valves.flow(ValveCommand::Vent, p),
            ];
            learning.observe(measured_pa, command, increments, h * self.eso.z2.min(0.0));
            self.valves_known = learning.learned();
        }
        command
    }

    /// The pressure expected when a command issued now takes effect: z1 plus the effect of the
    /// commands still in flight.
    fn predict_ahead(&self) -> f64 {
        let h = self.period_s;
        let mut p = self.eso.z1;
        for age in (0..self.valves_known.delay_periods).rev() {
            p += h * (self.eso.z2 + self.eso.b_hat() * self.flow(self.delivered(age), p.max(0.0)));
        }
        p
    }
}

fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}
