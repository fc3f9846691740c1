//! The hardware part of a configuration: which backend runs the hand, the ADCs, and each finger's
//! valve lines and pressure sensor, with the checks that need no device (so `check-config` passes on
//! any machine): every finger wired, no line or channel used twice, channels that exist, sensor
//! voltages that the ADC can read.

use serde::Deserialize;

use super::validate::positive;
use super::{Config, FingerConfig};
use crate::hw::adc::{Ads1x15, Mcp320x};
use crate::hw::gpio_valves::LineId;
use crate::hw::pressure_sensor::Transfer;
use crate::units::kpa_to_pa;

type Failure = (String, String);

/// The shortest `stuck_ms`, ms.
const MIN_STUCK_MS: f64 = 50.0;
/// The widest pressure sensor range, kPa gauge (10 MPa: far beyond any soft finger).
const MAX_SENSOR_RANGE_KPA: f64 = 10_000.0;

/// A chip as `gpiochipN` whether written so or as `/dev/gpiochipN` (a label stays itself: only the
/// device tells which chip it names, and the backend refuses a line taken twice once it knows).
fn same_chip(chip: &str) -> &str {
    chip.strip_prefix("/dev/").unwrap_or(chip)
}

/// What runs the hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// The plant-in-the-loop simulation of `[plant]`.
    #[default]
    Sim,
    /// Valves on GPIO lines (gpio-cdev) and sensors on SPI/I2C ADCs.
    Hardware,
}

/// How the simulated backend's time passes (`sim_time`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SimTime {
    /// One loop period per cycle, however late the loop wakes: the plant's physics are the
    /// same on a busy host as on an idle one.
    #[default]
    Lockstep,
    /// The time the loop measured between its cycles: a late wake-up lets the plant run on with
    /// the valves as they were, as a real finger would.
    Wall,
}

/// What the valve lines are set to at start and at shutdown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ShutdownValves {
    /// K1 off, K2 on: the finger vents.
    #[default]
    Vent,
    /// Both off.
    Closed,
}

#[derive(Debug, Clone, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HardwareConfig {
    pub backend: BackendKind,
    /// How the simulated plant's time passes (the simulated backend only).
    pub sim_time: SimTime,
    pub shutdown: ShutdownValves,
    /// At stop, vent this long before releasing the lines.
    pub shutdown_vent_ms: f64,
    /// Vent this long at start before taking the zero.
    pub zero_settle_ms: f64,
    /// Conversions averaged into each sensor's zero.
    pub zero_samples: u32,
    /// A zero further than this from 0 is a fault.
    pub max_zero_kpa: f64,
    /// The same conversion for this long is a stuck sensor.
    pub stuck_ms: f64,
    /// No new conversion for this long is a stale sensor.
    pub stale_ms: f64,
    /// SCHED_FIFO priority of the sampler threads (below the loop's).
    pub sampler_priority: u8,
    /// A CPU to pin the sampler threads to.
    pub sampler_cpu: Option<usize>,
    #[serde(rename = "adc")]
    pub adcs: Vec<AdcConfig>,
}

impl Default for HardwareConfig {
    fn default() -> Self {
        Self {
            backend: BackendKind::Sim,
            sim_time: SimTime::Lockstep,
            shutdown: ShutdownValves::Vent,
            shutdown_vent_ms: 500.0,
            zero_settle_ms: 500.0,
            zero_samples: 64,
            max_zero_kpa: 20.0,
            stuck_ms: 1000.0,
            stale_ms: 20.0,
            sampler_priority: 70,
            sampler_cpu: None,
            adcs: Vec::new(),
        }
    }
}

/// A pressure ADC.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AdcKind {
    Mcp3204,
    Mcp3208,
    Ads1015,
    Ads1115,
}

impl AdcKind {
    pub fn channels(self) -> u8 {
        match self {
            Self::Mcp3204 => 4,
            Self::Mcp3208 => 8,
            Self::Ads1015 | Self::Ads1115 => 4,
        }
    }

    pub fn is_spi(self) -> bool {
        matches!(self, Self::Mcp3204 | Self::Mcp3208)
    }

