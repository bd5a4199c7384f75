//! End-to-end tests of `segment` on video files: a simulated scene written by the tool,
//! encoded with FFmpeg, segmented from the videos and from the directory; live mode; and
//! the errors for missing FFmpeg, non-video and damaged files. Tests skip with a printed
//! reason when ffmpeg/ffprobe are absent.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

mod common;
use common::{s, thermovis, tmpdir};

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// True (after printing why) when ffmpeg or ffprobe is missing and the test must skip.
fn skip_without_ffmpeg() -> bool {
    let have = ["ffmpeg", "ffprobe"].iter().all(|p| {
        Command::new(p)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    if !have {
        thermovis::test_support::skip(format_args!("skipping: ffmpeg/ffprobe not found"));
    }
    !have
}

/// Lossless FFV1 for colour, and for 8-bit grey thermal.
const FFV1: &[&str] = &["-c:v", "ffv1"];
const FFV1_GRAY: &[&str] = &["-c:v", "ffv1", "-pix_fmt", "gray"];

fn ffmpeg(args: &[&str]) {
    let o = Command::new("ffmpeg")
        .args(["-nostdin", "-v", "error", "-y"])
        .args(args)
        .output()
        .expect("run ffmpeg");
    assert!(
        o.status.success(),
        "ffmpeg {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A simulated whiteboard scene (20 empty frames, then 40 with people), its calibration,
/// and the frames as one directory `all/` (stems 000000..000059, empty frames first, no
/// background/ folder, so the directory and the videos both train on the first 20 frames).
struct Scene {
    root: PathBuf,
    all: PathBuf,
    calib: PathBuf,
    frames: usize,
}

fn scene() -> &'static Scene {
    static S: OnceLock<Scene> = OnceLock::new();
    S.get_or_init(|| build_scene("video-scene", "whiteboard", 40))
}

fn build_scene(name: &str, preset: &str, frames: usize) -> Scene {
    {
        let root = tmpdir(name);
        let seq = root.join("seq");
        ok(&thermovis(&[
            "simulate",
            "scene",
            "--out",
            s(&seq),
            "--preset",
            preset,
            "--frames",
            &frames.to_string(),
            "--quiet",
        ]));
        let calib = root.join("calib.toml");
        ok(&thermovis(&[
            "calibrate",
            "--color",
            s(&seq.join("calib/color")),
            "--thermal",
            s(&seq.join("calib/thermal")),
            "--out",
            s(&calib),
            "--quiet",
        ]));
        let all = root.join("all");
        let mut k = 0;
        for part in ["background/", ""] {
            let c = seq.join(format!("{part}color"));
            let mut names: Vec<_> = std::fs::read_dir(&c)
                .unwrap()
                .map(|e| e.unwrap().file_name())
                .collect();
            names.sort();
            for n in names {
                for cam in ["color", "thermal"] {
                    let d = all.join(cam);
                    std::fs::create_dir_all(&d).unwrap();
                    std::fs::copy(
                        seq.join(format!("{part}{cam}")).join(&n),
                        d.join(format!("{k:06}.png")),
                    )
                    .unwrap();
                }
                k += 1;
            }
        }
        Scene {
            root,
            all,
            calib,
            frames: k,
        }
    }
}

fn gray(p: &Path) -> image::GrayImage {
    image::open(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .to_luma8()
}

/// Pixel F1 of masks `a` against masks `b` over the stems of `b`.
fn agreement(a: &Path, b: &Path) -> (f64, usize) {
    let (mut tp, mut fp, mut fn_) = (0u64, 0u64, 0u64);
    let mut n = 0;
    for e in std::fs::read_dir(b).unwrap() {
        let name = e.unwrap().file_name();
        let (ma, mb) = (gray(&a.join(&name)), gray(&b.join(&name)));
        for (x, y) in ma.pixels().zip(mb.pixels()) {
            match (x.0[0] != 0, y.0[0] != 0) {
                (true, true) => tp += 1,
                (true, false) => fp += 1,
                (false, true) => fn_ += 1,
                _ => {}
            }
        }
        n += 1;
    }
    (2.0 * tp as f64 / (2 * tp + fp + fn_).max(1) as f64, n)
}

fn count(dir: &Path) -> usize {
    std::fs::read_dir(dir).map(|r| r.count()).unwrap_or(0)
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn segment_dir(sc: &Scene, out: &Path) {
    ok(&thermovis(&[
        "segment",
        s(&sc.all),
        "--calib",
        s(&sc.calib),
        "--out",
        s(out),
        "--train-frames",
        "20",
        "--quiet",
    ]));
}

/// Encodes `all/` as two videos.
fn encode(sc: &Scene, name: &str, color_codec: &[&str], thermal_codec: &[&str]) -> [PathBuf; 2] {
    let mut made = Vec::new();
    for (cam, codec) in [("color", color_codec), ("thermal", thermal_codec)] {
        let v = sc.root.join(format!("{name}_{cam}.mkv"));
        let pattern = sc.all.join(cam).join("%06d.png");
        let mut a = vec!["-framerate", "10", "-i", s(&pattern)];
        a.extend_from_slice(codec);
        a.push(s(&v));
        ffmpeg(&a);
        made.push(v);
    }
    [made[0].clone(), made[1].clone()]
}

/// `segment` on the two videos with the scene's calibration, then `extra`.
fn segment_videos(sc: &Scene, v: &[PathBuf; 2], out: &Path, extra: &[&str]) -> Output {
    let mut a = vec![
        "segment",
        "--color-video",
        s(&v[0]),
        "--thermal-video",
        s(&v[1]),
        "--calib",
        s(&sc.calib),
        "--out",
        s(out),
    ];
    a.extend_from_slice(extra);
    thermovis(&a)
}

/// [`segment_videos`] training on 20 frames, quietly.
fn segment_video(sc: &Scene, v: &[PathBuf; 2], out: &Path, extra: &[&str]) -> Output {
    let mut a = vec!["--train-frames", "20", "--quiet"];
    a.extend_from_slice(extra);
    segment_videos(sc, v, out, &a)
}

#[test]
fn lossless_videos_give_the_directory_masks_and_lossy_ones_nearly() {
    if skip_without_ffmpeg() {
        return;
    }
    let sc = scene();
    let dir_out = sc.root.join("out_dir");
    let _ = std::fs::remove_dir_all(&dir_out);
    segment_dir(sc, &dir_out);
    assert_eq!(count(&dir_out.join("mask")), sc.frames);

    // Lossless: FFV1 keeps RGB and grey exactly, so the masks must be identical.
    // (Empty masks on both sides would also agree: the directory run must find people.)
    let (_, n) = agreement(&dir_out.join("mask"), &dir_out.join("mask"));
    assert_eq!(n, sc.frames);
    let fg: usize = std::fs::read_dir(dir_out.join("mask"))
        .unwrap()
        .map(|e| {
            gray(&e.unwrap().path())
                .pixels()
                .filter(|p| p.0[0] != 0)
                .count()
        })
        .sum();
    assert!(
        fg > 10_000,
        "only {fg} foreground pixels in the directory run"
    );
    let v = encode(sc, "ffv1", FFV1, FFV1_GRAY);
    // Videos that end among the training frames: every frame trains the models, which is
    // warned of, as for a folder.
    let short = sc.root.join("out_short");
    let _ = std::fs::remove_dir_all(&short);
    let more = (sc.frames + 5).to_string();
    let o = segment_videos(sc, &v, &short, &["--train-frames", &more]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let warning = format!(
        "thermovis: warning: {0} of the {0} frames train the background models (--train-frames {more})",
        sc.frames
    );
    assert!(err.contains(&warning), "{err}");
    let out = sc.root.join("out_ffv1");
    let _ = std::fs::remove_dir_all(&out);
    ok(&segment_video(
        sc,
        &v,
        &out,
        &["--video-out", "--privacy", "fill"],
    ));
    for e in std::fs::read_dir(dir_out.join("mask")).unwrap() {
        let name = e.unwrap().file_name();
        for d in ["mask", "mask_color", "mask_thermal"] {
            assert_eq!(
                gray(&out.join(d).join(&name)),
                gray(&dir_out.join(d).join(&name)),
                "{d}/{name:?} differs"
            );
        }
    }
    assert_eq!(count(&out.join("mask")), sc.frames);
    assert_eq!(
        std::fs::read_to_string(out.join("tracks.jsonl")).unwrap(),
        std::fs::read_to_string(dir_out.join("tracks.jsonl")).unwrap()
    );
    // The overlay and privacy videos hold every frame.
    for name in ["overlay.mp4", "privacy.mp4"] {
        let o = Command::new("ffprobe")
            .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
            .args(["-show_entries", "stream=nb_read_frames,width,height"])
            .args(["-of", "csv=p=0"])
            .arg(out.join(name))
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert_eq!(text.trim(), format!("320,240,{}", sc.frames), "{name}");
    }

    // Lossless H.264 in RGB (libx264rgb -qp 0) for colour: identical masks too.
    let v = encode(
        sc,
        "x264rgb",
        &["-c:v", "libx264rgb", "-qp", "0"],
        FFV1_GRAY,
    );
    let out = sc.root.join("out_x264rgb");
    let _ = std::fs::remove_dir_all(&out);
    ok(&segment_video(sc, &v, &out, &[]));
    let (f1, n) = agreement(&out.join("mask"), &dir_out.join("mask"));
    assert_eq!((f1, n), (1.0, sc.frames), "libx264rgb -qp 0");
    for e in std::fs::read_dir(dir_out.join("mask")).unwrap() {
        let name = e.unwrap().file_name();
        assert_eq!(
            gray(&out.join("mask").join(&name)),
            gray(&dir_out.join("mask").join(&name))
        );
    }

    // Lossy H.264 (yuv420p, crf 18, the usual "visually lossless"): codec noise flips a few
    // boundary pixels.
    let v = encode(
        sc,
        "x264",
        &["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18"],
        &["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18"],
    );
    let out = sc.root.join("out_x264");
    let _ = std::fs::remove_dir_all(&out);
    ok(&segment_video(sc, &v, &out, &[]));
    let (f1, n) = agreement(&out.join("mask"), &dir_out.join("mask"));
    eprintln!("lossy libx264 crf 18: mask F1 against the directory run {f1:.4} over {n} frames");
    assert_eq!(n, sc.frames);
    // Measured 0.976 (ffmpeg 6, this scene); the bar leaves room for other x264 builds.
    assert!(f1 >= 0.95, "F1 {f1}");
}

#[test]
fn frame_offset_skips_the_earlier_stream_and_stems_follow_the_colour_video() {
    if skip_without_ffmpeg() {
        return;
    }
    let sc = scene();
    let v = encode(
        sc,
        "off",
        FFV1,
        // The thermal recording starts 3 frames later.
        &[
            "-c:v",
            "ffv1",
            "-pix_fmt",
            "gray",
            "-vf",
            "trim=start_frame=3",
        ],
    );
    let out = sc.root.join("out_offset");
    let _ = std::fs::remove_dir_all(&out);
    ok(&segment_video(sc, &v, &out, &["--frame-offset", "-3"]));
    let mask = out.join("mask");
    assert_eq!(count(&mask), sc.frames - 3);
    assert!(mask.join("000003.png").is_file() && !mask.join("000002.png").exists());
    assert!(mask.join(format!("{:06}.png", sc.frames - 1)).is_file());
}

#[test]
fn live_mode_drops_frames_when_processing_is_slower_than_the_input() {
    if skip_without_ffmpeg() {
        return;
    }
    let sc = scene();
    let v = encode(sc, "live", FFV1, FFV1_GRAY);
    let out = sc.root.join("out_live");
    let _ = std::fs::remove_dir_all(&out);
    // The reader delivers 100 pairs/s; each frame takes at least 40 ms to process.
    let o = segment_video(
        sc,
        &v,
        &out,
        &["--live", "--live-fps", "100", "--process-delay-ms", "40"],
    );
    ok(&o);
    let sm = summary(&out);
    let (frames, dropped) = (
        sm["frames"].as_u64().unwrap() as usize,
        sm["dropped"].as_u64().unwrap() as usize,
    );
    eprintln!("live: processed {frames}, dropped {dropped}");
    assert!(dropped > 0, "{sm}");
    assert_eq!(frames + dropped, sc.frames, "{sm}");
    assert_eq!(count(&out.join("mask")), frames);
    // The 20 training frames are never dropped, and the last frame is always processed.
    let mask = out.join("mask");
    assert!((0..20).all(|i| mask.join(format!("{i:06}.png")).is_file()));
    assert!(mask.join(format!("{:06}.png", sc.frames - 1)).is_file());
    assert!(String::from_utf8_lossy(&o.stderr).contains(&format!("dropped {dropped} frame(s)")));
    // Directories work live too.
    let out2 = sc.root.join("out_live_dir");
    let _ = std::fs::remove_dir_all(&out2);
    ok(&thermovis(&[
        "segment",
        s(&sc.all),
        "--calib",
        s(&sc.calib),
        "--out",
        s(&out2),
        "--train-frames",
        "20",
        "--live",
        "--quiet",
    ]));
    let sm = summary(&out2);
    assert_eq!(
        sm["frames"].as_u64().unwrap() + sm["dropped"].as_u64().unwrap(),
        sc.frames as u64
    );
}

/// Runs `segment` on videos expecting failure; returns stderr and checks nothing was written.
fn fails(v: &[PathBuf; 2], out: &Path, env: &[(&str, &str)]) -> String {
    let _ = std::fs::remove_dir_all(out);
    let sc = scene();
    let o = Command::new(env!("CARGO_BIN_EXE_thermovis"))
        .args(["segment", "--color-video", s(&v[0]), "--thermal-video"])
        .arg(&v[1])
        .args(["--calib", s(&sc.calib), "--out", s(out), "--quiet"])
        .envs(env.iter().copied())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(!out.exists(), "{} was created", out.display());
    let parent = out.parent().unwrap();
    let stray: Vec<_> = std::fs::read_dir(parent)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".partial-") || n.contains(".tmp-"))
        .collect();
    assert!(stray.is_empty(), "left behind: {stray:?}");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn bad_videos_and_missing_ffmpeg_are_errors_naming_the_file() {
    if skip_without_ffmpeg() {
        return;
    }
    let sc = scene();
    let good = encode(sc, "bad", FFV1, FFV1_GRAY);
    let d = tmpdir("video-bad");
    let out = d.join("out");

    let e = fails(
        &good,
        &out,
        &[("THERMOVIS_FFPROBE", "/nonexistent/ffprobe")],
    );
    assert!(
        e.contains("/nonexistent/ffprobe") && e.contains("not found") && e.contains("bad_color"),
        "{e}"
    );

    let text = d.join("notes.mp4");
    std::fs::write(&text, "not a video\n").unwrap();
    let e = fails(&[text.clone(), good[1].clone()], &out, &[]);
    assert!(e.contains("notes.mp4") && e.contains("not a video"), "{e}");

    let zero = d.join("zero.mkv");
    std::fs::write(&zero, "").unwrap();
    let e = fails(&[good[0].clone(), zero], &out, &[]);
    assert!(e.contains("zero.mkv") && e.contains("empty"), "{e}");

    // A video cut short mid-file (an interrupted copy): FFmpeg decodes what is there and
    // reports the damage, which must fail the run rather than shorten it silently.
    let bytes = std::fs::read(&good[0]).unwrap();
    let cut = d.join("cut.mkv");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let before = std::fs::read(&cut).unwrap();
    let e = fails(&[cut.clone(), good[1].clone()], &out, &[]);
    assert!(e.contains("cut.mkv") && e.contains("truncated"), "{e}");
    assert_eq!(std::fs::read(&cut).unwrap(), before, "the input changed");

    // A grey video as colour is fine (replicated); a missing file is named.
    let e = fails(&[d.join("missing.mp4"), good[1].clone()], &out, &[]);
    assert!(e.contains("missing.mp4"), "{e}");
}

#[test]
fn sixteen_bit_thermal_video_is_read_at_16_bits() {
    if skip_without_ffmpeg() {
        return;
    }
    // The stress preset's thermal camera is 16-bit; FFV1 stores gray16le losslessly.
    let sc = build_scene("video-scene16", "stress", 12);
    let t0 = image::open(sc.all.join("thermal/000000.png")).unwrap();
    assert!(matches!(t0, image::DynamicImage::ImageLuma16(_)));
    let dir_out = sc.root.join("out_dir");
    segment_dir(&sc, &dir_out);
    let v = encode(
        &sc,
        "ffv1_16",
        FFV1,
        &["-c:v", "ffv1", "-pix_fmt", "gray16le"],
    );
    let out = sc.root.join("out_ffv1_16");
    ok(&segment_video(&sc, &v, &out, &[]));
    for e in std::fs::read_dir(dir_out.join("mask_thermal")).unwrap() {
        let name = e.unwrap().file_name();
        assert_eq!(
            gray(&out.join("mask_thermal").join(&name)),
            gray(&dir_out.join("mask_thermal").join(&name)),
            "{name:?}"
        );
        assert_eq!(
            gray(&out.join("mask").join(&name)),
            gray(&dir_out.join("mask").join(&name)),
            "{name:?}"
        );
    }
}

/// `segment` over the scene's lossless videos `name` into `out_<name>` (removed first), with
/// `program` (an executable script: `#!/bin/sh` and `body`) standing in for the FFmpeg
/// program that `env` names, and `extra` arguments; stderr piped. In a process group of its
/// own, as a shell gives a foreground job: the terminal's Ctrl-C goes to every process in it.
fn spawn_video_run(
    sc: &Scene,
    name: &str,
    (env, body): (&str, &str),
    extra: &[&str],
) -> (std::process::Child, PathBuf) {
    let v = encode(sc, name, FFV1, FFV1_GRAY);
    let out = sc.root.join(format!("out_{name}"));
    let _ = std::fs::remove_dir_all(&out);
    let program = sc.root.join(format!("{name}-{env}.sh"));
    std::fs::write(&program, format!("#!/bin/sh\n{body}\n")).unwrap();
    std::fs::set_permissions(
        &program,
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_thermovis"));
    cmd.args([
        "segment",
        "--color-video",
        s(&v[0]),
        "--thermal-video",
        s(&v[1]),
    ])
    .args(["--calib", s(&sc.calib), "--out", s(&out)])
    .args(extra)
    .env(env, &program)
    .stderr(std::process::Stdio::piped());
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    (cmd.spawn().unwrap(), out)
}

/// Ctrl-C at the terminal: SIGINT to the whole process group `pid` leads.
fn ctrl_c(pid: u32) {
    let kill = Command::new("kill")
        .args(["-INT", "--", &format!("-{pid}")])
        .status()
        .unwrap();
    assert!(kill.success());
}

/// Whether /proc is there to find a run's children; says so where not.
fn skip_without_proc() -> bool {
    let absent = !Path::new("/proc/self/stat").exists();
    if absent {
        thermovis::test_support::skip(format_args!("skipping: no /proc to find a run's children"));
    }
    absent
}

#[test]
fn ctrl_c_at_the_terminal_stops_a_video_run_as_interrupted() {
    if skip_without_ffmpeg() {
        return;
    }
    let sc = scene();
    // FFmpeg reading at the videos' own rate (10 frames/s), so that the run mostly waits on
    // it, as it does on a real-time source: the signal lands while FFmpeg is mid-stream.
    // FFmpeg writes the overlay and privacy videos too.
    let slow = ("THERMOVIS_FFMPEG", "exec ffmpeg -re \"$@\"");
    let extra = ["--train-frames", "20", "--video-out", "--privacy", "fill"];
    let (child, out) = spawn_video_run(sc, "interrupt", slow, &extra);
    let stage = sc
        .root
        .join(format!(".out_interrupt.partial-{}", child.id()));
    let t0 = std::time::Instant::now();
    while !stage.join("mask").is_dir() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(stage.is_dir(), "the run never staged its outputs");
    std::thread::sleep(std::time::Duration::from_millis(500));
    ctrl_c(child.id());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    assert!(!out.exists() && !stage.exists(), "left outputs: {err}");
}

/// The process ids whose parent is `pid` (from /proc).
fn children_of(pid: u32) -> Vec<u32> {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    dir.flatten()
        .filter_map(|e| {
            let child: u32 = e.file_name().to_str()?.parse().ok()?;
            let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
            // After the command's name in parentheses: state, then the parent's id.
            let after = &stat[stat.rfind(')')? + 1..];
            let ppid: u32 = after.split_whitespace().nth(1)?.parse().ok()?;
            (ppid == pid).then_some(child)
        })
        .collect()
}

/// A second Ctrl-C exits at once (status 130) and takes the run's FFmpeg children with it:
/// they run in process groups of their own, which the terminal's signal does not reach. Here
/// "FFmpeg" sleeps without sending a frame, so the first Ctrl-C cannot end the run.
#[test]
fn a_second_ctrl_c_exits_at_once_and_ends_ffmpeg() {
    if skip_without_ffmpeg() || skip_without_proc() {
        return;
    }
    let stuck = ("THERMOVIS_FFMPEG", "exec sleep 60");
    let (mut child, _out) = spawn_video_run(scene(), "interrupt2", stuck, &[]);
    // Until both readers run and nothing else does (ffprobe, which runs in the run's own
    // group, would take the Ctrl-C itself).
    let comm = |p: &u32| std::fs::read_to_string(format!("/proc/{p}/comm")).unwrap_or_default();
    let t0 = std::time::Instant::now();
    let mut ffmpeg = Vec::new();
    while !(ffmpeg.len() == 2 && ffmpeg.iter().all(|p| comm(p).trim() == "sleep"))
        && t0.elapsed().as_secs() < 60
    {
        std::thread::sleep(std::time::Duration::from_millis(20));
        ffmpeg = children_of(child.id());
    }
    assert_eq!(ffmpeg.len(), 2, "the run never started both readers");
    for _ in 0..2 {
        ctrl_c(child.id());
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    let t1 = std::time::Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        assert!(
            t1.elapsed().as_secs() < 10,
            "a second Ctrl-C did not end the run"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut err);
    }
    assert_eq!(status.code(), Some(130), "{err}");
    // Killed children of an exited parent are reaped by init: wait for them to go.
    let alive = |pid: &u32| std::path::Path::new(&format!("/proc/{pid}")).exists();
    let t2 = std::time::Instant::now();
    while ffmpeg.iter().any(alive) && t2.elapsed().as_secs() < 5 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let left: Vec<_> = ffmpeg.iter().filter(|p| alive(p)).collect();
    for p in &left {
        let _ = Command::new("kill")
            .args(["-KILL", &p.to_string()])
            .status();
    }
    assert!(
        left.is_empty(),
        "FFmpeg children {left:?} of {ffmpeg:?} outlived the run"
    );
}

/// A Ctrl-C while FFprobe reads a video's header (FFprobe runs in the run's own group, so
/// the signal ends it too) is reported as an interruption, not as an unreadable video.
#[test]
fn ctrl_c_while_probing_is_reported_as_an_interruption() {
    if skip_without_ffmpeg() || skip_without_proc() {
        return;
    }
    let stuck = ("THERMOVIS_FFPROBE", "exec sleep 60");
    let (child, out) = spawn_video_run(scene(), "interrupt3", stuck, &[]);
    let t0 = std::time::Instant::now();
    while children_of(child.id()).is_empty() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(
        !children_of(child.id()).is_empty(),
        "the run never started FFprobe"
    );
    ctrl_c(child.id());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("interrupted while opening the inputs"),
        "{err}"
    );
    assert!(!out.exists(), "{err}");
}
