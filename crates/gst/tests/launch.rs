//! `gst-launch-1.0` with the built plugin (`GST_PLUGIN_PATH`), over files made from a simulated
//! scene, checked against the library run the way `thermovis segment` runs it:
//! - PNG sequences (`multifilesrc ! pngdec`): lossless, masks and privacy frames bit-identical;
//! - FFV1 in Matroska through `filesrc ! decodebin ! videoconvert`, the README's pipeline shape:
//!   FFV1 is lossless (BGRx for colour, GRAY8 for thermal), so bit-identical too.
//!
//! Skips with a printed reason when `gst-launch-1.0`, the elements used or the built plugin
//! cannot be found.

use image::{GrayImage, RgbImage};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use thermovis::bgs::{CodebookModel, ColorFrame, ThermalModel};
use thermovis::fuse::{Method, Pipeline, PipelineConfig, RigGeometry};
use thermovis::privacy::{apply_privacy, privacy_mask, PrivacyMode, DEFAULT_PRIVACY_MARGIN_PX};
use thermovis_sim::scene::ThermalImage;
use thermovis_sim::true_calib::true_calibration;

const FRAMES: usize = 20;
const TRAIN: usize = 6;
const TIMEOUT: Duration = Duration::from_secs(120);

fn have(tool: &str, arg: &str) -> bool {
    Command::new(tool)
        .arg(arg)
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// A folder holding only the plugin built with this test (cargo leaves it beside the test
/// binary), so the scan sees nothing else; `None` (with a reason) when it is missing.
fn plugin_dir(tag: &str, elements: &[&str]) -> Option<PathBuf> {
    if !have("gst-launch-1.0", "--version") {
        thermovis::test_support::skip(format_args!(
            "skipping: gst-launch-1.0 not found (apt package gstreamer1.0-tools)"
        ));
        return None;
    }
    for e in elements {
        if !have("gst-inspect-1.0", e) {
            thermovis::test_support::skip(format_args!(
                "skipping: GStreamer element {e} not installed"
            ));
            return None;
        }
    }
    let exe = std::env::current_exe().ok()?;
    let so = exe.parent()?.join("libgstthermovis.so");
    if !so.is_file() {
        thermovis::test_support::skip(format_args!(
            "skipping: built plugin {} not found",
            so.display()
        ));
        return None;
    }
    // One folder per test, written by rename: a running gst-launch of another test keeps the
    // file it mapped (overwriting a loaded library in place crashes the process using it).
    let dir =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("gst-thermovis-plugin-{tag}"));
    std::fs::create_dir_all(&dir).ok()?;
    let part = dir.join("libgstthermovis.so.part");
    std::fs::copy(&so, &part).ok()?;
    std::fs::rename(&part, dir.join("libgstthermovis.so")).ok()?;
    Some(dir)
}

