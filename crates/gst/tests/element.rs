//! `thermovisfuse` in in-process pipelines (`appsrc` → element → `appsink`) over frames rendered
//! from the simulated scenes, against the library run directly on the same frames the way
//! `thermovis segment` runs it (train on the first N pairs: codebook, thermal median; then every
//! pair through `Pipeline::process`). Raw buffers, so the masks must be bit-identical.
//!
//! Skips with a printed reason when GStreamer or its `app` elements cannot be loaded.

use gst::glib;
use gst::prelude::*;
use image::{GrayImage, RgbImage};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;
use thermovis::bgs::{CodebookModel, ColorFrame, ThermalModel};
use thermovis::calib::Calibration;
use thermovis::fuse::{FrameOutput, Method, Pipeline, PipelineConfig, RigGeometry};
use thermovis::privacy::{apply_privacy, privacy_mask, PrivacyMode, DEFAULT_PRIVACY_MARGIN_PX};
use thermovis_sim::scene::ThermalImage;
use thermovis_sim::true_calib::true_calibration;

/// A pipeline that has not ended by then has hung.
const TIMEOUT: Duration = Duration::from_secs(120);
const FPS: u64 = 20;
const PERIOD_NS: u64 = 1_000_000_000 / FPS;

fn gst_ready() -> bool {
    static READY: OnceLock<Result<(), String>> = OnceLock::new();
    let r = READY.get_or_init(|| {
        gst::init().map_err(|e| format!("gst::init failed: {e}"))?;
        gstthermovis::plugin_register_static()
            .map_err(|e| format!("cannot register the plugin: {e}"))?;
        for f in ["appsrc", "appsink", "queue", "thermovisfuse"] {
            if gst::ElementFactory::find(f).is_none() {
                return Err(format!(
                    "element {f} not available (gstreamer1.0-plugins-base?)"
                ));
            }
        }
        Ok(())
    });
    match r {
        Ok(()) => true,
        Err(e) => {
            thermovis::test_support::skip(format_args!("skipping: {e}"));
            false
        }
    }
}

/// Rendered frames of a preset and its true calibration, written to a TOML file.
struct Frames {
    color: Vec<RgbImage>,
    thermal: Vec<ThermalImage>,
    calib: Calibration,
    calib_path: PathBuf,
}

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gst-thermovis");
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn render(preset: &str, n: usize) -> Frames {
    let scene = thermovis_sim::scene::preset(preset, 3, Some(n)).unwrap();
    let r = scene.renderer();
    let (color, thermal) = (0..n)
        .map(|i| {
            let f = r.render_frame(i);
            (f.color, f.thermal)
        })
        .unzip();
    let calib = true_calibration(&scene.rig, (1.0, 14.0), 3.0, 3).unwrap();
    let calib_path = tmp(&format!("{preset}-calib.toml"));
    std::fs::write(&calib_path, calib.to_toml()).unwrap();
    Frames {
        color,
        thermal,
        calib,
        calib_path,
    }
}

/// 8-bit thermal, thermal camera as large as the colour one.
fn whiteboard() -> &'static Frames {
    static F: OnceLock<Frames> = OnceLock::new();
    F.get_or_init(|| render("whiteboard", 24))
}

/// 16-bit thermal at 160×120 with lens distortion.
fn stress() -> &'static Frames {
    static F: OnceLock<Frames> = OnceLock::new();
    F.get_or_init(|| render("stress", 16))
}

/// The library run as `thermovis segment` does it.
fn library_run(
    color: &[&RgbImage],
    thermal: &[&ThermalImage],
    geometry: RigGeometry,
    method: Method,
    warp: Option<thermovis::geom::Homography<thermovis::geom::ThermalPx, thermovis::geom::ColorPx>>,
    train: usize,
) -> Vec<FrameOutput> {
    let cfg = PipelineConfig::default();
    let cf: Vec<ColorFrame> = color
        .iter()
        .take(train)
        .map(|c| ColorFrame::Rgb(c))
        .collect();
    let tf: Vec<_> = thermal.iter().take(train).map(|t| t.as_frame()).collect();
    let codebook = CodebookModel::train(cfg.codebook, &cf).unwrap();
    let tm = if tf.len() < 3 {
        ThermalModel::train(cfg.thermal, &tf)
    } else {
        ThermalModel::train_median(cfg.thermal, &tf)
    }
    .unwrap();
    let mut p = Pipeline::new(cfg.fusion, method, geometry, codebook, tm, warp).unwrap();
    color
        .iter()
        .zip(thermal)
        .map(|(c, t)| p.process(ColorFrame::Rgb(c), t.as_frame()).unwrap())
        .collect()
}

