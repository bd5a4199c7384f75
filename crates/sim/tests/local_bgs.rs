//! The local background models (paper §6.2) scored on the layered synthetic sequence:
//! colour codebook (with shadows, a highlight, illumination drift, a person crossing
//! during training) and thermal Gaussian (with a warm chair left behind).

use thermovis::bgs::{
    CodebookConfig, CodebookModel, ColorFrame, Learning, ThermalConfig, ThermalFrame, ThermalModel,
};
use thermovis::blobs::{Morphology, StructuringElement};
use thermovis::mask::Mask;
use thermovis_sim::layered::{Counts, LayeredConfig, LayeredFrame, LayeredScene};

fn frames(scene: &LayeredScene) -> Vec<LayeredFrame> {
    (0..scene.config().frames())
        .map(|t| scene.frame(t))
        .collect()
}

fn artefact_dir() -> Option<std::path::PathBuf> {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("layered");
    std::fs::create_dir_all(&d).ok()?;
    Some(d)
}

struct ColorScores {
    raw: Counts,
    shadow_bg: f64,
    highlight_bg: f64,
}

fn run_color(seed: u64, learning: Learning, save: bool) -> ColorScores {
    let scene = LayeredScene::new(LayeredConfig::default(), seed);
    let fr = frames(&scene);
    let train = scene.config().train_frames as usize;
    let refs: Vec<ColorFrame> = fr[..train].iter().map(|f| (&f.color).into()).collect();
    let mut m = CodebookModel::train(CodebookConfig::default(), &refs).unwrap();
    m.set_learning(learning);
    let (w, h) = m.dimensions();
    let mut mask = Mask::new(w, h);
    let mut raw = Counts::default();
    let (mut sh, mut sh_bg, mut hl, mut hl_bg) = (0usize, 0usize, 0usize, 0usize);
    let dir = if save { artefact_dir() } else { None };
    for f in &fr[train..] {
        m.apply((&f.color).into(), &mut mask).unwrap();
        raw.add(&mask, &f.person, None);
        for ((&p, &s), &l) in mask
            .as_raw()
            .iter()
            .zip(f.shadow.as_raw())
            .zip(f.highlight.as_raw())
        {
            if s != 0 {
                sh += 1;
                sh_bg += (p == 0) as usize;
            }
            if l != 0 {
                hl += 1;
                hl_bg += (p == 0) as usize;
            }
        }
        if let Some(d) = &dir {
            if f.t % 20 == 0 {
                f.color
                    .save(d.join(format!("color_{:03}.png", f.t)))
                    .unwrap();
                mask.as_gray()
                    .save(d.join(format!("color_mask_{:03}.png", f.t)))
                    .unwrap();
            }
        }
    }
    ColorScores {
        raw,
        shadow_bg: sh_bg as f64 / sh.max(1) as f64,
        highlight_bg: hl_bg as f64 / hl.max(1) as f64,
    }
}

#[test]
fn colour_codebook_on_layered_sequence() {
    let mut f1s = Vec::new();
    for seed in [1u64, 2, 3] {
        let s = run_color(seed, Learning::On, seed == 1);
        eprintln!(
            "colour seed {seed}: F1 {:.3} (P {:.3} R {:.3}), shadow pixels left background {:.3}, highlight {:.3}",
            s.raw.f1(),
            s.raw.precision(),
            s.raw.recall(),
            s.shadow_bg,
            s.highlight_bg
        );
        assert!(s.raw.f1() >= 0.9, "seed {seed}: colour F1 {}", s.raw.f1());
        assert!(s.shadow_bg >= 0.9, "seed {seed}: shadow bg {}", s.shadow_bg);
        assert!(
            s.highlight_bg >= 0.9,
            "seed {seed}: highlight bg {}",
            s.highlight_bg
        );
        f1s.push(s.raw.f1());
    }
    // Frozen: the same model without updates (drift of 20 % stays within β, so it works too).
    let s = run_color(1, Learning::Frozen, false);
    eprintln!(
        "colour frozen seed 1: F1 {:.3}, shadow bg {:.3}",
        s.raw.f1(),
        s.shadow_bg
    );
}

