//! How a configuration table is declared: each key once, with its type, default, valid range and
//! meaning (`config_table!`). From that one declaration come the struct (serde, unknown keys
//! refused, absent keys defaulted), its `Default`, the range checks that name the key, and the
//! table of `config/README.md` (a test keeps the file equal to what the code declares).

use super::validate::Failure;

/// The values a key accepts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Range {
    /// Any value of the key's type.
    Any,
    /// A finite number in [low, high].
    Within(f64, f64),
    /// A finite number in (0, high].
    AboveZero(f64),
}

impl Range {
    /// The range as the reference table shows it.
    pub fn describe(&self) -> String {
        match self {
            Range::Any => String::new(),
            Range::Within(low, high) => format!("{} to {}", number(*low), number(*high)),
            Range::AboveZero(high) => format!("> 0, at most {}", number(*high)),
        }
    }

    fn check(&self, key: &str, value: f64) -> Result<(), Failure> {
        let ok = match *self {
            Range::Any => true,
            Range::Within(low, high) => value.is_finite() && value >= low && value <= high,
            Range::AboveZero(high) => value.is_finite() && value > 0.0 && value <= high,
        };
        if ok { Ok(()) } else { Err((key.to_owned(), format!("must lie in {}, got {value:?}", self.bounds()))) }
    }

    fn bounds(&self) -> String {
        match self {
            Range::Any => "any value".into(),
            Range::Within(low, high) => format!("[{}, {}]", number(*low), number(*high)),
            Range::AboveZero(high) => format!("(0, {}]", number(*high)),
        }
    }
}

/// A number as a person writes it: `5000`, `0.3`, `1e-10`.
fn number(value: f64) -> String {
    let magnitude = value.abs();
    if value != 0.0 && !(1e-3..1e7).contains(&magnitude) { format!("{value:e}") } else { format!("{value}") }
}

/// A key's value, checked against its range.
pub trait Checked {
    fn check(&self, range: &Range, key: &str) -> Result<(), Failure>;
}

impl Checked for f64 {
    fn check(&self, range: &Range, key: &str) -> Result<(), Failure> {
        range.check(key, *self)
    }
}

impl Checked for Option<f64> {
    fn check(&self, range: &Range, key: &str) -> Result<(), Failure> {
        self.map_or(Ok(()), |value| range.check(key, value))
    }
}

macro_rules! checked_as_number {
    ($($ty:ty),*) => {
        $(impl Checked for $ty {
            fn check(&self, range: &Range, key: &str) -> Result<(), Failure> {
                range.check(key, *self as f64)
            }
        })*
    };
}
checked_as_number!(u8, u32);

impl Checked for Option<usize> {
    fn check(&self, range: &Range, key: &str) -> Result<(), Failure> {
        self.map_or(Ok(()), |value| range.check(key, value as f64))
    }
}

/// Keys whose type admits no range (choices, switches).
macro_rules! unchecked {
    ($($ty:ty),*) => {
        $(impl Checked for $ty {
            fn check(&self, _: &Range, _: &str) -> Result<(), Failure> {
                Ok(())
            }
        })*
    };
}
unchecked!(bool, crate::control::input_shaper::ShaperKind, super::ControllerKind, crate::rt::hand_loop::SafeAction);

/// One key of a table, as the reference shows it.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    pub name: &'static str,
    pub range: Range,
    pub doc: &'static str,
}

/// Declares a configuration table: `pub struct Name { /// meaning  key: Type = default, range, … }`.
macro_rules! config_table {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $($(#[doc = $doc:literal])* $key:ident: $ty:ty = $default:expr, $range:expr;)*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, serde::Deserialize, serde::Serialize, PartialEq)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            $($(#[doc = $doc])* pub $key: $ty,)*
        }

        impl Default for $name {
            fn default() -> Self {
                Self { $($key: $default,)* }
            }
        }

        impl $name {
            /// Every key of the table: its name, range and meaning.
            pub const KEYS: &'static [$crate::config::schema::Key] = &[$(
                $crate::config::schema::Key {
                    name: stringify!($key),
                    range: $range,
                    doc: concat!($($doc, " "),*),
                },
            )*];

            /// Checks every key against its declared range; `key` names it for the error.
            pub(crate) fn check_ranges(
                &self,
                key: &dyn Fn(&str) -> String,
            ) -> Result<(), $crate::config::validate::Failure> {
                use $crate::config::schema::Checked;
                $(self.$key.check(&$range, &key(stringify!($key)))?;)*
                Ok(())
            }
        }
    };
}
pub(crate) use config_table;

/// The reference table of a declared table: key, default, range, meaning.
pub fn reference_table<T: serde::Serialize + Default>(keys: &[Key]) -> String {
    let defaults = toml::Table::try_from(T::default()).unwrap_or_default();
    let mut table = String::from("| key | default | range | meaning |\n|---|---|---|---|\n");
    for key in keys {
        let default = defaults.get(key.name).map_or_else(|| "(none)".to_owned(), shown);
        let doc = key.doc.split_whitespace().collect::<Vec<_>>().join(" ");
        table.push_str(&format!("| `{}` | {default} | {} | {doc} |\n", key.name, key.range.describe()));
    }
    table
}

