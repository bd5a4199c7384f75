//! End-to-end tests of the `thermovis` binary: the contract's commands, outputs and errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn thermovis(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_thermovis"))
        .args(args)
        .output()
        .expect("run thermovis")
}

fn tmpdir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn shared_data() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    d.is_dir().then_some(d)
}

fn stderr_line(o: &Output) -> String {
    let s = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(
        s.trim_end().lines().count(),
        1,
        "error must be one line: {s}"
    );
    s
}

/// Projects points seen by a parallel rig (colour 640x480 f=800, thermal 160x120 f=200,
/// baseline 0.1 m, a small rotation) and writes the CSV. `planar` puts all points on z = 4.
fn write_rig_csv(path: &Path, n: usize, planar: bool, seed: u64) {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut rnd = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64) / ((1u64 << 53) as f64)
    };
    let mut csv = String::from("frame,x_color,y_color,x_thermal,y_thermal\n");
    let (a, b) = (0.02f64, -0.015f64); // rotation about y and x of the thermal camera
    for i in 0..n {
        let z = if planar { 4.0 } else { 1.5 + 8.0 * rnd() };
        let x = (rnd() - 0.5) * 0.7 * z;
        let y = (rnd() - 0.5) * 0.5 * z;
        let (uc, vc) = (320.0 + 800.0 * x / z, 240.0 + 800.0 * y / z);
        // thermal camera: rotate, translate 0.1 m to the right.
        let (x1, z1) = (a.cos() * x + a.sin() * z, -a.sin() * x + a.cos() * z);
        let (y2, z2) = (b.cos() * y - b.sin() * z1, b.sin() * y + b.cos() * z1);
        let x2 = x1 - 0.1;
        let (ut, vt) = (80.0 + 200.0 * x2 / z2, 60.0 + 200.0 * y2 / z2);
        csv += &format!("{},{uc:.4},{vc:.4},{ut:.4},{vt:.4}\n", i / 10);
    }
    std::fs::write(path, csv).unwrap();
}

