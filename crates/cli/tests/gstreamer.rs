//! The GStreamer element's tests (crates/gst, a workspace of its own because it needs
//! GStreamer's development files to build) run from here, so that `cargo test --workspace`
//! runs them wherever GStreamer is installed (CI installs it) and skips them, with a printed
//! reason, where it is not. The element's masks are compared there with the library's and with
//! this crate's `thermovis segment` binary.

use std::path::Path;
use std::process::Command;

const GST_MODULES: &[&str] = &[
    "gstreamer-1.0",
    "gstreamer-base-1.0",
    "gstreamer-video-1.0",
    "gstreamer-app-1.0",
];

#[test]
fn gstreamer_element_builds_and_passes_its_tests() {
    let pkg = Command::new("pkg-config")
        .arg("--exists")
        .args(GST_MODULES)
        .status();
    if !matches!(pkg, Ok(s) if s.success()) {
        thermovis::test_support::skip(format_args!(
            "skipping: GStreamer development files not found by pkg-config ({}); \
             install libgstreamer1.0-dev and libgstreamer-plugins-base1.0-dev (.ci/run does)",
            GST_MODULES.join(", ")
        ));
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["test", "--manifest-path"])
        .arg(root.join("crates/gst/Cargo.toml"))
        .args(["--", "--nocapture"])
        // Its own build folder under the main one: the outer build's lock is not shared.
        .env("CARGO_TARGET_DIR", root.join("target/gst"))
        .env("THERMOVIS_BIN", env!("CARGO_BIN_EXE_thermovis"))
        .output()
        .expect("run cargo test for crates/gst");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    for line in text.lines().filter(|l| {
        l.starts_with("test result")
            || l.contains("skipping")
            || l.contains("equal")
            || l.contains("pairs")
    }) {
        if line.contains("skipping") {
            thermovis::test_support::skip(format_args!("gst: {line}"));
        } else {
            eprintln!("gst: {line}");
        }
    }
    assert!(out.status.success(), "crates/gst tests failed:\n{text}");
}
