//! The shape of the workspace (docs/DESIGN.md): crates by role. The learner links no simulator
//! (actors step the episodes, the evaluator sends the dashboard's jump) and the actor links no
//! replay server (transitions reach it over shared memory or gRPC). Read from `cargo metadata`'s
//! resolved graph: a crate's normal dependencies, transitively, for this host.

use std::collections::{BTreeSet, HashMap};
use std::process::Command;

use serde_json::Value;

/// `cargo metadata`'s resolve graph: package id → (name, [(dependency id, is normal)]).
struct Graph {
    nodes: HashMap<String, (String, Vec<(String, bool)>)>,
}

fn host_triple() -> String {
    let out = Command::new("rustc").arg("-vV").output().expect("rustc -vV");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    text.lines().find_map(|l| l.strip_prefix("host: ")).expect("rustc -vV names the host").to_string()
}

fn graph() -> Graph {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../Cargo.toml");
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--offline", "--manifest-path", root])
        .args(["--filter-platform", &host_triple()])
        .output()
        .expect("cargo metadata");
    assert!(out.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&out.stderr));
    let meta: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata's JSON");
    let names: HashMap<&str, &str> = meta["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .map(|p| (p["id"].as_str().unwrap_or_default(), p["name"].as_str().unwrap_or_default()))
        .collect();
    let mut nodes = HashMap::new();
    for n in meta["resolve"]["nodes"].as_array().expect("resolve.nodes") {
        let id = n["id"].as_str().unwrap_or_default().to_string();
        let deps = n["deps"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|d| {
                let normal = d["dep_kinds"].as_array().into_iter().flatten().any(|k| k["kind"].is_null());
                (d["pkg"].as_str().unwrap_or_default().to_string(), normal)
            })
            .collect();
        nodes.insert(id.clone(), (names.get(id.as_str()).copied().unwrap_or_default().to_string(), deps));
    }
    Graph { nodes }
}

impl Graph {
    /// The names of everything `crate_name` links: its normal dependencies, transitively.
    fn links(&self, crate_name: &str) -> BTreeSet<String> {
        let start = self.nodes.iter().find(|(_, (n, _))| n == crate_name).map(|(id, _)| id.clone());
        let mut todo: Vec<String> = start.into_iter().collect();
        let (mut seen, mut names) = (BTreeSet::new(), BTreeSet::new());
        while let Some(id) = todo.pop() {
            if !seen.insert(id.clone()) {
                continue;
            }
            let Some((name, deps)) = self.nodes.get(&id) else { continue };
            names.insert(name.clone());
            todo.extend(deps.iter().filter(|(_, normal)| *normal).map(|(d, _)| d.clone()));
        }
        names
    }
}

#[test]
fn the_learner_links_no_simulator_and_the_actor_no_replay_server() {
    let g = graph();
    let learner = g.links("tgpo-learner");
    assert!(learner.contains("candle-core"), "the walk found the learner's own dependencies");
    for sim in ["rapier3d", "tgpo-actor"] {
        assert!(!learner.contains(sim), "tgpo-learner links {sim} (a normal dependency, directly or not)");
    }
    let actor = g.links("tgpo-actor");
    assert!(actor.contains("rapier3d"), "the walk found the actor's own dependencies");
    assert!(
        !actor.contains("tgpo-replay"),
        "tgpo-actor links tgpo-replay (a normal dependency, directly or not)"
    );
    let replay = g.links("tgpo-replay");
    for other in ["rapier3d", "candle-core", "tgpo-learner", "tgpo-actor"] {
        assert!(!replay.contains(other), "tgpo-replay links {other}");
    }
}

/// Functions over 80 lines and files over 600 (outside tests, examples, benches and fuzz
/// targets; a file's `#[cfg(test)]` module on): the house's limits, read as
/// `../shared/tools/fnlen.py` reads them (a function from its signature to the line its braces
/// close, string literals and `//` comments left out).
mod lengths {
    use std::path::{Path, PathBuf};

    pub const MAX_FN: usize = 80;
    pub const MAX_FILE: usize = 600;

