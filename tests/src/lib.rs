//! The integration tests of softfinger live in `tests/`; this library holds what the kernel-device
//! tests share with their helper programs (feature `kernel-devices`: they run in the QEMU guest of
//! `tests/kernel/run.sh`).

#[cfg(feature = "kernel-devices")]
pub mod kernel;
