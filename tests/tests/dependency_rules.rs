//! The dependency rule of docs/design.md: no library crate of the engine, the evaluators or the
//! CLI depends on a plugin crate. A *plugin crate* is a workspace crate that builds a cdylib, or
//! any crate that depends on the plugin SDK (`krigopt-plugin`) without being one of the host crates checked
//! here (the evaluators use the SDK's `ffi` mirror to host plugins; that does not make them a
//! plugin). Only normal dependencies count, followed transitively; dev-dependencies may link one
//! plugin's rlib into a test binary.
//!
//! Why it matters: a plugin crate's rlib carries its exported `krigopt_plugin_entry_v1`, so two of
//! them in one binary fail to link, and an engine that links a simulator is not evaluator-agnostic
//! (issue 13). The check reads `cargo metadata`, so it sees the manifests as they are.

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet, HashMap, VecDeque};
use std::path::Path;
use std::process::Command;

/// The library crates the rule applies to. Names that are not in the workspace (yet) are
/// skipped, so the crates the engine/CLI split introduces are covered as soon as they exist;
/// add any other host-side library crate here.
const CHECKED: &[&str] = &[
    "krigopt",
    "krigopt-evaluators",
    "krigopt-functions",
    "krigopt-report",
    "krigopt-paper",
    "krigopt-cli",
];

/// The plugin SDK: every host may depend on it (it is the ABI's Rust mirror, not a plugin).
const SDK: &str = "krigopt-plugin";

/// (crate, plugin crate) pairs tolerated: none. The reproduction reaches the microgrid through
/// the plugin ABI (`libkrigopt_microgrid.so`, paper/src/microgrid.rs), so the rule holds for
/// every checked crate, krigopt-paper and krigopt-cli included.
const KNOWN_EXCEPTIONS: &[(&str, &str)] = &[];

struct Package {
    name: String,
    /// A workspace crate with a cdylib target (third-party crates may build cdylibs for their
    /// own reasons, `wasip2` does; they are not krigopt plugins).
    cdylib: bool,
    /// Normal (not dev, not build) dependencies, as package ids.
    normal_deps: Vec<String>,
}

/// The packages of a `cargo metadata --format-version 1` document, by id.
fn packages(meta: &Value) -> HashMap<String, Package> {
    let members: BTreeSet<&str> = meta["workspace_members"]
        .as_array()
        .expect("metadata has workspace_members")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    let mut by_id: HashMap<String, Package> = HashMap::new();
    for p in meta["packages"].as_array().expect("metadata has packages") {
        let id = p["id"].as_str().expect("package id").to_owned();
        let cdylib = members.contains(id.as_str())
            && p["targets"].as_array().into_iter().flatten().any(|t| {
                t["crate_types"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .any(|k| k == "cdylib")
            });
        by_id.insert(
            id,
            Package {
                name: p["name"].as_str().expect("package name").to_owned(),
                cdylib,
                normal_deps: Vec::new(),
            },
        );
    }
    for node in meta["resolve"]["nodes"]
        .as_array()
        .expect("metadata has resolve.nodes")
    {
        let id = node["id"].as_str().expect("node id");
        let normal: Vec<String> = node["deps"]
            .as_array()
            .into_iter()
            .flatten()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .any(|k| k["kind"].is_null())
            })
            .filter_map(|d| d["pkg"].as_str().map(str::to_owned))
            .collect();
        if let Some(p) = by_id.get_mut(id) {
            p.normal_deps = normal;
        }
    }
    by_id
}

/// Every violation of the rule in `meta`, as "crate → ... → plugin (why it is a plugin)".
fn violations(meta: &Value, checked: &[&str], exceptions: &[(&str, &str)]) -> Vec<String> {
    let pkgs = packages(meta);
    let name_of = |id: &str| pkgs.get(id).map_or(id.to_owned(), |p| p.name.clone());
    let sdk_ids: BTreeSet<&str> = pkgs
        .iter()
        .filter(|(_, p)| p.name == SDK)
        .map(|(id, _)| id.as_str())
        .collect();
    let plugin_reason = |id: &str| -> Option<&'static str> {
        let p = pkgs.get(id)?;
        if p.name == SDK || checked.contains(&p.name.as_str()) {
            return None;
        }
        if p.cdylib {
            Some("builds a cdylib")
        } else if p.normal_deps.iter().any(|d| sdk_ids.contains(d.as_str())) {
            Some("depends on the plugin SDK")
        } else {
            None
        }
    };
    let mut out = Vec::new();
    let mut roots: Vec<(&String, &Package)> = pkgs
        .iter()
        .filter(|(_, p)| checked.contains(&p.name.as_str()))
        .collect();
    roots.sort_by(|a, b| a.1.name.cmp(&b.1.name));
    for (root_id, root) in roots {
        // Breadth-first over normal dependencies, remembering how each crate was reached.
        let mut parent: BTreeMap<String, String> = BTreeMap::new();
        let mut queue: VecDeque<String> = VecDeque::from([root_id.clone()]);
        let mut seen: BTreeSet<String> = BTreeSet::from([root_id.clone()]);
        while let Some(id) = queue.pop_front() {
            let Some(p) = pkgs.get(&id) else { continue };
            for dep in &p.normal_deps {
                if !seen.insert(dep.clone()) {
                    continue;
                }
                parent.insert(dep.clone(), id.clone());
                if let Some(why) = plugin_reason(dep) {
                    let dep_name = name_of(dep);
                    if !exceptions.contains(&(root.name.as_str(), dep_name.as_str())) {
                        let mut path = vec![dep_name.clone()];
                        let mut at = dep.clone();
                        while let Some(up) = parent.get(&at) {
                            path.push(name_of(up));
                            at = up.clone();
                        }
                        path.reverse();
                        out.push(format!("{} ({dep_name} {why})", path.join(" → ")));
                    }
                    // A plugin's own dependencies are its business, not the root's.
                    continue;
                }
                queue.push_back(dep.clone());
            }
        }
    }
    out
}

