//! Implementation of `thermovisfuse` (behaviour documented in the parent module).
//!
//! Threading: each sink pad's streaming thread queues its buffer and pairs heads under one
//! lock; whichever thread completes a pair processes it and pushes the outputs while holding
//! that lock, so outputs leave in pairing order. A pad more than [`MAX_QUEUE`] buffers ahead
//! waits on a condition variable; flushing, EOS of the other pad and PAUSED→READY wake it.

use super::{MethodProp, PrivacyProp};
use crate::fuser::{
    color_from_packed, copy_rows, thermal_from_packed, ColorLayout, Fuser, FuserSettings,
    GeometrySource, Output, DEFAULT_TRAIN_FRAMES,
};
use gst::glib;
use gst::prelude::*;
use gst::subclass::prelude::*;
use gst_video::prelude::*;
use gst_video::VideoFormat;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Condvar, LazyLock, Mutex, MutexGuard};

/// Buffers one sink pad may queue ahead of the other before its streaming thread waits.
pub const MAX_QUEUE: usize = 8;
/// How often a waiting pad re-checks whether it is being deactivated.
const WAIT_POLL: std::time::Duration = std::time::Duration::from_millis(100);
/// Default pairing tolerance, ns (under half the frame period of 25 fps streams).
pub const DEFAULT_TOLERANCE_NS: u64 = 20_000_000;

static CAT: LazyLock<gst::DebugCategory> = LazyLock::new(|| {
    gst::DebugCategory::new(
        "thermovisfuse",
        gst::DebugColorFlags::empty(),
        Some("thermovis colour + thermal fusion"),
    )
});

const COLOR_FORMATS: [VideoFormat; 10] = [
    VideoFormat::Rgb,
    VideoFormat::Bgr,
    VideoFormat::Rgbx,
    VideoFormat::Bgrx,
    VideoFormat::Xrgb,
    VideoFormat::Xbgr,
    VideoFormat::Rgba,
    VideoFormat::Bgra,
    VideoFormat::Argb,
    VideoFormat::Abgr,
];

fn color_layout(f: VideoFormat) -> Option<ColorLayout> {
    let (bpp, rgb) = match f {
        VideoFormat::Rgb => (3, [0, 1, 2]),
        VideoFormat::Bgr => (3, [2, 1, 0]),
        VideoFormat::Rgbx | VideoFormat::Rgba => (4, [0, 1, 2]),
        VideoFormat::Bgrx | VideoFormat::Bgra => (4, [2, 1, 0]),
        VideoFormat::Xrgb | VideoFormat::Argb => (4, [1, 2, 3]),
        VideoFormat::Xbgr | VideoFormat::Abgr => (4, [3, 2, 1]),
        _ => return None,
    };
    Some(ColorLayout { bpp, rgb })
}

#[derive(Debug, Clone)]
struct Settings {
    calibration: Option<String>,
    registered: bool,
    method: MethodProp,
    privacy: PrivacyProp,
    config: Option<String>,
    train_frames: u32,
    tolerance: u64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            calibration: None,
            registered: false,
            method: MethodProp::default(),
            privacy: PrivacyProp::default(),
            config: None,
            train_frames: DEFAULT_TRAIN_FRAMES,
            tolerance: DEFAULT_TOLERANCE_NS,
        }
    }
}

struct Queued {
    running: u64,
    buffer: gst::Buffer,
    info: gst_video::VideoInfo,
}

#[derive(Default)]
struct Side {
    queue: VecDeque<Queued>,
    info: Option<gst_video::VideoInfo>,
    segment: Option<gst::FormattedSegment<gst::ClockTime>>,
    eos: bool,
    received: u64,
    /// Between flush-start and flush-stop on this pad, or stopping.
    flushing: bool,
}

/// Timestamps of the colour buffer an output belongs to.
#[derive(Debug, Clone, Copy)]
struct Tag {
    pts: Option<gst::ClockTime>,
    duration: Option<gst::ClockTime>,
}

#[derive(Default)]
struct State {
    color: Side,
    thermal: Side,
    failed: bool,
    finished: bool,
    fuser: Option<Fuser<Tag>>,
    tolerance: u64,
    started: bool,
    caps_pending: bool,
    segment_pending: bool,
    segment_sent: bool,
    /// The colour pad's upstream stream id, the base of the src pads' ids.
    upstream_stream_id: Option<String>,
    combiner: gst_base::UniqueFlowCombiner,
}

