//! `tradeoff --plot`: frame time against RMSE on log axes, the Pareto front joined, the default
//! row ringed in red.
use super::Tradeoff;
use crate::inspect::raster::{fmt_num, Anchor, Canvas, Font, Rgb, BACKGROUND, INK, MUTED};

const W: u32 = 760;
const H: u32 = 500;
const LEFT: i32 = 78;
const RIGHT: i32 = 24;
const TOP: i32 = 40;
const BOTTOM: i32 = 56;
const POINT: Rgb = [120, 120, 120];
const FRONT: Rgb = [31, 97, 176];
const DEFAULT: Rgb = [200, 30, 30];
const GRID: Rgb = [225, 225, 225];

/// Decades covering `lo..hi` (both > 0), at least one decade wide.
fn decades(lo: f64, hi: f64) -> (f64, f64) {
    let a = lo.log10().floor();
    let mut b = hi.log10().ceil();
    if b <= a {
        b = a + 1.0;
    }
    (a, b)
}

/// The PNG bytes of the plot; `title` names the input.
pub fn png(t: &Tradeoff, title: &str) -> Vec<u8> {
    let mut c = Canvas::new(W, H, BACKGROUND);
    let (x0, x1) = (LEFT, W as i32 - RIGHT);
    let (y0, y1) = (TOP, H as i32 - BOTTOM);
    // an RMSE of 0 (the reference itself) is drawn at the bottom edge
    let pos: Vec<f64> = t.rows.iter().map(|r| r.rmse).filter(|&e| e > 0.0).collect();
    let emin = pos.iter().copied().fold(f64::INFINITY, f64::min);
    let emax = pos.iter().copied().fold(0.0, f64::max);
    let (emin, emax) = if pos.is_empty() {
        (1e-4, 1e-3)
    } else {
        (emin, emax)
    };
    let tmin = t
        .rows
        .iter()
        .map(|r| r.frame_ms.max(1e-3))
        .fold(f64::INFINITY, f64::min);
    let tmax = t
        .rows
        .iter()
        .map(|r| r.frame_ms.max(1e-3))
        .fold(0.0, f64::max);
    let (ta, tb) = decades(tmin, tmax);
    let (ea, eb) = decades(emin, emax);
    let px =
        |ms: f64| x0 + ((ms.max(1e-3).log10() - ta) / (tb - ta) * (x1 - x0) as f64).round() as i32;
    let py = |e: f64| {
        let v = if e > 0.0 { e.log10() } else { ea };
        y1 - ((v - ea) / (eb - ea) * (y1 - y0) as f64).round() as i32
    };
    let clip = [x0, x1 + 1, y0, y1 + 1];
    // grid and ticks at each decade
    // time: 1, 2 and 5 of each decade
    let mut d = ta;
    while d <= tb + 1e-9 {
        for m in [1.0, 2.0, 5.0] {
            let v = m * 10f64.powf(d);
            if v > 10f64.powf(tb) * 1.0001 {
                break;
            }
            let x = px(v);
            c.line(x, y0, x, y1, GRID, 1, clip);
            c.text(x, y1 + 6, &fmt_num(v), Font::Small, MUTED, Anchor::Centre);
        }
        d += 1.0;
    }
    let mut d = ea;
    while d <= eb + 1e-9 {
        let y = py(10f64.powf(d));
        c.line(x0, y, x1, y, GRID, 1, clip);
        c.text(
            x0 - 6,
            y - 4,
            &format!("1e{}", d as i32),
            Font::Small,
            MUTED,
            Anchor::Right,
        );
        d += 1.0;
    }
    c.frame(x0, y0, x1, y1, INK);
    c.text(
        (x0 + x1) / 2,
        H as i32 - 22,
        "steady frame time (ms, log)",
        Font::Normal,
        INK,
        Anchor::Centre,
    );
    c.text_vertical(
        14,
        (y0 + y1) / 2 + 60,
        "RMSE vs reference (log)",
        Font::Normal,
        INK,
    );
    c.text(
        W as i32 / 2,
        12,
        &format!("time against error: {title}"),
        Font::Title,
        INK,
        Anchor::Centre,
    );
    // the Pareto front, joined in time order
    let mut front: Vec<(i32, i32)> = t
        .rows
        .iter()
        .filter(|r| r.pareto)
        .map(|r| (px(r.frame_ms), py(r.rmse)))
        .collect();
    front.sort();
    for w in front.windows(2) {
        c.line(w[0].0, w[0].1, w[1].0, w[1].1, FRONT, 2, clip);
    }
    // front points are labelled with their values (the legend names the knobs), skipping a
    // label that would overlap one already drawn
    let names: Vec<&str> = t
        .rows
        .iter()
        .find(|r| !r.default)
        .map(|r| r.knobs.iter().map(|(k, _)| k.as_str()).collect())
        .unwrap_or_default();
    let legend = format!("labels: {}", names.join(" / "));
    if !names.is_empty() {
        c.text(x0 + 6, y0 + 6, &legend, Font::Small, FRONT, Anchor::Left);
    }
    let mut taken: Vec<[i32; 4]> = vec![[x0, y0, x0 + 12 + Font::Small.width(&legend), y0 + 18]];
    for r in &t.rows {
        let (x, y) = (px(r.frame_ms), py(r.rmse));
        let col = if r.pareto { FRONT } else { POINT };
        c.fill(x - 3, y - 3, x + 3, y + 3, col);
        if r.pareto && !r.default {
            let values: Vec<&str> = r.knobs.iter().map(|(_, v)| v.as_str()).collect();
            let label = values.join(" / ");
            let h = Font::Small.height();
            let w = Font::Small.width(&label);
            // to the left of the point where it would run past the frame
            let lx = if x + 6 + w > x1 { x - 6 - w } else { x + 6 };
            let bx = [lx, y - 12, lx + w, y - 12 + h];
            let free = taken
                .iter()
                .all(|o| bx[2] < o[0] || bx[0] > o[2] || bx[3] < o[1] || bx[1] > o[3]);
            if free {
                c.text(bx[0], bx[1], &label, Font::Small, FRONT, Anchor::Left);
                taken.push(bx);
            }
        }
        if r.default {
            c.frame(x - 6, y - 6, x + 6, y + 6, DEFAULT);
            c.frame(x - 7, y - 7, x + 7, y + 7, DEFAULT);
            c.text(x + 9, y + 2, "default", Font::Small, DEFAULT, Anchor::Left);
        }
    }
    c.png()
}
