//! The histogram pictures, from the histograms in the container's metadata (level 0, component
//! 0, finite values): the 1D histogram with a linear and a logarithmic count axis, and the 2D
//! value × gradient-magnitude histogram. Axes are labelled in data units.
use super::raster::{self, fmt_num, Anchor, Canvas, Font, BACKGROUND, INK, MUTED};
use crate::container::{ContainerReader, Histogram1D, Histogram2D};

/// Width of a histogram panel in pixels.
pub const PANEL_W: u32 = 760;
/// Left margin (count labels) of every plot.
pub const PLOT_LEFT: i32 = 78;
/// Width of the plot area.
pub const PLOT_W: i32 = 620;

/// Where a plot lies in its panel and what its x axis spans.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plot {
    /// The plot area `[x0, y0, x1, y1)` in panel pixels.
    pub frame: [i32; 4],
    /// Value at the left edge (`x0`) and at the right edge (`x1`).
    pub x_range: [f64; 2],
}

impl Plot {
    /// Pixel column of value `v` (the left edge of the plot is `x_range[0]`).
    pub fn x_of(&self, v: f64) -> f64 {
        let [a, b] = self.x_range;
        self.frame[0] as f64 + (v - a) / (b - a) * (self.frame[2] - self.frame[0]) as f64
    }
}

/// The histogram picture: three panels stacked, and where each plot lies in it.
#[derive(Debug, Clone)]
pub struct HistogramImage {
    /// The picture.
    pub canvas: Canvas,
    /// 1D linear, 1D logarithmic, 2D (frames in the picture's pixels).
    pub plots: [Plot; 3],
}

/// What the x axis of the plots is called.
fn value_title(r: &ContainerReader) -> String {
    let h = r.header();
    let comp = if h.components > 1 {
        ", component 0"
    } else {
        ""
    };
    format!("voxel value ({}{comp})", h.voxel_type.name())
}

fn x_axis(c: &mut Canvas, p: &Plot, title: &str) {
    let [x0, _, x1, y1] = p.frame;
    c.fill(x0, y1, x1, y1 + 1, INK);
    for t in raster::nice_ticks(p.x_range[0], p.x_range[1], 8) {
        let x = p.x_of(t).round() as i32;
        if x < x0 || x > x1 {
            continue;
        }
        c.fill(x, y1, x + 1, y1 + 5, INK);
        c.text(x, y1 + 7, &fmt_num(t), Font::Normal, INK, Anchor::Centre);
    }
    c.text(
        (x0 + x1) / 2,
        y1 + 24,
        title,
        Font::Normal,
        INK,
        Anchor::Centre,
    );
}