    fn skipped(dir: &Path) -> bool {
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        name.starts_with('.')
            || ["test", "tests", "benches", "fuzz", "target", "examples"].contains(&name.as_str())
    }

    pub fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                if !skipped(&p) {
                    rust_files(&p, out);
                }
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }

    /// The line without string literals and without a `//` comment.
    fn code(line: &str) -> String {
        let (mut out, mut chars) = (String::new(), line.chars().peekable());
        while let Some(c) = chars.next() {
            match c {
                '"' => {
                    while let Some(s) = chars.next() {
                        match s {
                            '\\' => drop(chars.next()),
                            '"' => break,
                            _ => {}
                        }
                    }
                    out.push_str("\"\"");
                }
                '/' if chars.peek() == Some(&'/') => break,
                _ => out.push(c),
            }
        }
        out
    }

    /// The function a line declares, if it starts one.
    fn fn_name(line: &str) -> Option<&str> {
        let mut s = line.trim_start();
        if let Some(rest) = s.strip_prefix("pub") {
            let rest = match rest.strip_prefix('(') {
                Some(r) => r.split_once(')')?.1,
                None => rest,
            };
            s = rest.strip_prefix(char::is_whitespace)?.trim_start();
        }
        for word in ["const", "async", "unsafe"] {
            if let Some(r) = s.strip_prefix(word).and_then(|r| r.strip_prefix(char::is_whitespace)) {
                s = r.trim_start();
            }
        }
        let rest = s.strip_prefix("fn")?.strip_prefix(char::is_whitespace)?.trim_start();
        let end = rest.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(rest.len());
        (end > 0).then(|| &rest[..end])
    }

    /// (lines of the file before its tests, (function, first line, lines) of each function).
    pub fn measure(text: &str) -> (usize, Vec<(String, usize, usize)>) {
        let mut lines: Vec<&str> = text.split('\n').collect();
        if let Some(i) = lines.iter().position(|l| l.trim_start().starts_with("#[cfg(test)]")) {
            lines.truncate(i);
        }
        let mut fns = Vec::new();
        for (i, line) in lines.iter().enumerate() {
            let Some(name) = fn_name(line) else { continue };
            let (mut depth, mut started) = (0i64, false);
            for (j, l) in lines.iter().enumerate().skip(i) {
                let c = code(l);
                if !started && c.contains(';') && !c.contains('{') {
                    break; // a declaration without a body
                }
                depth += c.matches('{').count() as i64 - c.matches('}').count() as i64;
                started |= c.contains('{');
                if started && depth <= 0 {
                    fns.push((name.to_string(), i + 1, j - i + 1));
                    break;
                }
            }
        }
        (lines.len(), fns)
    }
}

#[test]
fn no_function_over_80_lines_and_no_file_over_600() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    for krate in ["actor", "learner", "proto", "replay"] {
        lengths::rust_files(&root.join(krate), &mut files);
    }
    assert!(files.len() > 50, "the walk found the crates' sources: {}", files.len());
    let mut over = Vec::new();
    for f in &files {
        let (lines, fns) = lengths::measure(&std::fs::read_to_string(f).unwrap());
        if lines > lengths::MAX_FILE {
            over.push(format!("{}: {lines} lines", f.display()));
        }
        for (name, at, n) in fns.into_iter().filter(|(_, _, n)| *n > lengths::MAX_FN) {
            over.push(format!("{}:{at} fn {name}: {n} lines", f.display()));
        }
    }
    assert!(over.is_empty(), "over the house's limits (docs/DESIGN.md):\n{}", over.join("\n"));
}

#[test]
fn the_length_reader_counts_a_function_from_signature_to_closing_brace() {
    let text = "pub(crate) fn a(x: &str) -> usize {\n    let s = \"{ not a brace\";\n    // } nor this\n    x.len()\n}\nfn decl();\n#[cfg(test)]\nfn t() {\n}\n";
    let (lines, fns) = lengths::measure(text);
    assert_eq!(lines, 6, "the file stops at its tests");
    assert_eq!(fns, vec![("a".to_string(), 1, 5)]);
}
