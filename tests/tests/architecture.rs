//! The workspace's dependency rules (docs/architecture.md), read from the members' Cargo.toml
//! files so a new edge that breaks them fails here rather than in a review:
//! normal dependencies form no circle; no production crate reaches the simulator or the lab;
//! the estimator knows no navcal crate and the models only the estimator; and the table of
//! edges in docs/architecture.md names every member and every one of its navcal dependencies.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

fn read_toml(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every workspace member's package name and its navcal crates among the normal
/// dependencies (optional ones included: a feature may switch them on in production).
fn workspace_graph() -> BTreeMap<String, BTreeSet<String>> {
    let root = root();
    let manifest = read_toml(&root.join("Cargo.toml"));
    let members = manifest["workspace"]["members"]
        .as_array()
        .expect("workspace.members is a list");
    let mut graph = BTreeMap::new();
    for member in members {
        let dir = root.join(member.as_str().expect("a member is a path"));
        let toml = read_toml(&dir.join("Cargo.toml"));
        let name = toml["package"]["name"]
            .as_str()
            .expect("package.name")
            .to_string();
        let mut deps = BTreeSet::new();
        let mut tables = vec![toml.get("dependencies").cloned()];
        if let Some(targets) = toml.get("target").and_then(|t| t.as_table()) {
            tables.extend(targets.values().map(|t| t.get("dependencies").cloned()));
        }
        for table in tables.into_iter().flatten() {
            for key in table.as_table().expect("dependencies is a table").keys() {
                if key.starts_with("navcal-") {
                    deps.insert(key.clone());
                }
            }
        }
        graph.insert(name, deps);
    }
    graph
}

fn reachable(graph: &BTreeMap<String, BTreeSet<String>>, from: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut stack: Vec<&str> = graph[from].iter().map(String::as_str).collect();
    while let Some(next) = stack.pop() {
        if seen.insert(next.to_string()) {
            stack.extend(graph.get(next).into_iter().flatten().map(String::as_str));
        }
    }
    seen
}

#[test]
fn normal_dependencies_form_no_circle() {
    let graph = workspace_graph();
    for name in graph.keys() {
        assert!(
            !reachable(&graph, name).contains(name),
            "{name} depends on itself through {:?}",
            reachable(&graph, name)
        );
    }
}

#[test]
fn no_production_crate_depends_on_the_simulator_or_the_lab() {
    let graph = workspace_graph();
    let production = [
        "navcal-estimator",
        "navcal-models",
        "navcal-io",
        "navcal-catalogs",
        "navcal-images",
        "navcal-lis",
        "navcal-pipeline",
        "navcal-interop",
        "navcal-onboard",
        "navcal-python",
    ];
    for name in production {
        assert!(graph.contains_key(name), "{name} is not a workspace member");
        let reach = reachable(&graph, name);
        for forbidden in ["navcal-sim", "navcal-lab"] {
            assert!(
                !reach.contains(forbidden),
                "{name} reaches {forbidden} (its navcal dependencies: {reach:?})"
            );
        }
    }
}

#[test]
fn the_core_knows_only_what_is_below_it() {
    let graph = workspace_graph();
    assert_eq!(graph["navcal-estimator"], BTreeSet::new());
    assert_eq!(
        graph["navcal-models"],
        BTreeSet::from(["navcal-estimator".to_string()])
    );
}

#[test]
fn the_architecture_table_names_every_edge() {
    let doc = std::fs::read_to_string(root().join("docs/architecture.md")).expect("read doc");
    let rows: BTreeMap<String, String> = doc
        .lines()
        .filter_map(|line| {
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            let name = cells.get(1)?.split('`').nth(1)?;
            name.starts_with("navcal")
                .then(|| (name.to_string(), cells.get(2).unwrap_or(&"").to_string()))
        })
        .collect();
    for (name, deps) in workspace_graph() {
        let row = rows
            .get(&name)
            .unwrap_or_else(|| panic!("docs/architecture.md has no row for `{name}`"));
        if name == "navcal" || name == "navcal-tests" {
            continue; // "all of the above"
        }
        let words: BTreeSet<&str> = row
            .split(|c: char| !c.is_ascii_alphanumeric() && c != '-')
            .collect();
        for dep in deps {
            let short = dep.trim_start_matches("navcal-");
            assert!(
                words.contains(short),
                "docs/architecture.md's row for `{name}` does not name its dependency {short}: {row}"
            );
        }
    }
}
