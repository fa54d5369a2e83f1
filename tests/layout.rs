//! The house rules, checked on the workspace itself: each crate depends only on the crates below it in
//! the data flow, the core's tree holds no viewer, runtime or command line, and no source file or
//! module face grows past what a reader takes in.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Each of flowtwin's crates and the flowtwin crates its code may use.
const LAYERS: &[(&str, &[&str])] = &[
    ("flowtwin-core", &[]),
    ("flowtwin-io", &["flowtwin-core"]),
    ("flowtwin-pipeline", &["flowtwin-core", "flowtwin-io"]),
    (
        "flowtwin-sim",
        &["flowtwin-core", "flowtwin-io", "flowtwin-pipeline"],
    ),
    (
        "flowtwin-viz",
        &["flowtwin-core", "flowtwin-io", "flowtwin-pipeline"],
    ),
    (
        "flowtwin-eval",
        &[
            "flowtwin-core",
            "flowtwin-io",
            "flowtwin-pipeline",
            "flowtwin-sim",
            "flowtwin-viz",
        ],
    ),
    (
        "flowtwin-plant",
        &[
            "flowtwin-core",
            "flowtwin-io",
            "flowtwin-pipeline",
            "flowtwin-sim",
            "flowtwin-viz",
        ],
    ),
];

/// Crates the core's dependency tree must not hold: the viewer, the async runtime, the command line,
/// the plots.
const NOT_IN_CORE: &[&str] = &["rerun", "tokio", "clap", "plotters", "chrono", "anyhow"];

/// The largest source file, tests included, and the largest module face (`lib.rs`, `mod.rs`), in lines.
const MAX_FILE_LINES: usize = 800;
const MAX_FACE_LINES: usize = 200;

struct Metadata {
    /// Package id → name.
    names: BTreeMap<String, String>,
    /// Package id → the ids of its normal (not dev, not build) dependencies.
    normal: BTreeMap<String, Vec<String>>,
}

/// This machine's target triple (the packages of other platforms are left out of the tree, and need
/// not be downloaded).
fn host() -> String {
    let out = std::process::Command::new("rustc")
        .arg("-vV")
        .output()
        .expect("rustc -vV runs");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: "))
        .expect("rustc -vV names the host")
        .to_owned()
}

fn metadata() -> Metadata {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--offline",
            "--filter-platform",
        ])
        .arg(host())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata is JSON");
    let names = json["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .map(|p| {
            (
                p["id"].as_str().expect("id").to_owned(),
                p["name"].as_str().expect("name").to_owned(),
            )
        })
        .collect();
    let mut normal = BTreeMap::new();
    for node in json["resolve"]["nodes"].as_array().expect("resolve nodes") {
        let deps = node["deps"]
            .as_array()
            .expect("deps")
            .iter()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .expect("dep_kinds")
                    .iter()
                    .any(|k| k["kind"].is_null())
            })
            .map(|d| d["pkg"].as_str().expect("pkg").to_owned())
            .collect();
        normal.insert(node["id"].as_str().expect("id").to_owned(), deps);
    }
    Metadata { names, normal }
}

impl Metadata {
    fn id(&self, name: &str) -> &str {
        self.names
            .iter()
            .find(|(_, n)| *n == name)
            .map(|(id, _)| id.as_str())
            .unwrap_or_else(|| panic!("no package {name}"))
    }

    fn direct(&self, name: &str) -> BTreeSet<&str> {
        self.normal[self.id(name)]
            .iter()
            .map(|id| self.names[id].as_str())
            .collect()
    }

    fn tree(&self, name: &str) -> BTreeSet<&str> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![self.id(name)];
        while let Some(id) = todo.pop() {
            for dep in &self.normal[id] {
                if seen.insert(self.names[dep].as_str()) {
                    todo.push(dep);
                }
            }
        }
        seen
    }
}

#[test]
fn each_crate_uses_only_the_crates_below_it() {
    let meta = metadata();
    for (krate, allowed) in LAYERS {
        for dep in meta.direct(krate) {
            assert!(
                !dep.starts_with("flowtwin") || allowed.contains(&dep),
                "{krate} depends on {dep}, which is not below it"
            );
        }
    }
}

#[test]
fn the_core_tree_holds_no_viewer_runtime_or_command_line() {
    let meta = metadata();
    let tree = meta.tree("flowtwin-core");
    assert!(
        tree.contains("spade") && tree.contains("nalgebra"),
        "{tree:?}"
    );
    for name in NOT_IN_CORE {
        assert!(!tree.contains(name), "flowtwin-core's tree holds {name}");
    }
    // Rerun is the viewer crate's alone: nothing below it links it.
    assert!(meta.tree("flowtwin-viz").contains("rerun"));
    for krate in ["flowtwin-io", "flowtwin-pipeline", "flowtwin-sim"] {
        assert!(
            !meta.tree(krate).contains("rerun"),
            "{krate}'s tree holds rerun"
        );
    }
}

fn rust_files(path: &Path, out: &mut Vec<PathBuf>) {
    if path.is_dir() {
        for entry in std::fs::read_dir(path).expect("a source directory") {
            rust_files(&entry.expect("an entry").path(), out);
        }
    } else if path.extension().is_some_and(|e| e == "rs") {
        out.push(path.to_owned());
    }
}

#[test]
fn no_source_file_or_module_face_is_too_long() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for dir in ["src", "tests", "benches", "examples", "experiments"] {
        rust_files(&root.join(dir), &mut files);
    }
    for entry in std::fs::read_dir(root.join("crates")).expect("crates/") {
        let dir = entry.expect("an entry").path();
        rust_files(&dir.join("src"), &mut files);
        rust_files(&dir.join("tests"), &mut files);
    }
    assert!(files.len() > 100, "only {} files found", files.len());
    let mut long = Vec::new();
    for file in &files {
        let lines = std::fs::read_to_string(file)
            .expect("a source file")
            .lines()
            .count();
        let face = matches!(
            file.file_name().and_then(|n| n.to_str()),
            Some("lib.rs" | "mod.rs")
        );
        let limit = if face { MAX_FACE_LINES } else { MAX_FILE_LINES };
        if lines > limit {
            long.push(format!(
                "{}: {lines} lines (at most {limit})",
                file.display()
            ));
        }
    }
    assert!(long.is_empty(), "too long:\n{}", long.join("\n"));
}