#[test]
fn thermal_model_on_layered_sequence() {
    for seed in [1u64, 2, 3] {
        let scene = LayeredScene::new(LayeredConfig::default(), seed);
        let cfg = scene.config().clone();
        let fr = frames(&scene);
        // The paper trains the thermal model offline on empty frames: before the runner.
        let n_empty = cfg.training_person.0 as usize;
        let refs: Vec<ThermalFrame> = fr[..n_empty].iter().map(|f| (&f.thermal).into()).collect();
        let mut m = ThermalModel::train(ThermalConfig::default(), &refs).unwrap();
        let (w, h) = m.dimensions();
        let (mut mask, mut opened, mut joint) = (Mask::new(w, h), Mask::new(w, h), Mask::new(w, h));
        let mut morph = Morphology::new(StructuringElement::Square(1)).unwrap();
        let (mut raw, mut clean, mut joint_c) =
            (Counts::default(), Counts::default(), Counts::default());
        let (mut chair, mut chair_fg, mut chair_joint) = (0usize, 0usize, 0usize);
        for f in &fr[cfg.train_frames as usize..] {
            m.apply((&f.thermal).into(), &mut mask).unwrap();
            m.classify_joint((&f.thermal).into(), &mut joint).unwrap();
            morph.open(&mask, &mut opened).unwrap();
            raw.add(&mask, &f.person, Some(&f.warm_chair));
            clean.add(&opened, &f.person, Some(&f.warm_chair));
            joint_c.add(&joint, &f.person, Some(&f.warm_chair));
            // The chair while clearly warm (first 20 frames after the person left).
            if f.t >= cfg.leave_frame() && f.t < cfg.leave_frame() + 20 {
                for (&p, (&c, &j)) in mask
                    .as_raw()
                    .iter()
                    .zip(f.warm_chair.as_raw().iter().zip(joint.as_raw()))
                {
                    if c != 0 {
                        chair += 1;
                        chair_fg += (p != 0) as usize;
                        chair_joint += (j != 0) as usize;
                    }
                }
            }
        }
        let chair_frac = chair_fg as f64 / chair.max(1) as f64;
        eprintln!(
            "thermal seed {seed}: F1 raw {:.3} (P {:.3} R {:.3}), after 3x3 opening {:.3}, joint (|z|>3) {:.3}; warm chair reported {:.3} (joint {:.3})",
            raw.f1(), raw.precision(), raw.recall(), clean.f1(), joint_c.f1(), chair_frac,
            chair_joint as f64 / chair.max(1) as f64
        );
        assert!(
            clean.f1() >= 0.9,
            "seed {seed}: thermal F1 after opening {}",
            clean.f1()
        );
        assert!(
            joint_c.f1() >= 0.9,
            "seed {seed}: thermal joint F1 {}",
            joint_c.f1()
        );
        assert!(
            chair_frac >= 0.8,
            "seed {seed}: warm chair reported {chair_frac}"
        );
    }
}

#[test]
fn thermal_sixteen_bit_matches_eight_bit() {
    // No ambient drift: this compares depths, not adaptation.
    let cfg = LayeredConfig {
        ambient_drift: 0.0,
        ..LayeredConfig::default()
    };
    let scene = LayeredScene::new(cfg, 5);
    let fr: Vec<LayeredFrame> = (0..25).map(|t| scene.frame(t)).collect();
    let r8: Vec<ThermalFrame> = fr[..20].iter().map(|f| (&f.thermal).into()).collect();
    let r16: Vec<ThermalFrame> = fr[..20].iter().map(|f| (&f.thermal16).into()).collect();
    let m8 = ThermalModel::train(ThermalConfig::default(), &r8).unwrap();
    let m16 = ThermalModel::train(ThermalConfig::default(), &r16).unwrap();
    let late = scene.frame(scene.config().train_frames + 60);
    let (w, h) = m8.dimensions();
    let (mut a, mut b) = (Mask::new(w, h), Mask::new(w, h));
    m8.classify_joint((&late.thermal).into(), &mut a).unwrap();
    m16.classify_joint((&late.thermal16).into(), &mut b)
        .unwrap();
    let mut c8 = Counts::default();
    c8.add(&a, &late.person, None);
    let mut c16 = Counts::default();
    c16.add(&b, &late.person, None);
    eprintln!("16-bit F1 {:.3}, 8-bit F1 {:.3}", c16.f1(), c8.f1());
    assert!(c16.f1() >= 0.9 && c8.f1() >= 0.9);
    // 8-bit trained model refuses the 16-bit frame.
    assert!(m8.classify_joint((&late.thermal16).into(), &mut a).is_err());
}

#[test]
fn generator_is_deterministic_and_has_its_ingredients() {
    let s = LayeredScene::new(LayeredConfig::default(), 9);
    let cfg = s.config().clone();
    let a = s.frame(100);
    let b = LayeredScene::new(LayeredConfig::default(), 9).frame(100);
    assert_eq!(a.color, b.color);
    assert_eq!(a.thermal16, b.thermal16);
    assert_ne!(
        a.color,
        LayeredScene::new(LayeredConfig::default(), 10)
            .frame(100)
            .color
    );
    let walking = s.frame(cfg.train_frames + 20);
    assert!(walking.person.count_foreground() > 300);
    assert!(walking.shadow.count_foreground() > 100);
    assert!(s.frame(cfg.train_frames + 50).highlight.count_foreground() > 50);
    assert!(s.frame(cfg.leave_frame() + 5).warm_chair.count_foreground() > 100);
    assert_eq!(s.frame(5).person.count_foreground(), 0);
    assert!(s.frame(cfg.training_person.0 + 5).person.count_foreground() > 0);
}