#[derive(Clone, Copy, PartialEq)]
enum ColorFormat {
    Rgb,
    Bgrx,
}

fn color_buffer(img: &RgbImage, f: ColorFormat) -> (gst::Buffer, gst::Caps) {
    let (w, h) = img.dimensions();
    let (format, bytes) = match f {
        ColorFormat::Rgb => (gst_video::VideoFormat::Rgb, img.as_raw().clone()),
        ColorFormat::Bgrx => (
            gst_video::VideoFormat::Bgrx,
            img.pixels()
                .flat_map(|p| [p.0[2], p.0[1], p.0[0], 0xAB])
                .collect(),
        ),
    };
    (raw(format, w, h, &bytes), caps(format, w, h))
}

fn thermal_buffer(t: &ThermalImage) -> (gst::Buffer, gst::Caps) {
    match t {
        ThermalImage::Eight(i) => {
            let (w, h) = i.dimensions();
            let f = gst_video::VideoFormat::Gray8;
            (raw(f, w, h, i.as_raw()), caps(f, w, h))
        }
        ThermalImage::Sixteen(i) => {
            let (w, h) = i.dimensions();
            let f = gst_video::VideoFormat::Gray16Le;
            let bytes: Vec<u8> = i.as_raw().iter().flat_map(|v| v.to_le_bytes()).collect();
            (raw(f, w, h, &bytes), caps(f, w, h))
        }
    }
}

fn caps(f: gst_video::VideoFormat, w: u32, h: u32) -> gst::Caps {
    gst_video::VideoInfo::builder(f, w, h)
        .fps(gst::Fraction::new(FPS as i32, 1))
        .build()
        .unwrap()
        .to_caps()
        .unwrap()
}

/// Tightly packed rows into a buffer with GStreamer's default strides.
fn raw(f: gst_video::VideoFormat, w: u32, h: u32, tight: &[u8]) -> gst::Buffer {
    let info = gst_video::VideoInfo::builder(f, w, h).build().unwrap();
    let stride = info.stride()[0] as usize;
    let row = tight.len() / h as usize;
    let mut data = vec![0u8; info.size()];
    for (s, d) in tight.chunks_exact(row).zip(data.chunks_mut(stride)) {
        d[..row].copy_from_slice(s);
    }
    gst::Buffer::from_mut_slice(data)
}

/// What one element run produced.
#[derive(Default)]
struct Run {
    masks: Vec<(Option<u64>, GrayImage)>,
    video: Vec<(Option<u64>, RgbImage)>,
    tracks: Vec<String>,
    error: Option<String>,
    warnings: Vec<String>,
    eos: bool,
    stats: Option<(u64, u64, u64)>,
    pairs: u64,
    dropped: (u64, u64),
}

type Feed = Vec<(u64, gst::Buffer, gst::Caps)>;

fn appsink(samples: Arc<Mutex<Vec<gst::Sample>>>) -> gst_app::AppSink {
    gst_app::AppSink::builder()
        .sync(false)
        .callbacks(
            gst_app::AppSinkCallbacks::builder()
                .new_sample(move |s| {
                    let sample = s.pull_sample().map_err(|_| gst::FlowError::Eos)?;
                    samples.lock().unwrap().push(sample);
                    Ok(gst::FlowSuccess::Ok)
                })
                .build(),
        )
        .build()
}

