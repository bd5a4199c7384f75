//! Frame sources for `segment`: a sequence directory, a pair of video files or a synthetic
//! scene rendered on the fly, read one frame pair at a time so memory stays flat however
//! long the input (the paper's system ran on live cameras, §6; this is its file-based
//! stand-in).
//!
//! Three ways to hand frames to the pipeline:
//! - [`prefetch`]: decode-ahead on a reader thread; the next pair is decoded while the current
//!   one is processed (a bounded channel of 2, so at most two pairs wait). Every frame is
//!   processed.
//! - [`Inline`]: every frame, decoded on the processing thread (with one CPU, a reader thread
//!   overlaps nothing; `segment` chooses, see its `Reader`).
//! - [`live`]: a camera does not wait. The reader thread keeps only the newest pair; a pair
//!   not taken before the next one arrives is dropped and counted.

use crate::sequence::{read_color_reusing, read_thermal_reusing, FramePaths, ThermalImage};
use crate::video::VideoReader;
use anyhow::{bail, Context, Result};
use image::RgbImage;
use std::path::Path;
use std::sync::{mpsc, Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// One colour/thermal pair, ready for the pipeline.
pub struct Frame {
    /// Names every output of this frame.
    pub stem: String,
    pub color: RgbImage,
    pub thermal: ThermalImage,
}

/// Where frames come from.
pub trait FrameSource: Send {
    /// The next pair, `None` at the end.
    fn next_frame(&mut self) -> Result<Option<Frame>>;
    /// Pairs still to come, when known (progress bars).
    fn remaining(&self) -> Option<usize>;
    /// A processed pair handed back, whose buffers the next frames may be decoded into.
    fn give_back(&mut self, _frame: Frame) {}
}

/// Colour and thermal frame sizes.
type PairSizes = ((u32, u32), (u32, u32));

/// A paired sequence directory. Every frame must have the first frame's sizes.
pub struct DirSource {
    pairs: Vec<FramePaths>,
    next: usize,
    sizes: Option<PairSizes>,
    /// Processed pairs whose buffers are decoded into again.
    spare: Vec<Frame>,
}

impl DirSource {
    pub fn new(pairs: Vec<FramePaths>) -> Self {
        DirSource {
            pairs,
            next: 0,
            sizes: None,
            spare: Vec::new(),
        }
    }
}

fn size_check(
    want: &mut Option<PairSizes>,
    c: (u32, u32),
    t: (u32, u32),
    cname: &Path,
    tname: &Path,
) -> Result<()> {
    match *want {
        None => *want = Some((c, t)),
        Some((wc, wt)) => {
            if c != wc {
                bail!(
                    "{} is {}x{}, but the sequence's frames are {}x{}",
                    cname.display(),
                    c.0,
                    c.1,
                    wc.0,
                    wc.1
                );
            }
            if t != wt {
                bail!(
                    "{} is {}x{}, but the sequence's frames are {}x{}",
                    tname.display(),
                    t.0,
                    t.1,
                    wt.0,
                    wt.1
                );
            }
        }
    }
    Ok(())
}

impl FrameSource for DirSource {
    fn next_frame(&mut self) -> Result<Option<Frame>> {
        let Some(fp) = self.pairs.get(self.next) else {
            return Ok(None);
        };
        self.next += 1;
        let (spare_c, spare_t) = match self.spare.pop() {
            Some(f) => (Some(f.color), Some(f.thermal)),
            None => (None, None),
        };
        let color = read_color_reusing(&fp.color, spare_c)?;
        let thermal = read_thermal_reusing(&fp.thermal, spare_t)?;
        size_check(
            &mut self.sizes,
            color.dimensions(),
            thermal.dimensions(),
            &fp.color,
            &fp.thermal,
        )?;
        Ok(Some(Frame {
            stem: fp.stem.clone(),
            color,
            thermal,
        }))
    }
    fn remaining(&self) -> Option<usize> {
        Some(self.pairs.len() - self.next)
    }
    fn give_back(&mut self, frame: Frame) {
        // Decode-ahead keeps at most a few pairs in flight; more spares would only hold memory.
        if self.spare.len() < 4 {
            self.spare.push(frame);
        }
    }
}

/// A colour and a thermal video read in step. Stems are the colour video's frame index,
/// zero-padded to six digits (the colour camera is the reference view).
pub struct VideoSource {
    color: VideoReader,
    thermal: VideoReader,
    remaining: Option<usize>,
}

impl VideoSource {
    /// `offset` > 0 skips that many thermal frames (the thermal recording started earlier),
    /// `offset` < 0 skips that many colour frames.
    pub fn open(color: &Path, thermal: &Path, offset: i64) -> Result<Self> {
        let mut c = VideoReader::color(color)?;
        let mut t = VideoReader::thermal(thermal)?;
        if offset > 0 {
            t.skip(offset as u64)?;
        } else {
            c.skip(offset.unsigned_abs())?;
        }
        let remaining = match (c.info.frames, t.info.frames) {
            (Some(a), Some(b)) => Some(a.saturating_sub(c.index).min(b.saturating_sub(t.index))),
            _ => None,
        }
        .map(|n| n as usize);
        Ok(VideoSource {
            color: c,
            thermal: t,
            remaining,
        })
    }

    pub fn fps(&self) -> Option<f64> {
        self.color.info.fps
    }
}

impl FrameSource for VideoSource {
    fn next_frame(&mut self) -> Result<Option<Frame>> {
        let index = self.color.index;
        let color = self.color.next_color()?;
        let thermal = self.thermal.next_thermal()?;
        match (color, thermal) {
            (Some(color), Some(thermal)) => {
                self.remaining = self.remaining.map(|n| n.saturating_sub(1));
                Ok(Some(Frame {
                    stem: format!("{index:06}"),
                    color,
                    thermal,
                }))
            }
            // The longer video's tail has no partner: stop where the shorter one ends.
            _ => Ok(None),
        }
    }
    fn remaining(&self) -> Option<usize> {
        self.remaining
    }
}

impl FrameSource for Box<dyn FrameSource> {
    fn next_frame(&mut self) -> Result<Option<Frame>> {
        (**self).next_frame()
    }
    fn remaining(&self) -> Option<usize> {
        (**self).remaining()
    }
    fn give_back(&mut self, frame: Frame) {
        (**self).give_back(frame)
    }
}

/// Hands frames to the processing loop.
pub trait FrameFeed {
    fn next_frame(&mut self) -> Result<Option<Frame>>;
    /// Frames dropped so far (always 0 without `--live`).
    fn dropped(&self) -> u64;
    /// A processed pair handed back for its buffers (see [`FrameSource::give_back`]).
    fn give_back(&mut self, _frame: Frame) {}
}

/// Decode-ahead: a reader thread and a channel holding at most two pairs, and a channel
/// back for processed pairs, whose buffers the reader decodes into again.
pub struct Prefetch {
    rx: mpsc::Receiver<Result<Frame>>,
    back: mpsc::Sender<Frame>,
    handle: Option<JoinHandle<()>>,
}

pub fn prefetch<S: FrameSource + 'static>(mut source: S) -> Prefetch {
    let (tx, rx) = mpsc::sync_channel::<Result<Frame>>(2);
    let (back, returned) = mpsc::channel::<Frame>();
    let handle = std::thread::spawn(move || loop {
        while let Ok(f) = returned.try_recv() {
            source.give_back(f);
        }
        match source.next_frame() {
            Ok(Some(f)) => {
                if tx.send(Ok(f)).is_err() {
                    return; // the consumer stopped
                }
            }
            Ok(None) => return,
            Err(e) => {
                let _ = tx.send(Err(e));
                return;
            }
        }
    });
    Prefetch {
        rx,
        back,
        handle: Some(handle),
    }
}

