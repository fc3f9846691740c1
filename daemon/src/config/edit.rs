//! Writes values found by a procedure (`fingerd commission`, `fingerd fit-dynamics`) into a copy of
//! a configuration: keys of one finger's `[finger.model]` are set (added where missing), everything
//! else — comments, layout, other fingers — stays as the user wrote it.

use toml_edit::{DocumentMut, Item, Table, value};

/// Why the configuration could not be edited.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EditError {
    #[error("{source_name}: not TOML: {message}")]
    Parse { source_name: String, message: String },
    #[error("{source_name}: no [[finger]] named {finger:?}")]
    NoFinger { source_name: String, finger: String },
}

/// `source` with finger `finger`'s `[finger.model]` keys set to `settings` (key, a TOML number as
/// written).
pub fn set_model_keys(
    source: &str,
    source_name: &str,
    finger: &str,
    settings: &[(&str, String)],
) -> Result<String, EditError> {
    let mut document: DocumentMut = source.parse().map_err(|e: toml_edit::TomlError| EditError::Parse {
        source_name: source_name.to_owned(),
        message: e.to_string(),
    })?;
    let no_finger = || EditError::NoFinger { source_name: source_name.to_owned(), finger: finger.to_owned() };
    let fingers = document.get_mut("finger").and_then(Item::as_array_of_tables_mut).ok_or_else(no_finger)?;
    let entry =
        fingers.iter_mut().find(|t| t.get("name").and_then(Item::as_str) == Some(finger)).ok_or_else(no_finger)?;
    if !entry.contains_key("model") {
        entry.insert("model", Item::Table(Table::new()));
    }
    let model = entry["model"].as_table_like_mut().ok_or_else(no_finger)?;
    for (key, number) in settings {
        let mut number: toml_edit::Value = number.parse().expect("a formatted float is a TOML value");
        match model.get_mut(key) {
            // Replacing the value keeps the key, and with it the comments above it; the value's
            // own decoration (a comment after it) is carried over.
            Some(item) => {
                if let Some(old) = item.as_value() {
                    *number.decor_mut() = old.decor().clone();
                }
                *item = value(number);
            }
            None => {
                model.insert(key, value(number));
            }
        }
    }
    Ok(document.to_string())
}
