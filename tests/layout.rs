//! The library's layering, checked on its sources: each module uses only the modules below it in the
//! data flow (frame, csv → image → geometry → io → pipeline → tare, viz → service), and no product module
//! uses the harness (the simulator, the evaluation). Tests inside a module may use anything.

use std::collections::BTreeSet;
use std::path::Path;

/// The ground floor, which every module may use: frames and the ROI, the CSV dialect.
const GROUND: &[&str] = &["frame", "csv"];

/// Each module and the modules its non-test code may use (besides itself and the ground floor).
const ALLOWED: &[(&str, &[&str])] = &[
    ("frame", &[]),
    ("csv", &[]),
    ("runtime", &[]),
    ("image", &[]),
    ("geometry", &[]),
    ("io", &["geometry"]),
    ("pipeline", &["image", "geometry", "io"]),
    ("tare", &["geometry", "io", "pipeline"]),
    ("viz", &["geometry", "io", "pipeline"]),
    // The plant service runs pipelines and records their twins.
    ("service", &["geometry", "io", "pipeline", "viz"]),
    // The harness stands on the product, never the other way round.
    ("sim", &["geometry", "io", "pipeline", "tare", "runtime"]),
    (
        "eval",
        &["image", "geometry", "io", "pipeline", "tare", "sim", "viz"],
    ),
];

/// The `crate::NAME` modules a file's code (up to its first `#[cfg(test)]`) refers to.
fn used_modules(text: &str) -> BTreeSet<String> {
    let code = text.split("#[cfg(test)]").next().unwrap_or("");
    code.match_indices("crate::")
        .map(|(i, _)| {
            code[i + 7..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect()
        })
        .collect()
}

fn rust_files(path: &Path, out: &mut Vec<std::path::PathBuf>) {
    if path.is_dir() {
        for entry in std::fs::read_dir(path).expect("a source directory") {
            rust_files(&entry.expect("an entry").path(), out);
        }
    } else if path.is_file() && path.extension().is_some_and(|e| e == "rs") {
        out.push(path.to_owned());
    }
}

#[test]
fn modules_use_only_the_layers_below_them() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut checked = 0;
    for (module, allowed) in ALLOWED {
        let mut files = Vec::new();
        rust_files(&src.join(module), &mut files);
        rust_files(&src.join(format!("{module}.rs")), &mut files);
        assert!(!files.is_empty(), "no sources for `{module}`");
        for file in files {
            let text = std::fs::read_to_string(&file).expect("a source file");
            for used in used_modules(&text) {
                assert!(
                    used == *module
                        || allowed.contains(&used.as_str())
                        || GROUND.contains(&used.as_str()) && !GROUND.contains(module),
                    "{}: `{module}` uses `crate::{used}`, which is not below it",
                    file.display()
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 40, "only {checked} files checked");
}

#[test]
fn the_check_sees_a_use_and_skips_tests() {
    let text = "use crate::image::Frame;\nfn f() { crate::io::x(); }\n#[cfg(test)]\nuse crate::sim::Simulator;";
    let used: Vec<String> = used_modules(text).into_iter().collect();
    assert_eq!(used, ["image", "io"]);
}