/// A 1D panel (`log` for a logarithmic count axis) of width [`PANEL_W`].
pub fn hist1d_panel(r: &ContainerReader, log: bool) -> (Canvas, Plot) {
    let hist: &Histogram1D = &r.header().histogram;
    let (ph, top, bottom) = (190, 34, 46);
    let mut c = Canvas::new(PANEL_W, (top + ph + bottom) as u32, BACKGROUND);
    let frame = [PLOT_LEFT, top, PLOT_LEFT + PLOT_W, top + ph];
    let n = hist.counts.len();
    let bin_w = if n > 0 {
        (hist.range[1] - hist.range[0]) / n as f64
    } else {
        1.0
    };
    let plot = Plot {
        frame,
        x_range: if n > 0 && hist.range[1] > hist.range[0] {
            hist.range
        } else {
            [hist.range[0] - 0.5, hist.range[0] + 0.5]
        },
    };
    let title = format!(
        "Histogram of values, {} count axis  ({} bins of width {})",
        if log { "logarithmic" } else { "linear" },
        n,
        fmt_num(bin_w)
    );
    c.text(PLOT_LEFT, 8, &title, Font::Title, INK, Anchor::Left);
    c.fill(frame[0] - 1, frame[1], frame[0], frame[3] + 1, INK);
    let max = hist.counts.iter().copied().max().unwrap_or(0);
    if max == 0 {
        c.text(
            (frame[0] + frame[2]) / 2,
            top + ph / 2,
            "no finite values",
            Font::Normal,
            MUTED,
            Anchor::Centre,
        );
        x_axis(&mut c, &plot, &value_title(r));
        return (c, plot);
    }
    let height = |count: u64| -> f64 {
        if log {
            (1.0 + count as f64).log10() / (1.0 + max as f64).log10()
        } else {
            count as f64 / max as f64
        }
    };
    // Tallest bin per pixel column.
    let mut cols = vec![0u64; PLOT_W as usize];
    for (i, &cnt) in hist.counts.iter().enumerate() {
        let a = (i * PLOT_W as usize) / n;
        let b = (((i + 1) * PLOT_W as usize) / n)
            .max(a + 1)
            .min(PLOT_W as usize);
        for col in &mut cols[a..b] {
            *col = (*col).max(cnt);
        }
    }
    let bar = [49, 104, 142];
    for (k, &cnt) in cols.iter().enumerate() {
        if cnt == 0 {
            continue;
        }
        let hpx = (height(cnt) * ph as f64).round().max(1.0) as i32;
        let x = frame[0] + k as i32;
        c.fill(x, frame[3] - hpx, x + 1, frame[3], bar);
    }
    // Count axis.
    let ticks: Vec<f64> = if log {
        let decades = (max as f64).log10().floor() as i32;
        (0..=decades).map(|d| 10f64.powi(d)).collect()
    } else {
        raster::nice_ticks(0.0, max as f64, 4)
    };
    for t in ticks {
        let y = frame[3] - (height(t as u64) * ph as f64).round() as i32;
        c.fill(frame[0] - 5, y, frame[0], y + 1, INK);
        for gx in (frame[0]..frame[2]).step_by(4) {
            c.blend(gx, y, MUTED, 0.35);
        }
        c.text(
            frame[0] - 8,
            y - 6,
            &fmt_num(t),
            Font::Normal,
            INK,
            Anchor::Right,
        );
    }
    c.text_vertical(12, top + ph / 2, "voxels per bin", Font::Normal, INK);
    x_axis(&mut c, &plot, &value_title(r));
    (c, plot)
}

