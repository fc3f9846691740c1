//! The adaptive sliding-mode pressure controller with an extended state observer (paper Eq. 39, 46,
//! with the sign corrected to sign(s) and Ê bounded), in discrete time, for ON/OFF valves with a
//! response delay.
//!
//! Delay handling is a Smith predictor, done once: the observer is fed the flow that actually reached
//! the chamber (the command issued one delay ago, through the ISO 6358 model at the estimated
//! pressure), so z1 estimates the pressure now; the commands still in flight are then integrated to
//! predict the pressure when the new command takes effect, and the sliding variable is taken there.

use crate::control::eso::Eso;
use crate::control::reference::Reference;
use crate::control::valve_command::ValveCommand;
use crate::control::valve_realiser::{HoldBand, ValveRealiser};
use crate::model::valve_flow::ValvePair;

/// The longest valve delay the controller compensates, in control periods.
pub const MAX_DELAY_PERIODS: usize = 64;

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
    /// Minimum on-time of the valves, s.
    pub min_on_s: f64,
    /// The hold band is at least this many standard deviations of the pressure estimate's noise.
    pub noise_band_sigmas: f64,
}

/// Time constant of the measurement-noise estimate, s.
const NOISE_TIME_CONSTANT_S: f64 = 0.2;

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
    delay_periods: usize,
    /// The last `delay_periods + 1` commands, oldest at `history_head`.
    history: [ValveCommand; MAX_DELAY_PERIODS + 1],
    history_head: usize,
    last_measurement: Option<f64>,
    e_hat: f64,
    sliding: f64,
    /// Variance of the observer's innovation while the valves rest, Pa².
    innovation_variance: f64,
}

impl AsmcEso {
    /// `valves` is the controller's model of the valve pair (nominal C, b, supply); `b_hat` is
    /// k·R·T/V0; `delay_periods` the valve response delay in control periods (≤ MAX_DELAY_PERIODS).
    pub fn new(gains: AsmcEsoGains, valves: ValvePair, b_hat: f64, period_s: f64, delay_periods: usize) -> Self {
        Self {
            gains,
            eso: Eso::new(gains.observer_bandwidth, gains.beta1, gains.beta2, b_hat),
            valves,
            period_s,
            delay_periods: delay_periods.min(MAX_DELAY_PERIODS),
            history: [ValveCommand::Hold; MAX_DELAY_PERIODS + 1],
            history_head: 0,
            last_measurement: None,
            e_hat: 0.0,
            sliding: 0.0,
            innovation_variance: 0.0,
        }
    }

    /// Forgets the past (after a fault or at start): the next measurement restarts the observer.
    pub fn reset(&mut self) {
        self.last_measurement = None;
        self.history = [ValveCommand::Hold; MAX_DELAY_PERIODS + 1];
        self.e_hat = 0.0;
    }

    pub fn state(&self) -> AsmcEsoState {
        AsmcEsoState { z1: self.eso.z1, z2: self.eso.z2, e_hat: self.e_hat, sliding: self.sliding }
    }

    /// The standard deviation of the pressure estimate z1 due to sensor noise, Pa: the observer
    /// passes about 1.25·ω0·h of the measurement's variance (two poles at −ω0).
    pub fn estimate_noise_pa(&self) -> f64 {
        (1.25 * self.gains.observer_bandwidth * self.period_s * self.innovation_variance).sqrt()
    }

    /// One control period: a measured gauge pressure and the shaped reference. Returns the command
    /// for the valves, realised through `realiser`.
    pub fn step(&mut self, measured_pa: f64, reference: &Reference, realiser: &mut ValveRealiser) -> ValveCommand {
        let (reference_pa, reference_rate) = (reference.pressure, reference.pressure_rate);
        let h = self.period_s;
        match self.last_measurement {
            None => self.eso.reset(measured_pa),
            Some(previous) => {
                let delivered = self.history[self.history_head];
                let flow = self.valves.flow(delivered, self.eso.z1.max(0.0));
                let resting = self.history.iter().all(|&c| c == ValveCommand::Hold);
                if resting {
                    let innovation = previous - self.eso.z1;
                    let weight = h / NOISE_TIME_CONSTANT_S;
                    self.innovation_variance += weight * (innovation * innovation - self.innovation_variance);
                }
                self.eso.step(previous, flow, h);
            }
        }
        self.last_measurement = Some(measured_pa);

        let predicted = self.predict_ahead();
        let lead_s = self.delay_periods as f64 * h;
        let s = predicted - (reference_pa + reference_rate * lead_s);
        let g = &self.gains;
        self.e_hat = (self.e_hat + h * (g.adaptation_gain * s.abs() - g.adaptation_leakage * self.e_hat))
            .clamp(0.0, g.robust_gain_max);
        self.sliding = s;
        let rate_wanted = -self.eso.z2 + reference_rate - g.sliding_gain * s - self.e_hat * sign(s);
        let b_hat = self.eso.b_hat();
        let fill_rate = b_hat * self.valves.flow(ValveCommand::Fill, predicted).max(0.0);
        let vent_rate = -b_hat * self.valves.flow(ValveCommand::Vent, predicted).min(0.0);
        let pulse_pa = fill_rate.max(vent_rate) * g.min_on_s;
        let lead = reference.pressure_ahead - reference_pa;
        let band = HoldBand {
            open_pa: (g.hold_band_pulses * pulse_pa).max(g.noise_band_sigmas * self.estimate_noise_pa()),
            reverse_pa: 0.5 * pulse_pa,
            rest_periods: (g.reverse_rest_s / h).round() as u32,
            close_periods: g.close_periods,
            lead_fill_pa: lead.max(0.0),
            lead_vent_pa: (-lead).max(0.0),
        };
        let command = realiser.realise(rate_wanted, g.sliding_gain, fill_rate, vent_rate, band, h);
        self.push_history(command);
        command
    }

    /// The pressure expected when a command issued now takes effect: z1 plus the effect of the
    /// commands still in flight.
    fn predict_ahead(&self) -> f64 {
        let h = self.period_s;
        let mut p = self.eso.z1;
        for i in 1..=self.delay_periods {
            let command = self.history[(self.history_head + i) % (MAX_DELAY_PERIODS + 1)];
            p += h * (self.eso.z2 + self.eso.b_hat() * self.valves.flow(command, p.max(0.0)));
        }
        p
    }

    fn push_history(&mut self, command: ValveCommand) {
        // The ring holds delay_periods + 1 entries in slots head..head+delay (mod capacity); the new
        // command replaces the oldest, which becomes the newest.
        let len = self.delay_periods + 1;
        let newest = (self.history_head + len) % (MAX_DELAY_PERIODS + 1);
        self.history[newest] = command;
        self.history_head = (self.history_head + 1) % (MAX_DELAY_PERIODS + 1);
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
