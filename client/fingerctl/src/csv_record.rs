//! `fingerctl record --out FILE.csv`: every finger's telemetry, a row per finger and sample, until
//! the duration passes, SIGINT or SIGTERM comes, or the daemon restarts or goes; the file always
//! ends on a whole row and the summary line is printed whatever ended it.

use std::path::Path;

use softfinger_client::{ClientError, Hand};

use crate::recording::{Ending, SampleCount, Watch};

/// The CSV columns of `record`: the finger, then the simulate CSV's columns that a real hand has,
/// and the simulated plant's true angle (NaN on hardware).
const RECORD_HEADER: &str = "finger,t_s,theta_ref_deg,theta_est_deg,p_ref_kpa,p_meas_kpa,k1,k2,theta_plan_deg,z1_kpa,z2_kpa_per_s,e_hat_kpa_per_s,mode,faults,cycle,theta_true_deg,leak_ratio";

/// Records for `duration_s` into `out`; prints what it wrote and lost.
pub fn record(hand: &Hand, duration_s: f64, out: &Path) -> Result<(), ClientError> {
    let status = hand.status(std::time::Duration::from_secs(1))?;
    let names = crate::finger_names(&status);
    let telemetry = hand.telemetry()?;
    // The signals are taken over before the file exists: a file there is a recording that a signal
    // ends whole.
    let watch = Watch::start(duration_s)?;
    let io = |e: csv::Error| ClientError::io(out)(Box::new(e));
    let mut writer = csv::Writer::from_path(out).map_err(io)?;
    let mut t0 = None;
    let mut rows = 0u64;
    let mut samples = SampleCount::new(status.rate_hz);
    let ending = 'recording: loop {
        if let Some(ending) = watch.ending(hand) {
            break ending;
        }
        while let Some(sample) = telemetry.receive()? {
            if watch.past_deadline() {
                break 'recording Ending::Done;
            }
            if !samples.saw(sample.cycle, sample.t_ns) {
                break 'recording Ending::restarted(hand);
            }
            let t0 = *t0.get_or_insert(sample.t_ns);
            let t_s = sample.t_ns.saturating_sub(t0) as f64 * 1e-9;
            for (i, f) in sample.finger.iter().take(usize::from(sample.finger_count)).enumerate() {
                writer
                    .serialize(RecordRow {
                        finger: names.get(i).map_or("?", String::as_str),
                        t_s,
                        theta_ref_deg: f.setpoint_deg,
                        theta_est_deg: f.theta_est_deg,
                        p_ref_kpa: f.p_ref_kpa,
                        p_meas_kpa: f.p_meas_kpa,
                        k1: f.k1,
                        k2: f.k2,
                        theta_plan_deg: f.plan_deg,
                        z1_kpa: f.z1_kpa,
                        z2_kpa_per_s: f.z2_kpa_per_s,
                        e_hat_kpa_per_s: f.e_hat_kpa_per_s,
                        mode: f.mode,
                        faults: f.faults,
                        cycle: sample.cycle,
                        theta_true_deg: f.theta_true_deg,
                        leak_ratio: f.leak_ratio,
                    })
                    .map_err(io)?;
                rows += 1;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(2).min(watch.left()));
    };
    if rows == 0 {
        // Even an empty recording says what its columns are.
        writer.write_record(RECORD_HEADER.split(',')).map_err(io)?;
    }
    writer.flush().map_err(|e| ClientError::io(out)(Box::new(e)))?;
    eprintln!(
        "fingerctl: wrote {rows} rows ({} samples, {} lost) to {}{}",
        samples.received,
        samples.lost(),
        out.display(),
        ending.describe(watch.elapsed_s(), duration_s)
    );
    ending.into_result()
}

/// One row of `record`'s CSV; the field names are its header (`RECORD_HEADER`).
#[derive(serde::Serialize)]
struct RecordRow<'a> {
    finger: &'a str,
    t_s: f64,
    theta_ref_deg: f64,
    theta_est_deg: f64,
    p_ref_kpa: f64,
    p_meas_kpa: f64,
    k1: u8,
    k2: u8,
    theta_plan_deg: f64,
    z1_kpa: f64,
    z2_kpa_per_s: f64,
    e_hat_kpa_per_s: f64,
    mode: u8,
    faults: u32,
    cycle: u64,
    theta_true_deg: f64,
    leak_ratio: f64,
}
