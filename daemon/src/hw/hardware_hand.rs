//! The hardware backend of a hand, built from the configuration: the valve lines of every finger
//! (gpio-cdev), one sampler thread per ADC (MCP320x over spidev, ADS1x15 over i2c-dev), and the
//! start-up that makes the readings trustworthy — vent every finger, wait for the air to leave,
//! take each sensor's zero. Dropping it writes the shutdown values and stops the samplers.

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::config::{AdcConfig, Config, ShutdownValves};
use crate::hw::ads1x15_i2c::Ads1x15I2c;
use crate::hw::gpio_valves::{FingerValveLines, GpioValveBank};
use crate::hw::mcp320x_spi::Mcp320xSpi;
use crate::hw::pressure_sensor::SensorChannel;
use crate::hw::sampler::{AdcDevice, SampleSlot, SampledChannel, SampledPressures, Sampler};
use crate::interface::ValveCommand;
use crate::interface::{Backend, HardwareError, PressureInputs, ValveBank};
use crate::units::kpa_to_pa;

/// Valves, sensors and their samplers (dropped in this order).
pub struct HardwareHand {
    valves: GpioValveBank,
    pressures: SampledPressures,
    _samplers: Vec<Sampler>,
}

fn open_adc(adc: &AdcConfig, channels: &[u8]) -> Result<Box<dyn AdcDevice>, String> {
    let at = format!("ADC {:?}", adc.name);
    if let Some(mcp) = adc.kind.mcp() {
        let device =
            Mcp320xSpi::open(&adc.device, mcp, adc.speed_hz, adc.vref_v, channels).map_err(|e| format!("{at}: {e}"))?;
        return Ok(Box::new(device));
    }
    let ads = adc.kind.ads().ok_or_else(|| format!("{at}: not an SPI or I2C ADC"))?;
    let address = adc.address.ok_or_else(|| format!("{at}: no I2C address"))?;
    let device = Ads1x15I2c::open(&adc.device, address, ads, channels).map_err(|e| format!("{at}: {e}"))?;
    Ok(Box::new(device))
}

impl HardwareHand {
    /// Opens the hand of a validated hardware configuration; errors name the finger and device.
    pub fn open(config: &Config) -> Result<Self, String> {
        let h = &config.hardware;
        let shutdown = match h.shutdown {
            ShutdownValves::Vent => ValveCommand::Vent,
            ShutdownValves::Closed => ValveCommand::Hold,
        };
        let lines = config
            .fingers
            .iter()
            .map(|f| {
                let v = f.valves.as_ref().ok_or_else(|| format!("finger {}: no [finger.valves]", f.name))?;
                Ok(FingerValveLines {
                    finger: f.name.clone(),
                    chip: v.chip.clone(),
                    k1: v.k1.clone(),
                    k2: v.k2.clone(),
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        let mut valves = GpioValveBank::open(&lines, shutdown, "fingerd")?;
        let n = config.fingers.len();
        valves.write(&vec![ValveCommand::Vent; n]).map_err(|e| format!("venting every finger at start: {e}"))?;
        std::thread::sleep(Duration::from_secs_f64(h.zero_settle_ms * 1e-3));

        let slots: Arc<[SampleSlot]> = (0..n).map(|_| SampleSlot::default()).collect();
        let mut samplers = Vec::new();
        let mut longest_zero_s: f64 = 0.0;
        for adc in &h.adcs {
            let fingers: Vec<usize> =
                (0..n).filter(|&i| config.fingers[i].sensor.as_ref().is_some_and(|s| s.adc == adc.name)).collect();
            if fingers.is_empty() {
                continue;
            }
            let sensors: Vec<_> =
                fingers.iter().map(|&i| config.fingers[i].sensor.as_ref().expect("filtered")).collect();
            let channels: Vec<u8> = sensors.iter().map(|s| s.channel).collect();
            let device = open_adc(adc, &channels)?;
            let sweep_s = adc.sweep_s(channels.len());
            longest_zero_s = longest_zero_s.max(sweep_s * f64::from(h.zero_samples));
            let stuck_after = (h.stuck_ms * 1e-3 / sweep_s).ceil().max(2.0) as u32;
            let sampled = fingers
                .iter()
                .zip(&sensors)
                .map(|(&slot, sensor)| SampledChannel {
                    slot,
                    sensor: SensorChannel::new(
                        sensor.transfer(),
                        h.zero_samples,
                        kpa_to_pa(h.max_zero_kpa),
                        stuck_after,
                    ),
                })
                .collect();
            let min_sweep_ns = (1e9 / adc.sample_hz) as u64;
            samplers.push(Sampler::spawn(
                adc.name.clone(),
                device,
                sampled,
                Arc::clone(&slots),
                min_sweep_ns,
                (h.sampler_priority, h.sampler_cpu),
            )?);
        }
        let period_ms = 1e3 / config.control_loop.rate_hz;
        let stale_after_reads = (h.stale_ms / period_ms).ceil().max(1.0) as u32;
        let pressures = SampledPressures::new(slots, stale_after_reads);

        let deadline = Instant::now() + Duration::from_secs_f64(2.0 + 3.0 * longest_zero_s);
        while !pressures.waiting().is_empty() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
        }
        let waiting: Vec<&str> = pressures.waiting().iter().map(|&i| config.fingers[i].name.as_str()).collect();
        if !waiting.is_empty() {
            return Err(format!("no pressure reading from finger(s) {waiting:?} at start: is the ADC converting?"));
        }
        Ok(Self { valves, pressures, _samplers: samplers })
    }
}

impl ValveBank for HardwareHand {
    fn write(&mut self, commands: &[ValveCommand]) -> Result<(), HardwareError> {
        self.valves.write(commands)
    }
}

impl PressureInputs for HardwareHand {
    fn read(&mut self, gauge_pa: &mut [f64]) -> Result<(), HardwareError> {
        self.pressures.read(gauge_pa)
    }

    fn faults(&self, finger: usize) -> u32 {
        self.pressures.faults(finger)
    }
}

impl Backend for HardwareHand {
    fn emergency_stop(&self) -> Arc<dyn crate::interface::EmergencyStop> {
        Arc::new(self.valves.emergency_stop())
    }
}
