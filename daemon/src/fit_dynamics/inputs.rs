//! The files `fingerd fit-dynamics` reads: a recording of the finger's pressure (`fingerctl record`'s
//! CSV or MCAP, told apart by the MCAP magic, or `fingerd simulate`'s CSV) and the angle a camera
//! or an IMU measured (CSV with columns `t_s` and `angle_deg`, others ignored). Errors name the file
//! and, where there is one, the line.

use std::collections::BTreeSet;

use crate::fit_dynamics::Series;
use crate::units::{deg_to_rad, kpa_to_pa};

/// The largest recording or table read, bytes (a 5-finger recording at 1 kHz is about 1 MB a second).
pub const MAX_BYTES: u64 = 1 << 30;

/// The column names read.
pub const TIME_COLUMN: &str = "t_s";
pub const PRESSURE_COLUMN: &str = "p_meas_kpa";
pub const FINGER_COLUMN: &str = "finger";
pub const ANGLE_COLUMN: &str = "angle_deg";

/// What could not be read, and where: `file:line` or the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{at}: {message}")]
pub struct InputError {
    pub at: String,
    pub message: String,
}

fn error(at: impl Into<String>, message: impl Into<String>) -> InputError {
    InputError { at: at.into(), message: message.into() }
}

/// The chamber pressure of `finger` in a recording, Pa. Samples with no valid reading (`NaN` in the
/// CSV, null in the MCAP) are left out.
pub fn read_pressure(bytes: &[u8], source_name: &str, finger: &str) -> Result<Series, InputError> {
    if bytes.starts_with(mcap::MAGIC) {
        read_mcap(bytes, source_name, finger)
    } else {
        read_csv_pressure(bytes, source_name, finger)
    }
}

/// The measured angle, rad. Rows with an empty angle (a camera that lost its marker) are left out.
pub fn read_angles(bytes: &[u8], source_name: &str) -> Result<Series, InputError> {
    let mut reader = Columns::new(bytes, source_name, &[TIME_COLUMN, ANGLE_COLUMN])?;
    let mut series = Series::default();
    while let Some((line, fields)) = reader.next()? {
        let t_s = number(&fields[0], TIME_COLUMN, &line)?;
        if fields[1].is_empty() {
            continue;
        }
        let angle_deg = number(&fields[1], ANGLE_COLUMN, &line)?;
        series.push(t_s, deg_to_rad(angle_deg)).map_err(|e| error(&line, e.to_string()))?;
    }
    Ok(series)
}

fn read_csv_pressure(bytes: &[u8], source_name: &str, finger: &str) -> Result<Series, InputError> {
    let mut reader = Columns::new(bytes, source_name, &[TIME_COLUMN, PRESSURE_COLUMN])?;
    let finger_column = reader.optional(FINGER_COLUMN);
    let mut others = BTreeSet::new();
    let mut series = Series::default();
    while let Some((line, fields)) = reader.next()? {
        if let Some(column) = finger_column {
            let name = reader.field(column);
            if name != finger {
                others.insert(name.to_owned());
                continue;
            }
        }
        let t_s = number(&fields[0], TIME_COLUMN, &line)?;
        let p_kpa = number(&fields[1], PRESSURE_COLUMN, &line)?;
        if p_kpa.is_finite() {
            series.push(t_s, kpa_to_pa(p_kpa)).map_err(|e| error(&line, e.to_string()))?;
        }
    }
    if series.is_empty() && !others.is_empty() {
        return Err(error(
            source_name,
            format!("no rows of finger {finger:?}; it records {others:?}: name one with --finger"),
        ));
    }
    Ok(series)
}

/// One finger's telemetry message of the MCAP, the fields read.
#[derive(serde::Deserialize)]
struct FingerMessage {
    t_s: f64,
    p_meas_kpa: Option<f64>,
}

fn read_mcap(bytes: &[u8], source_name: &str, finger: &str) -> Result<Series, InputError> {
    let topic = softfinger_shared::topic::finger_topic(finger);
    let mut topics = BTreeSet::new();
    let mut series = Series::default();
    let stream =
        mcap::MessageStream::new(bytes).map_err(|e| error(source_name, format!("not a readable MCAP: {e}")))?;
    for (index, message) in stream.enumerate() {
        let message = message.map_err(|e| error(source_name, format!("message {index}: not readable: {e}")))?;
        if message.channel.topic != topic {
            topics.insert(message.channel.topic.clone());
            continue;
        }
        let number = series.len();
        let at = || format!("{source_name}: {topic} message {number}");
        let fields: FingerMessage =
            serde_json::from_slice(&message.data).map_err(|e| error(at(), format!("not a telemetry message: {e}")))?;
        if let Some(p_kpa) = fields.p_meas_kpa.filter(|p| p.is_finite()) {
            series.push(fields.t_s, kpa_to_pa(p_kpa)).map_err(|e| error(at(), e.to_string()))?;
        }
    }
    if series.is_empty() {
        return Err(error(
            source_name,
            format!("no telemetry of finger {finger:?} (topic {topic}); its topics: {topics:?}"),
        ));
    }
    Ok(series)
}

