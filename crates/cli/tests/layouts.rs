//! `segment` on the real datasets' own folder layouts, in place (no renaming or links):
//! TNO's `visual/` + `thermal/` with `NNNNv`/`NNNNi` stems, and LLVIP's split folders through
//! `--color-dir`/`--thermal-dir`. Skips when `../shared/data` is absent.

use std::path::{Path, PathBuf};
use std::process::Command;

fn shared_data() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    d.is_dir().then_some(d)
}

fn tmpdir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_thermovis"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn tno_in_place_and_llvip_by_folder() {
    let Some(data) = shared_data() else {
        eprintln!("skipping: ../shared/data not found");
        return;
    };
    let d = tmpdir("layouts");
    let tno = data.join("tno/seq7400");
    if tno.is_dir() {
        let out = d.join("tno");
        let o = run(&[
            "segment",
            tno.to_str().unwrap(),
            "--registered",
            "--out",
            out.to_str().unwrap(),
            "--train-frames",
            "10",
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        // Outputs are named by the colour stems.
        assert_eq!(std::fs::read_dir(out.join("mask")).unwrap().count(), 23);
        assert!(out.join("mask/7400v.png").is_file());
    } else {
        eprintln!("skipping TNO: absent");
    }
    let llvip = data.join("llvip");
    if llvip.is_dir() {
        // In place the two splits are ambiguous: the error names them.
        let out = d.join("llvip_amb");
        let o = run(&[
            "segment",
            llvip.to_str().unwrap(),
            "--registered",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success() && !out.exists());
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains("Test_LLVIP_vi") && e.contains("--color-dir"),
            "{e}"
        );
        // The test split (12 pairs of 1280x1024, ir as 3-channel JPEG read by luminance).
        let out = d.join("llvip");
        let o = run(&[
            "segment",
            "--color-dir",
            llvip.join("Test_LLVIP_vi").to_str().unwrap(),
            "--thermal-dir",
            llvip.join("Test_LLVIP_ir").to_str().unwrap(),
            "--registered",
            "--out",
            out.to_str().unwrap(),
            "--train-frames",
            "6",
            "--method",
            "thermal",
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(std::fs::read_dir(out.join("mask")).unwrap().count(), 12);
    } else {
        eprintln!("skipping LLVIP: absent");
    }
}
