//! Records the commit the binary is built from, for `grancool --version`
//! (a build outside a git checkout says `unknown`).
use std::process::Command;

fn main() {
    let commit = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into());
    let dirty = Command::new("git")
        .args(["status", "--porcelain", "--untracked-files=no"])
        .output()
        .ok()
        .is_some_and(|o| o.status.success() && !o.stdout.is_empty());
    let suffix = if dirty { "+changes" } else { "" };
    println!("cargo:rustc-env=GRANCOOL_COMMIT={commit}{suffix}");
    // The stages whose versions enter the cache keys, read from their
    // manifests (a workspace-versioned crate has the workspace's).
    for (name, var) in [
        ("grancool-init", "GRANCOOL_INIT_VERSION"),
        ("grancool-md", "GRANCOOL_MD_VERSION"),
        ("grancool-scaling", "GRANCOOL_SCALING_VERSION"),
    ] {
        let manifest = format!("../{name}/Cargo.toml");
        println!("cargo:rerun-if-changed={manifest}");
        let text = std::fs::read_to_string(&manifest).unwrap_or_default();
        let own = text.lines().find_map(|l| {
            let v = l.trim().strip_prefix("version")?.trim().strip_prefix('=')?;
            Some(v.trim().trim_matches('"').to_string())
        });
        let v = own.unwrap_or_else(|| std::env::var("CARGO_PKG_VERSION").unwrap_or_default());
        println!("cargo:rustc-env={var}={v}");
    }
    // HEAD moves on commits and checkouts; the index on staging.
    for f in ["../../.git/HEAD", "../../.git/index"] {
        println!("cargo:rerun-if-changed={f}");
    }
}
