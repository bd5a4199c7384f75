//! Real data (TNO fixed-camera sequences, registered 8-bit thermal + grey visual, see
//! /work/shared/data/tno/SOURCE.txt): the thermal and colour models run end to end and the
//! walking person comes out as a blob in the thermal mask. No ground truth exists, so the
//! checks are: the person blob is found where SOURCE.txt says the person is visible, it is
//! upright and it moves; the masks are mostly background. Masks are written under the
//! cargo target tmp dir for inspection (not committed).

use std::path::{Path, PathBuf};

use image::GrayImage;
use thermovis::bgs::{
    CodebookConfig, CodebookModel, ColorFrame, Learning, ThermalConfig, ThermalFrame, ThermalModel,
};
use thermovis::blobs::{BlobConfig, BlobExtractor, Morphology, StructuringElement};
use thermovis::mask::Mask;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/tno");

fn load_dir(dir: &Path) -> Vec<(String, GrayImage)> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|r| r.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    paths.retain(|p| p.extension().is_some_and(|e| e == "bmp"));
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let stem = p.file_stem().unwrap().to_string_lossy().into_owned();
            let img = image::open(&p)
                .unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
                .to_luma8();
            (stem, img)
        })
        .collect()
}

/// Largest blob of a frame: area, bbox width and height, centroid.
type BlobSummary = (u32, u32, u32, (f64, f64));

struct SeqResult {
    /// Per frame: stem, thermal foreground fraction after a 3×3 opening, largest blob, whether some blob
    /// is person-like (upright, 100–3000 px).
    frames: Vec<(String, f64, Option<BlobSummary>, bool)>,
    color_fg: f64,
}

fn run_sequence(name: &str) -> SeqResult {
    let root = Path::new(DATA).join(name);
    let thermal = load_dir(&root.join("thermal"));
    let visual = load_dir(&root.join("visual"));
    assert!(
        !thermal.is_empty() && thermal.len() == visual.len(),
        "{name}: frame counts"
    );
    let out = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("tno")
        .join(name);
    std::fs::create_dir_all(&out).unwrap();

    // Thermal: robust median / MAD model over the whole sequence (the person walks, so
    // each pixel sees it in few frames), then frozen.
    let trefs: Vec<ThermalFrame> = thermal.iter().map(|(_, f)| f.into()).collect();
    let mut tm = ThermalModel::train_median(ThermalConfig::default(), &trefs).unwrap();
    tm.set_learning(Learning::Frozen);
    // Colour: Kim training over the whole sequence; MNRL drops the transient person.
    let vrefs: Vec<ColorFrame> = visual.iter().map(|(_, f)| f.into()).collect();
    let mut cb = CodebookModel::train(CodebookConfig::default(), &vrefs).unwrap();
    cb.set_learning(Learning::Frozen);

    let (w, h) = tm.dimensions();
    let (mut tmask, mut topen, mut cmask) = (Mask::new(w, h), Mask::new(w, h), Mask::new(w, h));
    let mut morph = Morphology::new(StructuringElement::Square(1)).unwrap();
    let mut ex = BlobExtractor::new(BlobConfig {
        min_area: 8,
        ..BlobConfig::default()
    });
    let mut blobs = Vec::new();
    let mut res = SeqResult {
        frames: Vec::new(),
        color_fg: 0.0,
    };
    for ((stem, t), (vstem, v)) in thermal.iter().zip(&visual) {
        tm.apply(t.into(), &mut tmask).unwrap();
        morph.open(&tmask, &mut topen).unwrap();
        ex.extract(&topen, &mut blobs).unwrap();
        cb.apply(v.into(), &mut cmask).unwrap();
        res.color_fg += cmask.count_foreground() as f64 / cmask.len() as f64;
        let best = blobs
            .iter()
            .max_by_key(|b| b.area)
            .map(|b| (b.area, b.bbox.width(), b.bbox.height(), b.centroid));
        let person_like = blobs.iter().any(|b| {
            (100..=3000).contains(&b.area) && b.bbox.height() as f64 >= 1.5 * b.bbox.width() as f64
        });
        res.frames.push((
            stem.clone(),
            topen.count_foreground() as f64 / topen.len() as f64,
            best,
            person_like,
        ));
        let save = |m: &Mask, file: String| m.as_gray().save(out.join(file)).unwrap();
        save(&tmask, format!("{stem}_thermal.png"));
        save(&topen, format!("{stem}_thermal_open.png"));
        save(&cmask, format!("{vstem}_visual.png"));
    }
    res.color_fg /= visual.len() as f64;
    cb.background_image()
        .save(out.join("visual_background.png"))
        .unwrap();
    eprintln!("{name}: masks in {}", out.display());
    res
}

#[test]
fn tno_sequences_end_to_end() {
    if !Path::new(DATA).is_dir() {
        thermovis::test_support::skip(format_args!("skipping: {DATA} is absent"));
        return;
    }
    for name in ["Nato_camp_sequence", "Tree_sequence", "seq7400"] {
        let r = run_sequence(name);
        let mut fgs: Vec<f64> = r.frames.iter().map(|f| f.1).collect();
        fgs.sort_by(f64::total_cmp);
        let median_fg = fgs[fgs.len() / 2];
        let with_person = r.frames.iter().filter(|f| f.3).count();
        eprintln!(
            "{name}: median thermal fg after opening {median_fg:.4}, mean visual fg {:.4}, person-like thermal blob in {with_person}/{} frames",
            r.color_fg,
            r.frames.len()
        );
        for (stem, fg, best, person) in &r.frames {
            eprintln!("  {stem}: fg {fg:.4} person-like {person} largest blob {best:?}");
        }
        // The first frame of each sequence is globally offset (camera gain settling; about
        // half of it comes out foreground), hence the median.
        assert!(
            median_fg < 0.05,
            "{name}: thermal mask floods ({median_fg})"
        );
        assert!(
            with_person * 10 >= r.frames.len() * 7,
            "{name}: person-like blob in only {with_person}/{} frames",
            r.frames.len()
        );
        assert!(
            r.color_fg < 0.3,
            "{name}: visual mask floods ({})",
            r.color_fg
        );
        if name == "Nato_camp_sequence" {
            // SOURCE.txt: the person is visible in 1815 and 1831.
            let get = |s: &str| r.frames.iter().find(|f| f.0 == s).and_then(|f| f.2);
            let empty = r.frames.iter().find(|f| f.0 == "1800i").map(|f| f.3);
            eprintln!("  1800 (no person per SOURCE.txt): person-like blob {empty:?}");
            let a = get("1815i").expect("no thermal blob in 1815");
            let b = get("1831i").expect("no thermal blob in 1831");
            for (area, bw, bh, _) in [a, b] {
                assert!(area >= 20 && bh > bw, "person blob {area} px, {bw}x{bh}");
            }
            let moved = ((a.3 .0 - b.3 .0).powi(2) + (a.3 .1 - b.3 .1).powi(2)).sqrt();
            assert!(moved > 3.0, "person blob did not move ({moved:.1} px)");
        }
    }
}