/// Runs gst-launch-1.0 with the plugin; panics on failure or when it runs past [`TIMEOUT`].
fn launch(plugin: &Path, work: &Path, args: &str) {
    let mut child = Command::new("gst-launch-1.0")
        .arg("-q")
        .args(args.split_whitespace())
        .current_dir(work)
        .env("GST_PLUGIN_PATH", plugin)
        .env("GST_REGISTRY", work.join("registry.bin"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("gst-launch-1.0 starts");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                use std::io::Read;
                let _ = e.read_to_string(&mut err);
            }
            assert!(status.success(), "gst-launch-1.0 {args} failed: {err}");
            return;
        }
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            panic!("gst-launch-1.0 {args} hung for {TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

struct Scene {
    dir: PathBuf,
    color: Vec<RgbImage>,
    thermal: Vec<ThermalImage>,
    expected_masks: Vec<GrayImage>,
    expected_privacy: Vec<RgbImage>,
}

/// What the FFV1/Matroska tests need besides the plugin.
const FFV1_ELEMENTS: &[&str] = &[
    "multifilesrc",
    "pngdec",
    "videoconvert",
    "avenc_ffv1",
    "avdec_ffv1",
    "matroskamux",
    "matroskademux",
    "decodebin",
];

/// Encodes a scene's PNG streams as `color.mkv` (BGRx) and `thermal.mkv` (GRAY8), FFV1.
fn encode_ffv1(plugin: &Path, dir: &Path) {
    for (d, format) in [("color", "BGRx"), ("thermal", "GRAY8")] {
        launch(
            plugin,
            dir,
            &format!(
                "multifilesrc location={d}/%06d.png index=0 caps=image/png,framerate=20/1 ! pngdec \
                 ! videoconvert ! video/x-raw,format={format} ! avenc_ffv1 ! matroskamux \
                 ! filesink location={d}.mkv"
            ),
        );
    }
}

/// Renders the whiteboard scene as PNG sequences plus its true calibration, and the library's
/// masks and blur-privacy frames for it.
fn scene(name: &str) -> Scene {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("gst-launch-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    for d in ["color", "thermal", "out/mask", "out/video"] {
        std::fs::create_dir_all(dir.join(d)).unwrap();
    }
    let s = thermovis_sim::scene::preset("whiteboard", 5, Some(FRAMES)).unwrap();
    let r = s.renderer();
    let (color, thermal): (Vec<RgbImage>, Vec<ThermalImage>) = (0..FRAMES)
        .map(|i| {
            let f = r.render_frame(i);
            (f.color, f.thermal)
        })
        .unzip();
    for (i, (c, t)) in color.iter().zip(&thermal).enumerate() {
        c.save(dir.join(format!("color/{i:06}.png"))).unwrap();
        match t {
            ThermalImage::Eight(g) => g.save(dir.join(format!("thermal/{i:06}.png"))).unwrap(),
            ThermalImage::Sixteen(_) => panic!("the whiteboard preset has 8-bit thermal"),
        }
    }
    let calib = true_calibration(&s.rig, (1.0, 14.0), 3.0, 5).unwrap();
    std::fs::write(dir.join("calib.toml"), calib.to_toml()).unwrap();

    let cfg = PipelineConfig::default();
    let cf: Vec<ColorFrame> = color.iter().take(TRAIN).map(ColorFrame::Rgb).collect();
    let tf: Vec<_> = thermal.iter().take(TRAIN).map(|t| t.as_frame()).collect();
    let codebook = CodebookModel::train(cfg.codebook, &cf).unwrap();
    let tm = ThermalModel::train_median(cfg.thermal, &tf).unwrap();
    let geometry = RigGeometry::calibrated(&calib).unwrap();
    let mut p = Pipeline::new(cfg.fusion, Method::Fused, geometry, codebook, tm, None).unwrap();
    let mut expected_masks = Vec::new();
    let mut expected_privacy = Vec::new();
    for (c, t) in color.iter().zip(&thermal) {
        let out = p.process(ColorFrame::Rgb(c), t.as_frame()).unwrap();
        let mut v = c.clone();
        let mode = PrivacyMode::Blur { radius: 8 };
        let hide = privacy_mask(&out.privacy_evidence(), DEFAULT_PRIVACY_MARGIN_PX);
        apply_privacy(&mut v, &hide, mode, None).unwrap();
        expected_masks.push(out.mask.into_gray());
        expected_privacy.push(v);
    }
    let fg: usize = expected_masks
        .iter()
        .map(|m| m.as_raw().iter().filter(|&&v| v > 0).count())
        .sum();
    assert!(fg > 1000, "the scene has people ({fg} foreground pixels)");
    Scene {
        dir,
        color,
        thermal,
        expected_masks,
        expected_privacy,
    }
}

/// The element's outputs (mask and privacy PNGs, tracks) against the library's.
fn check_outputs(s: &Scene) {
    for i in 0..FRAMES {
        let m = image::open(s.dir.join(format!("out/mask/{i:06}.png")))
            .unwrap_or_else(|e| panic!("mask {i}: {e}"))
            .into_luma8();
        assert!(
            m == s.expected_masks[i],
            "frame {i}: mask differs from the library's"
        );
        let v = image::open(s.dir.join(format!("out/video/{i:06}.png")))
            .unwrap()
            .into_rgb8();
        assert!(
            v == s.expected_privacy[i],
            "frame {i}: privacy frame differs"
        );
    }
    assert!(!s.dir.join(format!("out/mask/{FRAMES:06}.png")).exists());
    let tracks = std::fs::read_to_string(s.dir.join("out/tracks.jsonl")).unwrap();
    assert_eq!(tracks.lines().count(), FRAMES);
    assert_eq!(s.color.len(), s.thermal.len());
}

const OUTPUTS: &str = "f.mask ! queue ! pngenc ! multifilesink location=out/mask/%06d.png \
     f.video ! queue ! pngenc ! multifilesink location=out/video/%06d.png \
     f.tracks ! queue ! filesink location=out/tracks.jsonl";

#[test]
fn gst_launch_over_png_sequences_matches_the_library() {
    let Some(plugin) = plugin_dir("png", &["multifilesrc", "pngdec", "pngenc", "videoconvert"])
    else {
        return;
    };
    let s = scene("png");
    let src = |d: &str| {
        format!("multifilesrc location={d}/%06d.png index=0 caps=image/png,framerate=20/1 ! pngdec")
    };
    launch(
        &plugin,
        &s.dir,
        &format!(
            "thermovisfuse name=f calibration=calib.toml train-frames={TRAIN} privacy=blur \
             {} ! videoconvert ! f.color {} ! f.thermal {OUTPUTS}",
            src("color"),
            src("thermal")
        ),
    );
    check_outputs(&s);
    eprintln!("gst-launch over PNG: {FRAMES} masks bit-identical to the library's");
    compare_with_cli(&s);
}

fn newest_mtime(dir: &Path) -> Option<std::time::SystemTime> {
    let mut newest = None;
    for e in std::fs::read_dir(dir).ok()?.flatten() {
        let p = e.path();
        let t = if p.is_dir() {
            newest_mtime(&p)
        } else {
            e.metadata().and_then(|m| m.modified()).ok()
        };
        newest = newest.max(t);
    }
    newest
}

/// `thermovis segment` itself on the same PNG sequence, when its binary is fresh: the one named
/// by `THERMOVIS_BIN` (the main workspace's test that runs these passes its own), else one
/// beside this test's build.
fn compare_with_cli(s: &Scene) {
    let Some(bin) = std::env::var_os("THERMOVIS_BIN")
        .map(PathBuf::from)
        .or_else(|| {
            std::env::current_exe()
                .ok()
                .and_then(|e| Some(e.parent()?.parent()?.join("thermovis")))
        })
        .filter(|b| b.is_file())
    else {
        thermovis::test_support::skip(format_args!(
            "skipping the thermovis segment comparison: the CLI binary is not built"
        ));
        return;
    };
    let built = std::fs::metadata(&bin).and_then(|m| m.modified()).ok();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let newest_source = ["core/src", "cli/src"]
        .iter()
        .filter_map(|d| newest_mtime(&root.join(d)))
        .max();
    if built.is_none() || newest_source > built {
        thermovis::test_support::skip(format_args!(
            "skipping the thermovis segment comparison: {} is older than the sources",
            bin.display()
        ));
        return;
    }
    let out = s.dir.with_extension("segment");
    let _ = std::fs::remove_dir_all(&out);
    let status = Command::new(&bin)
        .arg("--quiet")
        .arg("segment")
        .arg(&s.dir)
        .arg("--calib")
        .arg(s.dir.join("calib.toml"))
        .arg("--out")
        .arg(&out)
        .args(["--train-frames", &TRAIN.to_string(), "--privacy", "blur"])
        .status()
        .expect("thermovis runs");
    assert!(status.success(), "thermovis segment failed");
    for i in 0..FRAMES {
        let name = format!("{i:06}.png");
        let cli = image::open(out.join("mask").join(&name))
            .unwrap()
            .into_luma8();
        let element = image::open(s.dir.join("out/mask").join(&name))
            .unwrap()
            .into_luma8();
        assert!(
            cli == element,
            "frame {i}: element mask differs from thermovis segment's"
        );
        let cli = image::open(out.join("privacy").join(&name))
            .unwrap()
            .into_rgb8();
        let element = image::open(s.dir.join("out/video").join(&name))
            .unwrap()
            .into_rgb8();
        assert!(
            cli == element,
            "frame {i}: privacy frame differs from thermovis segment's"
        );
    }
    eprintln!(
        "gst-launch over PNG: {FRAMES} masks equal thermovis segment's ({})",
        bin.display()
    );
}

#[test]
fn gst_launch_filesrc_decodebin_over_lossless_video_matches_the_library() {
    // Its outputs are PNG files too.
    let Some(plugin) = plugin_dir("ffv1", &[FFV1_ELEMENTS, &["pngenc"]].concat()) else {
        return;
    };
    let s = scene("ffv1");
    encode_ffv1(&plugin, &s.dir);
    launch(
        &plugin,
        &s.dir,
        &format!(
            "thermovisfuse name=f calibration=calib.toml train-frames={TRAIN} privacy=blur \
             filesrc location=color.mkv ! decodebin ! videoconvert ! f.color \
             filesrc location=thermal.mkv ! decodebin ! videoconvert ! f.thermal {OUTPUTS}"
        ),
    );
    check_outputs(&s);
    eprintln!("gst-launch over FFV1/Matroska: {FRAMES} masks bit-identical to the library's");
}

/// A flushing seek on a file pipeline: both branches flush and restart at the seek position,
/// the element keeps its trained models and pairs again, and the stream still ends.
#[test]
fn a_flushing_seek_restarts_pairing_on_both_branches() {
    use gst::prelude::*;
    let Some(plugin) = plugin_dir("seek", FFV1_ELEMENTS) else {
        return;
    };
    if let Err(e) = gst::init().and_then(|_| {
        gstthermovis::plugin_register_static()
            .map_err(|e| gst::glib::Error::new(gst::CoreError::Failed, &e.to_string()))
    }) {
        thermovis::test_support::skip(format_args!("skipping: {e}"));
        return;
    }
    let s = scene("seek");
    encode_ffv1(&plugin, &s.dir);
    let p = |f: &str| s.dir.join(f).display().to_string();
    let pipeline = gst::parse::launch(&format!(
        "thermovisfuse name=f calibration={} train-frames={TRAIN} \
         filesrc location={} ! decodebin ! videoconvert ! f.color \
         filesrc location={} ! decodebin ! videoconvert ! f.thermal \
         f.mask ! queue ! appsink name=m sync=false",
        p("calib.toml"),
        p("color.mkv"),
        p("thermal.mkv")
    ))
    .unwrap()
    .downcast::<gst::Pipeline>()
    .unwrap();
    let sink = pipeline
        .by_name("m")
        .unwrap()
        .downcast::<gst_app::AppSink>()
        .unwrap();
    let pts = std::sync::Arc::new(std::sync::Mutex::new(Vec::<u64>::new()));
    let store = pts.clone();
    sink.set_callbacks(
        gst_app::AppSinkCallbacks::builder()
            .new_sample(move |s| {
                let sample = s.pull_sample().map_err(|_| gst::FlowError::Eos)?;
                if let Some(t) = sample.buffer().and_then(|b| b.pts()) {
                    store.lock().unwrap().push(t.nseconds());
                }
                Ok(gst::FlowSuccess::Ok)
            })
            .build(),
    );
    let bus = pipeline.bus().unwrap();
    let wait = |types: &[gst::MessageType]| -> gst::Message {
        let mut all = types.to_vec();
        all.push(gst::MessageType::Error);
        let m = bus
            .timed_pop_filtered(gst::ClockTime::from_seconds(TIMEOUT.as_secs()), &all)
            .expect("the pipeline answered in time");
        if let gst::MessageView::Error(e) = m.view() {
            panic!("bus error: {} ({:?})", e.error(), e.debug());
        }
        m
    };
    pipeline.set_state(gst::State::Paused).unwrap();
    wait(&[gst::MessageType::AsyncDone]);
    let seek_to = 10 * 50_000_000u64;
    pipeline
        .seek_simple(
            gst::SeekFlags::FLUSH | gst::SeekFlags::ACCURATE,
            gst::ClockTime::from_nseconds(seek_to),
        )
        .unwrap();
    wait(&[gst::MessageType::AsyncDone]);
    pipeline.set_state(gst::State::Playing).unwrap();
    wait(&[gst::MessageType::Eos]);
    let pairs: u64 = pipeline.by_name("f").unwrap().property("pairs");
    pipeline.set_state(gst::State::Null).unwrap();
    let pts = pts.lock().unwrap().clone();
    // After the seek: every frame from the seek position to the end, once, in order.
    let want: Vec<u64> = (10..FRAMES as u64).map(|i| i * 50_000_000).collect();
    let tail = &pts[pts.len().saturating_sub(want.len())..];
    assert_eq!(tail, &want[..], "mask timestamps {pts:?}");
    assert!(pairs >= want.len() as u64 + TRAIN as u64, "{pairs} pairs");
    eprintln!(
        "seek: {} masks in all, {} after the seek, {pairs} pairs",
        pts.len(),
        want.len()
    );
}
