//! Unit tests: metrics against closed-form values, and PNG/EXR files written here with the
//! `image` and `exr` crates.
use super::metrics::{self, SsimWindow, SSIM_C1, SSIM_C2};
use super::raster::{self, Channel, Domain, FileKind, Mismatch, Raster};
use super::*;
use std::path::Path;

fn raster(w: usize, h: usize, chans: &[(&str, Vec<f32>)], kind: FileKind) -> Raster {
    Raster {
        width: w,
        height: h,
        channels: chans
            .iter()
            .map(|(n, d)| Channel {
                name: n.to_string(),
                data: d.clone(),
            })
            .collect(),
        kind,
    }
}

fn grey(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> Raster {
    let d = (0..w * h).map(|i| f(i % w, i / w)).collect();
    raster(w, h, &[("Y", d)], FileKind::Exr)
}

/// A deterministic non-constant pattern in [0, 0.5].
fn pattern(x: usize, y: usize) -> f32 {
    ((x * 7 + y * 13) % 17) as f32 / 32.0
}

fn checker(x: usize, y: usize) -> f32 {
    ((x + y) % 2) as f32
}

fn opts(checks: &[(Metric, f64)]) -> Options {
    Options {
        checks: checks
            .iter()
            .map(|&(metric, threshold)| Check { metric, threshold })
            .collect(),
        ..Options::default()
    }
}

fn compared(o: Outcome) -> Comparison {
    match o {
        Outcome::Compared(c) => c,
        Outcome::Mismatch(m) => panic!("unexpected mismatch: {m}"),
    }
}

fn value(c: &Comparison, m: Metric) -> f64 {
    c.metrics
        .iter()
        .find(|r| r.metric == m)
        .map(|r| r.value)
        .expect("metric computed")
}

fn close(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{a} vs {b} (tol {tol})");
}

#[test]
fn identical_images_give_identity_values() {
    for window in [SsimWindow::Gaussian11, SsimWindow::Box8] {
        let a = grey(32, 24, pattern);
        let o = Options {
            ssim_window: window,
            ..opts(&[(Metric::Ssim, 1.0), (Metric::Psnr, f64::INFINITY)])
        };
        let c = compared(compare_rasters(a.clone(), a, &o).unwrap());
        assert_eq!(value(&c, Metric::Rmse), 0.0);
        assert_eq!(value(&c, Metric::MaxAbs), 0.0);
        assert_eq!(value(&c, Metric::MeanAbs), 0.0);
        assert_eq!(value(&c, Metric::Fraction), 0.0);
        assert_eq!(value(&c, Metric::Psnr), f64::INFINITY);
        assert_eq!(value(&c, Metric::Ssim), 1.0);
        assert!(c.pass);
    }
}

#[test]
fn constant_offset_closed_form() {
    // d = 1/8 is exact in f32, and so is every pattern value + d.
    let d = 0.125f64;
    let a = grey(20, 10, pattern);
    let b = grey(20, 10, |x, y| pattern(x, y) + d as f32);
    let c = compared(compare_rasters(a.clone(), b.clone(), &opts(&[])).unwrap());
    assert_eq!(value(&c, Metric::Rmse), d);
    assert_eq!(value(&c, Metric::MaxAbs), d);
    assert_eq!(value(&c, Metric::MeanAbs), d);
    close(value(&c, Metric::Psnr), 20.0 * (1.0 / d).log10(), 1e-12);
    close(value(&c, Metric::Psnr), 18.061_799_739_838_87, 1e-9);
    assert!(!c.pass, "default check is rmse <= 0");
    // fraction: every pixel differs by exactly d.
    let frac = |tol| {
        let o = Options {
            pixel_tolerance: tol,
            ..opts(&[(Metric::Fraction, 0.0)])
        };
        value(
            &compared(compare_rasters(a.clone(), b.clone(), &o).unwrap()),
            Metric::Fraction,
        )
    };
    assert_eq!(frac(0.1), 1.0);
    assert_eq!(
        frac(0.125),
        0.0,
        "tolerance is inclusive: only d > tol counts"
    );
}

#[test]
fn offset_in_a_quarter_of_the_pixels() {
    // 8×8, pixels with x < 4 and y < 4 (16 of 64) differ by 0.5 in one of three channels.
    let z = vec![0f32; 64];
    let r2: Vec<f32> = (0..64)
        .map(|i| if i % 8 < 4 && i / 8 < 4 { 0.5 } else { 0.0 })
        .collect();
    let kind = FileKind::Png { bits: 8 };
    let a = raster(
        8,
        8,
        &[("R", z.clone()), ("G", z.clone()), ("B", z.clone())],
        kind,
    );
    let b = raster(8, 8, &[("R", r2), ("G", z.clone()), ("B", z)], kind);
    let c = compared(compare_rasters(a, b, &opts(&[(Metric::MaxAbs, 0.5)])).unwrap());
    // 16 of 192 samples differ by 0.5.
    close(
        value(&c, Metric::Rmse),
        (16.0 * 0.25f64 / 192.0).sqrt(),
        1e-15,
    );
    close(value(&c, Metric::MeanAbs), 16.0 * 0.5 / 192.0, 1e-15);
    assert_eq!(value(&c, Metric::MaxAbs), 0.5);
    assert_eq!(value(&c, Metric::Fraction), 0.25);
    close(
        value(&c, Metric::Psnr),
        10.0 * (192.0f64 / 4.0).log10(),
        1e-12,
    );
    assert!(c.pass, "max-abs 0.5 <= 0.5");
    assert_eq!(c.stats.pixel_max[0], 0.5);
    assert_eq!(c.stats.pixel_max[63], 0.0);
}

fn ssim_by_hand(mx: f64, my: f64, vx: f64, vy: f64, cxy: f64) -> f64 {
    ((2.0 * mx * my + SSIM_C1) * (2.0 * cxy + SSIM_C2))
        / ((mx * mx + my * my + SSIM_C1) * (vx + vy + SSIM_C2))
}

#[test]
fn ssim_of_shifted_constant_image() {
    // Constant 0.5 vs constant 0.625: every window has σ = 0, so SSIM is the luminance term
    // (2·0.5·0.625 + C1) / (0.25 + 0.390625 + C1) = 0.6251 / 0.640725, for both windows.
    let expected = (2.0 * 0.5 * 0.625 + 1e-4) / (0.25 + 0.390625 + 1e-4);
    close(expected, 0.975_613_562_760_935, 1e-12);
    for window in [SsimWindow::Gaussian11, SsimWindow::Box8] {
        let a = grey(16, 16, |_, _| 0.5);
        let b = grey(16, 16, |_, _| 0.625);
        let o = Options {
            ssim_window: window,
            ..opts(&[(Metric::Ssim, 0.9)])
        };
        let c = compared(compare_rasters(a, b, &o).unwrap());
        close(value(&c, Metric::Ssim), expected, 1e-12);
        assert!(c.pass);
    }
}

#[test]
fn ssim_box8_of_scaled_and_shifted_checkerboard() {
    // x ∈ {0,1} checkerboard; y = x/2 + 1/8 ∈ {0.125, 0.625}. Every 8×8 window holds 32 of each:
    // μx = 0.5, μy = 0.375, σx² = 0.25, σy² = 0.0625, σxy = 0.125.
    let a = grey(19, 13, checker);
    let b = grey(19, 13, |x, y| checker(x, y) * 0.5 + 0.125);
    let expected = ssim_by_hand(0.5, 0.375, 0.25, 0.0625, 0.125);
    close(expected, (0.3751 / 0.390_725) * (0.2509 / 0.3134), 1e-12);
    let o = Options {
        ssim_window: SsimWindow::Box8,
        ..opts(&[(Metric::Ssim, 0.0)])
    };
    let c = compared(compare_rasters(a, b, &o).unwrap());
    close(value(&c, Metric::Ssim), expected, 1e-12);
}

#[test]
fn ssim_gaussian_window_weights() {
    let w = SsimWindow::Gaussian11.weights();
    assert_eq!(w.len(), 11);
    close(w.iter().sum::<f64>(), 1.0, 1e-15);
    for i in 0..11 {
        close(w[i], w[10 - i], 1e-17);
    }
    // Centre / edge = exp(25 / (2·1.5²)).
    close(w[5] / w[0], (25.0f64 / 4.5).exp(), 1e-9);
}

#[test]
fn ssim_gaussian_single_window_matches_formula() {
    // An 11×11 image has exactly one Gaussian window; compute its weighted moments by hand.
    let a = grey(11, 11, pattern);
    let b = grey(11, 11, |x, y| pattern(x, y) * 0.75 + 0.0625);
    let w = SsimWindow::Gaussian11.weights();
    let mut m = [0f64; 5];
    for y in 0..11 {
        for x in 0..11 {
            let (p, q) = (
                f64::from(pattern(x, y)),
                f64::from(pattern(x, y) * 0.75 + 0.0625),
            );
            let wt = w[x] * w[y];
            m[0] += wt * p;
            m[1] += wt * q;
            m[2] += wt * p * p;
            m[3] += wt * q * q;
            m[4] += wt * p * q;
        }
    }
    let expected = ssim_by_hand(
        m[0],
        m[1],
        m[2] - m[0] * m[0],
        m[3] - m[1] * m[1],
        m[4] - m[0] * m[1],
    );
    let la = metrics::luminance(&a).unwrap();
    let lb = metrics::luminance(&b).unwrap();
    close(
        metrics::ssim(&la, &lb, 11, 11, SsimWindow::Gaussian11),
        expected,
        1e-12,
    );
}

#[test]
fn ssim_small_image_is_one_global_window() {
    // 4×4 checkerboard vs its negative: μ = 0.5 both, σ² = 0.25 both, σxy = −0.25.
    let a = grey(4, 4, checker);
    let b = grey(4, 4, |x, y| 1.0 - checker(x, y));
    let la = metrics::luminance(&a).unwrap();
    let lb = metrics::luminance(&b).unwrap();
    let expected = ssim_by_hand(0.5, 0.5, 0.25, 0.25, -0.25);
    close(
        metrics::ssim(&la, &lb, 4, 4, SsimWindow::Gaussian11),
        expected,
        1e-15,
    );
}

#[test]
fn ssim_uses_rec709_luminance_and_ignores_alpha() {
    let n = 12 * 12;
    let ch = |v: f32| vec![v; n];
    let k = FileKind::Exr;
    let a = raster(
        12,
        12,
        &[
            ("R", ch(0.2)),
            ("G", ch(0.4)),
            ("B", ch(0.6)),
            ("A", ch(1.0)),
        ],
        k,
    );
    let b = raster(
        12,
        12,
        &[
            ("R", ch(0.2)),
            ("G", ch(0.4)),
            ("B", ch(0.6)),
            ("A", ch(0.0)),
        ],
        k,
    );
    let c = compared(compare_rasters(a.clone(), b, &opts(&[(Metric::Ssim, 1.0)])).unwrap());
    assert_eq!(value(&c, Metric::Ssim), 1.0);
    assert_eq!(
        value(&c, Metric::MaxAbs),
        1.0,
        "alpha is compared by the other metrics"
    );
    let y = metrics::luminance(&a).unwrap();
    close(
        y[0],
        0.2126 * 0.2f32 as f64 + 0.7152 * 0.4f32 as f64 + 0.0722 * 0.6f32 as f64,
        1e-15,
    );
}

#[test]
fn nan_and_infinity_rules() {
    assert_eq!(metrics::sample_diff(f32::NAN, f32::NAN), 0.0);
    assert_eq!(metrics::sample_diff(f32::NAN, 1.0), f64::INFINITY);
    assert_eq!(metrics::sample_diff(0.0, f32::NAN), f64::INFINITY);
    assert_eq!(metrics::sample_diff(f32::INFINITY, f32::INFINITY), 0.0);
    assert_eq!(
        metrics::sample_diff(f32::INFINITY, f32::NEG_INFINITY),
        f64::INFINITY
    );
    assert_eq!(metrics::sample_diff(f32::INFINITY, 3.0), f64::INFINITY);
    assert_eq!(metrics::sample_diff(0.25, -0.5), 0.75);

    let a = grey(12, 12, |x, _| if x == 3 { f32::NAN } else { 0.5 });
    let c = compared(compare_rasters(a.clone(), a.clone(), &opts(&[(Metric::Ssim, 1.0)])).unwrap());
    assert!(c.pass, "NaN in the same places is equal");
    assert_eq!(value(&c, Metric::Ssim), 1.0);
    let b = grey(12, 12, |_, _| 0.5);
    let c = compared(compare_rasters(a, b, &opts(&[(Metric::Ssim, 0.0)])).unwrap());
    assert_eq!(value(&c, Metric::MaxAbs), f64::INFINITY);
    assert_eq!(value(&c, Metric::Rmse), f64::INFINITY);
    assert_eq!(value(&c, Metric::Psnr), f64::NEG_INFINITY);
    assert!(value(&c, Metric::Ssim).is_nan());
    assert!(!c.pass, "NaN SSIM fails any threshold");
}

#[test]
fn strictest_of_several_thresholds_decides() {
    let a = grey(4, 4, |_, _| 0.5);
    let b = grey(4, 4, |_, _| 0.5625);
    let o = opts(&[
        (Metric::Rmse, 0.1),
        (Metric::Rmse, 0.01),
        (Metric::Psnr, 20.0),
    ]);
    let c = compared(compare_rasters(a, b, &o).unwrap());
    let r = c.metrics.iter().find(|r| r.metric == Metric::Rmse).unwrap();
    assert_eq!((r.threshold, r.pass), (Some(0.01), Some(false)));
    let p = c.metrics.iter().find(|r| r.metric == Metric::Psnr).unwrap();
    assert_eq!(p.pass, Some(true), "psnr 24.08 dB >= 20");
    assert!(!c.pass);
    assert!(
        c.metrics.iter().all(|r| r.metric != Metric::Ssim),
        "ssim only when checked"
    );
}

#[test]
fn harmonize_promotes_grey_and_alpha() {
    let n = 4;
    let k = FileKind::Png { bits: 8 };
    let mut g = raster(2, 2, &[("Y", vec![0.2, 0.4, 0.6, 0.8])], k);
    let rgb = vec![0.2, 0.4, 0.6, 0.8];
    let mut c = raster(
        2,
        2,
        &[
            ("R", rgb.clone()),
            ("G", rgb.clone()),
            ("B", rgb),
            ("A", vec![1.0; n]),
        ],
        FileKind::Png { bits: 16 },
    );
    assert_eq!(
        raster::harmonize(&mut g, &mut c, false),
        Ok(Domain::Encoded)
    );
    assert_eq!(g.channel_names(), ["R", "G", "B", "A"]);
    assert_eq!(
        g,
        Raster {
            kind: g.kind,
            ..c.clone()
        }
    );

    let mut z1 = raster(
        2,
        2,
        &[("Y", vec![0.0; n]), ("Z", vec![1.0; n])],
        FileKind::Exr,
    );
    let mut z0 = raster(2, 2, &[("Y", vec![0.0; n])], FileKind::Exr);
    assert!(matches!(
        raster::harmonize(&mut z1, &mut z0, false),
        Err(Mismatch::Channels { .. })
    ));
    let mut big = raster(2, 3, &[("Y", vec![0.0; 6])], FileKind::Exr);
    assert_eq!(
        raster::harmonize(&mut z0, &mut big, false),
        Err(Mismatch::Size((2, 2), (2, 3)))
    );
}

#[test]
fn srgb_decoding() {
    assert_eq!(volbrick_film::srgb::to_linear(0.0), 0.0);
    assert_eq!(volbrick_film::srgb::to_linear(1.0), 1.0);
    close(
        f64::from(volbrick_film::srgb::to_linear(0.5)),
        0.214_041_140_482_232_5,
        1e-7,
    );
    close(
        f64::from(volbrick_film::srgb::to_linear(0.04)),
        0.04 / 12.92,
        1e-9,
    );
}

// ---- files ----

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

fn write_exr(path: &Path, w: usize, h: usize, chans: Vec<(&str, exr::prelude::FlatSamples)>) {
    use exr::prelude::*;
    let list: SmallVec<[AnyChannel<FlatSamples>; 4]> = chans
        .into_iter()
        .map(|(n, s)| AnyChannel::new(n, s))
        .collect();
    Image::from_channels((w, h), AnyChannels::sort(list))
        .write()
        .to_file(path)
        .expect("write exr");
}

#[test]
fn png_files_all_layouts() {
    use image::{ImageBuffer, Luma, LumaA, Rgb, Rgba};
    let d = tmp();
    let p = |n: &str| d.path().join(n);
    ImageBuffer::<Luma<u8>, _>::from_raw(2, 1, vec![0u8, 51])
        .unwrap()
        .save(p("g8.png"))
        .unwrap();
    ImageBuffer::<LumaA<u8>, _>::from_raw(2, 1, vec![255u8, 255, 102, 0])
        .unwrap()
        .save(p("ga8.png"))
        .unwrap();
    ImageBuffer::<Rgb<u8>, _>::from_raw(1, 1, vec![255u8, 0, 51])
        .unwrap()
        .save(p("rgb8.png"))
        .unwrap();
    ImageBuffer::<Rgba<u8>, _>::from_raw(1, 1, vec![1u8, 2, 3, 255])
        .unwrap()
        .save(p("rgba8.png"))
        .unwrap();
    ImageBuffer::<Rgb<u16>, _>::from_raw(1, 1, vec![65535u16, 0, 13107])
        .unwrap()
        .save(p("rgb16.png"))
        .unwrap();
    ImageBuffer::<Luma<u16>, _>::from_raw(1, 1, vec![257u16])
        .unwrap()
        .save(p("g16.png"))
        .unwrap();

    let g8 = raster::load(&p("g8.png")).unwrap();
    assert_eq!(
        (g8.width, g8.height, g8.kind),
        (2, 1, FileKind::Png { bits: 8 })
    );
    assert_eq!(g8.channels[0].data, [0.0, 0.2]);
    let ga8 = raster::load(&p("ga8.png")).unwrap();
    assert_eq!(ga8.channel_names(), ["Y", "A"]);
    assert_eq!(ga8.channel("A").unwrap().data, [1.0, 0.0]);
    assert_eq!(ga8.channel("Y").unwrap().data, [1.0, 0.4]);
    let rgb8 = raster::load(&p("rgb8.png")).unwrap();
    assert_eq!(rgb8.channel_names(), ["R", "G", "B"]);
    assert_eq!(rgb8.channel("B").unwrap().data, [0.2]);
    let rgb16 = raster::load(&p("rgb16.png")).unwrap();
    assert_eq!(rgb16.kind, FileKind::Png { bits: 16 });
    assert_eq!(rgb16.channel("R").unwrap().data, [1.0]);
    assert_eq!(rgb16.channel("B").unwrap().data, [0.2]);
    assert_eq!(
        raster::load(&p("rgba8.png")).unwrap().channel_names(),
        ["R", "G", "B", "A"]
    );

    // 8-bit 51 and 16-bit 13107 are both exactly 0.2: the same image in two depths is equal.
    let c = compared(compare_files(&p("rgb8.png"), &p("rgb16.png"), &opts(&[])).unwrap());
    assert!(c.pass);
    assert_eq!(c.domain, Domain::Encoded);
    // 16-bit 257 = 8-bit 1 (257/65535 = 1/255); grey 8-bit 1 vs it, via a 1×1 grey PNG.
    ImageBuffer::<Luma<u8>, _>::from_raw(1, 1, vec![1u8])
        .unwrap()
        .save(p("g8b.png"))
        .unwrap();
    let c = compared(compare_files(&p("g8b.png"), &p("g16.png"), &opts(&[])).unwrap());
    assert!(c.pass, "{:?}", c.metrics);
    // RGB vs RGBA with alpha 255: alpha promoted to 1, so only colour differences count.
    let c = compared(
        compare_files(
            &p("rgb8.png"),
            &p("rgba8.png"),
            &opts(&[(Metric::MaxAbs, 1.0)]),
        )
        .unwrap(),
    );
    assert_eq!(c.channels, ["R", "G", "B", "A"]);
    close(value(&c, Metric::MaxAbs), 254.0 / 255.0, 1e-7);
}

#[test]
fn exr_files_f16_f32_and_depth() {
    use exr::prelude::*;
    let d = tmp();
    let a = d.path().join("a.exr");
    let b = d.path().join("b.exr");
    let vals = vec![0.1f32, -2.5, 1000.0, f32::NAN];
    write_exr(
        &a,
        2,
        2,
        vec![
            ("R", FlatSamples::F32(vals.clone())),
            (
                "G",
                FlatSamples::F16(vals.iter().map(|&v| f16::from_f32(v)).collect()),
            ),
            ("B", FlatSamples::F32(vec![0.0; 4])),
            ("Z", FlatSamples::F32(vec![5.0, 6.0, 7.0, 8.0])),
        ],
    );
    let r = raster::load(&a).unwrap();
    assert_eq!(r.kind, FileKind::Exr);
    assert_eq!(r.channel_names(), ["R", "G", "B", "Z"]);
    assert_eq!(r.channel("R").unwrap().data[..3], vals[..3]);
    assert!(r.channel("R").unwrap().data[3].is_nan());
    assert_eq!(r.channel("G").unwrap().data[0], f16::from_f32(0.1).to_f32());
    assert_eq!(r.channel("Z").unwrap().data, [5.0, 6.0, 7.0, 8.0]);

    // Same image with depth 0.001 further at one pixel, as f16 elsewhere.
    write_exr(
        &b,
        2,
        2,
        vec![
            ("R", FlatSamples::F32(vals.clone())),
            (
                "G",
                FlatSamples::F16(vals.iter().map(|&v| f16::from_f32(v)).collect()),
            ),
            ("B", FlatSamples::F32(vec![0.0; 4])),
            ("Z", FlatSamples::F32(vec![5.0, 6.0, 7.0, 8.5])),
        ],
    );
    let c = compared(compare_files(&a, &b, &opts(&[(Metric::MaxAbs, 0.5)])).unwrap());
    assert_eq!(value(&c, Metric::MaxAbs), 0.5, "raw floats, NaN == NaN");
    assert!(c.pass);
    close(value(&c, Metric::Rmse), (0.25f64 / 16.0).sqrt(), 1e-15);
}

#[test]
fn png_against_exr_is_linear() {
    use image::{ImageBuffer, Rgb};
    let d = tmp();
    let png = d.path().join("a.png");
    let exr_p = d.path().join("a.exr");
    let codes = [0u8, 64, 128, 255];
    ImageBuffer::<Rgb<u8>, _>::from_raw(
        4,
        1,
        codes.iter().flat_map(|&c| [c, c, c]).collect::<Vec<u8>>(),
    )
    .unwrap()
    .save(&png)
    .unwrap();
    let lin: Vec<f32> = codes
        .iter()
        .map(|&c| volbrick_film::srgb::to_linear(f32::from(c) / 255.0))
        .collect();
    write_exr(
        &exr_p,
        4,
        1,
        ["R", "G", "B"]
            .into_iter()
            .map(|n| (n, exr::prelude::FlatSamples::F32(lin.clone())))
            .collect(),
    );
    let c = compared(compare_files(&png, &exr_p, &opts(&[])).unwrap());
    assert_eq!(c.domain, Domain::Linear);
    assert!(c.pass, "{:?}", c.metrics);
    // --linear on two PNGs: the difference is taken after the sRGB decoding.
    use image::Luma;
    let p1 = d.path().join("g1.png");
    let p2 = d.path().join("g2.png");
    ImageBuffer::<Luma<u8>, _>::from_raw(1, 1, vec![200u8])
        .unwrap()
        .save(&p1)
        .unwrap();
    ImageBuffer::<Luma<u8>, _>::from_raw(1, 1, vec![201u8])
        .unwrap()
        .save(&p2)
        .unwrap();
    let o = Options {
        linear: true,
        ..opts(&[])
    };
    let c = compared(compare_files(&p1, &p2, &o).unwrap());
    let expected = f64::from(volbrick_film::srgb::to_linear(201.0 / 255.0))
        - f64::from(volbrick_film::srgb::to_linear(200.0 / 255.0));
    close(value(&c, Metric::MaxAbs), expected, 1e-7);
    let c = compared(compare_files(&p1, &p2, &opts(&[])).unwrap());
    close(value(&c, Metric::MaxAbs), 1.0 / 255.0, 1e-7);
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xedb8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

#[test]
fn bad_files_fail_cleanly() {
    let d = tmp();
    let missing = d.path().join("missing.png");
    assert!(matches!(
        raster::load(&missing),
        Err(CompareError::Io { .. })
    ));

    let junk = d.path().join("junk.png");
    std::fs::write(&junk, b"GIF89a not a png").unwrap();
    assert!(matches!(
        raster::load(&junk),
        Err(CompareError::UnknownFormat(_))
    ));

    // A PNG header claiming 100000 × 100000 RGBA: rejected before decoding or allocating.
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(100_000u32.to_be_bytes());
    ihdr.extend(100_000u32.to_be_bytes());
    ihdr.extend([8, 6, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(13u32.to_be_bytes());
    png.extend(&ihdr);
    png.extend(crc32(&ihdr).to_be_bytes());
    for chunk in [&b"IDAT"[..], &b"IEND"[..]] {
        png.extend(0u32.to_be_bytes());
        png.extend(chunk);
        png.extend(crc32(chunk).to_be_bytes());
    }
    let huge = d.path().join("huge.png");
    std::fs::write(&huge, &png).unwrap();
    let e = raster::load(&huge).unwrap_err();
    assert!(
        matches!(e, CompareError::TooLarge { width: 100_000, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("huge.png"));

    // A truncated real PNG.
    let good = d.path().join("good.png");
    image::ImageBuffer::<image::Rgb<u8>, _>::from_raw(16, 16, vec![7u8; 768])
        .unwrap()
        .save(&good)
        .unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let cut = d.path().join("cut.png");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = raster::load(&cut).unwrap_err();
    assert!(matches!(e, CompareError::Invalid { .. }), "{e}");
    assert!(e.to_string().contains("cut.png"));

    // A truncated EXR.
    let ex = d.path().join("a.exr");
    write_exr(
        &ex,
        4,
        4,
        vec![("Y", exr::prelude::FlatSamples::F32(vec![1.0; 16]))],
    );
    let bytes = std::fs::read(&ex).unwrap();
    let cut = d.path().join("cut.exr");
    std::fs::write(&cut, &bytes[..20]).unwrap();
    let e = raster::load(&cut).unwrap_err();
    assert!(matches!(e, CompareError::Invalid { .. }), "{e}");

    // The same EXR with its dataWindow patched to 100000 × 100000: rejected from the header.
    let mut big = bytes.clone();
    let key = b"dataWindow\0box2i\0";
    let at = big
        .windows(key.len())
        .position(|w| w == key)
        .expect("dataWindow attribute")
        + key.len()
        + 4;
    big[at + 8..at + 12].copy_from_slice(&99_999i32.to_le_bytes());
    big[at + 12..at + 16].copy_from_slice(&99_999i32.to_le_bytes());
    let huge = d.path().join("huge.exr");
    std::fs::write(&huge, &big).unwrap();
    let e = raster::load(&huge).unwrap_err();
    assert!(
        matches!(
            e,
            CompareError::TooLarge {
                width: 100_000,
                height: 100_000,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn ssim_without_luminance_is_an_error() {
    let a = raster(4, 4, &[("Z", vec![0.0; 16])], FileKind::Exr);
    let e = compare_rasters(a.clone(), a, &opts(&[(Metric::Ssim, 0.9)])).unwrap_err();
    assert!(matches!(e, CompareError::NoLuminance(_)));
}

#[test]
fn diff_colours_and_atomic_write() {
    assert_eq!(diff::colour(0.0, 1.0), [0, 0, 0]);
    assert_eq!(diff::colour(f64::INFINITY, 1.0), diff::NONFINITE_COLOUR);
    assert_eq!(diff::colour(1.0, 1.0), [255, 0, 0]);
    assert_eq!(diff::colour(5.0, 1.0), [255, 0, 0], "clamped");
    assert_eq!(diff::colour(0.5, 1.0), [0, 255, 0]);
    assert_ne!(
        diff::colour(1e-9, 1.0),
        [0, 0, 0],
        "tiny differences stay visible"
    );
    assert_eq!(diff::auto_scale(&[0.0, 0.25, f64::INFINITY]), 4.0);
    assert_eq!(diff::auto_scale(&[0.0]), 1.0);

    let d = tmp();
    let p = d.path().join("diff.png");
    let rgb = diff::render(&[0.0, 0.5, 1.0, f64::INFINITY], 1.0);
    diff::write_png_atomic(&p, &rgb, 2, 2, false).unwrap();
    let back = image::open(&p).unwrap().to_rgb8();
    assert_eq!(back.as_raw(), &rgb);
    assert_eq!(&back.as_raw()[3..6], &[0, 255, 0]);
    assert!(matches!(
        diff::write_png_atomic(&p, &rgb, 2, 2, false),
        Err(CompareError::Exists(_))
    ));
    diff::write_png_atomic(&p, &rgb, 2, 2, true).unwrap();
    let names: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "no temporary file left: {names:?}");
}

/// Direct 2D evaluation of every window, for checking the banded separable implementation.
fn ssim_brute(x: &[f64], y: &[f64], w: usize, h: usize, window: SsimWindow) -> f64 {
    let wt = window.weights();
    let k = wt.len();
    let mut total = 0.0;
    for oy in 0..=h - k {
        for ox in 0..=w - k {
            let mut m = [0f64; 5];
            for j in 0..k {
                for i in 0..k {
                    let p = (oy + j) * w + ox + i;
                    let c = wt[i] * wt[j];
                    m[0] += c * x[p];
                    m[1] += c * y[p];
                    m[2] += c * x[p] * x[p];
                    m[3] += c * y[p] * y[p];
                    m[4] += c * x[p] * y[p];
                }
            }
            total += ssim_by_hand(
                m[0],
                m[1],
                m[2] - m[0] * m[0],
                m[3] - m[1] * m[1],
                m[4] - m[0] * m[1],
            );
        }
    }
    total / ((w - k + 1) * (h - k + 1)) as f64
}

#[test]
fn ssim_banded_matches_direct_evaluation() {
    // 150 rows: several 64-row bands.
    let (w, h) = (23, 150);
    let x: Vec<f64> = (0..w * h)
        .map(|i| f64::from(pattern(i % w, i / w)))
        .collect();
    let y: Vec<f64> = (0..w * h)
        .map(|i| f64::from(pattern((i % w + 3) % w, i / w)) * 0.8 + ((i * 31) % 7) as f64 * 0.01)
        .collect();
    for window in [SsimWindow::Gaussian11, SsimWindow::Box8] {
        close(
            metrics::ssim(&x, &y, w, h, window),
            ssim_brute(&x, &y, w, h, window),
            1e-12,
        );
    }
}
