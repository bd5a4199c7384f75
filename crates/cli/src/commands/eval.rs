//! `thermovis eval`: scores predicted masks against ground truth, pooled over all frames
//! (pixels summed, as the contract says) and per frame. Masks pair by file stem; a
//! ground-truth frame with no prediction is an error naming it (a missing prediction must not
//! silently improve or worsen the score).

use crate::io::write_atomic;
use crate::sequence::{list_frames, stem};
use crate::Global;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use thermovis::eval::Counts;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder of predicted masks (0 = background, non-zero = foreground).
    #[arg(long)]
    pred: PathBuf,
    /// Folder of ground-truth masks (0, 255; other values are "don't care").
    #[arg(long)]
    gt: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Also write per-frame scores to this CSV file.
    #[arg(long)]
    per_frame: Option<PathBuf>,
    /// Replace an existing --per-frame file.
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args, global: Global) -> Result<()> {
    if let Some(path) = &args.per_frame {
        let at = crate::io::resolve(path);
        for (flag, dir) in [("--pred", &args.pred), ("--gt", &args.gt)] {
            if at.starts_with(crate::io::resolve(dir)) {
                bail!(
                    "refusing to write {}: it lies in the {flag} folder {}",
                    path.display(),
                    dir.display()
                );
            }
        }
    }
    let gts = list_frames(&args.gt)?;
    if gts.is_empty() {
        bail!("no ground-truth masks in {}", args.gt.display());
    }
    // Each predicted mask by stem (one look-up a ground-truth frame); two files of one stem
    // (`000001.png` and `000001.bmp`) leave no way to tell which is meant.
    let mut preds: std::collections::HashMap<String, PathBuf> = std::collections::HashMap::new();
    for p in list_frames(&args.pred)? {
        if let Some(other) = preds.insert(stem(&p), p.clone()) {
            bail!(
                "{} and {} are both predictions for frame '{}': keep one",
                other.display(),
                p.display(),
                stem(&p)
            );
        }
    }
    let mut total = Counts::default();
    let mut rows = String::from("stem,tp,fp,fn,tn,dont_care,precision,recall,f1,iou\n");
    let mut missing = Vec::new();
    for g in &gts {
        let s = stem(g);
        let Some(p) = preds.get(&s) else {
            missing.push(s);
            continue;
        };
        let gt = read_mask(g)?;
        let pred = read_mask(p)?;
        let c = Counts::of(&pred, &gt)
            .with_context(|| format!("{} against {}", p.display(), g.display()))?;
        let sc = c.scores();
        rows += &format!(
            "{s},{},{},{},{},{},{:.6},{:.6},{:.6},{:.6}\n",
            c.tp, c.fp, c.fn_, c.tn, c.dont_care, sc.precision, sc.recall, sc.f1, sc.iou
        );
        total += c;
    }
    if !missing.is_empty() {
        bail!(
            "{} ground-truth frame(s) have no predicted mask in {}: {}",
            missing.len(),
            args.pred.display(),
            missing
                .iter()
                .take(5)
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    // Scores of nothing would read as perfect (0/0 is 1 for a frame with no one in it).
    if total.tp + total.fp + total.fn_ + total.tn == 0 {
        bail!(
            "no pixel was scored: every pixel of the {} ground-truth mask(s) in {} is \
             \"don't care\" (ground truth is 0 for background and 255 for foreground)",
            gts.len(),
            args.gt.display()
        );
    }
    if let Some(path) = &args.per_frame {
        write_atomic(path, rows.as_bytes(), args.force, &[])?;
    }
    let s = total.scores();
    if args.json {
        let v = serde_json::json!({
            "frames": gts.len(), "tp": total.tp, "fp": total.fp, "fn": total.fn_, "tn": total.tn,
            "precision": s.precision, "recall": s.recall, "f1": s.f1, "fnr": s.fnr, "fpr": s.fpr, "iou": s.iou,
        });
        outln!("{v}");
    } else if !global.quiet {
        outln!(
            "{} frames: precision {:.4}  recall {:.4}  F1 {:.4}  FNR {:.2} %  FPR {:.2} %  IoU {:.4}",
            gts.len(),
            s.precision,
            s.recall,
            s.f1,
            100.0 * s.fnr,
            100.0 * s.fpr,
            s.iou
        );
    }
    Ok(())
}

fn read_mask(path: &std::path::Path) -> Result<image::GrayImage> {
    let img = image::open(path).with_context(|| format!("cannot read mask {}", path.display()))?;
    match img {
        image::DynamicImage::ImageLuma8(m) => Ok(m),
        other => bail!(
            "{} is not an 8-bit single-channel mask (found {:?})",
            path.display(),
            other.color()
        ),
    }
}