impl FrameFeed for Prefetch {
    fn next_frame(&mut self) -> Result<Option<Frame>> {
        match self.rx.recv() {
            Ok(r) => r.map(Some),
            Err(_) => {
                if let Some(h) = self.handle.take() {
                    if h.join().is_err() {
                        bail!("the frame reader thread panicked");
                    }
                }
                Ok(None)
            }
        }
    }
    fn dropped(&self) -> u64 {
        0
    }
    fn give_back(&mut self, frame: Frame) {
        // The reader may have finished: then the pair is simply dropped.
        let _ = self.back.send(frame);
    }
}

/// Reading on the processing thread, a pair at a time.
pub struct Inline<S>(pub S);

impl<S: FrameSource> FrameFeed for Inline<S> {
    fn next_frame(&mut self) -> Result<Option<Frame>> {
        self.0.next_frame()
    }
    fn dropped(&self) -> u64 {
        0
    }
    fn give_back(&mut self, frame: Frame) {
        self.0.give_back(frame)
    }
}

#[derive(Default)]
struct Slot {
    newest: Option<Frame>,
    error: Option<anyhow::Error>,
    done: bool,
    dropped: u64,
    stop: bool,
}

/// Live reading: only the newest pair is kept.
pub struct Live {
    shared: Arc<(Mutex<Slot>, Condvar)>,
    handle: Option<JoinHandle<()>>,
}

