//! Outer contour of a blob by Moore-neighbour tracing with Jacob's stopping criterion
//! (paper §6.1 needs blob boundaries for scan-line disparity and the blob homography).
//!
//! The blob is first drawn from its spans into a small padded bitmap of its bounding box,
//! so tracing never sees other blobs and never leaves the array. The contour is the
//! 8-connected outer boundary, clockwise on screen (x right, y down), starting at the
//! top-most then left-most pixel; pixels on one-pixel-wide parts appear twice, as the
//! tracer walks out and back.

use super::label::Span;

/// Clockwise neighbour offsets on screen, starting east.
const DIRS: [(i32, i32); 8] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// Traces the outer boundary of the pixels in `spans` (one 8-connected component, raster
/// order), whose bounding box starts at (x0, y0) and is `w`×`h`. Writes into `out`.
pub fn trace(
    spans: &[Span],
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
    bitmap: &mut Vec<u8>,
    out: &mut Vec<(u32, u32)>,
) {
    out.clear();
    let Some(first) = spans.first() else {
        return;
    };
    let bw = w as usize + 2;
    bitmap.clear();
    bitmap.resize(bw * (h as usize + 2), 0);
    let mut area = 0usize;
    for s in spans {
        let row = (s.y - y0) as usize + 1;
        let a = row * bw + (s.x0 - x0) as usize + 1;
        let b = row * bw + (s.x1 - x0) as usize + 1;
        bitmap[a..=b].fill(1);
        area += (s.x1 - s.x0 + 1) as usize;
    }
    let at = |x: i32, y: i32| bitmap[(y as usize) * bw + x as usize] != 0;
    // Local padded coordinates.
    let start = ((first.x0 - x0) as i32 + 1, (first.y - y0) as i32 + 1);
    let mut c = start;
    // Pretend we arrived moving east, so the backtrack pixel is north (background).
    let mut d = 0usize;
    let mut first_dir: Option<usize> = None;
    out.push((first.x0, first.y));
    let max_steps = 4 * area + 16;
    for _ in 0..max_steps {
        let st = if d % 2 == 0 { (d + 6) % 8 } else { (d + 5) % 8 };
        let next = (0..8)
            .map(|k| (st + k) % 8)
            .find(|&nd| at(c.0 + DIRS[nd].0, c.1 + DIRS[nd].1));
        let Some(nd) = next else {
            break; // isolated pixel
        };
        if c == start {
            match first_dir {
                None => first_dir = Some(nd),
                Some(fd) if fd == nd => break,
                Some(_) => {}
            }
        }
        c = (c.0 + DIRS[nd].0, c.1 + DIRS[nd].1);
        d = nd;
        out.push(((c.0 - 1) as u32 + x0, (c.1 - 1) as u32 + y0));
    }
    // The walk ends by re-entering the start pixel; drop the repeat.
    if out.len() > 1 && out.last() == out.first() {
        out.pop();
    }
}
