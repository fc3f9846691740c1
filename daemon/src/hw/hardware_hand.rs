//! The hardware backend of a hand, built from the configuration: the valve lines of every finger
//! (gpio-cdev), one sampler thread per ADC (MCP320x over spidev, ADS1x15 over i2c-dev), and the
//! start-up that makes the readings trustworthy — vent every finger, wait for the air to leave,
//! take each sensor's zero. Dropping it writes the shutdown values and stops the samplers.

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::hw::adc::{Ads1x15, Mcp320x, shortest_sweep_s};
use crate::hw::ads1x15_i2c::Ads1x15I2c;
use crate::hw::error::HwError;
use crate::hw::gpio_valves::{FingerValveLines, GpioValveBank};
use crate::hw::mcp320x_spi::Mcp320xSpi;
use crate::hw::pressure_sensor::{SensorChannel, Transfer};
use crate::hw::sampler::{AdcDevice, SampleSlot, SampledChannel, SampledPressures, Sampler};
use crate::interface::{Backend, CycleTime, HardwareError, PressureInputs, ValveBank, ValveCommand};
use crate::rt::truth::Truth;

/// What a hardware hand is opened from, in the drivers' own terms (the configuration builds it).
#[derive(Debug, Clone, PartialEq)]
pub struct HandSpec {
    /// What the valve lines are set to when requested and when the hand is dropped.
    pub shutdown: ValveCommand,
    /// How long every finger vents at start before the sensors' zeros are taken.
    pub zero_settle: Duration,
    /// Conversions averaged into each sensor's zero.
    pub zero_samples: u32,
    /// A zero further than this from 0 is a fault, Pa.
    pub max_zero_pa: f64,
    /// The very same conversion for this long is a stuck sensor, s.
    pub stuck_s: f64,
    /// No new conversion for this long is a stale sensor, s.
    pub stale_s: f64,
    /// SCHED_FIFO priority and CPU of the sampler threads.
    pub sampler_priority: u8,
    pub sampler_cpu: Option<usize>,
    /// The loop's period, s (the sensors count staleness in reads).
    pub period_s: f64,
    pub adcs: Vec<AdcSpec>,
    /// One per finger, in the loop's order.
    pub fingers: Vec<FingerWiring>,
}

/// One pressure ADC.
#[derive(Debug, Clone, PartialEq)]
pub struct AdcSpec {
    /// What fingers' sensors call it.
    pub name: String,
    pub chip: AdcChip,
    /// `/dev/spidevB.C` or `/dev/i2c-N`.
    pub device: String,
    /// The shortest time between the starts of two sweeps, s.
    pub min_sweep_s: f64,
}

/// Which converter, and what its driver needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AdcChip {
    Mcp320x { chip: Mcp320x, speed_hz: u32, vref_v: f64 },
    Ads1x15 { chip: Ads1x15, address: u16 },
}

impl AdcSpec {
    /// The shortest time one sweep over `channels` channels takes, s: the pacing, or an ADS1x15's
    /// own conversions (its multiplexer costs one per channel).
    pub fn sweep_s(&self, channels: usize) -> f64 {
        let ads = match self.chip {
            AdcChip::Ads1x15 { chip, .. } => Some(chip),
            AdcChip::Mcp320x { .. } => None,
        };
        shortest_sweep_s(self.min_sweep_s, ads, channels)
    }
}

/// A finger's valve lines and pressure sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct FingerWiring {
    pub valves: FingerValveLines,
    pub sensor: SensorWiring,
}

/// Where a finger's pressure sensor is read, and how its volts become pressure.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorWiring {
    /// The ADC's name (`AdcSpec::name`).
    pub adc: String,
    pub channel: u8,
    pub transfer: Transfer,
}

/// Valves, sensors and their samplers (dropped in this order).
pub struct HardwareHand {
    valves: GpioValveBank,
    pressures: SampledPressures,
    _samplers: Vec<Sampler>,
    fingers: usize,
}

fn open_adc(adc: &AdcSpec, channels: &[u8]) -> Result<Box<dyn AdcDevice>, HwError> {
    let opened: Result<Box<dyn AdcDevice>, HwError> = match adc.chip {
        AdcChip::Mcp320x { chip, speed_hz, vref_v } => {
            Mcp320xSpi::open(&adc.device, chip, speed_hz, vref_v, channels).map(|d| Box::new(d) as _)
        }
        AdcChip::Ads1x15 { chip, address } => {
            Ads1x15I2c::open(&adc.device, address, chip, channels).map(|d| Box::new(d) as _)
        }
    };
    opened.map_err(|e| e.of_adc(&adc.name))
}

/// A hand whose lines are requested (at their shutdown values) and whose ADCs are open and
/// checked, not yet sampling: `configure`'s result, to be activated.
pub struct ConfiguredHand {
    spec: HandSpec,
    valves: GpioValveBank,
    /// Each ADC with a finger on it: its spec's index, the fingers it reads, its open device.
    adcs: Vec<(usize, Vec<usize>, Box<dyn AdcDevice>)>,
}

