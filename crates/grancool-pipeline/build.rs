//! Records the git commit the binary is built on (`GRANCOOL_COMMIT`), for
//! the report's facts; "unknown" outside a git checkout. Changes not yet
//! committed when it was built are not seen: the report says "built on".

use std::path::Path;
use std::process::Command;

fn main() {
    let git = Path::new("../../.git");
    // Rebuild when HEAD moves: HEAD itself, the branch it names, packed refs.
    println!("cargo:rerun-if-changed=../../.git/HEAD");
    println!("cargo:rerun-if-changed=../../.git/packed-refs");
    if let Ok(head) = std::fs::read_to_string(git.join("HEAD"))
        && let Some(r) = head.strip_prefix("ref: ")
    {
        println!("cargo:rerun-if-changed=../../.git/{}", r.trim());
    }
    let commit = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=GRANCOOL_COMMIT={commit}");
}
