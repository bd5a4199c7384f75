//! Every reader against bad input: zero-byte, truncated, corrupt, wrong-depth and wrong-size
//! frames, calibrations, configurations and point files. Each failing case must give a
//! one-line error naming the file, write nothing (no OUT folder, no stray temporary files)
//! and leave the inputs byte-identical. The accepted variants (16-bit colour, colour thermal)
//! must run.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::path::Path;

mod common;
use common::{s, thermovis, tmpdir};

/// Hash of every file name and byte under `dir`.
fn tree_hash(dir: &Path) -> u64 {
    fn walk(p: &Path, h: &mut DefaultHasher) {
        let mut entries: Vec<_> = std::fs::read_dir(p)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for e in entries {
            e.file_name().hash(h);
            if e.is_dir() {
                walk(&e, h);
            } else {
                std::fs::read(&e).unwrap().hash(h);
            }
        }
    }
    let mut h = DefaultHasher::new();
    walk(dir, &mut h);
    h.finish()
}

/// A registered sequence of `n` 16×12 frames: a bright square moving on a textured
/// background, warm in thermal.
fn sequence(dir: &Path, n: usize) {
    for sub in ["color", "thermal"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    for i in 0..n {
        let c = image::RgbImage::from_fn(16, 12, |x, y| {
            if i > 3 && (x as usize).abs_diff(i) < 3 && (4..9).contains(&y) {
                image::Rgb([230, 40, 40])
            } else {
                image::Rgb([(x * 9) as u8, (y * 13) as u8, 90])
            }
        });
        let t = image::GrayImage::from_fn(16, 12, |x, y| {
            if i > 3 && (x as usize).abs_diff(i) < 3 && (4..9).contains(&y) {
                image::Luma([220])
            } else {
                image::Luma([60 + ((x + y) % 3) as u8])
            }
        });
        c.save(dir.join(format!("color/{i:06}.png"))).unwrap();
        t.save(dir.join(format!("thermal/{i:06}.png"))).unwrap();
    }
}

/// Runs a command that must fail; checks the one-line message names `file` and contains
/// `expect`, that `out` was not created, that no temporary file was left in `out`'s
/// parent, and that `inputs` are unchanged.
fn must_fail(args: &[&str], out: &Path, inputs: &Path, file: &str, expect: &str) {
    let before = tree_hash(inputs);
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_file(out);
    let o = thermovis(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "{args:?} succeeded");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(
        err.contains(file) && err.contains(expect),
        "{args:?}: expected '{file}' and '{expect}' in: {err}"
    );
    assert!(!out.exists(), "{} was written for {args:?}", out.display());
    let parent = out.parent().unwrap();
    let stray: Vec<String> = std::fs::read_dir(parent)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".partial-") || n.contains(".tmp-"))
        .collect();
    assert!(stray.is_empty(), "left behind: {stray:?}");
    assert_eq!(tree_hash(inputs), before, "inputs changed by {args:?}");
}

/// Writes each `(name, bytes, expected message)` case into `inputs` and runs [`must_fail`] on
/// `args(that file)`, which must not create `out`.
fn each_bad_file(
    inputs: &Path,
    out: &Path,
    cases: &[(&str, &[u8], &str)],
    args: impl Fn(&str) -> Vec<String>,
) {
    for (name, bytes, expect) in cases {
        let p = inputs.join(name);
        std::fs::write(&p, bytes).unwrap();
        must_fail(&strs(&args(s(&p))), out, inputs, name, expect);
    }
}

fn segment_registered(seq: &Path, out: &Path) -> Vec<String> {
    [
        "segment",
        s(seq),
        "--registered",
        "--out",
        s(out),
        "--train-frames",
        "3",
        "--quiet",
    ]
    .iter()
    .map(|a| a.to_string())
    .collect()
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(|a| a.as_str()).collect()
}

