//! Fuzz targets as proptest at scale: every parser and reader of user files gets random
//! bytes and mutated valid files (seed corpus in `tests/corpus/`, a few hundred bytes
//! each) and must return `Ok` or a typed error, never panic. Parsed values are pushed one
//! step further (a calibration into the rig geometry, a configuration through validation) so
//! a value that parses but breaks the next stage is caught too.
//!
//! Cases per target: 256 by default (CI stays fast); `THERMOVIS_FUZZ_CASES=N` runs longer:
//! `THERMOVIS_FUZZ_CASES=200000 cargo test --release -p thermovis-cli fuzz -- --nocapture`.

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::path::Path;

fn cases() -> u32 {
    std::env::var("THERMOVIS_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

fn corpus(name: &str) -> Vec<u8> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/corpus")
        .join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// One edit of a byte string.
#[derive(Debug, Clone)]
enum Edit {
    Set(usize, u8),
    Insert(usize, u8),
    Delete(usize),
    Truncate(usize),
    /// Copies a run of the input over another place (moves structure around).
    Splice(usize, usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Set(i, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Insert(i, b)),
        any::<usize>().prop_map(Edit::Delete),
        any::<usize>().prop_map(Edit::Truncate),
        (any::<usize>(), any::<usize>(), 1usize..32).prop_map(|(a, b, n)| Edit::Splice(a, b, n)),
    ]
}

fn apply(mut v: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    for e in edits {
        let n = v.len().max(1);
        match *e {
            Edit::Set(i, b) => {
                if !v.is_empty() {
                    let k = i % n;
                    v[k] = b;
                }
            }
            Edit::Insert(i, b) => v.insert(i % (v.len() + 1), b),
            Edit::Delete(i) => {
                if !v.is_empty() {
                    v.remove(i % n);
                }
            }
            Edit::Truncate(i) => v.truncate(i % n),
            Edit::Splice(a, b, len) => {
                if !v.is_empty() {
                    let (a, b) = (a % n, b % n);
                    let len = len.min(v.len() - a).min(v.len() - b);
                    let run: Vec<u8> = v[a..a + len].to_vec();
                    v[b..b + len].copy_from_slice(&run);
                }
            }
        }
    }
    v
}

/// Inputs for a target: a mutated seed (1-8 edits), or random bytes.
fn inputs(seeds: Vec<Vec<u8>>) -> impl Strategy<Value = Vec<u8>> {
    let k = seeds.len();
    prop_oneof![
        4 => (0..k, prop::collection::vec(edit(), 1..8))
            .prop_map(move |(i, e)| apply(seeds[i].clone(), &e)),
        1 => prop::collection::vec(any::<u8>(), 0..512),
    ]
}

/// Runs `target` on `cases()` inputs; returns how many ran.
fn fuzz(name: &str, seeds: &[&str], target: impl Fn(&[u8])) -> u32 {
    let n = cases();
    let mut runner = TestRunner::new(Config {
        cases: n,
        failure_persistence: None,
        ..Config::default()
    });
    let seeds: Vec<Vec<u8>> = seeds.iter().map(|s| corpus(s)).collect();
    // Every seed itself parses (otherwise the mutations test nothing).
    for s in &seeds {
        target(s);
    }
    let started = std::time::Instant::now();
    runner
        .run(&inputs(seeds), |bytes| {
            target(&bytes);
            Ok(())
        })
        .unwrap_or_else(|e| panic!("fuzz target {name}: {e}"));
    eprintln!(
        "fuzz {name}: {n} cases in {:.1} s, no panic",
        started.elapsed().as_secs_f64()
    );
    n
}

#[test]
fn fuzz_calibration_toml() {
    assert!(thermovis::calib::Calibration::from_toml(
        &String::from_utf8_lossy(&corpus("calib.toml")),
        "seed"
    )
    .is_ok());
    fuzz("calibration", &["calib.toml"], |b| {
        let text = String::from_utf8_lossy(b);
        if let Ok(c) = thermovis::calib::Calibration::from_toml(&text, "fuzz") {
            let _ = thermovis::fuse::RigGeometry::calibrated(&c);
            let _ = c.to_toml();
        }
    });
}

#[test]
fn fuzz_points_csv() {
    assert!(crate::io::parse_points_csv(&String::from_utf8_lossy(&corpus("points.csv"))).is_ok());
    fuzz("points csv", &["points.csv"], |b| {
        let _ = crate::io::parse_points_csv(&String::from_utf8_lossy(b));
    });
}

#[test]
fn fuzz_config_toml() {
    assert!(thermovis::fuse::PipelineConfig::from_toml(
        &String::from_utf8_lossy(&corpus("config.toml")),
        "seed"
    )
    .is_ok());
    fuzz("config", &["config.toml"], |b| {
        let text = String::from_utf8_lossy(b);
        if let Ok(c) = thermovis::fuse::PipelineConfig::from_toml(&text, "fuzz") {
            let _ = c.thermal.validate();
            let _ = c.codebook.validate();
            let _ = crate::config_doc::commented_toml(&c);
        }
    });
}

#[test]
fn fuzz_frame_readers() {
    let seeds = [
        "color.png",
        "thermal16.png",
        "color.bmp",
        "thermal.tiff",
        "thermal.pgm",
    ];
    for s in seeds {
        assert!(
            crate::sequence::decode_image(&corpus(s), s, 64, 1 << 20).is_ok(),
            "{s}"
        );
    }
    // Small limits: a mutated header claiming a huge image must be refused, not allocated.
    fuzz("frames", &seeds, |b| {
        if let Ok(img) = crate::sequence::decode_image(b, "fuzz", 4096, 64 << 20) {
            let _ = img.to_rgb8();
            let _ = crate::sequence::thermal_image(img, "fuzz");
        }
    });
}

#[test]
fn fuzz_model_bytes() {
    use thermovis::bgs::{
        CodebookConfig, CodebookModel, ColorFrame, ThermalConfig, ThermalFrame, ThermalModel,
    };
    let c = image::RgbImage::from_fn(5, 4, |x, y| image::Rgb([x as u8 * 40, y as u8 * 50, 7]));
    let t = image::GrayImage::from_fn(5, 4, |x, y| image::Luma([(x + y) as u8 * 9]));
    let cb = CodebookModel::train(
        CodebookConfig::default(),
        &[ColorFrame::Rgb(&c), ColorFrame::Rgb(&c)],
    )
    .unwrap()
    .to_bytes();
    let th = ThermalModel::train(
        ThermalConfig::default(),
        &[ThermalFrame::U8(&t), ThermalFrame::U8(&t)],
    )
    .unwrap()
    .to_bytes();
    let n = cases();
    let mut runner = TestRunner::new(Config {
        cases: n,
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&inputs(vec![cb, th]), |b| {
            let _ = CodebookModel::from_bytes(&b);
            let _ = ThermalModel::from_bytes(&b);
            Ok(())
        })
        .unwrap_or_else(|e| panic!("fuzz target model bytes: {e}"));
    eprintln!("fuzz model bytes: {n} cases, no panic");
}
