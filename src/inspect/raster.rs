//! A small RGB canvas for the inspect pictures: rectangles, lines, hatching, text (the X11 bitmap
//! fonts of `embedded-graphics`), colour ramps, nice axis ticks and deterministic PNG encoding.
use embedded_graphics::mono_font::{iso_8859_1, MonoFont, MonoTextStyle};
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::text::{Alignment, Baseline, Text, TextStyleBuilder};

/// An 8-bit RGB colour.
pub type Rgb = [u8; 3];

/// Page background of the pictures.
pub const BACKGROUND: Rgb = [255, 255, 255];
/// Text and axis colour.
pub const INK: Rgb = [30, 30, 30];
/// Secondary text colour.
pub const MUTED: Rgb = [100, 100, 100];

/// Text sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Font {
    /// 6 × 10 pixels: tick labels on small plots.
    Small,
    /// 7 × 13 pixels: labels and legend text.
    Normal,
    /// 9 × 15 pixels, bold: titles.
    Title,
}

impl Font {
    fn mono(self) -> &'static MonoFont<'static> {
        match self {
            Font::Small => &iso_8859_1::FONT_6X10,
            Font::Normal => &iso_8859_1::FONT_7X13,
            Font::Title => &iso_8859_1::FONT_9X15_BOLD,
        }
    }

    /// Width of `s` in pixels.
    pub fn width(self, s: &str) -> i32 {
        let f = self.mono();
        (s.chars().count() as u32 * (f.character_size.width + f.character_spacing)) as i32
    }

    /// Line height in pixels.
    pub fn height(self) -> i32 {
        self.mono().character_size.height as i32
    }
}

/// Horizontal anchor of a text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// `x` is the left edge.
    Left,
    /// `x` is the centre.
    Centre,
    /// `x` is the right edge.
    Right,
}

/// An RGB8 image, row-major from the top-left.
#[derive(Debug, Clone, PartialEq)]
pub struct Canvas {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Interleaved RGB.
    pub rgb: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with `bg`.
    pub fn new(width: u32, height: u32, bg: Rgb) -> Canvas {
        let n = width as usize * height as usize;
        let mut rgb = Vec::with_capacity(n * 3);
        for _ in 0..n {
            rgb.extend_from_slice(&bg);
        }
        Canvas { width, height, rgb }
    }

