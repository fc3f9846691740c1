//! Builds the running objects from a validated configuration: each finger's controller, the
//! simulated plant (the physics of `[plant]` for each finger) and the hardware hand's spec. The configuration itself is data and
//! its checks; this is where it becomes controllers and plants.

use crate::config::{Config, ControllerKind, FingerConfig, PlantConfig, ShutdownValves, SimTime};
use crate::control::asmc_eso::{AsmcEso, AsmcEsoGains};
use crate::control::diagnosis::{Diagnosis, LeakLimits};
use crate::control::fill_guard::FillGuard;
use crate::control::finger_controller::{FingerController, PressureLaw};
use crate::control::hysteresis::Hysteresis;
use crate::control::reading_check::ReadingCheck;
use crate::control::reference::{ReferenceShaper, ShaperParams};
use crate::control::valve_learning::{self, LearnedValves, LearningLimits};
use crate::control::valve_realiser::{Pacing, ValveRealiser};
use crate::hw::gpio_valves::FingerValveLines;
use crate::hw::hardware_hand::{AdcChip, AdcSpec, FingerWiring, HandSpec, SensorWiring};
use crate::interface::ValveCommand;
use crate::model::angle_map::AngleMap;
use crate::model::chamber::{Chamber, ChamberGeometry, Gas};
use crate::model::finger::FingerDynamics;
use crate::model::sensor::SensorModel;
use crate::model::valve_flow::{IsoValve, ValvePair};
use crate::sim::plant::{FingerPlant, FingerPlantParams, PlantTime, SimHand};
use crate::units::{AIR_GAS_CONSTANT, kpa_to_pa, ml_to_m3, mm_to_m, mpa_to_pa};

/// Why a configuration does not describe a hardware hand (a validated hardware configuration
/// always does).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WiringError {
    #[error("ADC {0:?}: an I2C ADC needs its address")]
    NoAddress(String),
    #[error("finger {finger}: no [finger.{table}]")]
    Unwired { finger: String, table: &'static str },
}

impl Config {
    /// What the hardware hand is opened from; an error names a finger that is not wired.
    pub fn hand_spec(&self) -> Result<HandSpec, WiringError> {
        let h = &self.hardware;
        let adcs = h
            .adcs
            .iter()
            .map(|adc| {
                let chip = match (adc.kind.mcp(), adc.kind.ads(), adc.address) {
                    (Some(chip), _, _) => AdcChip::Mcp320x { chip, speed_hz: adc.speed_hz, vref_v: adc.vref_v },
                    (None, Some(chip), Some(address)) => AdcChip::Ads1x15 { chip, address },
                    _ => return Err(WiringError::NoAddress(adc.name.clone())),
                };
                Ok(AdcSpec {
                    name: adc.name.clone(),
                    chip,
                    device: adc.device.clone(),
                    min_sweep_s: 1.0 / adc.sample_hz,
                })
            })
            .collect::<Result<_, WiringError>>()?;
        let fingers = self
            .fingers
            .iter()
            .map(|f| {
                let unwired = |table| WiringError::Unwired { finger: f.name.clone(), table };
                let v = f.valves.as_ref().ok_or_else(|| unwired("valves"))?;
                let sensor = f.sensor.as_ref().ok_or_else(|| unwired("sensor"))?;
                Ok(FingerWiring {
                    valves: FingerValveLines {
                        finger: f.name.clone(),
                        chip: v.chip.clone(),
                        k1: v.k1.clone(),
                        k2: v.k2.clone(),
                    },
                    sensor: SensorWiring {
                        adc: sensor.adc.clone(),
                        channel: sensor.channel,
                        transfer: sensor.transfer(),
                    },
                })
            })
            .collect::<Result<_, WiringError>>()?;
        Ok(HandSpec {
            shutdown: match h.shutdown {
                ShutdownValves::Vent => ValveCommand::Vent,
                ShutdownValves::Closed => ValveCommand::Hold,
            },
            zero_settle: std::time::Duration::from_secs_f64(h.zero_settle_ms * 1e-3),
            zero_samples: h.zero_samples,
            max_zero_pa: kpa_to_pa(h.max_zero_kpa),
            stuck_s: h.stuck_ms * 1e-3,
            stale_s: h.stale_ms * 1e-3,
            sampler_priority: h.sampler_priority,
            sampler_cpu: h.sampler_cpu,
            period_s: self.period_s(),
            adcs,
            fingers,
        })
    }