fn workspace_metadata() -> Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new(env!("CARGO"))
        .current_dir(&root)
        .args(["metadata", "--format-version", "1"])
        .output()
        .expect("run cargo metadata");
    assert!(
        out.status.success(),
        "cargo metadata failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON")
}

#[test]
fn no_library_crate_depends_on_a_plugin_crate() {
    let meta = workspace_metadata();
    let names: BTreeSet<String> = packages(&meta).into_values().map(|p| p.name).collect();
    // The check must be looking at the real workspace: the host crates and the plugins are there.
    for must in ["krigopt", "krigopt-evaluators", "krigopt-microgrid", SDK] {
        assert!(names.contains(must), "cargo metadata lists no `{must}`");
    }
    let v = violations(&meta, CHECKED, KNOWN_EXCEPTIONS);
    assert!(
        v.is_empty(),
        "library crates depend on plugin crates (docs/design.md, \"Dependency rules\"):\n  {}",
        v.join("\n  ")
    );
}

/// A workspace in miniature, in `cargo metadata`'s shape: `deps` are (name, kind) with kind
/// `None` for a normal dependency, `Some("dev")` for a dev-dependency.
/// One crate of [`fake_metadata`]: name, has a cdylib, dependencies (name, kind).
type FakeCrate<'a> = (&'a str, bool, &'a [(&'a str, Option<&'a str>)]);

fn fake_metadata(crates: &[FakeCrate<'_>]) -> Value {
    let id = |n: &str| format!("path+file:///ws/{n}#{n}@0.1.0");
    let packages: Vec<Value> = crates
        .iter()
        .map(|(name, cdylib, _)| {
            let kinds = if *cdylib {
                serde_json::json!(["cdylib", "rlib"])
            } else {
                serde_json::json!(["lib"])
            };
            serde_json::json!({"id": id(name), "name": name,
                "targets": [{"name": name, "kind": kinds, "crate_types": kinds}]})
        })
        .collect();
    let nodes: Vec<Value> = crates
        .iter()
        .map(|(name, _, deps)| {
            let deps: Vec<Value> = deps
                .iter()
                .map(|(d, kind)| {
                    serde_json::json!({"name": d, "pkg": id(d),
                        "dep_kinds": [{"kind": kind, "target": null}]})
                })
                .collect();
            serde_json::json!({"id": id(name), "deps": deps})
        })
        .collect();
    let members: Vec<String> = crates
        .iter()
        .filter(|(name, _, _)| *name != "thirdparty")
        .map(|(name, _, _)| id(name))
        .collect();
    serde_json::json!({"packages": packages, "workspace_members": members,
        "resolve": {"nodes": nodes}})
}

#[test]
fn the_check_catches_direct_transitive_and_sdk_only_plugins() {
    let meta = fake_metadata(&[
        (
            "krigopt",
            false,
            &[
                ("krigopt-evaluators", None),
                ("glue", None),
                ("thirdparty", None),
            ],
        ),
        // Not a workspace member: its cdylib target does not make it a plugin.
        ("thirdparty", true, &[]),
        (
            "krigopt-evaluators",
            false,
            &[(SDK, None), ("krigopt-testfns", Some("dev"))],
        ),
        (SDK, false, &[]),
        ("glue", false, &[("simlib", None)]),
        // rlib-only, but exports a plugin through the SDK.
        ("simlib", false, &[(SDK, None)]),
        ("krigopt-testfns", true, &[(SDK, None)]),
        ("krigopt-microgrid", true, &[(SDK, None)]),
    ]);
    // The host's own SDK dependency and a dev-dependency on a plugin are fine; the transitive
    // path to an SDK-only plugin is not.
    let v = violations(&meta, CHECKED, &[]);
    assert_eq!(
        v,
        ["krigopt → glue → simlib (simlib depends on the plugin SDK)"]
    );

    // A direct cdylib dependency is caught, and an exception covers exactly its own pair.
    let meta = fake_metadata(&[
        (
            "krigopt",
            false,
            &[("krigopt-microgrid", None), ("krigopt-testfns", None)],
        ),
        ("krigopt-evaluators", false, &[("krigopt-microgrid", None)]),
        (SDK, false, &[]),
        ("krigopt-testfns", true, &[(SDK, None)]),
        ("krigopt-microgrid", true, &[(SDK, None)]),
    ]);
    let v = violations(&meta, CHECKED, &[("krigopt", "krigopt-microgrid")]);
    assert_eq!(
        v,
        [
            "krigopt → krigopt-testfns (krigopt-testfns builds a cdylib)",
            "krigopt-evaluators → krigopt-microgrid (krigopt-microgrid builds a cdylib)",
        ]
    );
    assert_eq!(violations(&meta, CHECKED, &[]).len(), 3);
}