impl State {
    fn side(&self, color: bool) -> &Side {
        if color {
            &self.color
        } else {
            &self.thermal
        }
    }
    fn side_mut(&mut self, color: bool) -> &mut Side {
        if color {
            &mut self.color
        } else {
            &mut self.thermal
        }
    }
}

fn name(color: bool) -> &'static str {
    if color {
        "color"
    } else {
        "thermal"
    }
}

pub struct ThermovisFuse {
    color_sink: gst::Pad,
    thermal_sink: gst::Pad,
    mask_src: gst::Pad,
    video_src: gst::Pad,
    tracks_src: gst::Pad,
    settings: Mutex<Settings>,
    state: Mutex<State>,
    cond: Condvar,
    pairs: AtomicU64,
    dropped_color: AtomicU64,
    dropped_thermal: AtomicU64,
}

impl ThermovisFuse {
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn settings(&self) -> Settings {
        self.settings
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    fn srcs(&self) -> [&gst::Pad; 3] {
        [&self.mask_src, &self.video_src, &self.tracks_src]
    }

    fn count_drop(&self, color: bool) {
        let c = if color {
            &self.dropped_color
        } else {
            &self.dropped_thermal
        };
        let n = c.fetch_add(1, Ordering::Relaxed) + 1;
        gst::debug!(
            CAT,
            imp = self,
            "dropped an unpaired {} buffer ({n} so far)",
            name(color)
        );
    }

    /// Posts a stream error and marks the element failed; the caller returns the flow error.
    fn fail(&self, st: &mut State, msg: &str) -> gst::FlowError {
        st.failed = true;
        gst::element_imp_error!(self, gst::StreamError::Failed, ["{}", msg]);
        self.cond.notify_all();
        gst::FlowError::Error
    }

    /// Reads the properties, the calibration and the config file.
    fn load(&self) -> Result<(Fuser<Tag>, u64), String> {
        let s = self.settings();
        let geometry = match (&s.calibration, s.registered) {
            (Some(p), true) => {
                return Err(format!(
                    "set either calibration ({p}) or registered=true, not both"
                ))
            }
            (None, true) => GeometrySource::Registered,
            (None, false) => {
                return Err("set calibration=FILE (the contract's TOML) or registered=true".into())
            }
            (Some(p), false) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| format!("cannot read calibration {p}: {e}"))?;
                let calib = thermovis::calib::Calibration::from_toml(&text, p)
                    .map_err(|e| e.to_string())?;
                GeometrySource::Calibrated {
                    calib: Box::new(calib),
                    source: p.clone(),
                }
            }
        };
        let config = match &s.config {
            None => thermovis::fuse::PipelineConfig::default(),
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| format!("cannot read config {p}: {e}"))?;
                thermovis::fuse::PipelineConfig::from_toml(&text, p).map_err(|e| e.to_string())?
            }
        };
        let fuser = Fuser::new(FuserSettings {
            geometry,
            method: s.method.method(),
            privacy: s.privacy.choice(),
            train_frames: s.train_frames.max(1) as usize,
            config,
        })
        .map_err(|e| e.to_string())?;
        Ok((fuser, s.tolerance))
    }

    fn sink_chain(
        &self,
        pad: &gst::Pad,
        buffer: gst::Buffer,
    ) -> Result<gst::FlowSuccess, gst::FlowError> {
        let color = pad == &self.color_sink;
        let mut st = self.lock();
        if st.side(color).flushing {
            return Err(gst::FlowError::Flushing);
        }
        if st.failed {
            return Err(gst::FlowError::Error);
        }
        st.side_mut(color).received += 1;
        let side = st.side(color);
        let (Some(info), Some(segment)) = (side.info.clone(), side.segment.as_ref()) else {
            let msg = format!(
                "a buffer on the {} pad before its caps and segment",
                name(color)
            );
            return Err(self.fail(&mut st, &msg));
        };
        let Some(pts) = buffer.pts() else {
            let msg = format!(
                "a buffer on the {} pad has no timestamp; pairing needs timestamps",
                name(color)
            );
            return Err(self.fail(&mut st, &msg));
        };
        let Some(running) = segment.to_running_time(pts) else {
            // Outside the segment: never shown, nothing to pair.
            self.count_drop(color);
            return Ok(gst::FlowSuccess::Ok);
        };
        // The other pad ended and nothing of it is left to pair with.
        if st.side(!color).eos && st.side(!color).queue.is_empty() {
            self.count_drop(color);
            return Err(gst::FlowError::Eos);
        }
        st.side_mut(color).queue.push_back(Queued {
            running: running.nseconds(),
            buffer,
            info,
        });
        let flow = self.drain(&mut st);
        self.cond.notify_all();
        flow?;
        loop {
            if st.side(color).flushing {
                return Err(gst::FlowError::Flushing);
            }
            if st.failed {
                return Err(gst::FlowError::Error);
            }
            if st.side(color).queue.len() <= MAX_QUEUE || st.side(!color).eos {
                return Ok(gst::FlowSuccess::Ok);
            }
            // GStreamer marks a pad flushing before it deactivates it: also seen when the
            // state change that should have woken us never reached this element.
            if pad.pad_flags().contains(gst::PadFlags::FLUSHING) {
                return Err(gst::FlowError::Flushing);
            }
            st = self
                .cond
                .wait_timeout(st, WAIT_POLL)
                .map(|(g, _)| g)
                .unwrap_or_else(|e| e.into_inner().0);
        }
    }

    /// Pairs queue heads within the tolerance, dropping the older of two that are not.
    fn drain(&self, st: &mut State) -> Result<gst::FlowSuccess, gst::FlowError> {
        let tol = st.tolerance;
        loop {
            let c = st.color.queue.front().map(|q| q.running);
            let t = st.thermal.queue.front().map(|q| q.running);
            match (c, t) {
                (Some(c), Some(t)) if c.abs_diff(t) <= tol => {
                    gst::trace!(CAT, imp = self, "pair: color {c} ns, thermal {t} ns");
                    let (Some(qc), Some(qt)) =
                        (st.color.queue.pop_front(), st.thermal.queue.pop_front())
                    else {
                        return Ok(gst::FlowSuccess::Ok);
                    };
                    self.handle_pair(st, qc, qt)?;
                }
                (Some(c), Some(t)) => {
                    let older_color = c < t;
                    gst::debug!(CAT, imp = self, "no pair: color {c} ns, thermal {t} ns");
                    st.side_mut(older_color).queue.pop_front();
                    self.count_drop(older_color);
                }
                (Some(_), None) if st.thermal.eos => {
                    st.color.queue.pop_front();
                    self.count_drop(true);
                }
                (None, Some(_)) if st.color.eos => {
                    st.thermal.queue.pop_front();
                    self.count_drop(false);
                }
                _ => return Ok(gst::FlowSuccess::Ok),
            }
        }
    }

    fn map_color(q: &Queued) -> Result<image::RgbImage, String> {
        let layout = color_layout(q.info.format())
            .ok_or_else(|| format!("unsupported colour format {:?}", q.info.format()))?;
        let frame = gst_video::VideoFrameRef::from_buffer_ref_readable(q.buffer.as_ref(), &q.info)
            .map_err(|e| format!("cannot map a colour buffer: {e}"))?;
        let data = frame.plane_data(0).map_err(|e| e.to_string())?;
        let stride = frame.plane_stride()[0].max(0) as usize;
        color_from_packed(data, stride, frame.width(), frame.height(), layout)
            .map_err(|e| e.to_string())
    }

    fn map_thermal(q: &Queued) -> Result<crate::fuser::ThermalOwned, String> {
        let sixteen = match q.info.format() {
            VideoFormat::Gray8 => false,
            VideoFormat::Gray16Le => true,
            f => return Err(format!("unsupported thermal format {f:?}")),
        };
        let frame = gst_video::VideoFrameRef::from_buffer_ref_readable(q.buffer.as_ref(), &q.info)
            .map_err(|e| format!("cannot map a thermal buffer: {e}"))?;
        let data = frame.plane_data(0).map_err(|e| e.to_string())?;
        let stride = frame.plane_stride()[0].max(0) as usize;
        thermal_from_packed(data, stride, frame.width(), frame.height(), sixteen)
            .map_err(|e| e.to_string())
    }

    fn handle_pair(
        &self,
        st: &mut State,
        c: Queued,
        t: Queued,
    ) -> Result<gst::FlowSuccess, gst::FlowError> {
        let color = Self::map_color(&c).map_err(|e| self.fail(st, &e))?;
        let thermal = Self::map_thermal(&t).map_err(|e| self.fail(st, &e))?;
        let tag = Tag {
            pts: c.buffer.pts(),
            duration: c.buffer.duration(),
        };
        self.pairs.fetch_add(1, Ordering::Relaxed);
        let Some(fuser) = st.fuser.as_mut() else {
            return Err(self.fail(st, "the element was not started"));
        };
        let outs = match fuser.push(color, thermal, tag) {
            Ok(o) => o,
            Err(e) => return Err(self.fail(st, &e.to_string())),
        };
        self.push_outputs(st, outs)
    }

    /// Sticky events the src pads need before data: stream-start, caps, segment.
    fn ensure_started(&self, st: &mut State) {
        if !st.started {
            let group = gst::GroupId::next();
            let upstream = st
                .upstream_stream_id
                .clone()
                .unwrap_or_else(|| format!("thermovisfuse/{}", self.obj().name()));
            for (pad, id) in self.srcs().into_iter().zip(["mask", "video", "tracks"]) {
                // Built by hand: gst_pad_create_stream_id can return NULL here.
                let stream_id = format!("{upstream}/{id}");
                pad.push_event(
                    gst::event::StreamStart::builder(&stream_id)
                        .group_id(group)
                        .build(),
                );
            }
            st.started = true;
        }
        if st.caps_pending {
            if let Some(info) = &st.color.info {
                for (pad, format) in [
                    (&self.mask_src, VideoFormat::Gray8),
                    (&self.video_src, VideoFormat::Rgb),
                ] {
                    let caps = gst_video::VideoInfo::builder(format, info.width(), info.height())
                        .fps(info.fps())
                        .par(info.par())
                        .build()
                        .ok()
                        .and_then(|i| i.to_caps().ok());
                    if let Some(caps) = caps {
                        pad.push_event(gst::event::Caps::new(&caps));
                    }
                }
                self.tracks_src.push_event(gst::event::Caps::new(
                    &gst::Caps::builder("application/x-json").build(),
                ));
            }
            st.caps_pending = false;
        }
        if st.segment_pending || !st.segment_sent {
            let seg = st.color.segment.clone().unwrap_or_default();
            for pad in self.srcs() {
                pad.push_event(gst::event::Segment::new(seg.upcast_ref()));
            }
            st.segment_pending = false;
            st.segment_sent = true;
        }
    }

    fn raw_buffer(
        &self,
        format: VideoFormat,
        w: u32,
        h: u32,
        px: &[u8],
    ) -> Result<gst::Buffer, String> {
        let info = gst_video::VideoInfo::builder(format, w, h)
            .build()
            .map_err(|e| e.to_string())?;
        let stride = info.stride()[0].max(0) as usize;
        let row = w as usize * if format == VideoFormat::Rgb { 3 } else { 1 };
        let mut buf = gst::Buffer::with_size(info.size()).map_err(|e| e.to_string())?;
        {
            let b = buf
                .get_mut()
                .ok_or_else(|| "output buffer not writable".to_string())?;
            let mut map = b.map_writable().map_err(|e| e.to_string())?;
            copy_rows(px, row, map.as_mut_slice(), stride);
        }
        Ok(buf)
    }

    fn push_outputs(
        &self,
        st: &mut State,
        outs: Vec<Output<Tag>>,
    ) -> Result<gst::FlowSuccess, gst::FlowError> {
        let mut flow = Ok(gst::FlowSuccess::Ok);
        for o in outs {
            self.ensure_started(st);
            let (w, h) = o.mask.dimensions();
            let pts_ns = o.tag.pts.map(|p| p.nseconds());
            let mut line = o.tracks_json(pts_ns);
            line.push('\n');
            let bufs = [
                self.raw_buffer(VideoFormat::Gray8, w, h, o.mask.as_raw()),
                self.raw_buffer(VideoFormat::Rgb, w, h, o.video.as_raw()),
                Ok(gst::Buffer::from_mut_slice(line.into_bytes())),
            ];
            for (pad, buf) in self.srcs().into_iter().zip(bufs) {
                let mut buf = buf.map_err(|e| self.fail(st, &e))?;
                if let Some(b) = buf.get_mut() {
                    b.set_pts(o.tag.pts);
                    b.set_duration(o.tag.duration);
                    b.set_offset(o.frame);
                    b.set_offset_end(o.frame + 1);
                }
                let r = pad.push(buf);
                flow = st.combiner.update_pad_flow(pad, r);
            }
            flow?;
        }
        flow
    }

    fn post_stats(&self) {
        let s = gst::Structure::builder("thermovisfuse-stats")
            .field("pairs", self.pairs.load(Ordering::Relaxed))
            .field("dropped-color", self.dropped_color.load(Ordering::Relaxed))
            .field(
                "dropped-thermal",
                self.dropped_thermal.load(Ordering::Relaxed),
            )
            .build();
        let obj = self.obj();
        let _ = obj.post_message(gst::message::Element::builder(s).src(&*obj).build());
        // Unpaired buffers mean the streams' rates or clocks differ (or frames were lost): the
        // run goes on, pairing by timestamp, but the user hears the cause on the bus.
        let (dc, dt) = (
            self.dropped_color.load(Ordering::Relaxed),
            self.dropped_thermal.load(Ordering::Relaxed),
        );
        if dc + dt > 0 {
            gst::element_imp_warning!(
                self,
                gst::StreamError::Format,
                [
                    "{dc} colour and {dt} thermal buffers had no partner within the tolerance of {} ms and were dropped: the two streams' frame rates or timestamps differ, or frames were lost",
                    self.settings().tolerance as f64 / 1e6
                ]
            );
        }
    }

    fn sink_caps(&self, color: bool, caps: &gst::CapsRef) -> bool {
        let mut st = self.lock();
        let info = match gst_video::VideoInfo::from_caps(caps) {
            Ok(i) => i,
            Err(_) => {
                let msg = format!("cannot read the {} caps {caps}", name(color));
                let _ = self.fail(&mut st, &msg);
                return false;
            }
        };
        let size = (info.width(), info.height());
        let other = st
            .side(!color)
            .info
            .as_ref()
            .map(|i| (i.width(), i.height()));
        let Some(fuser) = st.fuser.as_ref() else {
            return false;
        };
        let (c, t) = if color {
            (Some(size), other)
        } else {
            (other, Some(size))
        };
        let mut problem = fuser
            .settings()
            .check_sizes(c, t)
            .err()
            .map(|e| e.to_string());
        if let Some((c0, t0)) = fuser.sizes() {
            let was = if color { c0 } else { t0 };
            if was != size && problem.is_none() {
                problem = Some(format!(
                    "the {} caps changed size from {}x{} to {}x{} after frames arrived; the background models are trained for one size (restart the pipeline to re-train)",
                    name(color), was.0, was.1, size.0, size.1
                ));
            }
        }
        if let Some(p) = problem {
            st.failed = true;
            gst::element_imp_error!(self, gst::StreamError::Format, ["{}", p]);
            self.cond.notify_all();
            return false;
        }
        gst::debug!(CAT, imp = self, "{} caps {caps}", name(color));
        st.side_mut(color).info = Some(info);
        if color {
            st.caps_pending = true;
        }
        true
    }

    fn sink_eos(&self, color: bool) -> bool {
        let mut st = self.lock();
        st.side_mut(color).eos = true;
        let mut flow = self.drain(&mut st);
        if st.color.eos && st.thermal.eos && !st.finished {
            st.finished = true;
            if flow.is_ok() && !st.failed {
                let outs = st.fuser.as_mut().map(|f| f.finish());
                match outs {
                    Some(Ok(o)) => flow = self.push_outputs(&mut st, o),
                    Some(Err(e)) => {
                        let _ = self.fail(&mut st, &e.to_string());
                    }
                    None => {}
                }
            }
            let _ = flow;
            self.post_stats();
            if self.pairs.load(Ordering::Relaxed) == 0 && !st.failed {
                let (c, t) = (st.color.received, st.thermal.received);
                let why = match (c, t) {
                    (0, 0) => "neither pad received a buffer".to_string(),
                    (0, t) => format!("the color pad received no buffers (thermal had {t})"),
                    (c, 0) => format!("the thermal pad received no buffers (color had {c})"),
                    (c, t) => format!(
                        "no color and thermal buffer were within tolerance={} ns of each other ({c} color, {t} thermal buffers)",
                        st.tolerance
                    ),
                };
                st.failed = true;
                gst::element_imp_error!(
                    self,
                    gst::StreamError::Failed,
                    ("no frame pairs before end of stream: {}", why)
                );
            }
            self.ensure_started(&mut st);
            drop(st);
            for pad in self.srcs() {
                pad.push_event(gst::event::Eos::new());
            }
            self.cond.notify_all();
            return true;
        }
        self.cond.notify_all();
        true
    }

    fn sink_event(&self, pad: &gst::Pad, event: gst::Event) -> bool {
        use gst::EventView;
        let color = pad == &self.color_sink;
        match event.view() {
            EventView::Caps(c) => self.sink_caps(color, c.caps()),
            EventView::Segment(s) => {
                let mut st = self.lock();
                match s.segment().downcast_ref::<gst::ClockTime>() {
                    Some(seg) => {
                        st.side_mut(color).segment = Some(seg.clone());
                        if color {
                            st.segment_pending = true;
                        }
                        true
                    }
                    None => {
                        let msg = format!("the {} pad needs a TIME segment", name(color));
                        let _ = self.fail(&mut st, &msg);
                        false
                    }
                }
            }
            EventView::Eos(_) => self.sink_eos(color),
            EventView::FlushStart(_) => {
                // Forward first: a thread pushing downstream under the lock returns then.
                for p in self.srcs() {
                    p.push_event(event.clone());
                }
                let mut st = self.lock();
                st.side_mut(color).flushing = true;
                self.cond.notify_all();
                true
            }
            EventView::FlushStop(_) => {
                {
                    let mut st = self.lock();
                    let side = st.side_mut(color);
                    side.queue.clear();
                    side.eos = false;
                    side.flushing = false;
                    st.failed = false;
                    st.finished = false;
                    st.combiner.reset();
                }
                for p in self.srcs() {
                    p.push_event(event.clone());
                }
                true
            }
            // Generated per src pad instead.
            EventView::StreamStart(s) => {
                if color {
                    self.lock().upstream_stream_id = Some(s.stream_id().to_string());
                }
                true
            }
            EventView::Tag(_) => true,
            _ if !color && event.is_serialized() => true,
            _ => gst::Pad::event_default(pad, Some(&*self.obj()), event),
        }
    }

    fn sink_query(&self, pad: &gst::Pad, query: &mut gst::QueryRef) -> bool {
        match query.view_mut() {
            // Downstream's allocation is for other formats: upstream allocates its own.
            gst::QueryViewMut::Allocation(_) => false,
            _ => gst::Pad::query_default(pad, Some(&*self.obj()), query),
        }
    }
}

