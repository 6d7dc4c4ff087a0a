//! Records the git commit the extension is built from as `pst._native.__build_commit__`, so
//! that a run of an installed wheel (`pip install ./crates/pst-py`, no checkout at run time)
//! still names its code (`pst.run.provenance.git_commit`).

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let dir = std::env::var("CARGO_MANIFEST_DIR").ok()?;
    // --no-optional-locks: `git status` must not rewrite the index this script watches.
    let out = Command::new("git")
        .arg("--no-optional-locks")
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

fn main() {
    // Only a checkout of pst counts: a copy of these sources unpacked inside another
    // repository must not record that repository's commit (as provenance.py checks too).
    let tracked = git(&["ls-files", "--error-unmatch", "build.rs"]).is_some();
    let commit = match git(&["rev-parse", "HEAD"]).filter(|_| tracked) {
        Some(head) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            format!("{head}{}", if dirty { "+dirty" } else { "" })
        }
        None => "unknown".to_owned(),
    };
    println!("cargo:rustc-env=PST_BUILD_COMMIT={commit}");
    // Built again when HEAD moves (logs/HEAD: every commit and checkout), the index changes,
    // or any source below python/ or crates/ does (an unstaged edit makes the build dirty).
    match (
        git(&["rev-parse", "--absolute-git-dir"]),
        git(&["rev-parse", "--show-toplevel"]),
    ) {
        (Some(dir), Some(top)) if tracked => {
            for file in ["HEAD", "logs/HEAD", "index"] {
                println!("cargo:rerun-if-changed={dir}/{file}");
            }
            for sources in ["python", "crates"] {
                println!("cargo:rerun-if-changed={top}/{sources}");
            }
        }
        _ => println!("cargo:rerun-if-changed=build.rs"),
    }
}
