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
