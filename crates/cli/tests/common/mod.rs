//! Helpers shared by the binary's integration tests (each test file uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs this build's `thermovis` with `args`.
pub fn thermovis(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_thermovis"))
        .args(args)
        .output()
        .expect("run thermovis")
}

/// A fresh, empty folder under the target's temporary directory.
pub fn tmpdir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `../shared/data` beside the repository, when present.
pub fn shared_data() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    d.is_dir().then_some(d)
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}