/// Starts the live reader. `fps` paces it like a camera (a pair every 1/fps s); `None`
/// reads as fast as the source decodes.
pub fn live<S: FrameSource + 'static>(mut source: S, fps: Option<f64>) -> Live {
    let shared = Arc::new((Mutex::new(Slot::default()), Condvar::new()));
    let s2 = Arc::clone(&shared);
    let handle = std::thread::spawn(move || {
        let (lock, cv) = &*s2;
        let start = Instant::now();
        let mut k: u32 = 0;
        loop {
            let item = source.next_frame();
            if let Some(fps) = fps.filter(|f| *f > 0.0) {
                let due = start + Duration::from_secs_f64(f64::from(k) / fps);
                let now = Instant::now();
                if due > now {
                    std::thread::sleep(due - now);
                }
            }
            k = k.saturating_add(1);
            let Ok(mut slot) = lock.lock() else { return };
            if slot.stop {
                return;
            }
            match item {
                Ok(Some(f)) => {
                    if slot.newest.replace(f).is_some() {
                        slot.dropped += 1;
                    }
                }
                Ok(None) => slot.done = true,
                Err(e) => {
                    slot.error = Some(e);
                    slot.done = true;
                }
            }
            let done = slot.done;
            drop(slot);
            cv.notify_all();
            if done {
                return;
            }
        }
    });
    Live {
        shared,
        handle: Some(handle),
    }
}

impl FrameFeed for Live {
    fn next_frame(&mut self) -> Result<Option<Frame>> {
        let (lock, cv) = &*self.shared;
        let mut slot = lock
            .lock()
            .map_err(|_| anyhow::anyhow!("the frame reader thread panicked"))?;
        loop {
            if let Some(e) = slot.error.take() {
                return Err(e);
            }
            if let Some(f) = slot.newest.take() {
                return Ok(Some(f));
            }
            if slot.done {
                return Ok(None);
            }
            slot = cv
                .wait(slot)
                .map_err(|_| anyhow::anyhow!("the frame reader thread panicked"))?;
        }
    }
    fn dropped(&self) -> u64 {
        self.shared.0.lock().map(|s| s.dropped).unwrap_or(0)
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        if let Ok(mut s) = self.shared.0.lock() {
            s.stop = true;
        }
        // The reader notices at its next frame; don't wait for a slow source.
        drop(self.handle.take());
    }
}

