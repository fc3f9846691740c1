//! Reference shaping: the angle setpoint becomes a pressure reference and its rate.
//!
//! The finger bends as an underdamped second-order system driven by the static angle θ_s(p) of the
//! chamber pressure, so the reference is designed in θ_s and then mapped to pressure:
//! - Setpoint motion the valves can follow (a sine, a slow ramp, streamed at any update rate; see
//!   `setpoint_stream`) is inverted through the finger model,
//!   θ_s = θ + (2ζ/ωn)·θ̇ + θ̈/ωn², so the finger tracks it without the finger's own lag.
//! - A jump is the part that cannot be followed. The jumps' running sum J is rate-limited to what
//!   the valves can deliver at the current reference pressure (the ISO 6358 model times a margin),
//!   then passed through an input shaper tuned to the finger (`input_shaper`: ZV or ZVD). The
//!   shaped static angle is monotone, stays within the valves' rate, and leaves the finger at rest
//!   on the new angle once the shaper has passed.
//! - The pressure reference is the map's inverse of θ_s, clamped to the finger's pressure limit; its
//!   rate is the backward difference. The reference a short time ahead (the setpoint held, streamed
//!   motion extrapolated) is reported too: valve pulses aim at it, so that a train of pulses
//!   straddles a moving reference instead of trailing it, and none aims past where a step ends.
//! - The plan — the angle the finger model reaches when driven by θ_s — is reported alongside.

use crate::control::input_shaper::{InputShaper, ShaperKind};
use crate::control::setpoint_stream::SetpointStream;
use crate::interface::ValveCommand;
use crate::model::angle_map::AngleMap;
use crate::model::finger::{FingerDynamics, FingerState};
use crate::model::valve_flow::ValvePair;

/// Parameters of the shaping.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShaperParams {
    /// Fraction of the valves' flow that a planned step may ask for, 0 < margin ≤ 1.
    pub flow_margin: f64,
    /// Highest pressure reference, gauge Pa.
    pub max_pressure_pa: f64,
    /// The input shaper that steps pass through.
    pub shaper: ShaperKind,
    /// The shaper is designed for this fraction of the model's natural frequency.
    pub shaper_frequency_ratio: f64,
    /// How far ahead `Reference::pressure_ahead` looks, s.
    pub look_ahead_s: f64,
}

/// One sample of the shaped reference.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Reference {
    /// The angle the finger model reaches along the reference, rad.
    pub plan_angle: f64,
    /// Pressure reference, gauge Pa.
    pub pressure: f64,
    /// Its rate, Pa/s.
    pub pressure_rate: f64,
    /// The pressure reference `look_ahead_s` from now if the setpoint holds (or keeps its streamed
    /// motion), gauge Pa.
    pub pressure_ahead: f64,
}

#[derive(Clone, Debug)]
pub struct ReferenceShaper {
    map: AngleMap,
    finger: FingerDynamics,
    valves: ValvePair,
    b_hat: f64,
    params: ShaperParams,
    period_s: f64,
    setpoint: f64,
    setpoint_stamp_s: f64,
    stream: SetpointStream,
    /// The rate-limited sum of the setpoint's jumps, rad.
    jumps_limited: f64,
    shaper: InputShaper,
    plan: FingerState,
    pressure: f64,
    /// True flow over the model's, K1 and K2, as far as the controller has learned it.
    flow_gains: [f64; 2],
}

impl ReferenceShaper {
    /// `b_hat` = k·R·T/V0 converts the valves' mass flow into a pressure rate.
    pub fn new(
        map: AngleMap,
        finger: FingerDynamics,
        valves: ValvePair,
        b_hat: f64,
        params: ShaperParams,
        period_s: f64,
    ) -> Self {
        Self {
            map,
            finger,
            valves,
            b_hat,
            params,
            period_s,
            setpoint: 0.0,
            setpoint_stamp_s: 0.0,
            stream: SetpointStream::default(),
            jumps_limited: 0.0,
            shaper: InputShaper::new(params.shaper, finger, params.shaper_frequency_ratio, period_s),
            plan: FingerState::default(),
            pressure: 0.0,
            flow_gains: [1.0; 2],
        }
    }