    /// The simulated hand of this configuration at its supply, finger i's noise seeded `first_seed + i`,
    /// its time passing as `hardware.sim_time` says.
    pub fn sim_hand(&self, first_seed: u64) -> SimHand {
        let time = match self.hardware.sim_time {
            SimTime::Lockstep => PlantTime::Lockstep { period_s: self.period_s() },
            SimTime::Wall => PlantTime::Wall,
        };
        self.sim_hand_in(first_seed, time)
    }

    /// The simulated hand of this configuration, its time passing as `time` says.
    pub fn sim_hand_in(&self, first_seed: u64, time: PlantTime) -> SimHand {
        let supply = self.supply.pressure_kpa;
        let plants = (self.fingers.iter().zip(first_seed..))
            .map(|(f, seed)| FingerPlant::new(self.plant_params(f, supply), seed))
            .collect();
        SimHand::new(plants, time)
    }

    /// The physical truth of a simulated finger at a supply pressure (kPa gauge).
    pub fn plant_params(&self, finger: &FingerConfig, supply_kpa: f64) -> FingerPlantParams {
        let plant = self.finger_plant(finger);
        let map = plant.angle_map(&finger.calibration).expect("the true angle map is validated with the configuration");
        plant.finger_params(map, supply_kpa)
    }
}

impl PlantConfig {
    /// The physical truth of one simulated finger at a supply pressure (kPa gauge); `map` is its
    /// true angle map.
    pub fn finger_params(&self, map: AngleMap, supply_kpa: f64) -> FingerPlantParams {
        let chamber_area = std::f64::consts::PI * mm_to_m(self.chamber_diameter_mm / 2.0).powi(2);
        let body_area = std::f64::consts::PI * mm_to_m(self.body_diameter_mm / 2.0).powi(2) - chamber_area;
        let geometry = ChamberGeometry {
            dead_volume: ml_to_m3(self.dead_volume_ml),
            chamber_area,
            chamber_length: mm_to_m(self.chamber_length_mm),
            body_area,
            young_modulus: mpa_to_pa(self.young_modulus_mpa),
        };
        let gas = Gas {
            polytropic_k: self.polytropic_k,
            gas_constant: AIR_GAS_CONSTANT,
            temperature_k: self.gas_temperature_k,
        };
        let valve = IsoValve { conductance: self.valve_conductance, critical_ratio: self.valve_critical_ratio };
        FingerPlantParams {
            chamber: Chamber { geometry, gas },
            valves: ValvePair {
                inlet: valve,
                outlet: valve,
                supply_pa: kpa_to_pa(supply_kpa),
                temperature_k: self.gas_temperature_k,
            },
            valve_delay_s: self.valve_delay_ms * 1e-3,
            valve_min_on_s: self.valve_min_on_ms * 1e-3,
            dynamics: FingerDynamics {
                natural_frequency: 2.0 * std::f64::consts::PI * self.finger_natural_hz,
                damping: self.finger_damping,
            },
            map,
            sensor: SensorModel {
                bits: self.sensor_bits,
                full_scale_pa: kpa_to_pa(self.sensor_full_scale_kpa),
                noise_std_pa: kpa_to_pa(self.sensor_noise_kpa),
            },
            step_s: self.step_us * 1e-6,
        }
    }
}

impl FingerConfig {
    /// The bending the controller believes of this finger (`[finger.model]`).
    pub fn dynamics(&self) -> FingerDynamics {
        FingerDynamics {
            natural_frequency: 2.0 * std::f64::consts::PI * self.model.natural_hz,
            damping: self.model.damping,
        }
    }