fn plane(sample: &gst::Sample) -> (Option<u64>, u32, u32, Vec<u8>) {
    let info = gst_video::VideoInfo::from_caps(sample.caps().unwrap()).unwrap();
    let buf = sample.buffer().unwrap();
    let map = buf.map_readable().unwrap();
    let bpp = info.format_info().pixel_stride()[0] as usize;
    let row = info.width() as usize * bpp;
    let stride = info.stride()[0] as usize;
    let tight = map
        .chunks(stride)
        .take(info.height() as usize)
        .flat_map(|r| r[..row].to_vec())
        .collect();
    (
        buf.pts().map(|p| p.nseconds()),
        info.width(),
        info.height(),
        tight,
    )
}

/// Runs `appsrc ! thermovisfuse ! appsink` ×3 with `props` on the element.
fn run_element(props: &[(&str, glib::Value)], color: Feed, thermal: Feed) -> Run {
    let pipeline = gst::Pipeline::new();
    let src = |feed: &Feed| {
        let first = feed
            .first()
            .map(|f| f.2.clone())
            .unwrap_or_else(|| caps(gst_video::VideoFormat::Gray8, 320, 240));
        gst_app::AppSrc::builder()
            .format(gst::Format::Time)
            .max_bytes(0)
            .block(false)
            .caps(&first)
            .build()
    };
    let (csrc, tsrc) = (src(&color), src(&thermal));
    let fuse = gst::ElementFactory::make("thermovisfuse").build().unwrap();
    for (k, v) in props {
        fuse.set_property_from_value(k, v);
    }
    let store = || Arc::new(Mutex::new(Vec::<gst::Sample>::new()));
    let (ms, vs, ks) = (store(), store(), store());
    let (m, v, k) = (
        appsink(ms.clone()),
        appsink(vs.clone()),
        appsink(ks.clone()),
    );
    // A queue on each src pad, as after a demuxer: the element pushes its three outputs from one
    // thread, and a sink blocked in preroll on one would otherwise starve the others.
    let queues: Vec<gst::Element> = (0..3)
        .map(|_| gst::ElementFactory::make("queue").build().unwrap())
        .collect();
    pipeline
        .add_many([
            csrc.upcast_ref::<gst::Element>(),
            tsrc.upcast_ref(),
            &fuse,
            m.upcast_ref(),
            v.upcast_ref(),
            k.upcast_ref(),
        ])
        .unwrap();
    pipeline.add_many(&queues).unwrap();
    csrc.link_pads(None, &fuse, Some("color")).unwrap();
    tsrc.link_pads(None, &fuse, Some("thermal")).unwrap();
    for ((pad, sink), q) in ["mask", "video", "tracks"]
        .into_iter()
        .zip([
            m.upcast_ref::<gst::Element>(),
            v.upcast_ref(),
            k.upcast_ref(),
        ])
        .zip(&queues)
    {
        fuse.link_pads(Some(pad), q, None).unwrap();
        q.link(sink).unwrap();
    }
    let mut run = Run::default();
    let bus = pipeline.bus().unwrap();
    let started = pipeline.set_state(gst::State::Playing).is_ok();
    if started {
        for (feed, src) in [(color, &csrc), (thermal, &tsrc)] {
            let mut last_caps: Option<gst::Caps> = None;
            for (pts, mut buf, caps) in feed {
                if last_caps.as_ref() != Some(&caps) {
                    src.set_caps(Some(&caps));
                    last_caps = Some(caps);
                }
                buf.make_mut().set_pts(gst::ClockTime::from_nseconds(pts));
                buf.make_mut()
                    .set_duration(gst::ClockTime::from_nseconds(PERIOD_NS));
                // A refused buffer (the element answered EOS or an error) ends this feed.
                if src.push_buffer(buf).is_err() {
                    break;
                }
            }
            let _ = src.end_of_stream();
        }
    }
    loop {
        let msg = bus.timed_pop_filtered(
            gst::ClockTime::from_nseconds(TIMEOUT.as_nanos() as u64),
            &[
                gst::MessageType::Eos,
                gst::MessageType::Error,
                gst::MessageType::Warning,
                gst::MessageType::Element,
            ],
        );
        let Some(msg) = msg else {
            panic!("the pipeline neither ended nor failed within {TIMEOUT:?}");
        };
        match msg.view() {
            gst::MessageView::Eos(_) => {
                run.eos = true;
                break;
            }
            gst::MessageView::Error(e) => {
                run.error = Some(format!(
                    "{} ({})",
                    e.error(),
                    e.debug().map(|d| d.to_string()).unwrap_or_default()
                ));
                break;
            }
            gst::MessageView::Warning(w) => run.warnings.push(format!(
                "{} ({})",
                w.error(),
                w.debug().map(|d| d.to_string()).unwrap_or_default()
            )),
            gst::MessageView::Element(e) => {
                if let Some(s) = e.structure().filter(|s| s.name() == "thermovisfuse-stats") {
                    let g = |k: &str| s.get::<u64>(k).unwrap();
                    run.stats = Some((g("pairs"), g("dropped-color"), g("dropped-thermal")));
                }
            }
            _ => {}
        }
    }
    run.pairs = fuse.property("pairs");
    run.dropped = (
        fuse.property("dropped-color"),
        fuse.property("dropped-thermal"),
    );
    pipeline.set_state(gst::State::Null).unwrap();
    for s in ms.lock().unwrap().iter() {
        let (pts, w, h, px) = plane(s);
        run.masks
            .push((pts, GrayImage::from_raw(w, h, px).unwrap()));
    }
    for s in vs.lock().unwrap().iter() {
        let (pts, w, h, px) = plane(s);
        run.video.push((pts, RgbImage::from_raw(w, h, px).unwrap()));
    }
    for s in ks.lock().unwrap().iter() {
        let map = s.buffer().unwrap().map_readable().unwrap();
        run.tracks.push(String::from_utf8(map.to_vec()).unwrap());
    }
    run
}

