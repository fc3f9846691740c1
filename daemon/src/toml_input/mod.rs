//! Reading TOML input files (configurations, scenarios): unknown keys are refused, and every error
//! names the file, the line and the key path.

mod locate;

use serde::Serialize;
use serde::de::DeserializeOwned;

/// An error in a TOML input file: which key, on which line, and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct InputError {
    pub source_name: String,
    pub key: String,
    pub line: Option<usize>,
    pub message: String,
}

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{}: {}: {}", self.source_name, line, self.key, self.message),
            None => write!(f, "{}: {}: {}", self.source_name, self.key, self.message),
        }
    }
}

impl std::error::Error for InputError {}

/// A TOML source and the name it is reported under.
#[derive(Debug, Clone, Copy)]
pub struct Source<'a> {
    pub text: &'a str,
    pub name: &'a str,
}

impl<'a> Source<'a> {
    pub fn new(text: &'a str, name: &'a str) -> Self {
        Self { text, name }
    }

    /// Deserialises the whole source; a table written as an array of its values is refused.
    pub fn parse<T: DeserializeOwned + Serialize>(&self) -> Result<T, InputError> {
        let error = |e: toml::de::Error| InputError {
            source_name: self.name.to_owned(),
            key: locate::key_of_toml_error(self.text, &e),
            line: e.span().map(|span| locate::line_of_offset(self.text, span.start)),
            message: e.message().trim().to_owned(),
        };
        let parsed: T = toml::from_str(self.text).map_err(error)?;
        let written: toml::Value = toml::from_str(self.text).map_err(error)?;
        if let Ok(shape) = toml::Value::try_from(&parsed)
            && let Some(key) = array_for_a_table(&written, &shape, "")
        {
            return Err(self.error_at(
                key,
                "is a table: write it as one (`[name]` or `name = { key = value, … }`), not as an array of its values"
                    .to_owned(),
            ));
        }
        Ok(parsed)
    }

    /// An error about the key at `key_path` (for example `finger[0].limits.max_angle_deg`).
    pub fn error_at(&self, key_path: String, message: String) -> InputError {
        InputError {
            source_name: self.name.to_owned(),
            line: locate::line_of_key(self.text, &key_path),
            key: key_path,
            message,
        }
    }
}

/// The most bytes an input file may hold: a configuration of eight fingers with every key
/// written out is about 20 KiB.
pub const MAX_INPUT_BYTES: u64 = 1 << 20;

/// Reads a file to a string, as an `InputError` naming the file when it cannot: one that is not a
/// regular file (a FIFO, a device, a folder) or holds more than `MAX_INPUT_BYTES` is refused
/// before it is read.
pub fn read_file(path: &std::path::Path) -> Result<String, InputError> {
    let bytes = read_bytes(path, MAX_INPUT_BYTES)?;
    String::from_utf8(bytes).map_err(|e| InputError {
        source_name: path.display().to_string(),
        key: "(file)".to_owned(),
        line: None,
        message: format!("is not UTF-8 text: {e}"),
    })
}

/// Reads a file of at most `max_bytes`, as `read_file` does (a FIFO, a device or a folder refused).
pub fn read_bytes(path: &std::path::Path, max_bytes: u64) -> Result<Vec<u8>, InputError> {
    use std::io::Read;
    let refused = |message: String| InputError {
        source_name: path.display().to_string(),
        key: "(file)".to_owned(),
        line: None,
        message,
    };
    let metadata = std::fs::metadata(path).map_err(|e| refused(format!("cannot read: {e}")))?;
    if !metadata.is_file() {
        return Err(refused("is not a regular file (a FIFO, a device or a folder): give a file".to_owned()));
    }
    let too_big = |bytes: u64| refused(format!("holds {bytes} bytes or more; an input file may hold {max_bytes}"));
    if metadata.len() > max_bytes {
        return Err(too_big(metadata.len()));
    }
    let file = std::fs::File::open(path).map_err(|e| refused(format!("cannot read: {e}")))?;
    let mut bytes = Vec::new();
    file.take(max_bytes + 1).read_to_end(&mut bytes).map_err(|e| refused(format!("cannot read: {e}")))?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_big(bytes.len() as u64));
    }
    Ok(bytes)
}

/// The first key written as an array where the parsed input has a table: serde takes a struct
/// from a sequence of its fields in order, so `loop = [5000.0, 80]` would pass for `[loop]`.
fn array_for_a_table(written: &toml::Value, parsed: &toml::Value, path: &str) -> Option<String> {
    match (written, parsed) {
        (toml::Value::Array(_), toml::Value::Table(_)) => Some(path.to_owned()),
        (toml::Value::Table(written), toml::Value::Table(parsed)) => written.iter().find_map(|(key, value)| {
            let at = if path.is_empty() { key.clone() } else { format!("{path}.{key}") };
            parsed.get(key).and_then(|shape| array_for_a_table(value, shape, &at))
        }),
        (toml::Value::Array(written), toml::Value::Array(parsed)) => written
            .iter()
            .zip(parsed)
            .enumerate()
            .find_map(|(i, (value, shape))| array_for_a_table(value, shape, &format!("{path}[{i}]"))),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_is_not_a_small_regular_file_is_refused_unread() {
        let fifo = std::env::temp_dir().join(format!("softfinger-fifo-{}", std::process::id()));
        assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
        let refused = read_file(&fifo).unwrap_err();
        std::fs::remove_file(&fifo).unwrap();
        assert!(refused.message.contains("not a regular file"), "a FIFO does not hang the reader: {refused}");
        let device = read_file(std::path::Path::new("/dev/zero")).unwrap_err();
        assert!(device.message.contains("not a regular file"), "{device}");
        let big = std::env::temp_dir().join(format!("softfinger-big-{}", std::process::id()));
        std::fs::write(&big, vec![b'#'; MAX_INPUT_BYTES as usize + 1]).unwrap();
        let refused = read_file(&big).unwrap_err();
        std::fs::remove_file(&big).unwrap();
        assert!(refused.message.contains("an input file may hold 1048576"), "{refused}");
    }

    #[derive(Debug, serde::Deserialize, serde::Serialize)]
    struct Outer {
        inner: Inner,
        list: Vec<Inner>,
    }

    #[derive(Debug, serde::Deserialize, serde::Serialize)]
    struct Inner {
        a: f64,
        b: u32,
    }

    #[test]
    fn a_table_written_as_an_array_of_its_values_is_refused_by_its_key() {
        let as_tables = "inner = { a = 1.0, b = 2 }\n[[list]]\na = 3.0\nb = 4\n";
        assert!(Source::new(as_tables, "t.toml").parse::<Outer>().is_ok());
        let positional = "inner = [1.0, 2]\n[[list]]\na = 3.0\nb = 4\n";
        let refused = Source::new(positional, "t.toml").parse::<Outer>().unwrap_err();
        assert_eq!((refused.key.as_str(), refused.line), ("inner", Some(1)), "{refused}");
        let in_a_list = "inner = { a = 1.0, b = 2 }\nlist = [[3.0, 4]]\n";
        let refused = Source::new(in_a_list, "t.toml").parse::<Outer>().unwrap_err();
        assert_eq!(refused.key, "list[0]", "{refused}");
    }
}
