//! Finds where a key stands in a TOML source, so that every configuration error names a line.
//! Key paths look like `finger[0].controller.deadband`.

use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// 1-based line of a byte offset.
pub fn line_of_offset(source: &str, offset: usize) -> usize {
    source[..offset.min(source.len())].matches('\n').count() + 1
}

/// Line of the key at `path`, or of its nearest ancestor present in the source.
pub fn line_of_key(source: &str, path: &str) -> Option<usize> {
    let document = DeTable::parse(source).ok()?;
    let mut table = document.get_ref();
    let mut found = None;
    for segment in path.split('.') {
        let (name, index) = split_index(segment);
        let (key, value) = table.iter().find(|(k, _)| k.get_ref() == name)?;
        found = Some(key.span().start);
        let value = match (value.get_ref(), index) {
            (DeValue::Array(items), Some(i)) => {
                let item = items.get(i)?;
                found = Some(item.span().start.max(key.span().start));
                item
            }
            _ => value,
        };
        match value.get_ref() {
            DeValue::Table(inner) => table = inner,
            _ => break,
        }
    }
    found.map(|offset| line_of_offset(source, offset))
}

/// The key path whose key or value covers `offset`, if the source parses.
pub fn path_at_offset(source: &str, offset: usize) -> Option<String> {
    let document = DeTable::parse(source).ok()?;
    let mut path = String::new();
    walk(document.get_ref(), offset, &mut path).then_some(path)
}

/// The key path a deserialisation error points at, or the text it points at.
pub fn key_of_toml_error(source: &str, error: &toml::de::Error) -> String {
    let Some(span) = error.span() else { return "(document)".to_owned() };
    path_at_offset(source, span.start)
        .or_else(|| source.get(span.clone()).map(|text| text.trim().to_owned()))
        .filter(|text| !text.is_empty())
        .unwrap_or_else(|| "(syntax)".to_owned())
}

fn walk(table: &DeTable<'_>, offset: usize, path: &mut String) -> bool {
    for (key, value) in table.iter() {
        let mark = path.len();
        if !path.is_empty() {
            path.push('.');
        }
        path.push_str(key.get_ref());
        if key.span().contains(&offset) {
            return true;
        }
        if descend(value, offset, path) {
            return true;
        }
        path.truncate(mark);
    }
    false
}

fn descend(value: &Spanned<DeValue<'_>>, offset: usize, path: &mut String) -> bool {
    match value.get_ref() {
        DeValue::Table(inner) => walk(inner, offset, path),
        DeValue::Array(items) => items.iter().enumerate().any(|(i, item)| {
            let mark = path.len();
            path.push_str(&format!("[{i}]"));
            let hit = descend(item, offset, path);
            if !hit {
                path.truncate(mark);
            }
            hit
        }),
        _ => value.span().contains(&offset),
    }
}

fn split_index(segment: &str) -> (&str, Option<usize>) {
    match segment.split_once('[') {
        Some((name, rest)) => (name, rest.trim_end_matches(']').parse().ok()),
        None => (segment, None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SOURCE: &str = "[loop]\nrate_hz = 5000\n\n[[finger]]\nname = \"a\"\n[[finger]]\nname = \"b\"\n[finger.controller]\ndeadband = 2.0\n";

    #[test]
    fn finds_nested_keys_in_arrays_of_tables() {
        assert_eq!(line_of_key(SOURCE, "loop.rate_hz"), Some(2));
        assert_eq!(line_of_key(SOURCE, "finger[1].controller.deadband"), Some(9));
        assert_eq!(line_of_key(SOURCE, "finger[1].name"), Some(7));
    }

    #[test]
    fn names_the_key_under_an_offset() {
        let offset = SOURCE.find("2.0").unwrap();
        assert_eq!(path_at_offset(SOURCE, offset).as_deref(), Some("finger[1].controller.deadband"));
    }
}
