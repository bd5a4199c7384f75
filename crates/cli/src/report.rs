//! The demo's HTML report: one self-contained page (styles and charts inline, images as
//! relative links beside it). Charts are hand-written SVG, so the report needs no fonts or
//! plotting back end and renders the same everywhere.

use std::fmt::Write as _;

/// A line series for a chart.
pub struct Series {
    pub name: String,
    pub color: &'static str,
    pub points: Vec<(f64, f64)>,
    pub dashed: bool,
}

/// One row of the comparison table.
pub struct MethodRow {
    pub name: String,
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    pub fnr: f64,
    pub fpr: f64,
    pub iou: f64,
    pub boundary_f1: f64,
    pub fps: f64,
}

/// An image with a caption.
pub struct Figure {
    pub caption: String,
    pub src: String,
}

/// Everything the report shows.
pub struct Report {
    pub title: String,
    /// Key/value lines about the scene and rig.
    pub scene: Vec<(String, String)>,
    /// Key/value lines about the calibration.
    pub calibration: Vec<(String, String)>,
    pub methods: Vec<MethodRow>,
    pub f1_series: Vec<Series>,
    pub disparity_series: Vec<Series>,
    pub overlays: Vec<Figure>,
    pub privacy: Vec<Figure>,
    pub animation: Option<Figure>,
    pub notes: Vec<String>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A line chart as inline SVG.
pub fn line_chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    y_range: Option<(f64, f64)>,
) -> String {
    let (w, h, ml, mr, mt, mb) = (760.0, 300.0, 60.0, 150.0, 30.0, 45.0);
    let pts = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if let Some((a, b)) = y_range {
        (y0, y1) = (a, b);
    }
    if x1 - x0 < 1e-9 {
        x1 = x0 + 1.0;
    }
    if y1 - y0 < 1e-9 {
        y1 = y0 + 1.0;
    }
    let pw = w - ml - mr;
    let ph = h - mt - mb;
    let sx = |x: f64| ml + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| mt + ph - (y - y0) / (y1 - y0) * ph;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg class="chart" viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img" aria-label="{t}"><text x="{ml}" y="18" class="ct">{t}</text>"#,
        t = esc(title)
    );
    for k in 0..=4 {
        let v = y0 + (y1 - y0) * k as f64 / 4.0;
        let y = sy(v);
        let _ = write!(
            s,
            r##"<line x1="{ml}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" class="tick" text-anchor="end">{}</text>"##,
            ml + pw,
            ml - 6.0,
            y + 4.0,
            fmt_tick(v)
        );
    }
    for k in 0..=5 {
        let v = x0 + (x1 - x0) * k as f64 / 5.0;
        let x = sx(v);
        let _ = write!(
            s,
            r#"<text x="{x:.1}" y="{:.1}" class="tick" text-anchor="middle">{}</text>"#,
            mt + ph + 16.0,
            fmt_tick(v)
        );
    }
    let _ = write!(
        s,
        r##"<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="#888"/><text x="{:.1}" y="{:.1}" class="axis" text-anchor="middle">{}</text><text transform="translate(14 {:.1}) rotate(-90)" class="axis" text-anchor="middle">{}</text>"##,
        ml + pw / 2.0,
        h - 6.0,
        esc(x_label),
        mt + ph / 2.0,
        esc(y_label)
    );
    for (i, se) in series.iter().enumerate() {
        let mut d = String::new();
        let mut pen_up = true;
        for &(x, y) in &se.points {
            if !(x.is_finite() && y.is_finite()) {
                pen_up = true;
                continue;
            }
            let _ = write!(
                d,
                "{}{:.1},{:.1} ",
                if pen_up { "M" } else { "L" },
                sx(x),
                sy(y.clamp(y0, y1))
            );
            pen_up = false;
        }
        let dash = if se.dashed {
            r#" stroke-dasharray="5 3""#
        } else {
            ""
        };
        let _ = write!(
            s,
            r#"<path d="{d}" fill="none" stroke="{c}" stroke-width="1.8"{dash}/><line x1="{lx}" x2="{lx2}" y1="{ly}" y2="{ly}" stroke="{c}" stroke-width="3"{dash}/><text x="{tx}" y="{ty}" class="tick">{n}</text>"#,
            c = se.color,
            lx = w - mr + 10.0,
            lx2 = w - mr + 30.0,
            ly = mt + 10.0 + 18.0 * i as f64,
            tx = w - mr + 36.0,
            ty = mt + 14.0 + 18.0 * i as f64,
            n = esc(&se.name)
        );
    }
    s.push_str("</svg>");
    s
}

