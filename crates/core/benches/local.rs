//! Criterion benchmarks of the local processing stages (paper §6.2 and the blob stage) at
//! 320×240 and 640×480, one thread: thermal model, codebook detection, morphology,
//! labelling with contours, and the blob stage as a whole (open + close + blobs).
//!
//! Run: `cargo bench -p thermovis --bench local` (add `-- --quick` style filters as needed).

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use image::{GrayImage, Luma, Rgb, RgbImage};
use thermovis::bgs::{
    CodebookConfig, CodebookModel, ColorFrame, Learning, ThermalConfig, ThermalFrame, ThermalModel,
};
use thermovis::blobs::{BlobConfig, BlobExtractor, Morphology, StructuringElement};
use thermovis::mask::Mask;
use thermovis::rng::Rng;

const SIZES: [(u32, u32); 2] = [(320, 240), (640, 480)];

/// A person-sized ellipse at horizontal position `cx` (fraction of the width).
fn in_person(x: u32, y: u32, w: u32, h: u32, cx: f64) -> bool {
    let (u, v) = (
        (x as f64 - cx * w as f64) / (0.06 * w as f64),
        (y as f64 - 0.55 * h as f64) / (0.3 * h as f64),
    );
    u * u + v * v <= 1.0
}

fn color_frame(w: u32, h: u32, cx: f64, rng: &mut Rng) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let base = if in_person(x, y, w, h, cx) {
            [40.0, 70.0, 160.0]
        } else {
            let k = if (x / 16 + y / 16) % 2 == 0 {
                15.0
            } else {
                -15.0
            };
            [150.0 + k, 130.0 + k, 100.0 + k]
        };
        Rgb(base.map(|v: f64| (v + 3.0 * rng.normal()).round().clamp(0.0, 255.0) as u8))
    })
}

fn thermal_frame(w: u32, h: u32, cx: f64, rng: &mut Rng) -> GrayImage {
    GrayImage::from_fn(w, h, |x, y| {
        let base = if in_person(x, y, w, h, cx) {
            170.0
        } else {
            70.0
        };
        Luma([(base + 1.5 * rng.normal()).round().clamp(0.0, 255.0) as u8])
    })
}

fn bench_thermal(c: &mut Criterion) {
    let mut g = c.benchmark_group("thermal");
    g.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(20);
    for (w, h) in SIZES {
        let mut rng = Rng::new(1);
        let train: Vec<GrayImage> = (0..20)
            .map(|_| thermal_frame(w, h, -1.0, &mut rng))
            .collect();
        let refs: Vec<ThermalFrame> = train.iter().map(|f| f.into()).collect();
        let mut m = ThermalModel::train(ThermalConfig::default(), &refs).unwrap();
        let f = thermal_frame(w, h, 0.4, &mut rng);
        let mut mask = Mask::new(w, h);
        g.throughput(Throughput::Elements(1));
        let id = format!("{w}x{h}");
        m.set_learning(Learning::Frozen);
        g.bench_function(BenchmarkId::new("frozen", &id), |b| {
            b.iter(|| m.apply((&f).into(), &mut mask).unwrap())
        });
        m.set_learning(Learning::On);
        g.bench_function(BenchmarkId::new("learning", &id), |b| {
            b.iter(|| m.apply((&f).into(), &mut mask).unwrap())
        });
    }
    g.finish();
}

fn bench_codebook(c: &mut Criterion) {
    let mut g = c.benchmark_group("codebook");
    g.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(20);
    for (w, h) in SIZES {
        let mut rng = Rng::new(2);
        let train: Vec<RgbImage> = (0..30).map(|_| color_frame(w, h, -1.0, &mut rng)).collect();
        let refs: Vec<ColorFrame> = train.iter().map(|f| f.into()).collect();
        let mut m = CodebookModel::train(CodebookConfig::default(), &refs).unwrap();
        let frames: Vec<RgbImage> = (0..8)
            .map(|k| color_frame(w, h, 0.2 + 0.05 * k as f64, &mut rng))
            .collect();
        let mut mask = Mask::new(w, h);
        g.throughput(Throughput::Elements(1));
        let id = format!("{w}x{h}");
        let mut k = 0;
        m.set_learning(Learning::Frozen);
        g.bench_function(BenchmarkId::new("detect_frozen", &id), |b| {
            b.iter(|| {
                k = (k + 1) % frames.len();
                m.apply((&frames[k]).into(), &mut mask).unwrap()
            })
        });
        m.set_learning(Learning::On);
        g.bench_function(BenchmarkId::new("detect_learning", &id), |b| {
            b.iter(|| {
                k = (k + 1) % frames.len();
                m.apply((&frames[k]).into(), &mut mask).unwrap()
            })
        });
    }
    g.finish();
}

fn bench_blobs(c: &mut Criterion) {
    let mut g = c.benchmark_group("blobs");
    g.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(20);
    for (w, h) in SIZES {
        // A raw mask as the thermal model gives it: one person plus ~4.6 % speckle.
        let mut rng = Rng::new(3);
        let mut raw = Mask::new(w, h);
        for y in 0..h {
            for x in 0..w {
                raw.set(x, y, in_person(x, y, w, h, 0.4) || rng.uniform() < 0.046);
            }
        }
        let id = format!("{w}x{h}");
        let mut morph = Morphology::new(StructuringElement::Square(1)).unwrap();
        let (mut a, mut b2) = (Mask::new(w, h), Mask::new(w, h));
        g.throughput(Throughput::Elements(1));
        g.bench_function(BenchmarkId::new("open_3x3", &id), |b| {
            b.iter(|| morph.open(&raw, &mut a).unwrap())
        });
        let mut disc = Morphology::new(StructuringElement::Disc(2)).unwrap();
        g.bench_function(BenchmarkId::new("close_disc2", &id), |b| {
            b.iter(|| disc.close(&a, &mut b2).unwrap())
        });
        let mut ex = BlobExtractor::new(BlobConfig::default());
        let mut out = Vec::new();
        morph.open(&raw, &mut a).unwrap();
        g.bench_function(BenchmarkId::new("label_contour_clean", &id), |b| {
            b.iter(|| ex.extract(&a, &mut out).unwrap())
        });
        g.bench_function(BenchmarkId::new("label_contour_speckled", &id), |b| {
            b.iter(|| ex.extract(&raw, &mut out).unwrap())
        });
        g.bench_function(BenchmarkId::new("stage_open_close_blobs", &id), |b| {
            b.iter(|| {
                morph.open(&raw, &mut a).unwrap();
                morph.close(&a, &mut b2).unwrap();
                ex.extract(&b2, &mut out).unwrap()
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default();
    targets = bench_thermal, bench_codebook, bench_blobs
}
criterion_main!(benches);