fn feeds(
    f: &Frames,
    format: ColorFormat,
    keep: impl Fn(usize) -> bool,
    t_offset_ns: u64,
) -> (Feed, Feed) {
    let color = f
        .color
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let (b, caps) = color_buffer(c, format);
            (i as u64 * PERIOD_NS, b, caps)
        })
        .collect();
    let thermal = f
        .thermal
        .iter()
        .enumerate()
        .filter(|(i, _)| keep(*i))
        .map(|(i, t)| {
            let (b, caps) = thermal_buffer(t);
            (i as u64 * PERIOD_NS + t_offset_ns, b, caps)
        })
        .collect();
    (color, thermal)
}

fn props_calibrated(
    f: &Frames,
    method: &str,
    privacy: &str,
    train: u32,
) -> Vec<(&'static str, glib::Value)> {
    let fuse = gst::ElementFactory::make("thermovisfuse").build().unwrap();
    let e = |name: &str, nick: &str| {
        let pspec = fuse.find_property(name).unwrap();
        let ec = glib::EnumClass::with_type(pspec.value_type()).unwrap();
        ec.to_value_by_nick(nick).unwrap()
    };
    vec![
        ("calibration", f.calib_path.to_str().unwrap().to_value()),
        ("method", e("method", method)),
        ("privacy", e("privacy", privacy)),
        ("train-frames", train.to_value()),
    ]
}

/// Masks, privacy frames and tracks equal the library's, frame by frame.
fn check_equal(
    run: &Run,
    expected: &[FrameOutput],
    color: &[&RgbImage],
    pts: &[u64],
    privacy: Option<PrivacyMode>,
) {
    assert!(run.error.is_none(), "unexpected error: {:?}", run.error);
    assert!(run.eos);
    assert_eq!(run.masks.len(), expected.len(), "one mask per pair");
    assert_eq!(run.video.len(), expected.len());
    assert_eq!(run.tracks.len(), expected.len());
    let mut fg = 0;
    for (i, e) in expected.iter().enumerate() {
        let (p, m) = &run.masks[i];
        assert_eq!(
            *p,
            Some(pts[i]),
            "frame {i}: mask carries the colour timestamp"
        );
        assert!(
            m == e.mask.as_gray(),
            "frame {i}: element mask differs from the library's"
        );
        fg += e.mask.count_foreground();
        let mut want = color[i].clone();
        if let Some(mode) = privacy {
            let hide = privacy_mask(&e.privacy_evidence(), DEFAULT_PRIVACY_MARGIN_PX);
            apply_privacy(&mut want, &hide, mode, None).unwrap();
        }
        assert!(run.video[i].1 == want, "frame {i}: privacy frame differs");
        // Compared as text: serde_json's default float parsing may be 1 ulp off.
        let want = serde_json::json!({ "frame": i, "pts": pts[i], "objects": e.objects });
        assert_eq!(run.tracks[i], format!("{want}\n"), "frame {i}: tracks");
        let line: serde_json::Value = serde_json::from_str(run.tracks[i].trim_end()).unwrap();
        assert_eq!(line["frame"], i as u64);
    }
    // The comparison means something only if people were found.
    assert!(fg > 1000, "only {fg} foreground pixels in the whole run");
}