impl HardwareHand {
    /// Configures, then activates (the whole start of a hand).
    pub fn open(spec: &HandSpec) -> Result<Self, HwError> {
        Self::configure(spec)?.activate()
    }

    /// The first step of the lifecycle: requests every valve line at its shutdown value and opens
    /// every ADC a finger reads, checking the wiring the kernel can check (missing or busy lines,
    /// absent devices). Nothing moves air yet. Errors name the finger and the device.
    pub fn configure(spec: &HandSpec) -> Result<ConfiguredHand, HwError> {
        let lines: Vec<FingerValveLines> = spec.fingers.iter().map(|f| f.valves.clone()).collect();
        let valves = GpioValveBank::open(&lines, spec.shutdown, "fingerd")?;
        let n = spec.fingers.len();
        let mut adcs = Vec::new();
        for (index, adc) in spec.adcs.iter().enumerate() {
            let fingers: Vec<usize> = (0..n).filter(|&i| spec.fingers[i].sensor.adc == adc.name).collect();
            if fingers.is_empty() {
                continue;
            }
            let channels: Vec<u8> = fingers.iter().map(|&i| spec.fingers[i].sensor.channel).collect();
            adcs.push((index, fingers, open_adc(adc, &channels)?));
        }
        Ok(ConfiguredHand { spec: spec.clone(), valves, adcs })
    }
}

impl ConfiguredHand {
    /// The second step: vents every finger, waits for the air to leave, starts one sampler per ADC
    /// and waits for every sensor's zero. A sensor that gives no reading is an error naming its
    /// finger; a bad zero is a fault the finger keeps (its readings are invalid).
    pub fn activate(self) -> Result<HardwareHand, HwError> {
        let ConfiguredHand { spec, mut valves, adcs } = self;
        let n = spec.fingers.len();
        valves.write(&vec![ValveCommand::Vent; n]).map_err(HwError::VentAtStart)?;
        std::thread::sleep(spec.zero_settle);

        let slots: Arc<[SampleSlot]> = (0..n).map(|_| SampleSlot::default()).collect();
        let mut samplers = Vec::new();
        let mut longest_zero_s: f64 = 0.0;
        for (index, fingers, device) in adcs {
            let adc = &spec.adcs[index];
            let sweep_s = adc.sweep_s(fingers.len());
            longest_zero_s = longest_zero_s.max(sweep_s * f64::from(spec.zero_samples));
            let stuck_after = (spec.stuck_s / sweep_s).ceil().max(2.0) as u32;
            let sampled = fingers
                .iter()
                .map(|&slot| SampledChannel {
                    slot,
                    sensor: SensorChannel::new(
                        spec.fingers[slot].sensor.transfer,
                        spec.zero_samples,
                        spec.max_zero_pa,
                        stuck_after,
                    ),
                })
                .collect();
            samplers.push(Sampler::spawn(
                adc.name.clone(),
                device,
                sampled,
                Arc::clone(&slots),
                (adc.min_sweep_s * 1e9) as u64,
                (spec.sampler_priority, spec.sampler_cpu),
            )?);
        }
        let stale_after_reads = (spec.stale_s / spec.period_s).ceil().max(1.0) as u32;
        let pressures = SampledPressures::new(slots, stale_after_reads);

        let deadline = Instant::now() + Duration::from_secs_f64(2.0 + 3.0 * longest_zero_s);
        while !pressures.waiting().is_empty() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
        }
        let waiting: Vec<String> = pressures.waiting().iter().map(|&i| spec.fingers[i].valves.finger.clone()).collect();
        if !waiting.is_empty() {
            return Err(HwError::NoReading(waiting));
        }
        Ok(HardwareHand { valves, pressures, _samplers: samplers, fingers: n })
    }
}

impl ValveBank for HardwareHand {
    fn write(&mut self, commands: &[ValveCommand]) -> Result<(), HardwareError> {
        self.valves.write(commands)
    }
}

impl PressureInputs for HardwareHand {
    fn read(&mut self, time: &CycleTime, gauge_pa: &mut [f64]) -> Result<(), HardwareError> {
        self.pressures.read(time, gauge_pa)
    }

    fn faults(&self, finger: usize) -> softfinger_shared::Faults {
        self.pressures.faults(finger)
    }
}

/// A real hand knows no truth beyond its readings.
impl Truth for HardwareHand {}

impl Backend for HardwareHand {
    fn emergency_stop(&self) -> Arc<dyn crate::interface::EmergencyStop> {
        Arc::new(self.valves.emergency_stop())
    }

    /// The last step: every finger vents for `vent`, then the hand is dropped, which writes the
    /// shutdown values (kept until the process exits) and stops the samplers.
    fn deactivate(mut self, vent: Duration) {
        let n = self.fingers;
        // Nothing more can be done if this fails: the drop writes the shutdown values anyway.
        let _ = self.valves.write(&vec![ValveCommand::Vent; n]);
        std::thread::sleep(vent);
    }
}