    pub fn mcp(self) -> Option<Mcp320x> {
        match self {
            Self::Mcp3204 => Some(Mcp320x::Mcp3204),
            Self::Mcp3208 => Some(Mcp320x::Mcp3208),
            _ => None,
        }
    }

    pub fn ads(self) -> Option<Ads1x15> {
        match self {
            Self::Ads1015 => Some(Ads1x15::Ads1015),
            Self::Ads1115 => Some(Ads1x15::Ads1115),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AdcConfig {
    /// What fingers' `sensor.adc` call it.
    pub name: String,
    pub kind: AdcKind,
    /// `/dev/spidevB.C` (MCP320x) or `/dev/i2c-N` (ADS1x15).
    pub device: String,
    /// I2C address (ADS1x15: 0x48–0x4b).
    pub address: Option<u16>,
    /// SPI clock (MCP320x), Hz.
    #[serde(default = "default_speed_hz")]
    pub speed_hz: u32,
    /// Reference voltage (MCP320x), V.
    #[serde(default = "default_vref_v")]
    pub vref_v: f64,
    /// Sweeps over the ADC's channels per second, at most (the ADS1x15 is slower on its own).
    #[serde(default = "default_sample_hz")]
    pub sample_hz: f64,
}

fn default_speed_hz() -> u32 {
    1_000_000
}
fn default_vref_v() -> f64 {
    3.3
}
fn default_sample_hz() -> f64 {
    5000.0
}

impl AdcConfig {
    /// The highest voltage the ADC reads.
    pub fn full_scale_v(&self) -> f64 {
        if self.kind.is_spi() { self.vref_v } else { 4.096 }
    }

    /// The shortest time one sweep over `channels` channels takes, s.
    pub fn sweep_s(&self, channels: usize) -> f64 {
        crate::hw::adc::shortest_sweep_s(1.0 / self.sample_hz, self.kind.ads(), channels)
    }
}

/// A finger's valve lines.
#[derive(Debug, Clone, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ValvesConfig {
    /// `/dev/gpiochipN`, `gpiochipN` or the chip's label; K1 and K2 on the same chip.
    pub chip: String,
    /// The fill valve's line: its offset, or its name.
    pub k1: LineId,
    /// The vent valve's line.
    pub k2: LineId,
}

/// A finger's pressure sensor.
#[derive(Debug, Clone, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    pub adc: String,
    pub channel: u8,
    pub volts_at_zero: f64,
    pub volts_at_full: f64,
    pub range_kpa: f64,
    /// ADC volts per sensor volt.
    pub divider: f64,
    pub tolerance_v: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            adc: String::new(),
            channel: 0,
            volts_at_zero: 0.5,
            volts_at_full: 4.5,
            range_kpa: 1000.0,
            divider: 1.0,
            tolerance_v: 0.2,
        }
    }
}

impl SensorConfig {
    pub fn transfer(&self) -> Transfer {
        Transfer {
            volts_at_zero: self.volts_at_zero,
            volts_at_full: self.volts_at_full,
            range_pa: kpa_to_pa(self.range_kpa),
            divider: self.divider,
            tolerance_v: self.tolerance_v,
        }
    }
}

impl Config {
    /// The ADC of that name.
    pub fn adc(&self, name: &str) -> Option<&AdcConfig> {
        self.hardware.adcs.iter().find(|a| a.name == name)
    }

