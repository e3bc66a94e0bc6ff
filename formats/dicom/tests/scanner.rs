//! What scanners really write (fixtures/dicom/scanner, made by make_scanner_fixtures.py):
//! Siemens mosaics against dcm2niix, JPEG-LS against the uncompressed originals, gantry tilt
//! resampled against dcm2niix's tilt correction, PALETTE COLOR against pydicom's
//! `apply_color_lut`.
use serde_json::Value;
use std::io::Read;
use std::path::{Path, PathBuf};
use volbrick_dicom::{open, scan, DicomOptions};
use volbrick_source::conformance::{check_geometry, check_source};
use volbrick_source::VolumeSource;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/dicom/scanner")
}

fn cases() -> Vec<Value> {
    let s = std::fs::read_to_string(root().join("cases.json")).unwrap();
    serde_json::from_str::<Value>(&s)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

/// The reference JSON and its voxels as f64.
fn reference(name: &str) -> (Value, Vec<f64>) {
    let dir = root().join("refs");
    let j: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap())
            .unwrap();
    let mut gz = flate2::read::GzDecoder::new(
        std::fs::File::open(dir.join(format!("{name}.bin.gz"))).unwrap(),
    );
    let mut b = Vec::new();
    gz.read_to_end(&mut b).unwrap();
    let vals = volbrick_source::conformance::dtype_values(name, j["dtype"].as_str().unwrap(), &b);
    (j, vals)
}

fn arr<const N: usize>(v: &Value) -> [f64; N] {
    let a = v.as_array().unwrap();
    assert_eq!(a.len(), N);
    std::array::from_fn(|i| a[i].as_f64().unwrap())
}

fn opts(case: &Value) -> DicomOptions {
    DicomOptions {
        series: case["series"].as_str().map(String::from),
        resample_tilt: case["resample_tilt"].as_bool().unwrap_or(false),
        ..Default::default()
    }
}

#[test]
fn scanner_fixtures_match_references() {
    let mut checked = 0;
    for case in cases() {
        if case.get("error").is_some() {
            continue;
        }
        let name = case["name"].as_str().unwrap();
        let input = root().join(case["input"].as_str().unwrap());
        let o = opts(&case);
        let (r, ref_vals) = reference(name);
        let mut src = open(&input, &o).unwrap_or_else(|e| panic!("{name}: {e}"));
        let h = src.header().clone();
        assert_eq!(
            h.dims.map(|d| d as f64),
            arr::<3>(&r["dims"]),
            "{name}: dims"
        );
        assert_eq!(
            h.components as u64,
            r["components"].as_u64().unwrap(),
            "{name}: components"
        );
        assert_eq!(
            h.voxel_type.name(),
            case["type"].as_str().unwrap(),
            "{name}: voxel type"
        );
        let gtol = r["geometry_tolerance"].as_f64().unwrap_or(1e-4);
        check_geometry(
            name,
            &h,
            arr::<3>(&r["spacing"]),
            arr::<3>(&r["origin"]),
            arr::<9>(&r["direction"]),
            gtol,
        );
        let mut all = vec![0u8; h.total_bytes() as usize];
        src.read_slab(0..h.dims[2], &mut all)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let vt = h.voxel_type;
        let ours: Vec<f64> = all
            .chunks_exact(vt.size())
            .map(|c| vt.read_f64_le(c))
            .collect();
        assert_eq!(ours.len(), ref_vals.len(), "{name}: voxel count");
        let tol = r["tolerance"].as_f64().unwrap();
        // Voxels the reference leaves out (outside the field of a resampled tilt) are NaN there.
        let mut worst = 0f64;
        let mut compared = 0usize;
        for (i, (a, b)) in ours.iter().zip(&ref_vals).enumerate() {
            if b.is_nan() {
                continue;
            }
            let d = (a - b).abs();
            assert!(
                d <= tol,
                "{name}: voxel {i}: ours {a}, reference {b} (tolerance {tol})"
            );
            worst = worst.max(d);
            compared += 1;
        }
        assert!(compared * 2 > ours.len(), "{name}: too few voxels compared");
        check_source(name, || Box::new(open(&input, &o).unwrap()), &all);
        eprintln!(
            "{name}: ok ({compared} of {} voxels, {vt}, worst diff {worst}; reference: {})",
            ours.len(),
            r["source"]
        );
        checked += 1;
    }
    assert!(checked >= 4, "only {checked} cases checked");
}

#[test]
fn scanner_error_cases_name_the_problem() {
    let mut checked = 0;
    for case in cases() {
        let Some(words) = case.get("error").and_then(|v| v.as_array()) else {
            continue;
        };
        let name = case["name"].as_str().unwrap();
        let input = root().join(case["input"].as_str().unwrap());
        let e = match open(&input, &opts(&case)) {
            Ok(_) => panic!("{name}: opened, but must fail"),
            Err(e) => e.to_string(),
        };
        for w in words {
            let w = w.as_str().unwrap();
            assert!(e.contains(w), "{name}: error `{e}` does not mention `{w}`");
        }
        eprintln!("{name}: {e}");
        checked += 1;
    }
    assert!(checked >= 2);
}

#[test]
fn mosaic_volumes_are_listed_one_per_file() {
    let s = scan(&root().join("mosaic")).unwrap();
    assert_eq!(s.len(), 2);
    for (k, v) in s.iter().enumerate() {
        assert_eq!(v.dims, [72, 72, 5], "volume {k}");
        assert_eq!(v.files.len(), 1, "one file of five tiles");
        let why = v.split_reason.as_deref().unwrap();
        assert!(why.contains(&format!("volume {} of 2", k + 1)), "{why}");
    }
    // batch's scanner groups the same way.
    let files: Vec<PathBuf> = std::fs::read_dir(root().join("mosaic"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    let (b, errors) = volbrick_dicom::scan_files(&files);
    assert!(errors.is_empty());
    assert_eq!(
        b.iter().map(|i| (&i.id, i.dims)).collect::<Vec<_>>(),
        s.iter().map(|i| (&i.id, i.dims)).collect::<Vec<_>>()
    );
}