    /// The controller of this finger for a loop period, a law and a supply pressure (kPa gauge).
    pub fn controller(&self, period_s: f64, law: ControllerKind, supply_kpa: f64) -> FingerController {
        let m = &self.model;
        let g = &self.controller;
        let inlet = IsoValve { conductance: m.valve_conductance, critical_ratio: m.valve_critical_ratio };
        let outlet = IsoValve {
            conductance: m.vent_valve_conductance.unwrap_or(m.valve_conductance),
            critical_ratio: m.vent_valve_critical_ratio.unwrap_or(m.valve_critical_ratio),
        };
        let valves = ValvePair { inlet, outlet, supply_pa: kpa_to_pa(supply_kpa), temperature_k: m.gas_temperature_k };
        let b_hat = m.polytropic_k * AIR_GAS_CONSTANT * m.gas_temperature_k / ml_to_m3(m.volume_ml);
        let finger = self.dynamics();
        let max_pressure_pa = kpa_to_pa(self.limits.max_pressure_kpa.min(supply_kpa));
        let shaper_params = ShaperParams {
            flow_margin: g.flow_margin,
            max_pressure_pa,
            shaper: g.shaper,
            shaper_frequency_ratio: g.shaper_frequency_ratio,
            look_ahead_s: 0.5 * g.pulse_gap_ms * 1e-3,
        };
        let shaper = ReferenceShaper::new(self.angle_map(), finger, valves, b_hat, shaper_params, period_s);
        let periods = |ms: f64| (ms * 1e-3 / period_s).round() as usize;
        let (delay_periods, min_on_periods) = (periods(m.valve_delay_ms), periods(m.valve_min_on_ms) as u32);
        let prior = LearnedValves {
            delay_periods,
            gain: [1.0; 2],
            min_on_periods,
            // A minimum pulse longer than the delay is the coil's pick-up time: it delays the
            // opening (not the closing) by the difference.
            opening_lag_periods: min_on_periods.saturating_sub(delay_periods as u32),
            noise_pa: 0.0,
        };
        let pressure_law = match law {
            ControllerKind::AsmcEso => {
                let gains = AsmcEsoGains {
                    observer_bandwidth: g.observer_bandwidth_rad_s,
                    beta1: g.beta1,
                    beta2: g.beta2,
                    sliding_gain: g.sliding_gain_per_s,
                    adaptation_gain: g.adaptation_gain,
                    adaptation_leakage: g.adaptation_leakage_per_s,
                    robust_gain_max: kpa_to_pa(g.robust_gain_max_kpa_per_s),
                    hold_band_pulses: g.hold_band_pulses,
                    close_periods: g.close_periods,
                    reverse_rest_s: g.reverse_rest_ms * 1e-3,
                    noise_band_sigmas: g.noise_band_sigmas,
                    look_ahead_s: 0.5 * g.pulse_gap_ms * 1e-3,
                };
                let limits = g.learn_valves.then(|| LearningLimits {
                    max_delay_periods: valve_learning::MAX_LAG,
                    max_min_on_periods: periods(g.max_learned_min_on_ms) as u32,
                });
                PressureLaw::AsmcEso(Box::new(AsmcEso::new(gains, valves, b_hat, period_s, prior, limits)))
            }
            ControllerKind::Hysteresis => {
                PressureLaw::Hysteresis(Hysteresis { band_pa: kpa_to_pa(g.hysteresis_band_kpa) })
            }
        };
        let pacing = Pacing { openings_per_s: g.max_openings_per_s, burst: g.opening_burst };
        let realiser = ValveRealiser::new(periods(m.valve_min_on_ms) as u32, pacing, period_s);
        let d = &self.diagnosis;
        let leak_limits = LeakLimits { warn: d.leak_warn, fault: d.leak_fault };
        let diagnosis = Diagnosis::new(valves, b_hat, period_s, leak_limits);
        let limit_pa = kpa_to_pa(self.limits.max_pressure_kpa);
        let guard = FillGuard::new(valves, b_hat, limit_pa, period_s);
        let reading = ReadingCheck::new(valves, b_hat, limit_pa, period_s);
        FingerController::new(
            self.angle_map(),
            shaper,
            pressure_law,
            realiser,
            (limit_pa, period_s),
            (diagnosis, guard, reading, prior),
        )
    }
}
