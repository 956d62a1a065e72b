//! No import circles in the core: the modules of `src/` (the crate's top level, and the
//! files of each directory such as `src/session/`) depend on each other in one direction
//! only, so each can be read knowing only what it uses. Read from the source: every
//! `super::NAME` and `crate::…::NAME` outside comments and test modules is an edge.

// a test of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The non-test code of a file, without comment lines.
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let text = text.split("#[cfg(test)]").next().unwrap_or("");
    text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n")
}

/// Names following `prefix` in `code` (identifiers).
fn names_after<'a>(code: &'a str, prefix: &str) -> Vec<&'a str> {
    code.match_indices(prefix)
        .map(|(i, _)| {
            let rest = &code[i + prefix.len()..];
            let end = rest.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(rest.len());
            &rest[..end]
        })
        .filter(|n| !n.is_empty())
        .collect()
}

/// A cycle of `graph`, if it has one.
fn cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        match state.get(n) {
            Some(2) => return None,
            Some(1) => {
                let at = stack.iter().position(|s| s == n).unwrap_or(0);
                let mut c = stack[at..].to_vec();
                c.push(n.to_string());
                return Some(c);
            }
            _ => {}
        }
        state.insert(n.to_string(), 1);
        stack.push(n.to_string());
        for m in g.get(n).into_iter().flatten() {
            if let Some(c) = visit(m, g, state, stack) {
                return Some(c);
            }
        }
        stack.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in graph.keys() {
        if let Some(c) = visit(n, graph, &mut state, &mut Vec::new()) {
            return Some(c);
        }
    }
    None
}

fn rs_files(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rs"))
        .collect();
    v.sort();
    v
}

#[test]
fn the_cores_modules_import_each_other_without_circles() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let top: BTreeSet<String> = std::fs::read_dir(&src)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter_map(|p| {
            let stem = p.file_stem()?.to_str()?.to_string();
            (p.is_dir() || (p.extension().is_some_and(|e| e == "rs") && stem != "lib")).then_some(stem)
        })
        .collect();
    assert!(top.contains("session") && top.contains("kinematics"), "{top:?}");
    // the top level: a directory counts as one module with all its files
    let mut top_graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut edges = 0;
    for m in &top {
        let dir = src.join(m);
        let files = if dir.is_dir() { rs_files(&dir) } else { vec![src.join(format!("{m}.rs"))] };
        let deps = top_graph.entry(m.clone()).or_default();
        for f in files {
            for n in names_after(&code(&f), "crate::") {
                if n != m && top.contains(n) {
                    deps.insert(n.to_string());
                    edges += 1;
                }
            }
        }
    }
    assert!(edges > 10, "the scan found {edges} edges: it reads nothing");
    assert_eq!(cycle(&top_graph), None, "a circle between the crate's modules: {top_graph:?}");
    // inside each directory: its files
    for m in &top {
        let dir = src.join(m);
        if !dir.is_dir() {
            continue;
        }
        let files = rs_files(&dir);
        let siblings: BTreeSet<String> =
            files.iter().filter_map(|p| p.file_stem()?.to_str().map(str::to_string)).filter(|s| s != "mod").collect();
        let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for f in &files {
            let me = f.file_stem().unwrap().to_str().unwrap().to_string();
            if me == "mod" {
                continue;
            }
            let c = code(f);
            let mut names = names_after(&c, "super::");
            names.extend(names_after(&c, &format!("crate::{m}::")));
            // a file's own child modules (`machine.rs` and `machine/*.rs`) are part of it:
            // their `super::super::NAME` are its siblings
            let children = dir.join(&me);
            let child_code: Vec<String> =
                if children.is_dir() { rs_files(&children).iter().map(|p| code(p)).collect() } else { Vec::new() };
            for cc in &child_code {
                names.extend(names_after(cc, "super::super::"));
                names.extend(names_after(cc, &format!("crate::{m}::")));
            }
            let mut deps: BTreeSet<String> = BTreeSet::new();
            for n in names {
                if n != me && siblings.contains(n) {
                    deps.insert(n.to_string());
                }
            }
            graph.insert(me, deps);
        }
        assert_eq!(cycle(&graph), None, "a circle between the files of src/{m}/: {graph:?}");
    }
}

#[test]
fn the_check_finds_a_circle_when_there_is_one() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    g.insert("machine".into(), ["view".to_string()].into());
    g.insert("view".into(), ["machine".to_string(), "record".to_string()].into());
    g.insert("record".into(), BTreeSet::new());
    let c = cycle(&g).expect("machine → view → machine");
    assert_eq!(c.first(), c.last());
    assert!(c.contains(&"machine".to_string()) && c.contains(&"view".to_string()));
    g.get_mut("view").unwrap().remove("machine");
    assert_eq!(cycle(&g), None);
}
