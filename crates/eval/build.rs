//! Records the compiler and the build profile for `flowtwin eval`'s machine line.

use std::process::Command;

fn main() {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let version = Command::new(rustc)
        .arg("-V")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|v| v.trim().to_string())
        .filter(|v| !v.is_empty())
        .unwrap_or_else(|| "unknown rustc".into());
    println!("cargo:rustc-env=FLOWTWIN_RUSTC_VERSION={version}");
    for (var, name) in [
        ("PROFILE", "FLOWTWIN_BUILD_PROFILE"),
        ("OPT_LEVEL", "FLOWTWIN_OPT_LEVEL"),
    ] {
        let v = std::env::var(var).unwrap_or_else(|_| "unknown".into());
        println!("cargo:rustc-env={name}={v}");
    }
    println!("cargo:rerun-if-changed=build.rs");
}