/// A CSV file read row by row for the named columns.
struct Columns<'a> {
    reader: csv::Reader<&'a [u8]>,
    source_name: &'a str,
    headers: csv::StringRecord,
    wanted: Vec<usize>,
    record: csv::StringRecord,
}

impl<'a> Columns<'a> {
    fn new(bytes: &'a [u8], source_name: &'a str, columns: &[&str]) -> Result<Self, InputError> {
        let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(bytes);
        let headers = reader.headers().map_err(|e| error(source_name, format!("not CSV: {e}")))?.clone();
        let wanted = columns
            .iter()
            .map(|name| {
                headers.iter().position(|h| h == *name).ok_or_else(|| {
                    let found: Vec<&str> = headers.iter().collect();
                    error(format!("{source_name}:1"), format!("no column {name:?} (columns: {})", found.join(",")))
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { reader, source_name, headers, wanted, record: csv::StringRecord::new() })
    }

    fn optional(&self, column: &str) -> Option<usize> {
        self.headers.iter().position(|h| h == column)
    }

    /// The next row: its `file:line` and the wanted fields, in order.
    fn next(&mut self) -> Result<Option<(String, Vec<String>)>, InputError> {
        let read = self.reader.read_record(&mut self.record).map_err(|e| error(self.source_name, e.to_string()))?;
        if !read {
            return Ok(None);
        }
        let line = format!("{}:{}", self.source_name, self.record.position().map_or(0, csv::Position::line));
        let fields = self.wanted.iter().map(|&i| self.record.get(i).unwrap_or("").to_owned()).collect();
        Ok(Some((line, fields)))
    }

    fn field(&self, column: usize) -> &str {
        self.record.get(column).unwrap_or("")
    }
}

fn number(text: &str, column: &str, at: &str) -> Result<f64, InputError> {
    text.parse::<f64>().map_err(|_| error(at, format!("{column} {text:?} is not a number")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_one_finger_of_a_record_csv_and_a_camera_csv() {
        let record =
            "finger,t_s,p_meas_kpa,k1\nthumb,0.0,10.0,0\nindex,0.0,99.0,0\nthumb,0.001,NaN,1\nthumb,0.002,12.5,1\n";
        let series = read_pressure(record.as_bytes(), "r.csv", "thumb").unwrap();
        assert_eq!((series.len(), series.span_s()), (2, (0.0, 0.002)));
        let camera = "frame,t_s,angle_deg\n1,0.5,10\n2,0.516,\n3,0.533,11\n";
        let angles = read_angles(camera.as_bytes(), "cam.csv").unwrap();
        assert_eq!(angles.len(), 2, "the empty angle is a lost marker");
    }

    #[test]
    fn names_the_file_the_line_and_the_column_of_what_is_wrong() {
        let wrong =
            |bytes: &str, finger: &str| read_pressure(bytes.as_bytes(), "r.csv", finger).unwrap_err().to_string();
        assert_eq!(wrong("t_s,p_kpa\n0,1\n", "thumb"), "r.csv:1: no column \"p_meas_kpa\" (columns: t_s,p_kpa)");
        assert_eq!(wrong("t_s,p_meas_kpa\n0,1\n0.001,x\n", "thumb"), "r.csv:3: p_meas_kpa \"x\" is not a number");
        assert_eq!(
            wrong("t_s,p_meas_kpa\n0,1\n0,2\n", "thumb"),
            "r.csv:3: sample 1: its time 0 s is not after the one before (0 s)"
        );
        assert_eq!(
            wrong("finger,t_s,p_meas_kpa\nindex,0,1\n", "thumb"),
            "r.csv: no rows of finger \"thumb\"; it records {\"index\"}: name one with --finger"
        );
        let angles = read_angles(b"t_s,angle_deg\n0,1\n0.1,inf\n", "cam.csv").unwrap_err().to_string();
        assert_eq!(angles, "cam.csv:3: sample 1: its time or value is not a finite number");
        let mcap = read_pressure(b"\x89MCAP0\r\nbroken", "r.mcap", "thumb").unwrap_err().to_string();
        assert!(mcap.starts_with("r.mcap: "), "{mcap}");
    }
}
