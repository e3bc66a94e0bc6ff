//! The DICOM that scanners write, through the real binary: `convert` (with `--series` for a
//! mosaic volume and `--resample-tilt` for a tilted CT), `verify`, `inspect --json` and
//! `extract --level 0` give the voxels and geometry of the references in
//! fixtures/dicom/scanner/refs (dcm2niix, pydicom's apply_color_lut, the uncompressed originals
//! of the JPEG-LS files).
use crate::common;
use common::*;
use serde_json::Value;
use std::io::Read;
use std::path::{Path, PathBuf};

fn scanner() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/dicom/scanner")
}

/// The reference JSON and its voxels as f64 (NaN: not compared).
fn reference(name: &str) -> (Value, Vec<f64>) {
    let dir = scanner().join("refs");
    let j: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap())
            .unwrap();
    let mut gz = flate2::read::GzDecoder::new(
        std::fs::File::open(dir.join(format!("{name}.bin.gz"))).unwrap(),
    );
    let mut b = Vec::new();
    gz.read_to_end(&mut b).unwrap();
    let v = volbrick_source::conformance::dtype_values(name, j["dtype"].as_str().unwrap(), &b);
    (j, v)
}

fn close(a: &Value, b: &Value, tol: f64, what: &str) {
    let a: Vec<f64> = a
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let b: Vec<f64> = b
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(a.len(), b.len(), "{what}");
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= tol, "{what}: {a:?} vs reference {b:?}");
    }
}

/// convert (with `extra` flags) → verify → inspect → extract; compares with reference `name`.
fn check(name: &str, input: &Path, extra: &[&str], dir: &Path) -> Value {
    let out = dir.join(format!("{name}.vbk"));
    let raw = dir.join(format!("{name}.raw"));
    let mut args = vec!["convert", s(input), "-o", s(&out), "--no-fsync", "-q"];
    args.extend_from_slice(&["--brick-size", "16"]);
    args.extend_from_slice(extra);
    ok(&args);
    ok(&["verify", s(&out)]);
    ok(&["extract", s(&out), "--level", "0", "-o", s(&raw)]);
    let j: Value = serde_json::from_str(&ok(&["inspect", s(&out), "--json"])).unwrap();
    let (r, want) = reference(name);
    assert_eq!(j["dims"], r["dims"], "{name}: dims");
    assert_eq!(j["components"], r["components"], "{name}: components");
    close(
        &j["spacing"],
        &r["spacing"],
        1e-4,
        &format!("{name} spacing"),
    );
    close(&j["origin"], &r["origin"], 1e-4, &format!("{name} origin"));
    close(
        &j["direction"],
        &r["direction"],
        1e-4,
        &format!("{name} direction"),
    );
    let t = j["voxel_type"].as_str().unwrap().to_string();
    let got: Vec<f64> = decode(&t, &std::fs::read(&raw).unwrap())
        .iter()
        .map(|v| match v {
            V::I(i) => *i as f64,
            V::F(f) => *f,
        })
        .collect();
    assert_eq!(got.len(), want.len(), "{name}: voxel count");
    let tol = r["tolerance"].as_f64().unwrap();
    for (i, (a, b)) in got.iter().zip(&want).enumerate() {
        assert!(
            b.is_nan() || (a - b).abs() <= tol,
            "{name}: voxel {i}: {a} vs {b}"
        );
    }
    j
}

#[test]
fn mosaic_volume_converts_like_dcm2niix() {
    let dir = tempfile::tempdir().unwrap();
    let mosaic = scanner().join("mosaic");
    // Two volumes in the folder: convert asks for one.
    let o = volbrick(&[
        "convert",
        s(&mosaic),
        "-o",
        s(&dir.path().join("x.vbk")),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(1), "two volumes: one must be picked");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("volume 2 of 2") || err.contains("#2"), "{err}");
    let cases: Value =
        serde_json::from_str(&std::fs::read_to_string(scanner().join("cases.json")).unwrap())
            .unwrap();
    let series = cases
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "mosaic_vol2")
        .unwrap()["series"]
        .as_str()
        .unwrap()
        .to_string();
    check("mosaic_vol2", &mosaic, &["--series", &series], dir.path());
}

#[test]
fn tilted_ct_resamples_only_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let tilt = scanner().join("tilt");
    let o = volbrick(&[
        "convert",
        s(&tilt),
        "-o",
        s(&dir.path().join("x.vbk")),
        "-q",
    ]);
    assert_ne!(o.status.code(), Some(0));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("gantry tilt") && err.contains("--resample-tilt"),
        "{err}"
    );
    let j = check("tilt", &tilt, &["--resample-tilt"], dir.path());
    let p = j.to_string();
    assert!(p.contains("trilinear"), "the resampling is stated: {p}");
}

#[test]
fn palette_color_and_jpegls_convert_to_the_reference_voxels() {
    let dir = tempfile::tempdir().unwrap();
    let j = check(
        "palette_series",
        &scanner().join("palette_series"),
        &[],
        dir.path(),
    );
    assert_eq!(j["voxel_type"], "u16");
    check(
        "palette16_lut8",
        &scanner().join("palette16_lut8.dcm"),
        &[],
        dir.path(),
    );
    check(
        "jpegls_ct_near2",
        &scanner().join("jpegls/ct_near2.dcm"),
        &[],
        dir.path(),
    );
    check(
        "jpegls_mr_lossless",
        &scanner().join("jpegls/mr_lossless.dcm"),
        &[],
        dir.path(),
    );
}
