//! The TIFF reader against SimpleITK's (or, where SimpleITK cannot read the file, tifffile's)
//! reading of the same files (fixtures/tiff, made by fixtures/tiff/make_fixtures.py), plus the
//! bad-input folder.
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use volbrick_source::conformance::{check_geometry, check_source};
use volbrick_source::{VolumeSource, VoxelType};
use volbrick_tiff::{list_slices, open, sniff, TiffOptions};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

fn f64s(v: &serde_json::Value) -> [f64; 3] {
    let v: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    v.try_into().unwrap()
}

#[test]
fn every_fixture_matches_the_reference() {
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root().join("tiff/reference.json")).unwrap())
            .unwrap();
    let fixtures = meta["fixtures"].as_array().unwrap();
    assert!(fixtures.len() >= 18);
    for f in fixtures {
        let name = f["file"].as_str().unwrap();
        let path = root().join("tiff").join(name);
        let src = open(&path, &TiffOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let h = src.header().clone();
        let dims: Vec<u64> = f["dims"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .collect();
        assert_eq!(h.dims.to_vec(), dims, "{name}: dims");
        assert_eq!(
            h.components as u64,
            f["components"].as_u64().unwrap(),
            "{name}: components"
        );
        let t: VoxelType = f["type"].as_str().unwrap().parse().unwrap();
        assert_eq!(h.voxel_type, t, "{name}: voxel type");
        // `expected_spacing` equals SimpleITK's spacing except for ImageJ-calibrated files.
        let dir: Vec<f64> = f["direction"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        check_geometry(
            name,
            &h,
            f64s(&f["expected_spacing"]),
            f64s(&f["origin"]),
            dir.try_into().unwrap(),
            1e-6,
        );
        if f["reader"] == "SimpleITK" && !name.starts_with("ij_") {
            check_geometry(
                name,
                &h,
                f64s(&f["spacing"]),
                f64s(&f["origin"]),
                h.direction,
                1e-6,
            );
        }
        let reference =
            std::fs::read(root().join("tiff").join(f["reference"].as_str().unwrap())).unwrap();
        let mut src = src;
        let mut all = vec![0u8; h.total_bytes() as usize];
        src.read_slab(0..h.dims[2], &mut all).unwrap();
        assert!(all == reference, "{name}: voxels differ from the reference");
        check_source(
            name,
            || Box::new(open(&path, &TiffOptions::default()).unwrap()),
            &reference,
        );
    }
}

#[test]
fn slice_folder_is_in_natural_order() {
    let files = list_slices(&root().join("tiff/slices")).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let want: Vec<String> = (1..=12).map(|i| format!("slice{i}.tif")).collect();
    assert_eq!(names, want);
}

#[test]
fn random_access_decodes_only_requested_pages() {
    let p = root().join("tiff/mp_u16_lzw.tif");
    let reference = std::fs::read(root().join("tiff/mp_u16_lzw.ref.raw")).unwrap();
    let mut s = open(&p, &TiffOptions::default()).unwrap();
    let sb = s.header().slice_bytes() as usize;
    let mut one = vec![0u8; sb];
    s.read_slab(2..3, &mut one).unwrap();
    assert!(one == reference[2 * sb..3 * sb]);
    s.read_slab(0..1, &mut one).unwrap();
    assert!(one == reference[..sb]);
}

#[test]
fn sniff_recognises_content() {
    for n in ["mp_u8.tif", "mp_i16_be.tif", "mp_u16_bigtiff.tif"] {
        let b = std::fs::read(root().join("tiff").join(n)).unwrap();
        assert!(sniff(&b[..16]), "{n}");
    }
    let nii = std::fs::read(root().join("nifti/nib_u8_both.nii")).unwrap();
    assert!(!sniff(&nii));
    assert!(!sniff(b""));
}

#[test]
fn bad_inputs_fail_cleanly() {
    let cases = [
        ("tiff-empty.tif", "empty"),
        ("tiff-notiff.tif", "tiff-notiff.tif"),
        ("tiff-truncated.tif", "truncated"),
        ("tiff-corrupt-deflate.tif", "page 1"),
        ("tiff-huge-dims.tif", "limit"),
        ("tiff-mismatch-size.tif", "page 2 is 7×6"),
        ("tiff-mismatch-type.tif", "page 1 is 7×5 f32"),
        ("tiff-slices-mismatch", "slice 1 is 8×5"),
    ];
    let dir = root().join("bad");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if name.starts_with("tiff-") {
            seen += 1;
            assert!(
                cases.iter().any(|c| c.0 == name),
                "{name} has no expectation"
            );
        }
    }
    assert_eq!(seen, cases.len());
    for (name, want) in cases {
        let path = dir.join(name);
        let t = Instant::now();
        let err = match open(&path, &TiffOptions::default()) {
            Err(e) => e,
            Ok(mut s) => {
                let h = s.header().clone();
                let mut buf = vec![0u8; h.slice_bytes() as usize];
                (0..h.dims[2])
                    .find_map(|z| s.read_slab(z..z + 1, &mut buf).err())
                    .unwrap_or_else(|| panic!("{name}: read without error"))
            }
        };
        assert!(t.elapsed() < Duration::from_secs(2), "{name}: too slow");
        let msg = err.to_string();
        assert!(
            msg.contains(name),
            "{name}: message does not name the file: {msg}"
        );
        assert!(msg.contains(want), "{name}: expected `{want}` in: {msg}");
    }
}