#[test]
fn bad_frames_are_named_and_nothing_is_written() {
    let root = tmpdir("bad_frames");
    let out = root.join("out");
    let good = root.join("good");
    sequence(&good, 8);
    let ok = thermovis(&strs(&segment_registered(&good, &out)));
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert_eq!(std::fs::read_dir(out.join("mask")).unwrap().count(), 8);

    let png = std::fs::read(good.join("color/000007.png")).unwrap();
    // (name, which frame, bytes or image, expected text). The last frame is damaged, so the
    // failure happens mid-run, after earlier masks were computed: they must not appear.
    type Damage = Box<dyn Fn(&Path)>;
    let cases: Vec<(&str, &str, Damage, &str)> = vec![
        (
            "zero-byte",
            "color/000007.png",
            Box::new(|p: &Path| std::fs::write(p, b"").unwrap()),
            "empty (0 bytes)",
        ),
        (
            "truncated",
            "color/000007.png",
            Box::new(move |p: &Path| std::fs::write(p, &png[..png.len() / 2]).unwrap()),
            "cannot decode",
        ),
        (
            "corrupt",
            "thermal/000007.png",
            Box::new(|p: &Path| {
                std::fs::write(
                    p,
                    (0..400u32)
                        .map(|i| (i * 37 % 251) as u8)
                        .collect::<Vec<_>>(),
                )
                .unwrap()
            }),
            "cannot decode",
        ),
        (
            "wrong size",
            "thermal/000007.png",
            Box::new(|p: &Path| image::GrayImage::new(20, 12).save(p).unwrap()),
            "20x12",
        ),
        (
            "16-bit colour as thermal",
            "thermal/000007.png",
            Box::new(|p: &Path| {
                image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::new(16, 12)
                    .save(p)
                    .unwrap()
            }),
            "16-bit colour is not a thermal format",
        ),
    ];
    for (name, frame, damage, expect) in cases {
        let seq = root.join(name.replace(' ', "_"));
        sequence(&seq, 8);
        let path = seq.join(frame);
        damage(&path);
        must_fail(
            &strs(&segment_registered(&seq, &out)),
            &out,
            &seq,
            s(&path),
            expect,
        );
    }

    // A damaged training frame (read before anything is prepared).
    let seq = root.join("bad_first");
    sequence(&seq, 8);
    std::fs::write(seq.join("color/000000.png"), b"").unwrap();
    must_fail(
        &strs(&segment_registered(&seq, &out)),
        &out,
        &seq,
        "000000.png",
        "empty",
    );

    // A background/ folder whose frames all have another size than the sequence's (one
    // alone is told apart by the others): the error names a background file and a frame of
    // the sequence, for either stream.
    for stream in ["color", "thermal"] {
        let seq = root.join(format!("background_{stream}_size"));
        sequence(&seq, 8);
        sequence(&seq.join("background"), 3);
        for i in 0..3 {
            let p = seq.join(format!("background/{stream}/{i:06}.png"));
            match stream {
                "color" => image::RgbImage::new(8, 6).save(&p).unwrap(),
                _ => image::GrayImage::new(8, 6).save(&p).unwrap(),
            }
        }
        must_fail(
            &strs(&segment_registered(&seq, &out)),
            &out,
            &seq,
            &format!("background/{stream}/000000.png is 8x6"),
            &format!(
                "the sequence's frames ({}",
                s(&seq.join(stream).join("000000.png"))
            ),
        );
    }
}