#[test]
fn calibrate_then_check_calib_on_unseen_points() {
    let d = tmpdir("calib_ok");
    write_rig_csv(&d.join("train.csv"), 120, false, 1);
    write_rig_csv(&d.join("test.csv"), 60, false, 2);
    let calib = d.join("calib.toml");
    let o = thermovis(&[
        "calibrate",
        "--points",
        d.join("train.csv").to_str().unwrap(),
        "--color-size",
        "640x480",
        "--thermal-size",
        "160x120",
        "--out",
        calib.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&calib).unwrap();
    for key in [
        "version = 1",
        "color_size",
        "thermal_size",
        "rectified_size",
        "fundamental",
        "[rectify]",
        "[disparity]",
        "[quality]",
    ] {
        assert!(text.contains(key), "missing {key} in\n{text}");
    }
    let o = thermovis(&[
        "check-calib",
        "--calib",
        calib.to_str().unwrap(),
        "--points",
        d.join("test.csv").to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&o.stdout).expect("one JSON object on stdout");
    assert_eq!(v["points"], 60);
    let median = v["median_epipolar_px"].as_f64().unwrap();
    assert!(
        median < 0.05,
        "noise-free points should score near 0, got {median}"
    );
    for k in ["mean_epipolar_px", "p90_epipolar_px"] {
        assert!(v[k].as_f64().is_some(), "{k}");
    }
    // An existing output is not replaced without --force.
    let o = thermovis(&[
        "calibrate",
        "--points",
        d.join("train.csv").to_str().unwrap(),
        "--color-size",
        "640x480",
        "--thermal-size",
        "160x120",
        "--out",
        calib.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr_line(&o).contains("already exists"));
}

fn assert_calibrate_fails(name: &str, csv: &str, expect: &[&str]) {
    let d = tmpdir(name);
    let p = d.join("points.csv");
    std::fs::write(&p, csv).unwrap();
    let out = d.join("calib.toml");
    let o = thermovis(&[
        "calibrate",
        "--points",
        p.to_str().unwrap(),
        "--color-size",
        "640x480",
        "--thermal-size",
        "160x120",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success(), "{name}: should fail");
    let msg = stderr_line(&o).to_lowercase();
    for e in expect {
        assert!(msg.contains(e), "{name}: '{msg}' should mention '{e}'");
    }
    assert!(!out.exists(), "{name}: nothing may be written on failure");
    assert_eq!(
        std::fs::read_dir(&d).unwrap().count(),
        1,
        "{name}: no stray files"
    );
}

#[test]
fn bad_point_files_give_one_line_errors_and_write_nothing() {
    let header = "x_color,y_color,x_thermal,y_thermal\n";
    assert_calibrate_fails(
        "too_few",
        &format!("{header}1,2,3,4\n5,6,7,8\n10,2,3,9\n"),
        &["not enough"],
    );
    assert_calibrate_fails(
        "nan",
        &format!("{header}1,2,3,4\n1,inf,3,4\n"),
        &["line 3", "not finite"],
    );
    assert_calibrate_fails(
        "columns",
        "x_color,y_color,x_thermal\n1,2,3\n",
        &["missing column", "y_thermal"],
    );
    let line: String = (0..30)
        .map(|i| {
            format!(
                "{},{},{},{}\n",
                10.0 + 20.0 * i as f64,
                100.0 + 5.0 * i as f64,
                5.0 + 4.0 * i as f64,
                30.0 + i as f64
            )
        })
        .collect();
    assert_calibrate_fails("collinear", &format!("{header}{line}"), &["degenerate"]);
    let d = tmpdir("planar_src");
    write_rig_csv(&d.join("p.csv"), 80, true, 3);
    let planar = std::fs::read_to_string(d.join("p.csv")).unwrap();
    assert_calibrate_fails("planar", &planar, &["degenerate", "plane"]);
}

#[test]
fn check_calib_rejects_a_corrupt_calibration_naming_the_file() {
    let d = tmpdir("corrupt_calib");
    let c = d.join("calib.toml");
    std::fs::write(&c, "version = 1\ncolor_size = [640, 480]\n").unwrap();
    write_rig_csv(&d.join("t.csv"), 20, false, 4);
    let o = thermovis(&[
        "check-calib",
        "--calib",
        c.to_str().unwrap(),
        "--points",
        d.join("t.csv").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr_line(&o).contains("calib.toml"));
}

#[test]
fn warping_error_json_has_the_five_scenarios_in_order() {
    let o = thermovis(&["simulate", "warping-error", "--json", "--seed", "3"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 5);
    assert_eq!(rows[0]["scenario"], "close-up");
    for r in rows {
        for k in [
            "z_min_m",
            "z_max_m",
            "warp_mean_px",
            "warp_std_px",
            "blob_mean_px",
            "blob_std_px",
        ] {
            assert!(r[k].as_f64().is_some(), "{k} in {r}");
        }
    }
}

#[test]
fn real_rig_calibrate_and_check_calib_on_unseen_frames() {
    let Some(data) = shared_data() else {
        eprintln!("skipping: ../shared/data is absent");
        return;
    };
    let csv = std::fs::read_to_string(data.join("zed-lepton/corners.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    let mut frames: Vec<&str> = Vec::new();
    let rows: Vec<&str> = lines.collect();
    for r in &rows {
        let f = r.split(',').next().unwrap();
        if !frames.contains(&f) {
            frames.push(f);
        }
    }
    // Even-indexed frames calibrate, odd-indexed frames score.
    let (mut train, mut test) = (format!("{header}\n"), format!("{header}\n"));
    for r in &rows {
        let f = r.split(',').next().unwrap();
        let i = frames.iter().position(|x| *x == f).unwrap();
        if i % 2 == 0 {
            train += r;
            train += "\n"
        } else {
            test += r;
            test += "\n"
        }
    }
    let d = tmpdir("real_rig");
    std::fs::write(d.join("train.csv"), train).unwrap();
    std::fs::write(d.join("test.csv"), test).unwrap();
    let calib = d.join("calib.toml");
    let o = thermovis(&[
        "calibrate",
        "--points",
        d.join("train.csv").to_str().unwrap(),
        "--color-size",
        "1280x720",
        "--thermal-size",
        "120x160",
        "--out",
        calib.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = thermovis(&[
        "check-calib",
        "--calib",
        calib.to_str().unwrap(),
        "--points",
        d.join("test.csv").to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let median = v["median_epipolar_px"].as_f64().unwrap();
    eprintln!("zed-lepton, calibrated on even frames, scored on odd frames: {v}");
    assert!(
        median <= 0.30,
        "median epipolar error on unseen frames {median} > 0.30 px"
    );
}
