//! The import graph of the root crate keeps its layers: every top-level module of `src/`
//! imports only modules of lower layers (so dependencies point one way, as ARCHITECTURE.md
//! says), and within a module no two files import each other, directly or around a circle.
//! Folders of `src/` that are crates of their own (`recognition`, `calibration`) are left to
//! Cargo, which refuses a dependency they do not declare.
//!
//! Reads the source text: `crate::<module>` and `super::<sibling>` paths, braces included,
//! outside comments.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers of the root crate, lowest first. A module may import modules of lower layers
/// only; `lib` is the crate root (`error_chain`).
const LAYERS: &[&[&str]] = &[
    &["lib", "input", "paths", "clock", "encoding"],
    &["labels", "catalog", "recognition", "calibration"],
    &["public_data", "lsl"],
    &["config"],
    &["archive"],
    &["capture"],
    &["workflows"],
    &["live"],
    &["jobs"],
    &["api"],
    &["cli"],
];

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            // A crate of its own: Cargo keeps its dependencies.
            if !path.join("Cargo.toml").exists() {
                rust_files(&path, out);
            }
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The text of a file without its comments (`//` to the end of a line) and without its unit
/// tests (from the first `#[cfg(test)]` on: tests may use any sibling).
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let text = text.split("#[cfg(test)]").next().unwrap_or_default().to_string();
    text.lines().map(|l| l.find("//").map_or(l, |i| &l[..i])).collect::<Vec<_>>().join("\n")
}

/// The first segment of every path that starts with `prefix` (`crate::`, `super::`),
/// expanding a brace group: `crate::{a::x, b}` gives `a` and `b`.
fn first_segments(text: &str, prefix: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(i) = text[at..].find(prefix).map(|i| at + i) {
        let before = text[..i].chars().last();
        at = i + prefix.len();
        let rest = &text[at..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue; // part of a longer path (`super::super::`, `my_crate::`)
        }
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 1;
            let mut item = String::new();
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                }
                if depth == 0 || (depth == 1 && c == ',') {
                    out.push(ident(&item));
                    item.clear();
                    if depth == 0 {
                        break;
                    }
                } else if depth >= 1 {
                    item.push(c);
                }
            }
        } else {
            out.push(ident(rest));
        }
    }
    out.retain(|s| !s.is_empty() && !["crate", "super", "self"].contains(&s.as_str()));
    out
}

fn ident(s: &str) -> String {
    s.trim_start().chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect()
}

/// The top-level module of a file: `src/capture/start.rs` -> `capture`, `src/lib.rs` -> `lib`.
fn module_of(path: &Path) -> String {
    let rel = path.strip_prefix(src()).unwrap();
    let first = rel.components().next().unwrap().as_os_str().to_string_lossy().to_string();
    first.trim_end_matches(".rs").to_string()
}

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

#[test]
fn every_module_imports_only_lower_layers() {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let root_items: BTreeSet<String> = code(&src().join("lib.rs"))
        .lines()
        .filter_map(|l| l.trim_start().strip_prefix("pub fn "))
        .map(ident)
        .collect();
    let mut wrong = BTreeSet::new();
    let mut unknown = BTreeSet::new();
    for file in &files {
        let from = module_of(file);
        if from == "main" {
            continue; // the binary: above everything
        }
        let Some(from_layer) = layer_of(&from) else {
            unknown.insert(from.clone());
            continue;
        };
        for to in first_segments(&code(file), "crate::") {
            // An item of the crate root (`crate::error_chain`) is in `lib`'s layer.
            let to = if root_items.contains(&to) { "lib".to_string() } else { to };
            if to == from {
                continue;
            }
            match layer_of(&to) {
                None => {
                    unknown.insert(to.clone());
                }
                Some(l) if l >= from_layer => {
                    wrong.insert(format!("{} imports {to} (layer {l} >= {from_layer})", file.display()));
                }
                Some(_) => {}
            }
        }
    }
    assert!(unknown.is_empty(), "modules missing from LAYERS: {unknown:?}");
    assert!(
        wrong.is_empty(),
        "imports running up or sideways:\n{}",
        wrong.into_iter().collect::<Vec<_>>().join("\n")
    );
}

/// Edges between the sibling files of one module: `a.rs` (or `a/`) using `super::b` or
/// `crate::<module>::b`.
fn sibling_edges(module_dir: &Path, module: &str) -> BTreeMap<String, BTreeSet<String>> {
    let siblings: BTreeSet<String> = std::fs::read_dir(module_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir() || p.extension().is_some_and(|e| e == "rs"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().to_string())
        .filter(|s| s != "mod")
        .collect();
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for sibling in &siblings {
        let path = module_dir.join(sibling);
        let mut files = Vec::new();
        if path.is_dir() {
            rust_files(&path, &mut files);
        } else {
            files.push(module_dir.join(format!("{sibling}.rs")));
        }
        for file in files {
            let text = code(&file);
            // `super::` of a file directly in the module's folder names a sibling; deeper
            // files reach siblings by `crate::<module>::`.
            let mut used = first_segments(&text, &format!("crate::{module}::"));
            if file.parent() == Some(module_dir) {
                used.extend(first_segments(&text, "super::"));
            }
            for to in used {
                if &to != sibling && siblings.contains(&to) {
                    edges.entry(sibling.clone()).or_default().insert(to);
                }
            }
        }
    }
    edges
}

/// A circle in `edges`, if any, as the list of its nodes.
fn find_cycle(edges: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|n| n == node) {
            return Some(path[i..].to_vec());
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for next in edges.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, edges, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    for node in edges.keys() {
        if let Some(c) = visit(node, edges, &mut Vec::new(), &mut done) {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_two_files_of_a_module_import_each_other() {
    let mut circles = Vec::new();
    let mut dirs = vec![src()];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() && !path.join("Cargo.toml").exists() {
                let rel = path.strip_prefix(src()).unwrap().to_string_lossy().replace('/', "::");
                if let Some(c) = find_cycle(&sibling_edges(&path, &rel)) {
                    circles.push(format!("src/{}: {}", rel.replace("::", "/"), c.join(" -> ")));
                }
                dirs.push(path);
            }
        }
    }
    assert!(circles.is_empty(), "import circles:\n{}", circles.join("\n"));
}

#[test]
fn the_reader_finds_paths_in_braces_and_skips_longer_paths() {
    let text = "use crate::{capture::tap, config};\nuse super::super::x;\nlet a = crate::lsl::hostname();";
    assert_eq!(first_segments(text, "crate::"), ["capture", "config", "lsl"]);
    assert!(first_segments(text, "super::").is_empty());
    assert_eq!(first_segments("use super::{a::{b, c}, d};", "super::"), ["a", "d"]);
    let edges = BTreeMap::from([
        ("a".to_string(), BTreeSet::from(["b".to_string()])),
        ("b".to_string(), BTreeSet::from(["a".to_string()])),
    ]);
    assert_eq!(find_cycle(&edges), Some(vec!["a".to_string(), "b".to_string()]));
}