#[test]
fn accepted_depths_run() {
    let root = tmpdir("depths");
    let seq = root.join("seq");
    sequence(&seq, 8);
    // 16-bit colour (reduced to 8 bits) and RGB thermal (read by luminance) are accepted;
    // so is 16-bit grey thermal (kept at 16 bits), in a sequence of its own.
    let c16 = image::open(seq.join("color/000005.png"))
        .unwrap()
        .to_rgb16();
    c16.save(seq.join("color/000005.png")).unwrap();
    let t = image::open(seq.join("thermal/000006.png"))
        .unwrap()
        .to_rgb8();
    t.save(seq.join("thermal/000006.png")).unwrap();
    let out = root.join("out");
    let o = thermovis(&strs(&segment_registered(&seq, &out)));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let seq16 = root.join("seq16");
    sequence(&seq16, 6);
    for i in 0..6 {
        let p = seq16.join(format!("thermal/{i:06}.png"));
        let g = image::open(&p).unwrap().to_luma16();
        g.save(&p).unwrap();
    }
    let out = root.join("out16");
    let o = thermovis(&strs(&segment_registered(&seq16, &out)));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn bad_calibration_config_and_point_files_are_named() {
    let root = tmpdir("bad_text");
    let seq = root.join("seq");
    sequence(&seq, 6);
    let out = root.join("out");
    let inputs = root.join("inputs");
    std::fs::create_dir_all(&inputs).unwrap();

    // Calibration files.
    let pts = inputs.join("pts.csv");
    // A rig seeing points at depths 1.5-9.5 m (non-planar, so F is defined).
    let mut csv = String::from("x_color,y_color,x_thermal,y_thermal\n");
    let mut state = 12345u64;
    let mut rnd = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64) / ((1u64 << 53) as f64)
    };
    for _ in 0..60 {
        let z = 1.5 + 8.0 * rnd();
        let (x, y) = ((rnd() - 0.5) * 0.7 * z, (rnd() - 0.5) * 0.5 * z);
        let (a, b) = (0.02f64, -0.015f64);
        let (x1, z1) = (a.cos() * x + a.sin() * z, -a.sin() * x + a.cos() * z);
        let (y2, z2) = (b.cos() * y - b.sin() * z1, b.sin() * y + b.cos() * z1);
        csv += &format!(
            "{},{},{},{}\n",
            320.0 + 800.0 * x / z,
            240.0 + 800.0 * y / z,
            80.0 + 200.0 * (x1 - 0.1) / z2,
            60.0 + 200.0 * y2 / z2
        );
    }
    std::fs::write(&pts, &csv).unwrap();
    let good = root.join("good.toml");
    let o = thermovis(&[
        "calibrate",
        "--points",
        s(&pts),
        "--color-size",
        "640x480",
        "--thermal-size",
        "160x120",
        "--out",
        s(&good),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&good).unwrap();
    let calibs: [(&str, Vec<u8>, &str); 4] = [
        ("zero.toml", Vec::new(), "empty (0 bytes)"),
        (
            "truncated.toml",
            text.as_bytes()[..text.len() / 2].to_vec(),
            "calibration",
        ),
        (
            "binary.toml",
            vec![0xff, 0xfe, 0x00, 0x9c, 0x80],
            "not a text file",
        ),
        ("garbage.toml", b"[[[ = ".to_vec(), "calibration"),
    ];
    let calibs: Vec<(&str, &[u8], &str)> =
        calibs.iter().map(|(n, b, e)| (*n, &b[..], *e)).collect();
    each_bad_file(&inputs, &out, &calibs, |p| {
        let a = [
            "segment",
            s(&seq),
            "--calib",
            p,
            "--out",
            s(&out),
            "--quiet",
        ];
        a.map(String::from).to_vec()
    });

    // Configuration files.
    let configs: [(&str, &[u8], &str); 4] = [
        (
            "zero_cfg.toml",
            b"",
            "empty (0 bytes); for the defaults leave out --config",
        ),
        ("cut_cfg.toml", b"[thermal]\nz_thresh", "configuration"),
        ("bin_cfg.toml", &[0xc3, 0x28, 0x00], "not a text file"),
        ("unknown_cfg.toml", b"[thermal]\nzz_top = 1\n", "zz_top"),
    ];
    each_bad_file(&inputs, &out, &configs, |p| {
        let a = [
            "segment",
            s(&seq),
            "--registered",
            "--config",
            p,
            "--out",
            s(&out),
            "--quiet",
        ];
        a.map(String::from).to_vec()
    });
    // A configuration from a pipe (`--config /dev/stdin`, or `<(...)`) is read, not taken for
    // an empty file because a pipe's size is 0: its unknown key is the error.
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_thermovis"))
        .args(["segment", s(&seq), "--registered", "--config", "/dev/stdin"])
        .args(["--out", s(&out), "--quiet"])
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    std::io::Write::write_all(&mut stdin, b"[thermal]\nzz_top = 1\n").unwrap();
    drop(stdin);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("zz_top"), "{err}");
    assert!(!out.exists());

    // Point files (calibrate --points writes nothing on failure).
    let cal_out = root.join("cal_out.toml");
    let points: [(&str, &[u8], &str); 4] = [
        ("zero.csv", b"", "empty (0 bytes)"),
        (
            "bin.csv",
            &[0x89, 0x50, 0x4e, 0x47, 0xff, 0xff],
            "not a text file",
        ),
        (
            "cut.csv",
            b"x_color,y_color,x_thermal,y_thermal\n1,2,3,4\n5,6,7",
            "line 3",
        ),
        (
            "header_only.csv",
            b"x_color,y_color,x_thermal,y_thermal\n",
            "not enough correspondences",
        ),
    ];
    each_bad_file(&inputs, &cal_out, &points, |p| {
        let a = [
            "calibrate",
            "--points",
            p,
            "--color-size",
            "16x12",
            "--thermal-size",
            "16x12",
        ];
        let a = a.into_iter().chain(["--out", s(&cal_out), "--quiet"]);
        a.map(String::from).collect()
    });

    // Scoring a calibration: points of another rig, or none, are errors, not a score.
    let mut other = csv.clone();
    other += "1000,20,30,40\n";
    let cases: [(&str, &[u8], &str); 2] = [
        (
            "other_rig.csv",
            other.as_bytes(),
            "lies outside the 640x480 image",
        ),
        (
            "none.csv",
            b"x_color,y_color,x_thermal,y_thermal\n",
            "not enough correspondences",
        ),
    ];
    each_bad_file(&inputs, &root.join("no_output"), &cases, |p| {
        let a = ["check-calib", "--calib", s(&good), "--points", p];
        a.map(String::from).to_vec()
    });
}