#[glib::object_subclass]
impl ObjectSubclass for ThermovisFuse {
    const NAME: &'static str = "GstThermovisFuse";
    type Type = super::ThermovisFuse;
    type ParentType = gst::Element;

    fn with_class(klass: &Self::Class) -> Self {
        let sink = |name: &str| {
            let templ = klass
                .pad_template(name)
                .unwrap_or_else(|| unreachable!("template {name} registered in pad_templates"));
            gst::Pad::builder_from_template(&templ)
                .chain_function(|pad, parent, buffer| {
                    ThermovisFuse::catch_panic_pad_function(
                        parent,
                        || Err(gst::FlowError::Error),
                        |imp| imp.sink_chain(pad, buffer),
                    )
                })
                .event_function(|pad, parent, event| {
                    ThermovisFuse::catch_panic_pad_function(
                        parent,
                        || false,
                        |imp| imp.sink_event(pad, event),
                    )
                })
                .query_function(|pad, parent, query| {
                    ThermovisFuse::catch_panic_pad_function(
                        parent,
                        || false,
                        |imp| imp.sink_query(pad, query),
                    )
                })
                .build()
        };
        let src = |name: &str| {
            let templ = klass
                .pad_template(name)
                .unwrap_or_else(|| unreachable!("template {name} registered in pad_templates"));
            gst::Pad::builder_from_template(&templ).build()
        };
        ThermovisFuse {
            color_sink: sink("color"),
            thermal_sink: sink("thermal"),
            mask_src: src("mask"),
            video_src: src("video"),
            tracks_src: src("tracks"),
            settings: Mutex::new(Settings::default()),
            state: Mutex::new(State::default()),
            cond: Condvar::new(),
            pairs: AtomicU64::new(0),
            dropped_color: AtomicU64::new(0),
            dropped_thermal: AtomicU64::new(0),
        }
    }
}

