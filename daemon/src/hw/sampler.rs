//! The pressure samplers: one thread per ADC converts its channels as fast as the converter (or
//! the configured rate) allows, runs each through its sensor channel (transfer, zero, faults) and
//! publishes the newest gauge pressure in a wait-free slot per finger. The loop thread never touches
//! a bus for pressure: it reads the slots (`SampledPressures`), so a slow or hung ADC costs it
//! nothing; a slot that stops advancing is a fault of its own (stale).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;

use softfinger_shared::{Faults, fault};

use crate::hw::error::HwError;
use crate::hw::pressure_sensor::{SensorChannel, SensorFault};
use crate::interface::{CycleTime, HardwareError, PressureInputs};
use crate::rt::clock::{Clock, MonotonicClock};
use crate::rt::thread::{RealTimeSettings, make_real_time};

/// An ADC as its sampler sees it.
pub trait AdcDevice: Send {
    /// The channels one sweep converts, in order.
    fn channels(&self) -> &[u8];
    /// Converts every channel once: `volts[k]` for `channels()[k]`, at the ADC's input.
    fn sweep(&mut self, volts: &mut [f64]) -> std::io::Result<()>;
}

/// The newest reading of one finger's sensor. The pressure and its fault bits travel in one
/// atomic word, so that a reader never pairs a pressure with another reading's faults: the
/// pressure as an f32 (0.06 Pa steps at 1 MPa, far below any ADC's), the faults beside it.
#[derive(Debug, Default)]
pub struct SampleSlot {
    reading: AtomicU64,
    /// Readings published so far (0: none yet, still zeroing).
    sequence: AtomicU64,
}

impl SampleSlot {
    fn publish(&self, pressure_pa: f64, faults: u32) {
        let word = (u64::from((pressure_pa as f32).to_bits()) << 32) | u64::from(faults);
        self.reading.store(word, Ordering::Relaxed);
        self.sequence.fetch_add(1, Ordering::Release);
    }

    /// (sequence, gauge Pa, fault bits) of the newest reading; the pressure and the faults are
    /// always of one reading (the sequence may lag it by one publish).
    pub fn load(&self) -> (u64, f64, u32) {
        let sequence = self.sequence.load(Ordering::Acquire);
        let word = self.reading.load(Ordering::Relaxed);
        (sequence, f64::from(f32::from_bits((word >> 32) as u32)), word as u32)
    }
}

/// One channel of a sampler: which finger's slot it feeds, and its sensor.
pub struct SampledChannel {
    pub slot: usize,
    pub sensor: SensorChannel,
}