#[test]
fn outputs_in_inputs_and_counts_of_zero_are_refused() {
    let root = tmpdir("overlap");
    let seq = root.join("seq");
    sequence(&seq, 6);
    // An output folder still to be made inside the input sequence.
    let inside = seq.join("out");
    must_fail(
        &strs(&segment_registered(&seq, &inside)),
        &inside,
        &seq,
        "seq/out",
        "overlaps the input",
    );
    // An output inside a dataset folder that the sequence's color/ links to.
    let data = root.join("data");
    sequence(&data, 6);
    let linked = root.join("linked");
    std::fs::create_dir_all(&linked).unwrap();
    for sub in ["color", "thermal"] {
        std::os::unix::fs::symlink(data.join(sub), linked.join(sub)).unwrap();
    }
    let into_data = data.join("color/out");
    must_fail(
        &strs(&segment_registered(&linked, &into_data)),
        &into_data,
        &data,
        "color/out",
        "overlaps the input",
    );
    // Per-frame scores written into the predictions' folder.
    let pf = seq.join("color/pf.csv");
    let (pred, gt) = (seq.join("color"), seq.join("thermal"));
    must_fail(
        &[
            "eval",
            "--pred",
            s(&pred),
            "--gt",
            s(&gt),
            "--per-frame",
            s(&pf),
        ],
        &pf,
        &seq,
        "pf.csv",
        "lies in the --pred folder",
    );
    let out = root.join("out");
    let mut zero = segment_registered(&seq, &out);
    zero.retain(|a| a != "3");
    zero.retain(|a| a != "--train-frames");
    zero.extend(["--train-frames".into(), "0".into()]);
    must_fail(&strs(&zero), &out, &seq, "--train-frames", "at least 1");
    must_fail(
        &["bench", "--frames", "0", "--one-thread"],
        &out,
        &seq,
        "--frames",
        "at least 1",
    );
    // A usage error is one line too (clap's own adds the usage on more lines).
    let mut both = segment_registered(&seq, &out);
    both.extend(["--calib".into(), s(&root.join("c.toml")).into()]);
    must_fail(&strs(&both), &out, &seq, "--calib", "cannot be used with");
    // Values whose cost or meaning has no bound: the bench's scales (a scale of 100 asked
    // for 74 GB and aborted), frame rates.
    for (scale, shown) in [("100", "100"), ("0.2", "0.2"), ("nan", "nan")] {
        must_fail(
            &["bench", "--one-thread", "--scales", scale],
            &out,
            &seq,
            "--scales",
            &format!("{shown} is outside [0.25, 4]"),
        );
    }
    for (flag, v) in [("--fps", "0"), ("--fps", "1e30"), ("--live-fps", "nan")] {
        let mut args = segment_registered(&seq, &out);
        args.extend(["--live".into(), flag.into(), v.into()]);
        must_fail(
            &strs(&args),
            &out,
            &seq,
            flag,
            &format!("{v} frames/s is outside (0, 1000]"),
        );
    }
}