    /// What the controller has learned of its valves' flow (true over model, K1 and K2): steps are
    /// planned at what the valves really give.
    pub fn set_flow_gains(&mut self, gains: [f64; 2]) {
        self.flow_gains = gains;
    }

    /// The angle setpoint (rad) from now on, as its source computed it at `stamp_s` (any clock that
    /// counts seconds; only differences matter).
    pub fn set_setpoint(&mut self, angle: f64, stamp_s: f64) {
        self.setpoint = angle;
        self.setpoint_stamp_s = stamp_s;
    }

    /// Restarts the plan at rest at the finger's current (estimated) angle, e.g. after a vent.
    pub fn restart_at(&mut self, angle: f64) {
        self.stream.restart(self.setpoint);
        self.jumps_limited = angle;
        self.shaper.reset(angle);
        self.plan = FingerState { angle, rate: 0.0 };
        self.pressure = self.map.pressure(angle);
    }

    /// Advances one control period.
    pub fn step(&mut self) -> Reference {
        let h = self.period_s;
        let (rate_up, rate_down) = self.trackable_rates();
        let split = self.stream.step(self.setpoint, self.setpoint_stamp_s, h, rate_up, rate_down);
        let gap = split.jumps - self.jumps_limited;
        let max_move = if gap > 0.0 { rate_up * h } else { rate_down * h };
        self.jumps_limited += gap.clamp(-max_move, max_move);
        let shaped_jumps = self.shaper.step(self.jumps_limited);

        let wn = self.finger.natural_frequency;
        let inversion = 2.0 * self.finger.damping / wn * split.rate + split.accel / (wn * wn);
        let static_angle = shaped_jumps + split.followed + inversion;
        self.finger.step(&mut self.plan, static_angle, h);
        let pressure = self.map.pressure(static_angle).min(self.params.max_pressure_pa);
        let pressure_rate = (pressure - self.pressure) / h;
        self.pressure = pressure;

        let ahead_periods = (self.params.look_ahead_s / h).round() as usize;
        let ahead_s = ahead_periods as f64 * h;
        let reach = max_move * ahead_periods as f64;
        let jumps_ahead = self.jumps_limited + (split.jumps - self.jumps_limited).clamp(-reach, reach);
        let static_ahead =
            self.shaper.ahead(ahead_periods, jumps_ahead) + split.followed + split.rate * ahead_s + inversion;
        let pressure_ahead = self.map.pressure(static_ahead).min(self.params.max_pressure_pa);
        Reference { plan_angle: self.plan.angle, pressure, pressure_rate, pressure_ahead }
    }