impl ObjectImpl for ThermovisFuse {
    fn properties() -> &'static [glib::ParamSpec] {
        static PROPS: LazyLock<Vec<glib::ParamSpec>> = LazyLock::new(|| {
            vec![
                glib::ParamSpecString::builder("calibration")
                    .nick("Calibration file")
                    .blurb("Path of the rig calibration (the contract's TOML, as written by `thermovis calibrate`); its colour and thermal sizes must match the input caps. Required unless registered=true")
                    .mutable_ready()
                    .build(),
                glib::ParamSpecBoolean::builder("registered")
                    .nick("Registered")
                    .blurb("The two streams are already pixel-aligned and of one size (no calibration)")
                    .default_value(false)
                    .mutable_ready()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("method", MethodProp::default())
                    .nick("Method")
                    .blurb("Segmentation on the mask pad: fused (the paper's), color, thermal, or warp (global homography; needs the calibration's [warp])")
                    .mutable_ready()
                    .build(),
                glib::ParamSpecEnum::builder_with_default("privacy", PrivacyProp::default())
                    .nick("Privacy")
                    .blurb("How people are hidden in the video pad's frames: none (unchanged), fill, remove, blur, pixelate")
                    .mutable_ready()
                    .build(),
                glib::ParamSpecString::builder("config")
                    .nick("Pipeline config")
                    .blurb("Path of a pipeline parameters TOML ([thermal], [codebook], [fusion]; `thermovis config --default` writes one); unset = defaults")
                    .mutable_ready()
                    .build(),
                glib::ParamSpecUInt::builder("train-frames")
                    .nick("Training frames")
                    .blurb("The first N frame pairs train the background models; they are held (nothing is output) until then, then processed and pushed like every later pair")
                    .minimum(1)
                    .maximum(100_000)
                    .default_value(DEFAULT_TRAIN_FRAMES)
                    .mutable_ready()
                    .build(),
                glib::ParamSpecUInt64::builder("tolerance")
                    .nick("Pairing tolerance (ns)")
                    .blurb("Largest running-time difference of a colour and a thermal buffer that pair; the older of two unpaired buffers is dropped and counted. Keep it under half the faster stream's frame period")
                    .default_value(DEFAULT_TOLERANCE_NS)
                    .mutable_ready()
                    .build(),
                glib::ParamSpecUInt64::builder("pairs")
                    .nick("Pairs")
                    .blurb("Frame pairs made so far")
                    .read_only()
                    .build(),
                glib::ParamSpecUInt64::builder("dropped-color")
                    .nick("Dropped colour buffers")
                    .blurb("Colour buffers dropped for having no thermal partner within the tolerance")
                    .read_only()
                    .build(),
                glib::ParamSpecUInt64::builder("dropped-thermal")
                    .nick("Dropped thermal buffers")
                    .blurb("Thermal buffers dropped for having no colour partner within the tolerance")
                    .read_only()
                    .build(),
            ]
        });
        PROPS.as_ref()
    }

    fn set_property(&self, _id: usize, value: &glib::Value, pspec: &glib::ParamSpec) {
        let mut s = self.settings.lock().unwrap_or_else(|e| e.into_inner());
        match pspec.name() {
            "calibration" => s.calibration = value.get().unwrap_or(None),
            "registered" => s.registered = value.get().unwrap_or(false),
            "method" => s.method = value.get().unwrap_or_default(),
            "privacy" => s.privacy = value.get().unwrap_or_default(),
            "config" => s.config = value.get().unwrap_or(None),
            "train-frames" => s.train_frames = value.get().unwrap_or(DEFAULT_TRAIN_FRAMES),
            "tolerance" => s.tolerance = value.get().unwrap_or(DEFAULT_TOLERANCE_NS),
            other => gst::warning!(CAT, imp = self, "no writable property {other}"),
        }
    }

    fn property(&self, _id: usize, pspec: &glib::ParamSpec) -> glib::Value {
        let s = self.settings();
        match pspec.name() {
            "calibration" => s.calibration.to_value(),
            "registered" => s.registered.to_value(),
            "method" => s.method.to_value(),
            "privacy" => s.privacy.to_value(),
            "config" => s.config.to_value(),
            "train-frames" => s.train_frames.to_value(),
            "tolerance" => s.tolerance.to_value(),
            "pairs" => self.pairs.load(Ordering::Relaxed).to_value(),
            "dropped-color" => self.dropped_color.load(Ordering::Relaxed).to_value(),
            "dropped-thermal" => self.dropped_thermal.load(Ordering::Relaxed).to_value(),
            _ => pspec.default_value().clone(),
        }
    }

    fn constructed(&self) {
        self.parent_constructed();
        let obj = self.obj();
        for pad in [
            &self.color_sink,
            &self.thermal_sink,
            &self.mask_src,
            &self.video_src,
            &self.tracks_src,
        ] {
            if let Err(e) = obj.add_pad(pad) {
                gst::error!(CAT, imp = self, "cannot add pad {}: {e}", pad.name());
            }
        }
    }
}