/// A sampler thread; dropping it stops and joins the thread.
pub struct Sampler {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Sampler {
    /// Starts sampling `device` into `slots`, a sweep at most every `min_sweep_ns`, at SCHED_FIFO
    /// `priority` when it is granted (the loop thread's priority should be higher), on `cpu` if
    /// given.
    pub fn spawn(
        name: String,
        mut device: Box<dyn AdcDevice>,
        mut channels: Vec<SampledChannel>,
        slots: Arc<[SampleSlot]>,
        min_sweep_ns: u64,
        (priority, cpu): (u8, Option<usize>),
    ) -> Result<Self, HwError> {
        let stop = Arc::new(AtomicBool::new(false));
        let thread_stop = Arc::clone(&stop);
        let adc = name.clone();
        let thread = std::thread::Builder::new()
            .name(format!("fingerd-{name}"))
            .spawn(move || {
                let settings = RealTimeSettings { priority, cpu, lock_memory: false };
                let report = make_real_time(&settings);
                for refused in [report.fifo_refused, report.affinity_refused].into_iter().flatten() {
                    tracing::warn!("sampler {name}: real time refused: {refused}");
                }
                let clock = MonotonicClock;
                let mut volts = vec![0.0; device.channels().len()];
                let mut failing = false;
                let mut next_ns = clock.now_ns();
                while !thread_stop.load(Ordering::Relaxed) {
                    let swept = device.sweep(&mut volts);
                    match &swept {
                        Err(e) if !failing => tracing::error!("sampler {name}: conversion failed: {e}"),
                        Ok(()) if failing => tracing::info!("sampler {name}: converting again"),
                        _ => {}
                    }
                    failing = swept.is_err();
                    for (channel, &v) in channels.iter_mut().zip(&volts) {
                        let pressure_pa = channel.sensor.sample(if failing { Err(()) } else { Ok(v) });
                        let fault = channel.sensor.fault();
                        if channel.sensor.zeroed() || fault.is_some() {
                            slots[channel.slot].publish(pressure_pa, fault.map_or(0, SensorFault::flag));
                        }
                    }
                    next_ns += min_sweep_ns;
                    let now = clock.now_ns();
                    if next_ns > now {
                        clock.sleep_until_ns(next_ns);
                    } else {
                        next_ns = now;
                    }
                }
            })
            .map_err(|source| HwError::SamplerThread { adc, source })?;
        Ok(Self { stop, thread: Some(thread) })
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The loop's side: the newest reading of every finger, NaN when faulty or stale.
pub struct SampledPressures {
    slots: Arc<[SampleSlot]>,
    seen: Vec<u64>,
    unchanged: Vec<u32>,
    faults: Vec<u32>,
    stale_after_reads: u32,
}

impl SampledPressures {
    /// Reads `slots`; a slot that has not advanced for `stale_after_reads` reads is stale.
    pub fn new(slots: Arc<[SampleSlot]>, stale_after_reads: u32) -> Self {
        let n = slots.len();
        Self { slots, seen: vec![0; n], unchanged: vec![0; n], faults: vec![0; n], stale_after_reads }
    }

    /// The fingers (indices) that have no reading yet.
    pub fn waiting(&self) -> Vec<usize> {
        (0..self.slots.len()).filter(|&i| self.slots[i].load().0 == 0).collect()
    }
}

impl PressureInputs for SampledPressures {
    /// The newest conversion of every channel, whenever the cycle runs.
    fn read(&mut self, _time: &CycleTime, gauge_pa: &mut [f64]) -> Result<(), HardwareError> {
        if gauge_pa.len() != self.slots.len() {
            return Err(HardwareError::WrongCount { count: gauge_pa.len(), fingers: self.slots.len() });
        }
        for (i, out) in gauge_pa.iter_mut().enumerate() {
            let (sequence, pressure_pa, mut faults) = self.slots[i].load();
            if sequence == self.seen[i] {
                self.unchanged[i] = self.unchanged[i].saturating_add(1);
            } else {
                self.seen[i] = sequence;
                self.unchanged[i] = 0;
            }
            if sequence == 0 || self.unchanged[i] > self.stale_after_reads {
                faults |= fault::SENSOR_STALE;
            }
            self.faults[i] = faults;
            *out = if faults == 0 { pressure_pa } else { f64::NAN };
        }
        Ok(())
    }

    fn faults(&self, finger: usize) -> Faults {
        Faults::from_bits_truncate(self.faults.get(finger).copied().unwrap_or(0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hw::pressure_sensor::Transfer;

    #[test]
    fn a_reading_and_its_faults_are_never_torn_apart() {
        let slot = Arc::new(SampleSlot::default());
        let done = Arc::new(AtomicBool::new(false));
        let (writer_slot, writer_done) = (Arc::clone(&slot), Arc::clone(&done));
        let writer = std::thread::spawn(move || {
            let mut k = 0u32;
            // Each reading's faults say which reading it is; a NaN now and then, as a fault.
            while !writer_done.load(Ordering::Relaxed) && k < u32::MAX {
                k += 1;
                writer_slot.publish(if k % 97 == 0 { f64::NAN } else { f64::from(k % 1_000_000) }, k);
            }
            k
        });
        let mut checked = 0;
        while checked < 100_000 {
            let (_, pressure, faults) = slot.load();
            if faults != 0 {
                let expected = if faults % 97 == 0 { f64::NAN } else { f64::from(faults % 1_000_000) };
                assert!(pressure == expected || (pressure.is_nan() && expected.is_nan()), "{pressure} with {faults}");
                checked += 1;
            }
        }
        done.store(true, Ordering::Relaxed);
        let last = writer.join().unwrap();
        let (sequence, _, faults) = slot.load();
        assert_eq!((sequence, faults), (u64::from(last), last), "the newest reading, counted");
    }

    const TRANSFER: Transfer =
        Transfer { volts_at_zero: 0.5, volts_at_full: 4.5, range_pa: 1e6, divider: 1.0, tolerance_v: 0.2 };

    /// An ADC whose volts the test sets, and which fails on demand.
    struct FakeAdc {
        volts: Arc<AtomicU64>,
        fail: Arc<AtomicBool>,
        channels: Vec<u8>,
    }

    impl AdcDevice for FakeAdc {
        fn channels(&self) -> &[u8] {
            &self.channels
        }

        fn sweep(&mut self, volts: &mut [f64]) -> std::io::Result<()> {
            if self.fail.load(Ordering::Relaxed) {
                return Err(std::io::Error::other("bus error"));
            }
            let v = f64::from_bits(self.volts.load(Ordering::Relaxed));
            volts.iter_mut().enumerate().for_each(|(k, out)| *out = v + 1e-3 * k as f64);
            Ok(())
        }
    }

    fn wait_for(mut done: impl FnMut() -> bool) {
        for _ in 0..5000 {
            if done() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        panic!("timed out");
    }

    /// The samplers keep their own time: the loop's is of no matter to them.
    const ANY_TIME: CycleTime = CycleTime { now_ns: 0, elapsed_s: 0.0 };

    #[test]
    fn readings_are_zeroed_published_and_go_stale_when_the_sampler_stops() {
        let volts = Arc::new(AtomicU64::new(0.5f64.to_bits()));
        let fail = Arc::new(AtomicBool::new(false));
        let slots: Arc<[SampleSlot]> = (0..2).map(|_| SampleSlot::default()).collect();
        let adc = FakeAdc { volts: Arc::clone(&volts), fail: Arc::clone(&fail), channels: vec![0, 1] };
        let channels = (0..2)
            .map(|slot| SampledChannel { slot, sensor: SensorChannel::new(TRANSFER, 8, 20e3, 1_000_000) })
            .collect();
        let sampler =
            Sampler::spawn("test".into(), Box::new(adc), channels, Arc::clone(&slots), 100_000, (1, None)).unwrap();
        let mut inputs = SampledPressures::new(Arc::clone(&slots), 3);
        wait_for(|| inputs.waiting().is_empty());

        // 0.9 V is 100 kPa above the 0.5 V zero on both channels (channel 1's offset is zeroed away).
        volts.store(0.9f64.to_bits(), Ordering::Relaxed);
        let mut p = [0.0; 2];
        wait_for(|| {
            inputs.read(&ANY_TIME, &mut p).unwrap();
            (p[0] - 100e3).abs() < 1.0 && (p[1] - 100e3).abs() < 1.0
        });

        fail.store(true, Ordering::Relaxed);
        wait_for(|| {
            std::thread::sleep(std::time::Duration::from_millis(1));
            inputs.read(&ANY_TIME, &mut p).unwrap();
            p[0].is_nan()
        });
        assert!(inputs.faults(0).contains(Faults::SENSOR_READ_ERROR));
        fail.store(false, Ordering::Relaxed);
        wait_for(|| {
            inputs.read(&ANY_TIME, &mut p).unwrap();
            p[0].is_finite()
        });

        drop(sampler);
        // The first read may still bring the sampler's last conversion; then 4 reads without a new
        // one (more than the 3 allowed) make the readings stale.
        for _ in 0..5 {
            inputs.read(&ANY_TIME, &mut p).unwrap();
        }
        assert!(p[0].is_nan() && p[1].is_nan(), "no new conversion for 4 reads");
        assert!(inputs.faults(1).contains(Faults::SENSOR_STALE));
    }
}
