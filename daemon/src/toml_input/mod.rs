//! Reading TOML input files (configurations, scenarios): unknown keys are refused, and every error
//! names the file, the line and the key path.

mod locate;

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

    /// Deserialises the whole source.
    pub fn parse<T: DeserializeOwned>(&self) -> Result<T, InputError> {
        toml::from_str(self.text).map_err(|e| InputError {
            source_name: self.name.to_owned(),
            key: locate::key_of_toml_error(self.text, &e),
            line: e.span().map(|span| locate::line_of_offset(self.text, span.start)),
            message: e.message().trim().to_owned(),
        })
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

/// Reads a file to a string, as an `InputError` naming the file when it cannot.
pub fn read_file(path: &std::path::Path) -> Result<String, InputError> {
    std::fs::read_to_string(path).map_err(|e| InputError {
        source_name: path.display().to_string(),
        key: "(file)".to_owned(),
        line: None,
        message: format!("cannot read: {e}"),
    })
}
