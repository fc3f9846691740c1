//! The hardware backend against real kernel devices: gpio-sim lines, an SPI controller with an
//! emulated MCP3208 (spi-adc-sim) bound to spidev, and i2c-stub standing in for an ADS1x15. These
//! tests run inside the QEMU guest that `tests/kernel/run.sh` boots, whose `/init` creates the
//! devices (`softfinger_tests::kernel::devices`); they are built only with the `kernel-devices`
//! feature. Run them one at a time (`--test-threads=1`): they share the devices.

mod adcs;
#[path = "../../../daemon/tests/support/counting_allocator.rs"]
mod allocations;
mod closed_loop;
mod valves;
