//! The layer rule of `docs/architecture.md`, checked: every `use crate::…` (and `crate::…` path) in
//! the library's code outside its tests names a module of its own layer or of one below.

use std::path::Path;

/// The library's modules, bottom layer first. A module may use its own layer and those below.
const LAYERS: &[&[&str]] = &[
    &["units", "toml_input"],
    &["interface"],
    &["model"],
    &["control", "calibrate", "calibrate_angle", "fit_dynamics"],
    &["rt"],
    &["sim::plant", "hw"],
    &["config"],
    &["sim", "commission", "assemble"],
    &["daemon"],
];

/// The layer of a module path such as `sim::plant::SimHand` or `config`.
fn layer_of(path: &str) -> Option<usize> {
    LAYERS
        .iter()
        .position(|layer| layer.iter().any(|module| path == *module || path.starts_with(&format!("{module}::"))))
        .or_else(|| {
            // `sim::runner` and other parts of `sim` but the plant sit with the applications.
            path.starts_with("sim").then(|| LAYERS.iter().position(|l| l.contains(&"sim")).unwrap())
        })
}

/// The module path of a source file: `sim/plant.rs` → `sim::plant`, `rt/mod.rs` → `rt`.
fn module_of(file: &Path, src: &Path) -> String {
    let relative = file.strip_prefix(src).unwrap().with_extension("");
    let parts: Vec<String> = relative.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    let parts: Vec<&str> = parts.iter().map(String::as_str).filter(|p| *p != "mod").collect();
    parts.join("::")
}

/// The `crate::a::b` paths a line uses, as `a::b`.
fn crate_paths(line: &str) -> Vec<String> {
    let mut paths = Vec::new();
    let mut rest = line;
    while let Some(at) = rest.find("crate::") {
        let tail = &rest[at + "crate::".len()..];
        let end = tail.find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':')).unwrap_or(tail.len());
        let path = tail[..end].trim_end_matches(':');
        if !path.is_empty() {
            paths.push(path.to_owned());
        }
        rest = &tail[end..];
    }
    paths
}

fn sources(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn layers_only_look_down() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut violations = Vec::new();
    let mut checked = 0;
    for file in &files {
        let module = module_of(file, &src);
        if module == "lib" || module == "main" {
            continue;
        }
        let own = layer_of(&module).unwrap_or_else(|| panic!("{module} is in no layer of docs/architecture.md"));
        let text = std::fs::read_to_string(file).unwrap();
        // The tests of a module may assemble anything.
        let code = text.split("#[cfg(test)]").next().unwrap();
        let name = file.strip_prefix(&src).unwrap().to_string_lossy().into_owned();
        for (number, line) in code.lines().enumerate() {
            for used in crate_paths(line) {
                let Some(layer) = layer_of(&used) else { continue };
                checked += 1;
                if layer > own {
                    violations.push(format!(
                        "{name}:{}: {module} (layer {own}) uses crate::{used} (layer {layer})",
                        number + 1
                    ));
                }
            }
        }
    }
    assert!(checked > 100, "the check saw only {checked} imports");
    assert!(violations.is_empty(), "imports that run up a layer:\n{}", violations.join("\n"));
}
