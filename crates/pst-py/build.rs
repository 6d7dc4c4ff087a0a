//! Records the git commit the extension is built from as `pst._native.__build_commit__`, so
//! that a run of an installed wheel (`pip install ./crates/pst-py`, no checkout at run time)
//! still names its code (`pst.run.provenance.git_commit`).

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let dir = std::env::var("CARGO_MANIFEST_DIR").ok()?;
    let out = Command::new("git")
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

fn main() {
    let commit = match git(&["rev-parse", "HEAD"]) {
        Some(head) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            format!("{head}{}", if dirty { "+dirty" } else { "" })
        }
        None => "unknown".to_owned(),
    };
    println!("cargo:rustc-env=PST_BUILD_COMMIT={commit}");
    // Built again when HEAD moves (logs/HEAD: every commit and checkout) or the index changes.
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        for file in ["HEAD", "logs/HEAD", "index"] {
            println!("cargo:rerun-if-changed={dir}/{file}");
        }
    } else {
        println!("cargo:rerun-if-changed=build.rs");
    }
}