#[test]
fn whiteboard_masks_equal_the_library_bit_for_bit() {
    if !gst_ready() {
        return;
    }
    let f = whiteboard();
    let (c, t) = feeds(f, ColorFormat::Rgb, |_| true, 0);
    let run = run_element(&props_calibrated(f, "fused", "fill", 6), c, t);
    let colors: Vec<&RgbImage> = f.color.iter().collect();
    let thermals: Vec<&ThermalImage> = f.thermal.iter().collect();
    let geometry = RigGeometry::calibrated(&f.calib).unwrap();
    let expected = library_run(&colors, &thermals, geometry, Method::Fused, None, 6);
    let pts: Vec<u64> = (0..colors.len() as u64).map(|i| i * PERIOD_NS).collect();
    check_equal(&run, &expected, &colors, &pts, Some(PrivacyMode::default()));
    assert_eq!(run.stats, Some((24, 0, 0)));
    eprintln!(
        "whiteboard: {} frames, masks bit-identical to the library's",
        run.masks.len()
    );
}

#[test]
fn stress_gray16_and_bgrx_input_equal_the_library() {
    if !gst_ready() {
        return;
    }
    let f = stress();
    assert!(matches!(f.thermal[0], ThermalImage::Sixteen(_)));
    let (c, t) = feeds(f, ColorFormat::Bgrx, |_| true, 0);
    let run = run_element(&props_calibrated(f, "fused", "none", 5), c, t);
    let colors: Vec<&RgbImage> = f.color.iter().collect();
    let thermals: Vec<&ThermalImage> = f.thermal.iter().collect();
    let geometry = RigGeometry::calibrated(&f.calib).unwrap();
    let expected = library_run(&colors, &thermals, geometry, Method::Fused, None, 5);
    let pts: Vec<u64> = (0..colors.len() as u64).map(|i| i * PERIOD_NS).collect();
    check_equal(&run, &expected, &colors, &pts, None);
}

#[test]
fn warp_and_registered_modes_equal_the_library() {
    if !gst_ready() {
        return;
    }
    let f = whiteboard();
    let colors: Vec<&RgbImage> = f.color.iter().collect();
    let thermals: Vec<&ThermalImage> = f.thermal.iter().collect();
    let pts: Vec<u64> = (0..colors.len() as u64).map(|i| i * PERIOD_NS).collect();

    let (c, t) = feeds(f, ColorFormat::Rgb, |_| true, 0);
    let run = run_element(&props_calibrated(f, "warp", "none", 4), c, t);
    let geometry = RigGeometry::calibrated(&f.calib).unwrap();
    let expected = library_run(&colors, &thermals, geometry, Method::Warp, f.calib.warp, 4);
    check_equal(&run, &expected, &colors, &pts, None);

    let (c, t) = feeds(f, ColorFormat::Rgb, |_| true, 0);
    let props = vec![
        ("registered", true.to_value()),
        ("train-frames", 4u32.to_value()),
    ];
    let run = run_element(&props, c, t);
    let (w, h) = colors[0].dimensions();
    let expected = library_run(
        &colors,
        &thermals,
        RigGeometry::registered([w, h]),
        Method::Fused,
        None,
        4,
    );
    check_equal(&run, &expected, &colors, &pts, None);
}

