//! Metrics of the PNG (Pillow) and OpenEXR (OpenEXR 3 library) fixture pairs against the values
//! scikit-image / numpy reported when `fixtures/compare/make_fixtures.py` made them.
use std::path::PathBuf;
use volbrick::compare::metrics::SsimWindow;
use volbrick::compare::{compare_files, raster, Check, Comparison, Metric, Options, Outcome};

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/compare")
}

fn expected() -> serde_json::Value {
    let text = std::fs::read_to_string(dir().join("expected.json")).expect("expected.json");
    serde_json::from_str(&text).expect("valid JSON")
}

fn run(case: &str, reference: &str, test: &str) -> (Comparison, serde_json::Value) {
    let opts = Options {
        checks: vec![Check {
            metric: Metric::Ssim,
            threshold: 0.0,
        }],
        ssim_window: SsimWindow::Gaussian11,
        ..Options::default()
    };
    let o = compare_files(&dir().join(reference), &dir().join(test), &opts).expect("compare");
    let Outcome::Compared(c) = o else {
        panic!("{case}: unexpected mismatch")
    };
    (c, expected()["cases"][case].clone())
}

fn check(case: &str, c: &Comparison, e: &serde_json::Value, tol: f64, ssim_tol: f64) {
    assert_eq!(c.width as u64, e["width"].as_u64().unwrap(), "{case}");
    assert_eq!(c.height as u64, e["height"].as_u64().unwrap(), "{case}");
    for (m, key, t) in [
        (Metric::Rmse, "rmse", tol),
        (Metric::MaxAbs, "max_abs", tol),
        (Metric::MeanAbs, "mean_abs", tol),
        (Metric::Psnr, "psnr", 1e-5),
        (Metric::Ssim, "ssim_gaussian11", ssim_tol),
    ] {
        let got = c.metrics.iter().find(|r| r.metric == m).unwrap().value;
        let want = e[key].as_f64().unwrap();
        assert!((got - want).abs() <= t, "{case} {key}: {got} vs {want}");
    }
}

#[test]
fn grey8_pillow_pair_matches_skimage() {
    let (c, e) = run("grey8", "grey8_ref.png", "grey8_test.png");
    check("grey8", &c, &e, 1e-7, 1e-6);
}

#[test]
fn grey16_pillow_pair_matches_skimage() {
    let (c, e) = run("grey16", "grey16_ref.png", "grey16_test.png");
    check("grey16", &c, &e, 1e-7, 1e-6);
}

#[test]
fn rgb8_pillow_pair_matches_skimage() {
    let (c, e) = run("rgb8", "rgb8_ref.png", "rgb8_test.png");
    assert_eq!(c.channels, ["R", "G", "B"]);
    check("rgb8", &c, &e, 1e-7, 1e-6);
}

#[test]
fn openexr_pair_matches_numpy() {
    let (c, e) = run("rgbaz_exr", "rgbaz_ref.exr", "rgbaz_test.exr");
    assert_eq!(c.channels, ["R", "G", "B", "A", "Z"]);
    // EXR samples are exact in f32, so only summation order differs.
    check("rgbaz_exr", &c, &e, 1e-12, 1e-9);
    let r = raster::load(&dir().join("rgbaz_ref.exr")).unwrap();
    let row = |name: &str, y: usize| -> Vec<f64> {
        let ch = r.channel(name).unwrap();
        ch.data[y * r.width..y * r.width + 8]
            .iter()
            .map(|&v| f64::from(v))
            .collect()
    };
    let want = |key: &str| -> Vec<f64> {
        e[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    assert_eq!(row("R", 0), want("ref_R_row0"));
    assert_eq!(row("Z", 1), want("ref_Z_row1"));
}

/// exr decompresses a compressed image on a rayon pool of its own, which it drops without
/// joining ("OpenEXR Block Decompressor Thread #N"); `compare` reads on the calling thread, so
/// loading starts none (fuzzing reported those threads' state as leaks; docs/reliability.md).
#[test]
fn exr_inputs_start_no_threads_of_their_own() {
    // both fixtures are ZIP-compressed
    let seen = volbrick_source::conformance::threads_named_during("OpenEXR Block D", || {
        for _ in 0..5 {
            for f in ["rgbaz_ref.exr", "rgbaz_test.exr"] {
                raster::load(&dir().join(f)).unwrap();
            }
        }
    });
    assert_eq!(seen, Vec::<String>::new(), "exr's decompressor threads");
}
