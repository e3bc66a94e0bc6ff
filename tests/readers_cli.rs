//! End to end through the real binary: fixtures written by other tools (SimpleITK, nibabel,
//! tifffile, pydicom) → `convert` → `extract --level 0` equals the reference voxels those tools
//! recorded, and `inspect --json` reports their geometry.
use crate::common;
use common::*;
use serde_json::Value;
use std::path::Path;

fn fixtures() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures")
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

fn convert_and_extract(input: &Path, dir: &Path) -> (Value, Vec<u8>) {
    let out = dir.join("v.vbk");
    let raw = dir.join("l0.raw");
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_file(&raw);
    ok(&[
        "convert",
        s(input),
        "-o",
        s(&out),
        "--no-fsync",
        "-q",
        "--brick-size",
        "16",
    ]);
    ok(&["verify", s(&out)]);
    ok(&["extract", s(&out), "--level", "0", "-o", s(&raw)]);
    let j: Value = serde_json::from_str(&ok(&["inspect", s(&out), "--json"])).unwrap();
    (j, std::fs::read(&raw).unwrap())
}

#[test]
fn nifti_fixtures_match_simpleitk() {
    let dir = tempfile::tempdir().unwrap();
    let base = fixtures().join("nifti");
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(base.join("reference.json")).unwrap())
            .unwrap();
    let mut checked = 0;
    for f in r["fixtures"].as_array().unwrap() {
        if f["sitk_type"] != f["expected_type"] || f["reference"].is_null() {
            continue; // value-equal but typed differently: covered by the reader's own tests
        }
        let name = f["file"].as_str().unwrap();
        let (j, got) = convert_and_extract(&base.join(name), dir.path());
        let want = std::fs::read(base.join(f["reference"].as_str().unwrap())).unwrap();
        assert!(got == want, "{name}: voxels differ from SimpleITK's");
        assert_eq!(j["dims"], f["dims"], "{name}");
        close(
            &j["spacing"],
            &f["spacing"],
            1e-6,
            &format!("{name} spacing"),
        );
        close(&j["origin"], &f["origin"], 1e-6, &format!("{name} origin"));
        close(
            &j["direction"],
            &f["direction"],
            1e-6,
            &format!("{name} direction"),
        );
        checked += 1;
    }
    assert!(checked >= 10, "only {checked} NIfTI fixtures checked");
}

#[test]
fn tiff_fixtures_match_their_reference_reader() {
    let dir = tempfile::tempdir().unwrap();
    let base = fixtures().join("tiff");
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(base.join("reference.json")).unwrap())
            .unwrap();
    let mut checked = 0;
    for f in r["fixtures"].as_array().unwrap() {
        let name = f["file"].as_str().unwrap();
        let (j, got) = convert_and_extract(&base.join(name.trim_end_matches('/')), dir.path());
        let want = std::fs::read(base.join(f["reference"].as_str().unwrap())).unwrap();
        assert!(got == want, "{name}: voxels differ from {}", f["reader"]);
        assert_eq!(j["voxel_type"], f["type"], "{name}");
        close(
            &j["spacing"],
            &f["expected_spacing"],
            1e-6,
            &format!("{name} spacing"),
        );
        checked += 1;
    }
    assert_eq!(checked, 20);
}

#[test]
fn dicom_series_match_simpleitk_sum_and_geometry() {
    let dir = tempfile::tempdir().unwrap();
    let base = fixtures().join("dicom");
    for case in ["ct_shuffled", "oblique", "rescale_int", "signed12"] {
        let r: Value = serde_json::from_str(
            &std::fs::read_to_string(base.join("refs").join(format!("{case}.json"))).unwrap(),
        )
        .unwrap();
        let (j, got) = convert_and_extract(&base.join("series").join(case), dir.path());
        let t = j["voxel_type"].as_str().unwrap().to_string();
        let sum: f64 = decode(&t, &got)
            .iter()
            .map(|v| match v {
                V::I(i) => *i as f64,
                V::F(f) => *f,
            })
            .sum();
        assert_eq!(
            sum,
            r["sum"].as_f64().unwrap(),
            "{case}: voxel sum vs SimpleITK"
        );
        assert_eq!(j["dims"], r["dims"], "{case}");
        close(
            &j["spacing"],
            &r["spacing"],
            1e-6,
            &format!("{case} spacing"),
        );
        close(&j["origin"], &r["origin"], 1e-6, &format!("{case} origin"));
        close(
            &j["direction"],
            &r["direction"],
            1e-6,
            &format!("{case} direction"),
        );
    }
}

