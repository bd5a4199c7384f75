//! Criterion benchmark of the whole fused pipeline (paper §7's timing: 12.8 frames/s at
//! 320×240 on one 2 GHz core) on the simulator's `whiteboard` scene, one thread, decode
//! excluded: frames are rendered once, the models trained on the empty-scene frames, then
//! each iteration is one `Pipeline::process` call on the next frame of the sequence.
//! `thermovis bench` reports the same per stage.
//!
//! Run: `cargo bench -p thermovis-sim --bench pipeline`.

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use thermovis::bgs::ColorFrame;
use thermovis::fuse::{FusionConfig, Method, Pipeline, RigGeometry};
use thermovis_sim::scene::{preset, train_default_models, RenderedFrame};
use thermovis_sim::true_calib::true_calibration;

struct Rendered {
    geometry: RigGeometry,
    background: Vec<RenderedFrame>,
    frames: Vec<RenderedFrame>,
}

fn render(scale: f64) -> Rendered {
    let mut scene = preset("whiteboard", 1, Some(60)).expect("preset");
    if scale != 1.0 {
        scene.rig = scene.rig.scaled(scale).expect("scale");
    }
    let calib = true_calibration(&scene.rig, (1.0, 14.0), 3.0, 1).expect("calibration");
    let r = scene.renderer();
    Rendered {
        geometry: RigGeometry::calibrated(&calib).expect("geometry"),
        background: (0..scene.background_frames)
            .map(|i| r.render_background(i))
            .collect(),
        frames: (0..scene.frames).map(|i| r.render_frame(i)).collect(),
    }
}

fn pipeline(s: &Rendered, method: Method) -> Pipeline {
    let (cb, th) = train_default_models(&s.background).expect("background models");
    Pipeline::new(
        FusionConfig::default(),
        method,
        s.geometry.clone(),
        cb,
        th,
        None,
    )
    .expect("pipeline")
}

fn bench_pipeline(c: &mut Criterion) {
    let mut g = c.benchmark_group("pipeline");
    g.measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(20)
        .throughput(Throughput::Elements(1));
    for scale in [1.0, 2.0] {
        let s = render(scale);
        let [w, h] = s.geometry.color_size;
        for method in [Method::Fused, Method::Color] {
            let mut p = pipeline(&s, method);
            let mut k = 0;
            g.bench_function(BenchmarkId::new(method.name(), format!("{w}x{h}")), |b| {
                b.iter(|| {
                    let f = &s.frames[k % s.frames.len()];
                    k += 1;
                    p.process(ColorFrame::Rgb(&f.color), f.thermal.as_frame())
                        .expect("process")
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_pipeline);
criterion_main!(benches);
