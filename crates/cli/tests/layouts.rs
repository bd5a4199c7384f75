//! `segment` on the real datasets' own folder layouts, in place (no renaming or links):
//! TNO's `visual/` + `thermal/` with `NNNNv`/`NNNNi` stems, LLVIP's `visible/` + `infrared/`,
//! and one folder holding both streams split by name. Skips when `../shared/data` is absent.

mod common;
use common::{shared_data, thermovis, tmpdir};

#[test]
fn tno_in_place_and_llvip_by_folder() {
    let Some(data) = shared_data() else {
        thermovis::test_support::skip(format_args!("skipping: ../shared/data not found"));
        return;
    };
    let d = tmpdir("layouts");
    let tno = data.join("tno/seq7400");
    if tno.is_dir() {
        let out = d.join("tno");
        let o = thermovis(&[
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
        thermovis::test_support::skip(format_args!("skipping TNO: absent"));
    }
    let llvip = data.join("llvip");
    if llvip.is_dir() {
        // In place the two splits are ambiguous: the error names them.
        let out = d.join("llvip_amb");
        let o = thermovis(&[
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
        // Three pairs of the test split (1280x1024, ir as 3-channel JPEG read by luminance),
        // linked into folders of LLVIP's release names (visible/, infrared/), to stay fast.
        let sub = d.join("llvip_sub");
        for (from, to) in [("Test_LLVIP_vi", "visible"), ("Test_LLVIP_ir", "infrared")] {
            std::fs::create_dir_all(sub.join(to)).unwrap();
            for n in ["190001.jpg", "190002.jpg", "190003.jpg"] {
                std::os::unix::fs::symlink(llvip.join(from).join(n), sub.join(to).join(n)).unwrap();
            }
        }
        let out = d.join("llvip");
        let o = thermovis(&[
            "segment",
            sub.to_str().unwrap(),
            "--registered",
            "--out",
            out.to_str().unwrap(),
            "--train-frames",
            "2",
            // Trained on two frames with people in them, the thermal model sees hundreds of
            // blobs and fusion takes seconds a frame at this size; the layout is the point.
            "--method",
            "color",
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(std::fs::read_dir(out.join("mask")).unwrap().count(), 3);
        assert!(out.join("mask/190003.png").is_file());
    } else {
        thermovis::test_support::skip(format_args!("skipping LLVIP: absent"));
    }
}

/// LITIV 2014 keeps both streams in one folder (`Vis<n>.jpg` beside `IR<n>.jpg`).
#[test]
fn both_streams_in_one_folder_split_by_name() {
    let d = tmpdir("one_folder");
    let frames = d.join("videoFrames");
    std::fs::create_dir_all(&frames).unwrap();
    for i in 0..6u32 {
        image::RgbImage::from_fn(12, 10, |x, y| {
            image::Rgb([(x * 20) as u8, (y * 25) as u8, i as u8])
        })
        .save(frames.join(format!("Vis{i}.png")))
        .unwrap();
        image::GrayImage::from_fn(12, 10, |x, _| image::Luma([(x * 10) as u8]))
            .save(frames.join(format!("IR{i}.png")))
            .unwrap();
    }
    let f = frames.to_str().unwrap();
    let out = d.join("out");
    let o = thermovis(&[
        "segment",
        "--color-dir",
        f,
        "--thermal-dir",
        f,
        "--color-match",
        "Vis",
        "--thermal-match",
        "IR",
        "--registered",
        "--out",
        out.to_str().unwrap(),
        "--train-frames",
        "3",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_dir(out.join("mask")).unwrap().count(), 6);
    assert!(out.join("mask/Vis5.png").is_file());
    // A match no frame has is named.
    let out2 = d.join("out2");
    let o = thermovis(&[
        "segment",
        "--color-dir",
        f,
        "--thermal-dir",
        f,
        "--color-match",
        "Nope",
        "--thermal-match",
        "IR",
        "--registered",
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && !out2.exists());
    assert!(String::from_utf8_lossy(&o.stderr).contains("'Nope'"));
    // One folder for both streams needs both matches: otherwise each frame would pair with
    // itself and the colour stream would hold the thermal frames too.
    // Matches that pick the same frames for both streams.
    let o = thermovis(&[
        "segment",
        "--color-dir",
        f,
        "--thermal-dir",
        f,
        "--color-match",
        "5",
        "--thermal-match",
        "5",
        "--registered",
        "--out",
        out2.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && !out2.exists(), "{err}");
    assert!(err.contains("picked for both streams"), "{err}");
    for only in [
        &["--color-match", "Vis"][..],
        &["--thermal-match", "IR"],
        &[],
    ] {
        let mut a = vec!["segment", "--color-dir", f, "--thermal-dir", f];
        a.extend_from_slice(only);
        a.extend(["--registered", "--out", out2.to_str().unwrap()]);
        let o = thermovis(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && !out2.exists(), "{only:?}: {err}");
        assert!(
            err.contains("--color-match and --thermal-match") && err.lines().count() == 1,
            "{only:?}: {err}"
        );
    }
}