fn fmt_tick(v: f64) -> String {
    if v.abs() >= 100.0 || (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

fn kv_table(rows: &[(String, String)]) -> String {
    let mut s = String::from("<table class=\"kv\">");
    for (k, v) in rows {
        let _ = write!(s, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(v));
    }
    s.push_str("</table>");
    s
}

fn figures(figs: &[Figure]) -> String {
    let mut s = String::from("<div class=\"figs\">");
    for f in figs {
        let _ = write!(
            s,
            r#"<figure><img src="{}" alt="{c}"><figcaption>{c}</figcaption></figure>"#,
            esc(&f.src),
            c = esc(&f.caption)
        );
    }
    s.push_str("</div>");
    s
}

impl Report {
    pub fn to_html(&self) -> String {
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{t}</title><style>
body{{font-family:system-ui,sans-serif;margin:24px auto;max-width:1100px;color:#222}}
h1{{font-size:1.6em}} h2{{margin-top:1.6em;border-bottom:1px solid #ccc}}
table{{border-collapse:collapse;margin:8px 0}} td,th{{padding:4px 10px;border:1px solid #ccc;text-align:right}}
table.kv th{{text-align:left;background:#f4f4f4}} tr.best td{{font-weight:bold;background:#eef8ee}}
.figs{{display:flex;flex-wrap:wrap;gap:12px}} figure{{margin:0}} figure img{{image-rendering:pixelated;border:1px solid #aaa;max-width:100%}}
figcaption{{font-size:.85em;color:#555;max-width:340px}} .chart .ct{{font-weight:bold;font-size:13px}} .tick{{font-size:11px}} .axis{{font-size:12px}}
.legend span{{display:inline-block;width:12px;height:12px;margin:0 4px 0 12px;vertical-align:middle}}
</style></head><body><h1>{t}</h1>"#,
            t = esc(&self.title)
        );
        s.push_str("<h2>Scene and rig</h2>");
        s.push_str(&kv_table(&self.scene));
        s.push_str("<h2>Calibration</h2>");
        s.push_str(&kv_table(&self.calibration));
        s.push_str("<h2>Segmentation against ground truth</h2><p>Pixels pooled over all scored frames (as the paper's Table 3). Boundary F1: outline pixels within 1 px of the true outline.</p>");
        s.push_str("<table><tr><th>method</th><th>precision</th><th>recall</th><th>F1</th><th>FNR</th><th>FPR</th><th>IoU</th><th>boundary F1</th><th>frames/s</th></tr>");
        let best = self.methods.iter().map(|m| m.f1).fold(f64::MIN, f64::max);
        for m in &self.methods {
            let _ = write!(
                s,
                "<tr{}><td style=\"text-align:left\">{}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.2} %</td><td>{:.2} %</td><td>{:.4}</td><td>{:.4}</td><td>{:.0}</td></tr>",
                if m.f1 == best { " class=\"best\"" } else { "" },
                esc(&m.name),
                m.precision,
                m.recall,
                m.f1,
                100.0 * m.fnr,
                100.0 * m.fpr,
                m.iou,
                m.boundary_f1,
                m.fps
            );
        }
        s.push_str("</table>");
        s.push_str(&line_chart(
            "F1 per frame",
            "frame",
            "F1",
            &self.f1_series,
            Some((0.0, 1.0)),
        ));
        if !self.disparity_series.is_empty() {
            s.push_str(&line_chart(
                "Disparity over time (solid: estimated d̄, dashed: truth)",
                "frame",
                "disparity (rectified px)",
                &self.disparity_series,
                None,
            ));
        }
        s.push_str("<h2>Overlays</h2><p class=\"legend\"><span style=\"background:rgb(255,105,180)\"></span>correct<span style=\"background:rgb(230,20,20)\"></span>false negative<span style=\"background:rgb(30,80,255)\"></span>false positive</p>");
        s.push_str(&figures(&self.overlays));
        if let Some(a) = &self.animation {
            s.push_str("<h2>Animation</h2>");
            s.push_str(&figures(std::slice::from_ref(a)));
        }
        s.push_str("<h2>Privacy</h2>");
        s.push_str(&figures(&self.privacy));
        if !self.notes.is_empty() {
            s.push_str("<h2>Notes</h2><ul>");
            for n in &self.notes {
                let _ = write!(s, "<li>{}</li>", esc(n));
            }
            s.push_str("</ul>");
        }
        // Lets a headless browser test confirm that every image decoded.
        s.push_str(
            r#"<script>window.addEventListener('load',function(){var im=document.images,ok=0;for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0)ok++;}document.body.setAttribute('data-images',ok+'/'+im.length);});</script>"#,
        );
        s.push_str("</body></html>\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chart_and_page_are_well_formed() {
        let series = vec![Series {
            name: "fused <x>".into(),
            color: "#c00",
            points: vec![(0.0, 0.5), (1.0, f64::NAN), (2.0, 0.9)],
            dashed: false,
        }];
        let svg = line_chart("t", "x", "y", &series, Some((0.0, 1.0)));
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert!(svg.contains("fused &lt;x&gt;"));
        assert!(svg.matches('M').count() >= 2);
        let r = Report {
            title: "demo".into(),
            scene: vec![("preset".into(), "hallway".into())],
            calibration: vec![],
            methods: vec![],
            f1_series: series,
            disparity_series: vec![],
            overlays: vec![Figure {
                caption: "a".into(),
                src: "img/a.png".into(),
            }],
            privacy: vec![],
            animation: None,
            notes: vec![],
        };
        let html = r.to_html();
        assert!(html.contains("<img src=\"img/a.png\"") && html.contains("data-images"));
    }
}