    /// Pixel `(x, y)`.
    pub fn get(&self, x: u32, y: u32) -> Rgb {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Sets pixel `(x, y)`; outside the canvas nothing happens.
    pub fn set(&mut self, x: i32, y: i32, c: Rgb) {
        if x < 0 || y < 0 || x >= self.width as i32 || y >= self.height as i32 {
            return;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        self.rgb[i..i + 3].copy_from_slice(&c);
    }

    /// Blends `c` over pixel `(x, y)` with opacity `a` in `[0, 1]`.
    pub fn blend(&mut self, x: i32, y: i32, c: Rgb, a: f32) {
        if x < 0 || y < 0 || x >= self.width as i32 || y >= self.height as i32 {
            return;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        for (dst, &src) in self.rgb[i..i + 3].iter_mut().zip(&c) {
            let v = *dst as f32 * (1.0 - a) + src as f32 * a;
            *dst = v.round().clamp(0.0, 255.0) as u8;
        }
    }

    /// Fills the rectangle `[x0, x1) × [y0, y1)`.
    pub fn fill(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb) {
        for y in y0.max(0)..y1.min(self.height as i32) {
            for x in x0.max(0)..x1.min(self.width as i32) {
                self.set(x, y, c);
            }
        }
    }

    /// Outlines the rectangle `[x0, x1) × [y0, y1)` with a one-pixel line.
    pub fn frame(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb) {
        self.fill(x0, y0, x1, y0 + 1, c);
        self.fill(x0, y1 - 1, x1, y1, c);
        self.fill(x0, y0, x0 + 1, y1, c);
        self.fill(x1 - 1, y0, x1, y1, c);
    }

    /// A straight line from `(x0, y0)` to `(x1, y1)` (Bresenham), `w` pixels wide, clipped to the
    /// rectangle `clip` = `[cx0, cx1) × [cy0, cy1)`.
    #[allow(clippy::too_many_arguments)]
    pub fn line(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb, w: i32, clip: [i32; 4]) {
        let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
        let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
        let (mut x, mut y, mut err) = (x0, y0, dx + dy);
        loop {
            for oy in 0..w {
                for ox in 0..w {
                    let (px, py) = (x + ox - w / 2, y + oy - w / 2);
                    if px >= clip[0] && px < clip[1] && py >= clip[2] && py < clip[3] {
                        self.set(px, py, c);
                    }
                }
            }
            if x == x1 && y == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    /// Draws `s` with its top at `y`, anchored at `x`.
    pub fn text(&mut self, x: i32, y: i32, s: &str, font: Font, c: Rgb, anchor: Anchor) {
        let style = MonoTextStyle::new(font.mono(), Rgb888::new(c[0], c[1], c[2]));
        let align = match anchor {
            Anchor::Left => Alignment::Left,
            Anchor::Centre => Alignment::Center,
            Anchor::Right => Alignment::Right,
        };
        let ts = TextStyleBuilder::new()
            .alignment(align)
            .baseline(Baseline::Top)
            .build();
        // Drawing into a canvas cannot fail (`Error = Infallible`).
        let _ = Text::with_text_style(s, Point::new(x, y), style, ts).draw(self);
    }

    /// Text rotated a quarter turn anticlockwise (reads bottom to top), centred on `(x, y)`.
    pub fn text_vertical(&mut self, x: i32, y: i32, s: &str, font: Font, c: Rgb) {
        let w = font.width(s).max(1);
        let h = font.height();
        let mut tmp = Canvas::new(w as u32, h as u32, [0, 0, 0]);
        tmp.text(0, 0, s, font, [255, 255, 255], Anchor::Left);
        for ty in 0..h {
            for tx in 0..w {
                if tmp.get(tx as u32, ty as u32)[0] > 127 {
                    // (tx, ty) → (ty, w-1-tx)
                    self.set(x - h / 2 + ty, y + w / 2 - 1 - tx, c);
                }
            }
        }
    }

    /// Copies `src` with its top-left at `(x, y)`.
    pub fn blit(&mut self, src: &Canvas, x: i32, y: i32) {
        for sy in 0..src.height {
            for sx in 0..src.width {
                self.set(x + sx as i32, y + sy as i32, src.get(sx, sy));
            }
        }
    }

    /// The canvas as PNG bytes (RGB8, no text or time chunks, so the bytes depend on the
    /// pixels only).
    pub fn png(&self) -> Vec<u8> {
        use image::ImageEncoder;
        let mut out = Vec::new();
        // Encoding into memory fails only for a size mismatch, which the canvas rules out.
        let _ = image::codecs::png::PngEncoder::new(&mut out).write_image(
            &self.rgb,
            self.width,
            self.height,
            image::ExtendedColorType::Rgb8,
        );
        out
    }
}

impl OriginDimensions for Canvas {
    fn size(&self) -> Size {
        Size::new(self.width, self.height)
    }
}

impl DrawTarget for Canvas {
    type Color = Rgb888;
    type Error = core::convert::Infallible;
    fn draw_iter<I>(&mut self, pixels: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Pixel<Self::Color>>,
    {
        for Pixel(p, c) in pixels {
            self.set(p.x, p.y, [c.r(), c.g(), c.b()]);
        }
        Ok(())
    }
}

/// Viridis (matplotlib's perceptually uniform map), sampled at nine stops.
const VIRIDIS: [Rgb; 9] = [
    [68, 1, 84],
    [71, 44, 122],
    [59, 81, 139],
    [44, 113, 142],
    [33, 144, 141],
    [39, 173, 129],
    [92, 200, 99],
    [170, 220, 50],
    [253, 231, 37],
];

/// The sequential colour ramp at `t` in `[0, 1]` (clamped; NaN gives the low end).
pub fn ramp(t: f64) -> Rgb {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let mut c = [0u8; 3];
    for k in 0..3 {
        c[k] = (VIRIDIS[i][k] as f64 * (1.0 - f) + VIRIDIS[i + 1][k] as f64 * f).round() as u8;
    }
    c
}

/// Round tick values covering `[lo, hi]`, about `n` of them (1, 2 or 5 times a power of ten).
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo || n == 0 {
        return if lo.is_finite() { vec![lo] } else { Vec::new() };
    }
    // the 1, 2, 5 × 10^k nearest (in ratio) to an even split
    let raw = (hi - lo) / n as f64;
    let up = nice_step(raw);
    let down = nice_floor(raw);
    let step = if up / raw < raw / down { up } else { down };
    let first = (lo / step).ceil();
    let last = (hi / step).floor();
    let mut out = Vec::new();
    let mut k = first;
    while k <= last && out.len() < 64 {
        let v = k * step;
        out.push(if v.abs() < step * 1e-9 { 0.0 } else { v });
        k += 1.0;
    }
    out
}

/// The smallest of 1, 2, 5 × 10^k that is at least `raw`.
pub fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(raw.log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * p >= raw * (1.0 - 1e-9) {
            return m * p;
        }
    }
    10.0 * p
}

/// The largest of 1, 2, 5 × 10^k that is at most `raw`.
pub fn nice_floor(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(raw.log10().floor());
    for m in [5.0, 2.0, 1.0] {
        if m * p <= raw * (1.0 + 1e-9) {
            return m * p;
        }
    }
    p
}

/// A short label for a number: integers plainly, otherwise up to 4 significant digits, and
/// scientific notation outside `[1e-3, 1e6)`.
pub fn fmt_num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if a == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e6).contains(&a) {
        let s = format!("{v:.2e}");
        return s.replace("e0", "e").replace(".00e", "e");
    }
    if v.fract() == 0.0 {
        return format!("{v:.0}");
    }
    let digits = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Human-readable bytes (B, KiB, MiB, GiB).
pub fn fmt_bytes(n: u64) -> String {
    let f = n as f64;
    if f >= (1u64 << 30) as f64 {
        format!("{:.2} GiB", f / (1u64 << 30) as f64)
    } else if f >= (1u64 << 20) as f64 {
        format!("{:.1} MiB", f / (1u64 << 20) as f64)
    } else if f >= 1024.0 {
        format!("{:.1} KiB", f / 1024.0)
    } else {
        format!("{n} B")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        assert_eq!(
            nice_ticks(0.0, 10.0, 5),
            vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
        );
        assert_eq!(
            nice_ticks(-1024.0, 3071.0, 4),
            vec![-1000.0, 0.0, 1000.0, 2000.0, 3000.0]
        );
        assert_eq!(nice_step(0.3), 0.5);
        assert_eq!(nice_floor(128.0), 100.0);
        assert_eq!(nice_floor(22.4), 20.0);
        assert_eq!(nice_floor(0.7), 0.5);
        assert_eq!(fmt_num(2.5), "2.5");
        assert_eq!(fmt_num(-1000.0), "-1000");
        assert_eq!(fmt_num(1.5e7), "1.50e7");
    }

    #[test]
    fn ramp_ends() {
        assert_eq!(ramp(0.0), VIRIDIS[0]);
        assert_eq!(ramp(1.0), VIRIDIS[8]);
        assert_eq!(ramp(f64::NAN), VIRIDIS[0]);
    }
}