#[test]
fn dicom_folder_with_two_series_lists_them_and_series_picks_one() {
    let dir = tempfile::tempdir().unwrap();
    let two = fixtures().join("dicom/series/two_series");
    let out = dir.path().join("x.vbk");
    let o = volbrick(&["convert", s(&two), "-o", s(&out), "-q"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("2 series") && err.contains("first series") && err.contains("second series"),
        "{err}"
    );
    assert!(!out.exists());
    let j: Value = serde_json::from_str(&ok(&["list-series", s(&two), "--json"])).unwrap();
    let list = j.as_array().unwrap();
    assert_eq!(list.len(), 2);
    let first = list
        .iter()
        .find(|s| s["description"] == "first series")
        .unwrap();
    assert_eq!(first["slices"], 4);
    assert_eq!(first["dims"], serde_json::json!([24, 20, 4]));
    ok(&[
        "convert",
        s(&two),
        "--series",
        first["id"].as_str().unwrap(),
        "-o",
        s(&out),
        "-q",
        "--no-fsync",
    ]);
    let i: Value = serde_json::from_str(&ok(&["inspect", s(&out), "--json"])).unwrap();
    assert_eq!(i["dims"], serde_json::json!([24, 20, 4]));
}

#[test]
fn broken_series_fail_with_the_positions_involved() {
    let dir = tempfile::tempdir().unwrap();
    for (case, word) in [
        ("missing_slice", "missing"),
        ("nonuniform", "spacing"),
        ("tilt", "tilt"),
    ] {
        let out = dir.path().join("x.vbk");
        let o = volbrick(&[
            "convert",
            s(&fixtures().join("dicom/series").join(case)),
            "-o",
            s(&out),
            "-q",
        ]);
        assert_eq!(o.status.code(), Some(1), "{case}");
        let err = String::from_utf8_lossy(&o.stderr).to_lowercase();
        assert!(
            err.contains(word) && err.contains("position"),
            "{case}: {err}"
        );
        assert!(!out.exists());
    }
}

#[test]
fn empty_and_unknown_inputs_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.bin");
    std::fs::write(&empty, b"").unwrap();
    let junk = dir.path().join("junk.bin");
    std::fs::write(&junk, b"hello, this is not a volume").unwrap();
    let nodicom = dir.path().join("folder");
    std::fs::create_dir(&nodicom).unwrap();
    std::fs::write(nodicom.join("readme.txt"), b"nothing here").unwrap();
    for (p, msg) in [
        (&empty, "empty"),
        (&junk, "cannot tell the format"),
        (&nodicom, "neither DICOM"),
    ] {
        let out = dir.path().join("o.vbk");
        let o = volbrick(&["convert", s(p), "-o", s(&out), "-q"]);
        assert_eq!(o.status.code(), Some(1), "{p:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(msg), "{p:?}: {err}");
        assert!(!out.exists());
    }
}

#[test]
fn nrrd_and_metaimage_fixtures_match_their_references() {
    let dir = tempfile::tempdir().unwrap();
    for fmt in ["nrrd", "metaimage"] {
        let base = fixtures().join(fmt);
        let r: Value =
            serde_json::from_str(&std::fs::read_to_string(base.join("references.json")).unwrap())
                .unwrap();
        let mut checked = 0;
        for (key, f) in r.as_object().unwrap() {
            // Fixtures that need reader options (time steps) are covered by the crates' own tests.
            if f["options"].as_object().is_some_and(|o| !o.is_empty()) {
                continue;
            }
            let (j, got) = convert_and_extract(&base.join(f["file"].as_str().unwrap()), dir.path());
            let want = std::fs::read(base.join(f["raw"].as_str().unwrap())).unwrap();
            assert!(
                got == want,
                "{fmt} {key}: voxels differ from {}",
                f["reference"]
            );
            assert_eq!(j["voxel_type"], f["voxel_type"], "{key}");
            assert_eq!(j["components"], f["components"], "{key}");
            close(
                &j["spacing"],
                &f["spacing"],
                1e-9,
                &format!("{key} spacing"),
            );
            close(&j["origin"], &f["origin"], 1e-9, &format!("{key} origin"));
            close(
                &j["direction"],
                &f["direction"],
                1e-9,
                &format!("{key} direction"),
            );
            checked += 1;
        }
        assert!(checked >= 30, "{fmt}: only {checked} fixtures");
    }
}

/// `extract` to NRRD/MetaImage writes files the NRRD and MetaImage readers (themselves checked
/// against SimpleITK above) read back with the same voxels and the level's geometry.
#[test]
fn extracted_headers_read_back_with_geometry() {
    let dir = tempfile::tempdir().unwrap();
    let src = fixtures().join("nifti/nib_i16_sform.nii.gz");
    let out = dir.path().join("v.vbk");
    ok(&[
        "convert",
        s(&src),
        "-o",
        s(&out),
        "-q",
        "--no-fsync",
        "--brick-size",
        "16",
    ]);
    let j: Value = serde_json::from_str(&ok(&["inspect", s(&out), "--json"])).unwrap();
    let raw0 = dir.path().join("l0.raw");
    ok(&["extract", s(&out), "-o", s(&raw0)]);
    let want = std::fs::read(&raw0).unwrap();
    for ext in ["nrrd", "nhdr", "mha", "mhd"] {
        let p = dir.path().join(format!("l0.{ext}"));
        if ext == "nhdr" || ext == "mhd" {
            let _ = std::fs::remove_file(dir.path().join("l0.raw"));
        }
        ok(&["extract", s(&out), "-o", s(&p)]);
        let back = dir.path().join(format!("back-{ext}.vbk"));
        ok(&[
            "convert",
            s(&p),
            "-o",
            s(&back),
            "-q",
            "--no-fsync",
            "--brick-size",
            "16",
        ]);
        let b: Value = serde_json::from_str(&ok(&["inspect", s(&back), "--json"])).unwrap();
        for k in ["dims", "voxel_type", "components"] {
            assert_eq!(b[k], j[k], "{ext}: {k}");
        }
        for k in ["spacing", "origin", "direction"] {
            close(&b[k], &j[k], 1e-12, &format!("{ext} {k}"));
        }
        let again = dir.path().join(format!("again-{ext}.raw"));
        ok(&["extract", s(&back), "-o", s(&again)]);
        assert!(
            std::fs::read(&again).unwrap() == want,
            "{ext}: voxels differ"
        );
    }
}

/// The README sample (SimpleITK-written gzip NRRD, oblique, anisotropic).
#[test]
fn readme_sample_converts_with_simpleitk_geometry() {
    let dir = tempfile::tempdir().unwrap();
    let base = fixtures().join("sample");
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(base.join("ct_phantom.json")).unwrap())
            .unwrap();
    let (j, got) = convert_and_extract(&base.join("ct_phantom.nrrd"), dir.path());
    let vals = decode("i16", &got);
    let sum: i128 = vals
        .iter()
        .map(|v| if let V::I(i) = v { *i } else { 0 })
        .sum();
    assert_eq!(sum, r["sum"].as_i64().unwrap() as i128);
    assert_eq!(j["dims"], r["dims"]);
    assert_eq!(
        j["value_range"],
        serde_json::json!([r["min"].as_f64().unwrap(), r["max"].as_f64().unwrap()])
    );
    close(&j["spacing"], &r["spacing"], 1e-12, "spacing");
    close(&j["origin"], &r["origin"], 1e-12, "origin");
    close(&j["direction"], &r["direction"], 1e-12, "direction");
    // Anisotropic 0.7 × 0.7 × 2 mm: the first step keeps z.
    assert_eq!(j["levels"][1]["dims"], serde_json::json!([64, 56, 72]));
}