impl GstObjectImpl for ThermovisFuse {}

impl ElementImpl for ThermovisFuse {
    fn metadata() -> Option<&'static gst::subclass::ElementMetadata> {
        static META: LazyLock<gst::subclass::ElementMetadata> = LazyLock::new(|| {
            gst::subclass::ElementMetadata::new(
                "Thermovis colour + thermal fusion",
                "Filter/Analyzer/Video",
                "Segments people by geometrically fusing a colour and a thermal camera (Zhao & Cheung 2012): pairs the two streams by timestamp, outputs the fused mask, privacy-rendered colour video and tracks as JSON lines",
                "thermovis developers",
            )
        });
        Some(&*META)
    }

    fn pad_templates() -> &'static [gst::PadTemplate] {
        static TEMPLATES: LazyLock<Vec<gst::PadTemplate>> = LazyLock::new(|| {
            let color = gst_video::VideoCapsBuilder::new()
                .format_list(COLOR_FORMATS)
                .build();
            let thermal = gst_video::VideoCapsBuilder::new()
                .format_list([VideoFormat::Gray8, VideoFormat::Gray16Le])
                .build();
            let mask = gst_video::VideoCapsBuilder::new()
                .format(VideoFormat::Gray8)
                .build();
            let video = gst_video::VideoCapsBuilder::new()
                .format(VideoFormat::Rgb)
                .build();
            let tracks = gst::Caps::builder("application/x-json").build();
            [
                ("color", gst::PadDirection::Sink, color),
                ("thermal", gst::PadDirection::Sink, thermal),
                ("mask", gst::PadDirection::Src, mask),
                ("video", gst::PadDirection::Src, video),
                ("tracks", gst::PadDirection::Src, tracks),
            ]
            .into_iter()
            .filter_map(|(n, d, caps)| {
                gst::PadTemplate::new(n, d, gst::PadPresence::Always, &caps).ok()
            })
            .collect()
        });
        TEMPLATES.as_ref()
    }

    fn change_state(
        &self,
        transition: gst::StateChange,
    ) -> Result<gst::StateChangeSuccess, gst::StateChangeError> {
        match transition {
            gst::StateChange::ReadyToPaused => {
                let (fuser, tolerance) = self.load().map_err(|e| {
                    gst::element_imp_error!(self, gst::ResourceError::Settings, ["{}", e]);
                    gst::StateChangeError
                })?;
                let mut combiner = gst_base::UniqueFlowCombiner::new();
                for p in self.srcs() {
                    combiner.add_pad(p);
                }
                *self.lock() = State {
                    fuser: Some(fuser),
                    tolerance,
                    combiner,
                    ..State::default()
                };
                for c in [&self.pairs, &self.dropped_color, &self.dropped_thermal] {
                    c.store(0, Ordering::Relaxed);
                }
            }
            gst::StateChange::PausedToReady => {
                let mut st = self.lock();
                st.color.flushing = true;
                st.thermal.flushing = true;
                self.cond.notify_all();
            }
            _ => {}
        }
        let r = self.parent_change_state(transition)?;
        if transition == gst::StateChange::PausedToReady {
            *self.lock() = State::default();
        }
        Ok(r)
    }
}