/// `calibrate --force` replaces an earlier output, and nothing else: not a file inside its
/// input folders, nor the folders, nor a symbolic link (whose target might be an input), a
/// device, a pipe or a socket, which the rename would have put a file in place of. Without
/// `--force` an existing file stays. Each refusal comes before any work, in one line.
#[test]
fn calibrate_replaces_only_its_own_regular_file_outside_its_inputs() {
    let root = tmpdir("calibrate_out");
    let seq = root.join("seq");
    sequence(&seq, 4);
    let kept = root.join("kept.toml");
    std::fs::write(&kept, "an earlier calibration\n").unwrap();
    let link = root.join("link.toml");
    std::os::unix::fs::symlink(&kept, &link).unwrap();
    let socket = root.join("socket.toml");
    let _listener = std::os::unix::net::UnixListener::bind(&socket).unwrap();
    let (color, thermal) = (seq.join("color"), seq.join("thermal"));
    let inside = color.join("000000.png");
    let cases: [(&Path, bool, &str); 6] = [
        (&inside, true, "lies inside the input"),
        (&color, true, "it is one of the inputs"),
        (&link, true, "it is a symbolic link"),
        (&socket, true, "not a regular file"),
        (&root, true, "it is a folder"),
        (&kept, false, "already exists (use --force to replace it)"),
    ];
    for (out, force, expect) in cases {
        let before = (tree_hash(&seq), std::fs::read(&kept).unwrap());
        let mut args = vec![
            "calibrate",
            "--color",
            s(&color),
            "--thermal",
            s(&thermal),
            "--out",
            s(out),
        ];
        if force {
            args.push("--force");
        }
        let o = thermovis(&args);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(!o.status.success(), "{args:?} succeeded");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
        assert!(
            err.contains(expect),
            "{args:?}: expected '{expect}' in: {err}"
        );
        assert_eq!(
            (tree_hash(&seq), std::fs::read(&kept).unwrap()),
            before,
            "{args:?}"
        );
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert!(!std::fs::symlink_metadata(&socket).unwrap().is_file());
    }
    // From point correspondences, the CSV is the input.
    let csv = root.join("points.csv");
    std::fs::write(&csv, "x_color,y_color,x_thermal,y_thermal\n").unwrap();
    let o = thermovis(&[
        "calibrate",
        "--points",
        s(&csv),
        "--color-size",
        "16x12",
        "--thermal-size",
        "16x12",
        "--out",
        s(&csv),
        "--force",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("it is one of the inputs"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap(),
        "x_color,y_color,x_thermal,y_thermal\n"
    );
}

#[test]
fn an_interrupted_run_leaves_nothing_and_a_killed_one_is_cleared_next_time() {
    let root = tmpdir("interrupt");
    let seq = root.join("seq");
    sequence(&seq, 40);
    let out = root.join("out");
    // A staging folder of a run killed outright (no such process).
    let dead = root.join(".out.partial-4000000000");
    std::fs::create_dir_all(dead.join("mask")).unwrap();
    // Untouched for an hour (a live run elsewhere would have written to it).
    let old = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
    for d in [dead.join("mask"), dead.clone()] {
        std::fs::File::open(&d).unwrap().set_modified(old).unwrap();
    }
    // A recent one of a process that is not running here is left alone.
    let recent = root.join(".out.partial-4000000001");
    std::fs::create_dir_all(&recent).unwrap();
    let mut args = segment_registered(&seq, &out);
    args.extend(["--process-delay-ms".into(), "100".into()]);
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_thermovis"))
        .args(&args)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stage = root.join(format!(".out.partial-{}", child.id()));
    let t0 = std::time::Instant::now();
    while !stage.join("mask").is_dir() && t0.elapsed().as_secs() < 30 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(stage.is_dir(), "the run never staged its outputs");
    assert!(!dead.exists(), "the dead run's staging folder is cleared");
    std::thread::sleep(std::time::Duration::from_millis(300));
    let kill = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("interrupted"), "{err}");
    assert!(
        !out.exists() && !stage.exists(),
        "an interrupted run left outputs"
    );
    assert!(
        recent.is_dir(),
        "a recently written staging folder was removed"
    );
}

#[test]
fn an_existing_output_folder_is_refused_unless_forced() {
    let root = tmpdir("force");
    let seq = root.join("seq");
    sequence(&seq, 6);
    let out = root.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let before = tree_hash(&out);
    let o = thermovis(&strs(&segment_registered(&seq, &out)));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert_eq!(tree_hash(&out), before);
    let mut args = segment_registered(&seq, &out);
    args.push("--force".into());
    let o = thermovis(&strs(&args));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("keep.txt").is_file() && out.join("mask/000005.png").is_file());
    // Forced again over its own outputs: replaced, still one set.
    let o = thermovis(&strs(&args));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_dir(out.join("mask")).unwrap().count(), 6);
}