fn shown(value: &toml::Value) -> String {
    match value {
        toml::Value::String(s) => format!("`\"{s}\"`"),
        toml::Value::Float(f) => number(*f),
        other => other.to_string(),
    }
}

/// The reference tables of `config/README.md`, each after the heading that starts with its section
/// (`## `[loop]`` …); the hardware tables are written by hand.
pub fn reference_tables() -> [(&'static str, String); 8] {
    use super::{
        CalibrationConfig, ControllerConfig, DiagnosisConfig, LimitsConfig, LoopConfig, ModelConfig, PlantConfig,
        SupplyConfig,
    };
    [
        ("## `[loop]`", reference_table::<LoopConfig>(LoopConfig::KEYS)),
        ("## `[supply]`", reference_table::<SupplyConfig>(SupplyConfig::KEYS)),
        ("## `[plant]`", reference_table::<PlantConfig>(PlantConfig::KEYS)),
        ("### `[finger.calibration]`", reference_table::<CalibrationConfig>(CalibrationConfig::KEYS)),
        ("### `[finger.limits]`", reference_table::<LimitsConfig>(LimitsConfig::KEYS)),
        ("### `[finger.model]`", reference_table::<ModelConfig>(ModelConfig::KEYS)),
        ("### `[finger.controller]`", reference_table::<ControllerConfig>(ControllerConfig::KEYS)),
        ("### `[finger.diagnosis]`", reference_table::<DiagnosisConfig>(DiagnosisConfig::KEYS)),
    ]
}

/// A section heading config/README.md lacks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("no heading starting with {0:?}")]
pub struct MissingHeading(&'static str);

/// `text` (config/README.md) with the table after each section's heading replaced by the one the
/// code declares; an error names a heading that is missing.
pub fn with_reference_tables(text: &str) -> Result<String, MissingHeading> {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    for (heading, table) in reference_tables() {
        let at = lines.iter().position(|line| line.starts_with(heading)).ok_or(MissingHeading(heading))?;
        let start = at + 1;
        let end = start + lines[start..].iter().take_while(|line| line.starts_with('|')).count();
        lines.splice(start..end, table.lines().map(str::to_owned));
    }
    Ok(lines.join("\n") + "\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    config_table! {
        /// A table for the test.
        pub struct Example {
            /// A rate, Hz.
            rate_hz: f64 = 5000.0, Range::Within(100.0, 50_000.0);
            /// A small one.
            gain: f64 = 1e-10, Range::AboveZero(1e-7);
            /// Optional.
            cpu: Option<usize> = None, Range::Within(0.0, 1023.0);
            /// A switch.
            learn: bool = true, Range::Any;
        }
    }

    #[test]
    fn a_declared_table_defaults_checks_and_describes_its_keys() {
        let example = Example::default();
        assert_eq!((example.rate_hz, example.gain, example.cpu, example.learn), (5000.0, 1e-10, None, true));
        assert!(example.check_ranges(&|k| format!("t.{k}")).is_ok());
        let wrong = Example { gain: 1e308, ..Example::default() };
        let (key, message) = wrong.check_ranges(&|k| format!("t.{k}")).unwrap_err();
        assert_eq!(key, "t.gain");
        assert_eq!(message, "must lie in (0, 1e-7], got 1e308");
        let nan = Example { rate_hz: f64::NAN, ..Example::default() };
        assert_eq!(nan.check_ranges(&|k| k.to_owned()).unwrap_err().0, "rate_hz");
        assert_eq!(
            reference_table::<Example>(Example::KEYS),
            "| key | default | range | meaning |\n|---|---|---|---|\n\
             | `rate_hz` | 5000 | 100 to 50000 | A rate, Hz. |\n\
             | `gain` | 1e-10 | > 0, at most 1e-7 | A small one. |\n\
             | `cpu` | (none) | 0 to 1023 | Optional. |\n\
             | `learn` | true |  | A switch. |\n"
        );
    }

    /// config/README.md shows every key as the code declares it. To bring the file up to date:
    /// `SOFTFINGER_WRITE_CONFIG_README=1 cargo test -p softfinger-daemon config_readme`.
    #[test]
    fn config_readme_shows_every_key_as_declared() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/README.md");
        let text = std::fs::read_to_string(path).unwrap();
        let expected = with_reference_tables(&text).unwrap();
        if std::env::var_os("SOFTFINGER_WRITE_CONFIG_README").is_some() {
            std::fs::write(path, &expected).unwrap();
            return;
        }
        let differing = text.lines().zip(expected.lines()).position(|(a, b)| a != b);
        assert!(
            text == expected,
            "config/README.md differs from the declared keys (first at line {:?}); run \
             SOFTFINGER_WRITE_CONFIG_README=1 cargo test -p softfinger-daemon config_readme",
            differing.map(|i| i + 1)
        );
    }
}