/// Takes the first `n` frames of a source (for training), erroring if it has none.
pub fn take_front<S: FrameSource>(source: &mut S, n: usize, what: &Path) -> Result<Vec<Frame>> {
    let mut v = Vec::with_capacity(n);
    while v.len() < n {
        match source
            .next_frame()
            .with_context(|| format!("reading {}", what.display()))?
        {
            Some(f) => v.push(f),
            None => break,
        }
    }
    if v.is_empty() {
        bail!("no frame pairs in {}", what.display());
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::GrayImage;
    use std::path::PathBuf;

    /// n tiny frames, each taking `delay` to "decode".
    struct Counting {
        n: usize,
        i: usize,
        delay: Duration,
    }
    impl FrameSource for Counting {
        fn next_frame(&mut self) -> Result<Option<Frame>> {
            if self.i == self.n {
                return Ok(None);
            }
            std::thread::sleep(self.delay);
            self.i += 1;
            Ok(Some(Frame {
                stem: format!("{}", self.i - 1),
                color: RgbImage::new(2, 2),
                thermal: ThermalImage::U8(GrayImage::new(2, 2)),
            }))
        }
        fn remaining(&self) -> Option<usize> {
            Some(self.n - self.i)
        }
    }

    #[test]
    fn prefetch_delivers_every_frame_in_order() {
        let mut p = prefetch(Counting {
            n: 20,
            i: 0,
            delay: Duration::ZERO,
        });
        let mut stems = Vec::new();
        while let Some(f) = p.next_frame().unwrap() {
            stems.push(f.stem);
        }
        assert_eq!(stems, (0..20).map(|i| i.to_string()).collect::<Vec<_>>());
    }

    /// `n` pairs of small PNGs, each of its own colour and temperature.
    fn png_pairs(name: &str, n: u8) -> (PathBuf, Vec<FramePaths>) {
        let d = std::env::temp_dir().join(format!("thermovis-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let pairs = (0..n)
            .map(|i| {
                let (c, t) = (d.join(format!("c{i}.png")), d.join(format!("t{i}.png")));
                RgbImage::from_pixel(16, 8, image::Rgb([i, 2 * i, 3 * i]))
                    .save(&c)
                    .unwrap();
                GrayImage::from_pixel(16, 8, image::Luma([10 + i]))
                    .save(&t)
                    .unwrap();
                FramePaths {
                    stem: i.to_string(),
                    color: c,
                    thermal: t,
                }
            })
            .collect();
        (d, pairs)
    }

    fn has_its_own_pixels(f: &Frame) -> bool {
        let i: u8 = f.stem.parse().unwrap();
        f.color.pixels().all(|px| px.0 == [i, 2 * i, 3 * i])
            && matches!(&f.thermal, ThermalImage::U8(g) if g.pixels().all(|px| px.0 == [10 + i]))
    }

    #[test]
    fn a_dir_source_decodes_into_the_pair_given_back() {
        let (d, pairs) = png_pairs("dir-reuse", 3);
        let mut src = DirSource::new(pairs);
        let f0 = src.next_frame().unwrap().unwrap();
        let (c0, t0) = match &f0.thermal {
            ThermalImage::U8(g) => (f0.color.as_raw().as_ptr(), g.as_raw().as_ptr()),
            ThermalImage::U16(_) => unreachable!(),
        };
        src.give_back(f0);
        // Were the pair freed rather than kept, these would take its memory.
        let hold = (vec![1u8; 16 * 8 * 3], vec![1u8; 16 * 8]);
        let f1 = src.next_frame().unwrap().unwrap();
        assert_eq!(
            f1.color.as_raw().as_ptr(),
            c0,
            "colour decoded into the spare"
        );
        assert!(matches!(&f1.thermal, ThermalImage::U8(g) if g.as_raw().as_ptr() == t0));
        assert!(has_its_own_pixels(&f1));
        let f2 = src.next_frame().unwrap().unwrap();
        assert!(has_its_own_pixels(&f2));
        drop(hold);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn inline_reading_hands_pairs_back_and_every_frame_keeps_its_pixels() {
        let (d, pairs) = png_pairs("inline-reuse", 5);
        let mut p = Inline(DirSource::new(pairs));
        let mut stems = Vec::new();
        let mut buffers = std::collections::HashSet::new();
        while let Some(f) = p.next_frame().unwrap() {
            assert!(has_its_own_pixels(&f), "frame {}", f.stem);
            buffers.insert(f.color.as_raw().as_ptr() as usize);
            stems.push(f.stem.clone());
            p.give_back(f);
        }
        assert_eq!(stems, (0..5).map(|i| i.to_string()).collect::<Vec<_>>());
        assert_eq!(
            buffers.len(),
            1,
            "each pair decoded into the one given back"
        );
        assert_eq!(p.dropped(), 0);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn prefetch_hands_pairs_back_and_every_frame_keeps_its_pixels() {
        let (d, pairs) = png_pairs("prefetch-reuse", 8);
        let mut p = prefetch(DirSource::new(pairs));
        let mut stems = Vec::new();
        while let Some(f) = p.next_frame().unwrap() {
            assert!(has_its_own_pixels(&f), "frame {}", f.stem);
            stems.push(f.stem.clone());
            p.give_back(f);
        }
        assert_eq!(stems, (0..8).map(|i| i.to_string()).collect::<Vec<_>>());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn live_drops_frames_when_processing_is_slow_and_counts_them() {
        let mut l = live(
            Counting {
                n: 30,
                i: 0,
                delay: Duration::from_millis(1),
            },
            None,
        );
        let mut got = Vec::new();
        while let Some(f) = l.next_frame().unwrap() {
            got.push(f.stem.parse::<usize>().unwrap());
            std::thread::sleep(Duration::from_millis(10));
        }
        let dropped = l.dropped() as usize;
        assert!(dropped > 0, "nothing dropped");
        assert_eq!(got.len() + dropped, 30);
        assert!(got.windows(2).all(|w| w[0] < w[1]), "{got:?}");
        // The newest frame is never lost.
        assert_eq!(got.last(), Some(&29));
    }

    #[test]
    fn errors_reach_the_consumer() {
        struct Bad;
        impl FrameSource for Bad {
            fn next_frame(&mut self) -> Result<Option<Frame>> {
                bail!("broken.png is corrupt")
            }
            fn remaining(&self) -> Option<usize> {
                None
            }
        }
        let e = prefetch(Bad).next_frame().err().unwrap();
        assert!(e.to_string().contains("broken.png"));
        let e = live(Bad, None).next_frame().err().unwrap();
        assert!(e.to_string().contains("broken.png"));
    }
}