#[test]
fn mismatched_frame_rates_and_dropped_frames_pair_by_timestamp() {
    if !gst_ready() {
        return;
    }
    let f = whiteboard();
    // Thermal at half the colour rate, frame 10 lost, 3 ms late; tolerance 10 ms.
    let keep = |i: usize| i % 2 == 0 && i != 10;
    let (c, t) = feeds(f, ColorFormat::Rgb, keep, 3_000_000);
    let mut props = props_calibrated(f, "fused", "none", 4);
    props.push(("tolerance", 10_000_000u64.to_value()));
    let run = run_element(&props, c, t);
    let idx: Vec<usize> = (0..f.color.len()).filter(|&i| keep(i)).collect();
    let colors: Vec<&RgbImage> = idx.iter().map(|&i| &f.color[i]).collect();
    let thermals: Vec<&ThermalImage> = idx.iter().map(|&i| &f.thermal[i]).collect();
    let geometry = RigGeometry::calibrated(&f.calib).unwrap();
    let expected = library_run(&colors, &thermals, geometry, Method::Fused, None, 4);
    let pts: Vec<u64> = idx.iter().map(|&i| i as u64 * PERIOD_NS).collect();
    check_equal(&run, &expected, &colors, &pts, None);
    let paired = idx.len() as u64;
    let dropped_color = f.color.len() as u64 - paired;
    assert_eq!(run.stats, Some((paired, dropped_color, 0)));
    assert_eq!((run.pairs, run.dropped), (paired, (dropped_color, 0)));
    // The cause reaches the bus as a warning (the run itself goes on).
    assert!(
        run.warnings
            .iter()
            .any(|w| w.contains(&format!("{dropped_color} colour")) && w.contains("frame rates")),
        "{:?}",
        run.warnings
    );
    eprintln!("mismatched rates: {paired} pairs, {dropped_color} colour buffers dropped");
}

#[test]
fn a_pad_that_never_receives_buffers_is_a_bus_error_not_a_hang() {
    if !gst_ready() {
        return;
    }
    let f = whiteboard();
    let (c, _) = feeds(f, ColorFormat::Rgb, |_| true, 0);
    let c: Feed = c.into_iter().take(5).collect();
    let run = run_element(&props_calibrated(f, "fused", "none", 2), c, Vec::new());
    let err = run.error.expect("an error on the bus");
    assert!(err.contains("thermal pad received no buffers"), "{err}");
    assert!(run.masks.is_empty());
    eprintln!("no thermal buffers: {err}");
}

#[test]
fn timestamps_that_never_meet_are_a_bus_error() {
    if !gst_ready() {
        return;
    }
    let f = whiteboard();
    let (c, t) = feeds(f, ColorFormat::Rgb, |_| true, 0);
    let c: Feed = c.into_iter().take(4).collect();
    // Thermal 10 s later than colour: nothing pairs.
    let t: Feed = t
        .into_iter()
        .take(4)
        .map(|(p, b, caps)| (p + 10_000_000_000, b, caps))
        .collect();
    let run = run_element(&props_calibrated(f, "fused", "none", 2), c, t);
    let err = run.error.expect("an error on the bus");
    assert!(err.contains("tolerance"), "{err}");
    assert_eq!(run.dropped.0, 4);
}

#[test]
fn a_calibration_for_another_size_is_a_bus_error_naming_the_sizes() {
    if !gst_ready() {
        return;
    }
    // The stress rig's calibration (thermal 160x120) on the whiteboard's 320x240 thermal frames.
    let (w, s) = (whiteboard(), stress());
    let (c, t) = feeds(w, ColorFormat::Rgb, |_| true, 0);
    let run = run_element(&props_calibrated(s, "fused", "none", 2), c, t);
    let err = run.error.expect("an error on the bus");
    assert!(err.contains("160x120") && err.contains("320x240"), "{err}");
    assert!(run.masks.is_empty());
    eprintln!("wrong calibration: {err}");
}

