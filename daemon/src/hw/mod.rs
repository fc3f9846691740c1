//! The Raspberry Pi's hardware backend: the gpio-cdev valve bank, the pressure ADCs (MCP320x over
//! spidev, ADS1x15 over i2c-dev) with their sampler threads and sensor channels, and the hand that
//! puts them together behind the traits of `crate::interface`.

pub mod adc;
pub mod ads1x15_i2c;
pub mod error;
pub mod gpio_valves;
pub mod hardware_hand;
pub mod mcp320x_spi;
pub mod pressure_sensor;
pub mod sampler;