/// Ground truth that is "don't care" everywhere scores nothing: an error naming the folder,
/// where the scores of nothing read as perfect. One scored pixel is enough to score. Two
/// predicted masks of one stem are an error too.
#[test]
fn eval_with_nothing_to_score_is_an_error() {
    let root = tmpdir("eval_nothing");
    let (pred, gt) = (root.join("pred"), root.join("gt"));
    for d in [&pred, &gt] {
        std::fs::create_dir_all(d).unwrap();
    }
    for i in 0..2 {
        image::GrayImage::from_pixel(4, 3, image::Luma([255]))
            .save(pred.join(format!("{i:06}.png")))
            .unwrap();
        image::GrayImage::from_pixel(4, 3, image::Luma([128]))
            .save(gt.join(format!("{i:06}.png")))
            .unwrap();
    }
    let args = ["eval", "--pred", s(&pred), "--gt", s(&gt), "--json"];
    must_fail(
        &args,
        &root.join("none"),
        &root,
        &format!("2 ground-truth mask(s) in {}", s(&gt)),
        "no pixel was scored",
    );
    let mut one = image::GrayImage::from_pixel(4, 3, image::Luma([128]));
    one.put_pixel(0, 0, image::Luma([255]));
    one.save(gt.join("000001.png")).unwrap();
    let o = thermovis(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((v["tp"].as_u64(), v["fn"].as_u64()), (Some(1), Some(0)));
    // Two predictions of one stem: which is meant cannot be told.
    image::GrayImage::new(4, 3)
        .save(pred.join("000001.bmp"))
        .unwrap();
    must_fail(
        &args,
        &root.join("none"),
        &root,
        "000001.",
        "are both predictions for frame '000001'",
    );
}