/// The 2D value × gradient-magnitude panel (log-scaled counts), width [`PANEL_W`].
pub fn hist2d_panel(r: &ContainerReader) -> (Canvas, Plot) {
    let h2: &Histogram2D = &r.header().histogram2d;
    let (ph, top, bottom) = (256, 34, 46);
    let mut c = Canvas::new(PANEL_W, (top + ph + bottom) as u32, BACKGROUND);
    let frame = [PLOT_LEFT, top, PLOT_LEFT + PLOT_W, top + ph];
    let [nv, ng] = [h2.bins[0] as usize, h2.bins[1] as usize];
    let vr = if h2.value_range[1] > h2.value_range[0] {
        h2.value_range
    } else {
        [h2.value_range[0] - 0.5, h2.value_range[0] + 0.5]
    };
    let gr = if h2.grad_range[1] > h2.grad_range[0] {
        h2.grad_range
    } else {
        [h2.grad_range[0], h2.grad_range[0] + 1.0]
    };
    // Crop both axes to the cells in use (bin edges kept, so labels stay exact).
    let used = |axis: usize| -> Option<(usize, usize)> {
        let n = [nv, ng][axis];
        let on = |i: usize| {
            if axis == 0 {
                (0..ng).any(|g| h2.counts.get(g * nv + i).is_some_and(|&c| c > 0))
            } else {
                (0..nv).any(|v| h2.counts.get(i * nv + v).is_some_and(|&c| c > 0))
            }
        };
        let a = (0..n).find(|&i| on(i))?;
        let b = (0..n).rev().find(|&i| on(i))?;
        Some((a, b + 1))
    };
    let (va, vb) = used(0).unwrap_or((0, nv.max(1)));
    let (ga, gb) = used(1).map(|(_, b)| (0, b)).unwrap_or((0, ng.max(1)));
    let vstep = (vr[1] - vr[0]) / nv.max(1) as f64;
    let gstep = (gr[1] - gr[0]) / ng.max(1) as f64;
    let vr = [vr[0] + va as f64 * vstep, vr[0] + vb as f64 * vstep];
    let gr = [gr[0] + ga as f64 * gstep, gr[0] + gb as f64 * gstep];
    let plot = Plot { frame, x_range: vr };
    c.text(
        PLOT_LEFT,
        8,
        "Value x gradient magnitude (voxels per cell, log colour)",
        Font::Title,
        INK,
        Anchor::Left,
    );
    let max = h2.counts.iter().copied().max().unwrap_or(0);
    c.frame(frame[0] - 1, frame[1] - 1, frame[2] + 1, frame[3] + 1, INK);
    if max == 0 || nv == 0 || ng == 0 || h2.counts.len() < nv * ng {
        c.text(
            (frame[0] + frame[2]) / 2,
            top + ph / 2,
            "no 2D histogram in this container",
            Font::Normal,
            MUTED,
            Anchor::Centre,
        );
    } else {
        let lmax = (1.0 + max as f64).ln();
        for py in 0..ph {
            // gradient grows upward
            let gi = ga + (((ph - 1 - py) as usize * (gb - ga)) / ph as usize).min(gb - ga - 1);
            for px in 0..PLOT_W {
                let vi = va + ((px as usize * (vb - va)) / PLOT_W as usize).min(vb - va - 1);
                let cnt = h2.counts[gi * nv + vi];
                if cnt > 0 {
                    let t = (1.0 + cnt as f64).ln() / lmax;
                    c.set(frame[0] + px, frame[1] + py, raster::ramp(t));
                }
            }
        }
    }
    // Gradient axis.
    for t in raster::nice_ticks(gr[0], gr[1], 5) {
        let f = (t - gr[0]) / (gr[1] - gr[0]);
        let y = frame[3] - (f * ph as f64).round() as i32;
        c.fill(frame[0] - 5, y, frame[0], y + 1, INK);
        c.text(
            frame[0] - 8,
            y - 6,
            &fmt_num(t),
            Font::Normal,
            INK,
            Anchor::Right,
        );
    }
    c.text_vertical(
        12,
        top + ph / 2,
        "|gradient| (value / mm)",
        Font::Normal,
        INK,
    );
    // Count colour bar.
    let (bx, bw) = (frame[2] + 14, 12);
    for k in 0..ph {
        let t = 1.0 - (k as f64 + 0.5) / ph as f64;
        c.fill(bx, top + k, bx + bw, top + k + 1, raster::ramp(t));
    }
    c.frame(bx - 1, top - 1, bx + bw + 1, top + ph + 1, INK);
    c.text(
        bx + bw / 2,
        top + ph + 4,
        "1",
        Font::Small,
        INK,
        Anchor::Centre,
    );
    c.text(
        bx + bw / 2,
        top - 12,
        &fmt_num(max as f64),
        Font::Small,
        INK,
        Anchor::Centre,
    );
    x_axis(&mut c, &plot, &value_title(r));
    (c, plot)
}

/// The three panels stacked into one picture.
pub fn render(r: &ContainerReader) -> HistogramImage {
    let (a, pa) = hist1d_panel(r, false);
    let (b, pb) = hist1d_panel(r, true);
    let (c2, pc) = hist2d_panel(r);
    let total = a.height + b.height + c2.height;
    let mut out = Canvas::new(PANEL_W, total, BACKGROUND);
    out.blit(&a, 0, 0);
    out.blit(&b, 0, a.height as i32);
    out.blit(&c2, 0, (a.height + b.height) as i32);
    let shift = |p: Plot, dy: u32| Plot {
        frame: [
            p.frame[0],
            p.frame[1] + dy as i32,
            p.frame[2],
            p.frame[3] + dy as i32,
        ],
        ..p
    };
    HistogramImage {
        canvas: out,
        plots: [pa, shift(pb, a.height), shift(pc, a.height + b.height)],
    }
}