#[test]
fn a_size_change_mid_stream_is_a_bus_error() {
    if !gst_ready() {
        return;
    }
    let f = whiteboard();
    let (mut c, t) = feeds(f, ColorFormat::Rgb, |_| true, 0);
    c.truncate(8);
    let small = image::imageops::thumbnail(&f.color[8], 160, 120);
    let (b, caps) = color_buffer(&small, ColorFormat::Rgb);
    c.push((8 * PERIOD_NS, b, caps));
    let run = run_element(&props_calibrated(f, "fused", "none", 4), c, t);
    let err = run.error.expect("an error on the bus");
    assert!(err.contains("160x120") && err.contains("320x240"), "{err}");
}

#[test]
fn missing_or_unreadable_calibration_fails_at_start() {
    if !gst_ready() {
        return;
    }
    let run = run_element(&[], Vec::new(), Vec::new());
    let err = run.error.expect("an error on the bus");
    assert!(
        err.contains("calibration") && err.contains("registered"),
        "{err}"
    );
    let props = vec![("calibration", "/nonexistent/calib.toml".to_value())];
    let run = run_element(&props, Vec::new(), Vec::new());
    let err = run.error.expect("an error on the bus");
    assert!(err.contains("/nonexistent/calib.toml"), "{err}");
}

#[test]
fn stopping_while_one_pad_waits_for_the_other_does_not_hang() {
    if !gst_ready() {
        return;
    }
    // Colour runs far ahead of a thermal pad that never gets anything (not even EOS): the colour
    // streaming thread waits in the element; going to NULL must still return.
    let f = whiteboard();
    let (c, _) = feeds(f, ColorFormat::Rgb, |_| true, 0);
    let pipeline = gst::parse::launch(&format!(
        "appsrc name=c format=time max-bytes=0 ! thermovisfuse name=f calibration={} train-frames=2 \
         appsrc name=t format=time caps=video/x-raw,format=GRAY8,width=320,height=240,framerate=20/1 ! f.thermal \
         f.mask ! queue ! fakesink f.video ! queue ! fakesink f.tracks ! queue ! fakesink",
        f.calib_path.display()
    ))
    .unwrap()
    .downcast::<gst::Pipeline>()
    .unwrap();
    let csrc = pipeline
        .by_name("c")
        .unwrap()
        .downcast::<gst_app::AppSrc>()
        .unwrap();
    csrc.set_caps(Some(&c[0].2));
    pipeline.set_state(gst::State::Playing).unwrap();
    for (pts, mut buf, _) in c {
        buf.make_mut().set_pts(gst::ClockTime::from_nseconds(pts));
        csrc.push_buffer(buf).unwrap();
    }
    // Let the colour thread reach the element's wait.
    std::thread::sleep(Duration::from_millis(500));
    let (tx, rx) = std::sync::mpsc::channel();
    let p = pipeline.clone();
    std::thread::spawn(move || {
        let _ = tx.send(p.set_state(gst::State::Null));
    });
    let r = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("set_state(Null) returned within 30 s");
    assert!(r.is_ok(), "{r:?}");
}

#[test]
fn a_format_change_mid_stream_is_followed() {
    if !gst_ready() {
        return;
    }
    // Same frames, colour switching from RGB to BGRx after training: the same masks.
    let f = whiteboard();
    let (rgb, t) = feeds(f, ColorFormat::Rgb, |_| true, 0);
    let (bgrx, _) = feeds(f, ColorFormat::Bgrx, |_| true, 0);
    let c: Feed = rgb
        .into_iter()
        .take(12)
        .chain(bgrx.into_iter().skip(12))
        .collect();
    let run = run_element(&props_calibrated(f, "fused", "fill", 6), c, t);
    let colors: Vec<&RgbImage> = f.color.iter().collect();
    let thermals: Vec<&ThermalImage> = f.thermal.iter().collect();
    let geometry = RigGeometry::calibrated(&f.calib).unwrap();
    let expected = library_run(&colors, &thermals, geometry, Method::Fused, None, 6);
    let pts: Vec<u64> = (0..colors.len() as u64).map(|i| i * PERIOD_NS).collect();
    check_equal(&run, &expected, &colors, &pts, Some(PrivacyMode::default()));
}
