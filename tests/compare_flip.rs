//! `compare --metric flip` against NVIDIA's reference implementation: mean ꟻLIP and the error
//! map that `flip-evaluator` (PyPI) computed for the fixture pairs
//! (fixtures/compare/make_flip_refs.py wrote flip_refs.json and the flip_*_{error,magma}.png).
use std::path::{Path, PathBuf};
use volbrick::compare::raster;
use volbrick::compare::{compare_files, flip, Check, Metric, Options, Outcome};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/compare")
}

fn refs() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir().join("flip_refs.json")).unwrap()).unwrap()
}

fn flip_of(pair: &str) -> volbrick::compare::Comparison {
    let opts = Options {
        checks: vec![Check {
            metric: Metric::Flip,
            threshold: 1.0,
        }],
        ..Default::default()
    };
    let d = dir();
    match compare_files(
        &d.join(format!("{pair}_ref.png")),
        &d.join(format!("{pair}_test.png")),
        &opts,
    )
    .unwrap()
    {
        Outcome::Compared(c) => c,
        Outcome::Mismatch(m) => panic!("{pair}: {m}"),
    }
}

#[test]
fn mean_flip_matches_flip_evaluator() {
    let r = refs();
    for (pair, v) in r["pairs"].as_object().unwrap() {
        let c = flip_of(pair);
        let got = c
            .metrics
            .iter()
            .find(|m| m.metric == Metric::Flip)
            .unwrap()
            .value;
        let want = v["mean"].as_f64().unwrap();
        let rel = (got - want).abs() / want;
        eprintln!("{pair}: volbrick {got:.6}, flip-evaluator {want:.6}, relative {rel:.2e}");
        // 8-bit pairs: the same algorithm on the same bytes (measured 2e-6, f32 summation);
        // grey16 is rounded to 8 bits on our side (measured 9e-3)
        let tol = if pair == "grey16" { 2e-2 } else { 1e-5 };
        assert!(rel <= tol, "{pair}: mean FLIP {got} vs reference {want}");
    }
}

#[test]
fn flip_error_map_matches_flip_evaluator() {
    let r = refs();
    for (pair, v) in r["pairs"].as_object().unwrap() {
        let c = flip_of(pair);
        let map = c.flip_map.as_ref().expect("flip map");
        let reference = raster::load(&dir().join(format!("flip_{pair}_error.png"))).unwrap();
        let want = &reference.channel("Y").unwrap().data;
        assert_eq!(map.len(), want.len());
        assert_eq!(
            (c.width, c.height),
            (
                v["width"].as_u64().unwrap() as usize,
                v["height"].as_u64().unwrap() as usize
            )
        );
        let max = map
            .iter()
            .zip(want)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        eprintln!("{pair}: largest per-pixel difference {max:.2e}");
        // 8-bit: within the 16-bit storage step of the reference map (½ / 65535 = 7.6e-6);
        // grey16: measured 3.2e-2 (8-bit rounding of the inputs)
        let tol = if pair == "grey16" { 0.05 } else { 1e-5 };
        assert!(max <= tol, "{pair}: error map differs by {max}");
        // the magma picture: our colour map against the one flip-evaluator drew
        let magma = flip::magma(map, c.width, c.height);
        let theirs = image::open(dir().join(format!("flip_{pair}_magma.png")))
            .unwrap()
            .into_rgb8();
        let worst = magma
            .iter()
            .zip(theirs.as_raw())
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        eprintln!("{pair}: magma largest code-value difference {worst}");
        if pair != "grey16" {
            assert_eq!(worst, 0, "{pair}: magma map differs by {worst} code values");
        }
    }
}

#[test]
fn identical_images_have_zero_flip_and_cli_reports_it() {
    let d = dir().join("rgb8_ref.png");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .args(["compare"])
        .arg(&d)
        .arg(&d)
        .args(["--metric", "flip", "--threshold", "0", "--json"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["metrics"]["flip"]["value"].as_f64(), Some(0.0));
}

#[test]
fn cli_flip_threshold_fails_and_writes_the_magma_error_map() {
    let t = tempfile::tempdir().unwrap();
    let diff = t.path().join("flip.png");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .arg("compare")
        .arg(dir().join("rgb8_ref.png"))
        .arg(dir().join("rgb8_test.png"))
        .args([
            "--metric",
            "flip",
            "--threshold",
            "0.05",
            "--json",
            "--diff",
        ])
        .arg(&diff)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let want = refs()["pairs"]["rgb8"]["mean"].as_f64().unwrap();
    let got = v["metrics"]["flip"]["value"].as_f64().unwrap();
    assert!((got - want).abs() / want < 1e-3, "{got} vs {want}");
    assert_eq!(v["metrics"]["flip"]["pass"], serde_json::json!(false));
    // the diff is the error map in magma, as flip-evaluator draws it
    let ours = image::open(&diff).unwrap().into_rgb8();
    let theirs = image::open(dir().join("flip_rgb8_magma.png"))
        .unwrap()
        .into_rgb8();
    let worst = ours
        .as_raw()
        .iter()
        .zip(theirs.as_raw())
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap();
    assert!(worst <= 2, "magma diff differs by {worst}");
}