    /// Angle rates (rad/s, up and down) that the valves can follow at the current reference.
    fn trackable_rates(&self) -> (f64, f64) {
        let p = self.pressure;
        let gain = self.params.flow_margin * self.b_hat * self.map.slope(p);
        let [fill_gain, vent_gain] = self.flow_gains;
        let fill = fill_gain * self.valves.flow(ValveCommand::Fill, p).max(0.0);
        // Venting slows to nothing at atmosphere: keep a floor so that every plan ends.
        let floor = 0.05 * fill_gain * self.valves.flow(ValveCommand::Fill, 0.0);
        let vent = (-vent_gain * self.valves.flow(ValveCommand::Vent, p)).max(floor);
        (gain * fill.max(floor), gain * vent)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::valve_flow::IsoValve;

    fn shaper() -> ReferenceShaper {
        let map = AngleMap::from_calibration(1176.96, 1.61, 0.05).unwrap();
        let finger = FingerDynamics { natural_frequency: 2.0 * std::f64::consts::PI * 12.0, damping: 0.4 };
        let valve = IsoValve { conductance: 1e-10, critical_ratio: 0.3 };
        let valves = ValvePair { inlet: valve, outlet: valve, supply_pa: 380e3, temperature_k: 297.0 };
        let params = ShaperParams {
            flow_margin: 0.8,
            max_pressure_pa: 300e3,
            shaper: ShaperKind::Zvd,
            shaper_frequency_ratio: 1.0,
            look_ahead_s: 5e-3,
        };
        ReferenceShaper::new(map, finger, valves, 1.4 * 287.0 * 297.0 / 3.98e-6, params, 2e-4)
    }

    #[test]
    fn a_step_plan_is_monotone_and_ends_at_rest_without_overshoot() {
        let mut s = shaper();
        s.set_setpoint(50f64.to_radians(), 0.0);
        let mut last = Reference::default();
        let mut peak: f64 = 0.0;
        for _ in 0..5000 {
            let r = s.step();
            assert!(r.pressure >= last.pressure - 1e-9, "pressure reference must rise monotonically on an up step");
            peak = peak.max(r.plan_angle);
            last = r;
        }
        assert!(peak.to_degrees() < 50.0 + 1e-3, "overshoot {}", peak.to_degrees() - 50.0);
        assert!((last.plan_angle.to_degrees() - 50.0).abs() < 1e-3);
        assert!(last.pressure_rate.abs() < 1e-6);
    }

    #[test]
    fn the_reference_ahead_is_where_the_reference_gets_to() {
        // From 20° (above the map's dead zone, where the valves' rate limit changes abruptly) to 50°.
        let mut s = shaper();
        s.set_setpoint(20f64.to_radians(), 0.0);
        s.restart_at(20f64.to_radians());
        s.set_setpoint(50f64.to_radians(), 0.0);
        let refs: Vec<Reference> = (0..4000).map(|_| s.step()).collect();
        let ahead = 25; // 5 ms at 0.2 ms
        let worst =
            refs.windows(ahead + 1).map(|w| (w[0].pressure_ahead - w[ahead].pressure).abs()).fold(0.0, f64::max);
        // The valves' rate limit changes with the pressure over 5 ms; nothing else is guessed.
        assert!(worst < 100.0, "the look-ahead misses by up to {worst} Pa");
        assert_eq!(refs.last().unwrap().pressure_ahead, refs.last().unwrap().pressure);
    }

    #[test]
    fn the_pressure_reference_never_asks_more_than_the_valves_give() {
        let mut s = shaper();
        for target in [60.0, 5.0, 40.0, 0.0] {
            s.set_setpoint(f64::to_radians(target), 0.0);
            for _ in 0..3000 {
                let p = s.pressure;
                let fill = s.b_hat * s.valves.flow(ValveCommand::Fill, p);
                let r = s.step();
                assert!(r.pressure_rate <= fill * 1.01 + 1.0, "rate {} > fill {}", r.pressure_rate, fill);
            }
        }
    }

    #[test]
    fn a_sine_streamed_every_ten_periods_is_planned_as_well_as_one_sampled_every_period() {
        let w = 2.0 * std::f64::consts::PI * 0.625;
        let angle = |t: f64| f64::to_radians(30.0 + 20.0 * (w * t).sin());
        let rms = |every: u32| {
            let mut s = shaper();
            s.restart_at(angle(0.0));
            let (mut sq, mut n) = (0.0, 0);
            let mut held = (angle(0.0), 0.0);
            for k in 0..20_000u32 {
                let t = f64::from(k) * 2e-4;
                if k % every == 0 {
                    held = (angle(t), t);
                }
                s.set_setpoint(held.0, held.1);
                let r = s.step();
                if t > 1.0 {
                    sq += (r.plan_angle - angle(t)).powi(2);
                    n += 1;
                }
            }
            (sq / f64::from(n)).sqrt().to_degrees()
        };
        let (each, streamed) = (rms(1), rms(10));
        assert!(each < 0.02 && streamed < 0.02, "every period {each}°, every ten {streamed}°");
    }

    #[test]
    fn smooth_motion_passes_through_with_the_finger_inverted() {
        let mut s = shaper();
        let w = 2.0 * std::f64::consts::PI * 0.625;
        let angle = |t: f64| f64::to_radians(30.0 + 20.0 * (w * t).sin());
        s.restart_at(angle(0.0));
        let mut worst: f64 = 0.0;
        for k in 0..10_000 {
            let t = k as f64 * 2e-4;
            s.set_setpoint(angle(t), t);
            let r = s.step();
            if t > 0.5 {
                worst = worst.max((r.plan_angle - angle(t)).abs());
            }
        }
        assert!(worst.to_degrees() < 0.02, "plan departs from the sine by {}°", worst.to_degrees());
    }
}