    pub(super) fn validate_hardware(&self) -> Result<(), Failure> {
        let h = &self.hardware;
        for (key, value, low) in [
            ("shutdown_vent_ms", h.shutdown_vent_ms, 0.0),
            ("zero_settle_ms", h.zero_settle_ms, 0.0),
            ("max_zero_kpa", h.max_zero_kpa, 0.0),
            // A sensor at rest repeats its conversion for a while: shorter than this, every held
            // pressure would read as stuck.
            ("stuck_ms", h.stuck_ms, MIN_STUCK_MS),
            ("stale_ms", h.stale_ms, 0.0),
        ] {
            if !(value.is_finite() && (low..=60_000.0).contains(&value)) {
                return Err((format!("hardware.{key}"), format!("must lie in [{low}, 60000], got {value:?}")));
            }
        }
        if !(1..=100_000).contains(&h.zero_samples) {
            return Err(("hardware.zero_samples".into(), format!("must lie in [1, 100000], got {}", h.zero_samples)));
        }
        if !(1..=99).contains(&h.sampler_priority) {
            return Err((
                "hardware.sampler_priority".into(),
                format!("must lie in [1, 99], got {}", h.sampler_priority),
            ));
        }
        if let Some(cpu) = h.sampler_cpu
            && cpu >= 1024
        {
            return Err(("hardware.sampler_cpu".into(), format!("must be a CPU number below 1024, got {cpu}")));
        }
        for (i, adc) in h.adcs.iter().enumerate() {
            let at = format!("hardware.adc[{i}]");
            if let Some(j) = h.adcs[..i].iter().position(|a| a.name == adc.name) {
                return Err((format!("{at}.name"), format!("{:?} is already the name of hardware.adc[{j}]", adc.name)));
            }
            if adc.device.is_empty() {
                return Err((format!("{at}.device"), "must name a device (/dev/spidevB.C or /dev/i2c-N)".into()));
            }
            if let Some(j) = h.adcs[..i].iter().position(|a| a.device == adc.device && a.address == adc.address) {
                return Err((
                    format!("{at}.device"),
                    format!("{} is already hardware.adc[{j}]'s: one ADC per device (and I2C address)", adc.device),
                ));
            }
            if adc.kind.is_spi() {
                if adc.address.is_some() {
                    return Err((format!("{at}.address"), format!("{:?} is an SPI ADC: it has no address", adc.kind)));
                }
                if !(10_000..=2_000_000).contains(&adc.speed_hz) {
                    return Err((
                        format!("{at}.speed_hz"),
                        format!("must lie in [10000, 2000000] (the MCP320x's limit at 5 V), got {}", adc.speed_hz),
                    ));
                }
                if !(adc.vref_v.is_finite() && (0.25..=5.5).contains(&adc.vref_v)) {
                    return Err((format!("{at}.vref_v"), format!("must lie in [0.25, 5.5], got {:?}", adc.vref_v)));
                }
            } else {
                match adc.address {
                    Some(0x48..=0x4b) => {}
                    Some(address) => {
                        return Err((
                            format!("{at}.address"),
                            format!("an ADS1x15 answers at 0x48–0x4b, got {address:#04x}"),
                        ));
                    }
                    None => return Err((format!("{at}.address"), "an I2C ADC needs its address (0x48–0x4b)".into())),
                }
            }
            if !(adc.sample_hz.is_finite() && (1.0..=100_000.0).contains(&adc.sample_hz)) {
                return Err((format!("{at}.sample_hz"), format!("must lie in [1, 100000], got {:?}", adc.sample_hz)));
            }
        }
        if h.backend == BackendKind::Sim {
            return Ok(());
        }
        for (i, finger) in self.fingers.iter().enumerate() {
            self.validate_finger_wiring(i, finger)?;
        }
        Ok(())
    }

