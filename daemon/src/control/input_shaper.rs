//! Input shapers for an underdamped second-order system: a signal convolved with a few impulses
//! spaced half a damped period apart leaves the system at rest when the signal stops changing.
//! ZV (two impulses, half a period long) is the fastest; ZVD (three, one period long) tolerates
//! about ±20 % error in the natural frequency and damping. A shaper may be designed for a fraction
//! of the model's natural frequency: a finger slower than its model overshoots more than a faster
//! one, so centring the tolerance a little below the model evens the two out. Allocation happens
//! only in `new`.

use serde::Deserialize;

use crate::model::finger::FingerDynamics;

/// Which shaper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ShaperKind {
    /// Zero vibration: impulses 1 : K at 0 and T/2.
    Zv,
    /// Zero vibration and derivative: impulses 1 : 2K : K² at 0, T/2 and T.
    Zvd,
}

#[derive(Clone, Debug)]
pub struct InputShaper {
    /// Impulse amplitudes (summing to 1), the first applying to the present input.
    amplitudes: [f64; 3],
    impulses: usize,
    /// Half a damped period, in samples.
    spacing: usize,
    /// The last (impulses − 1)·spacing inputs, oldest at `head`.
    history: Box<[f64]>,
    head: usize,
}

impl InputShaper {
    /// A shaper for `system` sampled every `period_s`, designed for `frequency_ratio` times its
    /// natural frequency.
    pub fn new(kind: ShaperKind, system: FingerDynamics, frequency_ratio: f64, period_s: f64) -> Self {
        let zeta = system.damping.clamp(0.0, 0.99);
        let damped = frequency_ratio * system.natural_frequency * (1.0 - zeta * zeta).sqrt();
        let spacing = ((std::f64::consts::PI / damped / period_s).round() as usize).max(1);
        // K: the ratio of successive half-period peaks of the free vibration.
        let k = (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
        let (amplitudes, impulses) = match kind {
            ShaperKind::Zv => ([1.0 / (1.0 + k), k / (1.0 + k), 0.0], 2),
            ShaperKind::Zvd => {
                let norm = (1.0 + k) * (1.0 + k);
                ([1.0 / norm, 2.0 * k / norm, k * k / norm], 3)
            }
        };
        Self { amplitudes, impulses, spacing, history: vec![0.0; (impulses - 1) * spacing].into_boxed_slice(), head: 0 }
    }

    /// Forgets the past: as if the input had always been `value`.
    pub fn reset(&mut self, value: f64) {
        self.history.fill(value);
    }

    /// Shapes one sample.
    pub fn step(&mut self, input: f64) -> f64 {
        let n = self.history.len();
        let mut shaped = self.amplitudes[0] * input;
        for i in 1..self.impulses {
            // The input i·spacing samples ago sits (impulses − 1 − i)·spacing after the oldest.
            let offset = (self.impulses - 1 - i) * self.spacing;
            shaped += self.amplitudes[i] * self.history[(self.head + offset) % n];
        }
        self.history[self.head] = input;
        self.head = (self.head + 1) % n;
        shaped
    }

    /// What `step` will return `samples` steps from now (at most one impulse spacing) if the input
    /// is then `future_input`: the later impulses act on inputs already in the history.
    pub fn ahead(&self, samples: usize, future_input: f64) -> f64 {
        let n = self.history.len();
        let samples = samples.min(self.spacing);
        let mut shaped = self.amplitudes[0] * future_input;
        for i in 1..self.impulses {
            // The input `ago` steps before the latest one (which sits just before `head`).
            let ago = i * self.spacing - samples;
            let input = if ago < n { self.history[(self.head + n - 1 - ago) % n] } else { future_input };
            shaped += self.amplitudes[i] * input;
        }
        shaped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::finger::FingerState;

    const FINGER: FingerDynamics =
        FingerDynamics { natural_frequency: 2.0 * std::f64::consts::PI * 12.0, damping: 0.4 };

    /// Peak overshoot of the finger driven by a shaped unit step, for a finger that differs from the
    /// shaper's model by `scale` in natural frequency.
    fn overshoot(kind: ShaperKind, scale: f64) -> f64 {
        let h = 1e-4;
        let mut shaper = InputShaper::new(kind, FINGER, 1.0, h);
        let real = FingerDynamics { natural_frequency: FINGER.natural_frequency * scale, ..FINGER };
        let mut state = FingerState::default();
        let mut peak: f64 = 0.0;
        for _ in 0..20_000 {
            real.step(&mut state, shaper.step(1.0), h);
            peak = peak.max(state.angle);
        }
        peak - 1.0
    }

    #[test]
    fn shaped_steps_do_not_overshoot_the_modelled_finger() {
        // Unshaped, ζ = 0.4 overshoots by 25 %.
        assert!(overshoot(ShaperKind::Zv, 1.0) < 0.005);
        assert!(overshoot(ShaperKind::Zvd, 1.0) < 0.005);
    }

    #[test]
    fn zvd_tolerates_a_wrong_natural_frequency_better_than_zv() {
        let zv = overshoot(ShaperKind::Zv, 1.2);
        let zvd = overshoot(ShaperKind::Zvd, 1.2);
        assert!(zvd < 0.6 * zv, "ZVD {zvd} vs ZV {zv}");
        assert!(zvd < 0.02);
    }

    #[test]
    fn looking_ahead_gives_what_the_steps_will() {
        let mut s = InputShaper::new(ShaperKind::Zvd, FINGER, 0.9, 1e-4);
        let input = |k: usize| if k < 300 { 0.0 } else { (k - 300) as f64 * 1e-3 };
        for k in 0..2000 {
            s.step(input(k));
            if k % 97 == 0 {
                let mut copy = s.clone();
                let promised = s.ahead(40, input(k + 40));
                let got = (k + 1..=k + 40).map(|j| copy.step(input(j))).last().unwrap();
                assert!((promised - got).abs() < 1e-12, "at {k}: {promised} vs {got}");
            }
        }
    }

    #[test]
    fn amplitudes_sum_to_one_and_durations_follow_the_damped_period() {
        for kind in [ShaperKind::Zv, ShaperKind::Zvd] {
            let mut s = InputShaper::new(kind, FINGER, 1.0, 1e-4);
            let mut last = 0.0;
            for _ in 0..2000 {
                last = s.step(1.0);
            }
            assert!((last - 1.0).abs() < 1e-12);
        }
        // Damped period of 12 Hz, ζ = 0.4: 1/(12·√0.84) = 90.9 ms; its half is 455 samples of 0.1 ms,
        // so a ZVD-shaped step first reaches its end at sample 2·455.
        let mut zvd = InputShaper::new(ShaperKind::Zvd, FINGER, 1.0, 1e-4);
        let samples = (0..1000).position(|_| (zvd.step(1.0) - 1.0).abs() < 1e-12).unwrap();
        assert_eq!(samples, 910);
    }
}