    fn validate_finger_wiring(&self, i: usize, finger: &FingerConfig) -> Result<(), Failure> {
        let at = format!("finger[{i}]");
        let Some(valves) = &finger.valves else {
            return Err((at, "the hardware backend needs [finger.valves] (chip, k1, k2) for every finger".into()));
        };
        if valves.chip.is_empty() {
            return Err((format!("{at}.valves.chip"), "must name a GPIO chip".into()));
        }
        for (name, line) in [("k1", &valves.k1), ("k2", &valves.k2)] {
            if *line == LineId::Name(String::new()) {
                return Err((format!("{at}.valves.{name}"), "a line's name must not be empty".into()));
            }
        }
        if valves.k1 == valves.k2 {
            return Err((format!("{at}.valves.k2"), format!("is K1's {} too", valves.k1)));
        }
        for (j, other) in self.fingers[..i].iter().enumerate() {
            let Some(theirs) = &other.valves else { continue };
            if same_chip(&theirs.chip) != same_chip(&valves.chip) {
                continue;
            }
            for (name, line) in [("k1", &valves.k1), ("k2", &valves.k2)] {
                if *line == theirs.k1 || *line == theirs.k2 {
                    return Err((format!("{at}.valves.{name}"), format!("{line} of {} is finger[{j}]'s", valves.chip)));
                }
            }
        }
        let Some(sensor) = &finger.sensor else {
            return Err((at, "the hardware backend needs [finger.sensor] (adc, channel, ...) for every finger".into()));
        };
        let Some(adc) = self.adc(&sensor.adc) else {
            let names: Vec<&str> = self.hardware.adcs.iter().map(|a| a.name.as_str()).collect();
            return Err((
                format!("{at}.sensor.adc"),
                format!("no [[hardware.adc]] named {:?}; there are {names:?}", sensor.adc),
            ));
        };
        if sensor.channel >= adc.kind.channels() {
            return Err((
                format!("{at}.sensor.channel"),
                format!("{:?} has channels 0–{}, got {}", adc.kind, adc.kind.channels() - 1, sensor.channel),
            ));
        }
        for (j, other) in self.fingers[..i].iter().enumerate() {
            if let Some(theirs) = &other.sensor
                && theirs.adc == sensor.adc
                && theirs.channel == sensor.channel
            {
                return Err((
                    format!("{at}.sensor.channel"),
                    format!("channel {} of {} is finger[{j}]'s", sensor.channel, sensor.adc),
                ));
            }
        }
        positive(format!("{at}.sensor.range_kpa"), sensor.range_kpa)?;
        if sensor.range_kpa > MAX_SENSOR_RANGE_KPA {
            return Err((
                format!("{at}.sensor.range_kpa"),
                format!("must be at most {MAX_SENSOR_RANGE_KPA} kPa, got {:?}", sensor.range_kpa),
            ));
        }
        if sensor.range_kpa < finger.limits.max_pressure_kpa {
            return Err((
                format!("{at}.sensor.range_kpa"),
                format!(
                    "{} kPa is below limits.max_pressure_kpa ({} kPa)",
                    sensor.range_kpa, finger.limits.max_pressure_kpa
                ),
            ));
        }
        if !(sensor.divider.is_finite() && sensor.divider > 0.0 && sensor.divider <= 1.0) {
            return Err((format!("{at}.sensor.divider"), format!("must lie in (0, 1], got {:?}", sensor.divider)));
        }
        if !(sensor.tolerance_v.is_finite() && sensor.tolerance_v >= 0.0) {
            return Err((format!("{at}.sensor.tolerance_v"), format!("must be ≥ 0, got {:?}", sensor.tolerance_v)));
        }
        if !(sensor.volts_at_zero.is_finite()
            && sensor.volts_at_full.is_finite()
            && sensor.volts_at_zero - sensor.tolerance_v >= 0.0
            && sensor.volts_at_full > sensor.volts_at_zero)
        {
            return Err((
                format!("{at}.sensor.volts_at_full"),
                format!(
                    "the output band must satisfy 0 ≤ volts_at_zero − tolerance_v < volts_at_full, got {:?} and {:?} ± {:?}",
                    sensor.volts_at_zero, sensor.volts_at_full, sensor.tolerance_v
                ),
            ));
        }
        let top_v = (sensor.volts_at_full + sensor.tolerance_v) * sensor.divider;
        if top_v >= adc.full_scale_v() {
            return Err((
                format!("{at}.sensor.divider"),
                format!(
                    "({} + {}) V × {} = {top_v:.3} V reaches the full scale of {} ({} V): a short could not be told from full pressure",
                    sensor.volts_at_full,
                    sensor.tolerance_v,
                    sensor.divider,
                    sensor.adc,
                    adc.full_scale_v()
                ),
            ));
        }
        let sensors_on_adc =
            self.fingers.iter().filter(|f| f.sensor.as_ref().is_some_and(|s| s.adc == sensor.adc)).count();
        let sweep_ms = adc.sweep_s(sensors_on_adc) * 1e3;
        if self.hardware.stale_ms < 3.0 * sweep_ms {
            return Err((
                "hardware.stale_ms".into(),
                format!(
                    "{} ms is under three sweeps of {} ({sensors_on_adc} channel(s), {sweep_ms:.2} ms each)",
                    self.hardware.stale_ms, sensor.adc
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{BackendKind, Config};

    const RPI_HAND: &str = include_str!("../../../config/rpi-hand.toml");

    /// The error of rpi-hand.toml with `from` replaced by `to` (the first occurrence).
    fn error_with(from: &str, to: &str) -> String {
        assert!(RPI_HAND.contains(from), "{from:?} is not in rpi-hand.toml");
        let text = RPI_HAND.replacen(from, to, 1);
        Config::parse(&text, "rpi-hand.toml").err().map(|e| e.to_string()).unwrap_or_default()
    }

    #[test]
    fn rpi_hand_is_valid_and_wired() {
        let config = Config::parse(RPI_HAND, "rpi-hand.toml").unwrap();
        assert_eq!(config.hardware.backend, BackendKind::Hardware);
        assert_eq!(config.fingers.len(), 5);
        assert!(config.fingers.iter().all(|f| f.valves.is_some() && f.sensor.is_some()));
    }

    #[test]
    fn wiring_mistakes_name_their_key() {
        let cases = [
            ("k2 = 6\n", "k2 = 5\n", "finger[0].valves.k2", "is K1's line 5"),
            ("k1 = 12\n", "k1 = 6\n", "finger[1].valves.k1", "finger[0]'s"),
            ("channel = 1\n", "channel = 0\n", "finger[1].sensor.channel", "channel 0 of mcp is finger[0]'s"),
            ("channel = 4\n", "channel = 8\n", "finger[4].sensor.channel", "channels 0–7"),
            (
                "adc = \"mcp\"\nchannel = 2",
                "adc = \"spi7\"\nchannel = 2",
                "finger[2].sensor.adc",
                "no [[hardware.adc]] named \"spi7\"",
            ),
            ("divider = 0.667\n", "divider = 0.8\n", "finger[0].sensor.divider", "full scale"),
            (
                "channel = 0\n",
                "channel = 0\nrange_kpa = 200.0\n",
                "finger[0].sensor.range_kpa",
                "below limits.max_pressure_kpa",
            ),
            ("speed_hz = 1000000\n", "speed_hz = 5000000\n", "hardware.adc[0].speed_hz", "2000000"),
            ("kind = \"mcp3208\"\n", "kind = \"ads1115\"\n", "hardware.adc[0].address", "needs its address"),
            ("stale_ms = 20.0\n", "stale_ms = 0.1\n", "hardware.stale_ms", "three sweeps"),
            ("kind = \"mcp3208\"\n", "kind = \"mcp9999\"\n", "kind", "unknown variant"),
        ];
        for (from, to, key, message) in cases {
            let error = error_with(from, to);
            assert!(error.contains(key) && error.contains(message), "{from:?} → {to:?}: {error:?}");
        }
        let unwired = RPI_HAND.replacen("[finger.valves]\nchip = \"gpiochip0\"\nk1 = 5\nk2 = 6\n", "", 1);
        let error = Config::parse(&unwired, "x.toml").unwrap_err().to_string();
        assert!(error.contains("finger[0]") && error.contains("[finger.valves]"), "{error}");
        // Lines by name.
        let named = RPI_HAND.replacen("k1 = 5\n", "k1 = \"GPIO5\"\n", 1);
        let config = Config::parse(&named, "x.toml").unwrap();
        let valves = config.fingers[0].valves.as_ref().unwrap();
        assert_eq!(valves.k1, crate::hw::gpio_valves::LineId::Name("GPIO5".into()));
        // The simulated backend does not need wiring.
        let simulated = unwired.replacen("backend = \"hardware\"", "backend = \"sim\"", 1);
        assert!(Config::parse(&simulated, "x.toml").is_ok());
    }
}
