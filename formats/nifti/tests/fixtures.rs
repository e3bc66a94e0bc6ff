//! The NIfTI reader against SimpleITK's reading of the same files (fixtures/nifti, made by
//! fixtures/nifti/make_fixtures.py with nibabel and SimpleITK), plus the bad-input folder.
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use volbrick_nifti::{open, sniff, NiftiOptions};
use volbrick_source::conformance::{check_reference, Reference};
use volbrick_source::{SourceError, VolumeSource, VoxelType};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

fn reference() -> serde_json::Value {
    let p = root().join("nifti/reference.json");
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Converts reference scalars of `from` to little-endian bytes of `to` (exact for the fixtures
/// where this is used: integer-valued results of whole-number scl_slope/scl_inter).
fn convert(bytes: &[u8], from: VoxelType, to: VoxelType) -> Vec<u8> {
    let mut out = Vec::new();
    for c in bytes.chunks_exact(from.size()) {
        let v = from.read_f64_le(c);
        assert_eq!(v.fract(), 0.0, "reference value {v} is not whole");
        match to {
            VoxelType::U8 => out.push(v as u8),
            VoxelType::I8 => out.push(v as i8 as u8),
            VoxelType::U16 => out.extend((v as u16).to_le_bytes()),
            VoxelType::I16 => out.extend((v as i16).to_le_bytes()),
            VoxelType::U32 => out.extend((v as u32).to_le_bytes()),
            VoxelType::I32 => out.extend((v as i32).to_le_bytes()),
            other => panic!("no conversion to {other} needed"),
        }
    }
    out
}

#[test]
fn every_fixture_matches_simpleitk() {
    let meta = reference();
    let fixtures = meta["fixtures"].as_array().unwrap();
    assert!(fixtures.len() >= 20);
    for f in fixtures {
        let name = f["file"].as_str().unwrap();
        let path = root().join("nifti").join(name);
        let sitk_type: VoxelType = f["sitk_type"].as_str().unwrap().parse().unwrap();
        let expected_type: VoxelType = f["expected_type"].as_str().unwrap().parse().unwrap();
        let sitk =
            std::fs::read(root().join("nifti").join(f["reference"].as_str().unwrap())).unwrap();
        // Where whole-number scaling gave an integer type (SimpleITK: f32), the reference values
        // are converted (exactly) to our type.
        let voxels = if sitk_type == expected_type {
            sitk
        } else {
            convert(&sitk, sitk_type, expected_type)
        };
        let reference = Reference {
            dims: f64s(&f["dims"])
                .iter()
                .map(|&v| v as u64)
                .collect::<Vec<_>>()
                .try_into()
                .unwrap(),
            components: f["components"].as_u64().unwrap() as u32,
            voxel_type: expected_type,
            spacing: f64s(&f["spacing"]).try_into().unwrap(),
            origin: f64s(&f["origin"]).try_into().unwrap(),
            direction: f64s(&f["direction"]).try_into().unwrap(),
            tol: 1e-6,
            voxels,
        };
        check_reference(
            name,
            || {
                Box::new(
                    open(&path, &NiftiOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}")),
                )
            },
            &reference,
        );
    }
}

#[test]
fn scaling_is_recorded_and_can_be_switched_off() {
    let p = root().join("nifti/nib_i16_scl_frac.nii.gz");
    let s = open(&p, &NiftiOptions::default()).unwrap();
    let md = &s.header().metadata;
    assert_eq!(md["nifti.scl_slope"], "0.5");
    assert_eq!(md["nifti.scl_inter"], "1.25");
    assert_eq!(md["nifti.stored_type"], "i16");
    assert_eq!(s.header().voxel_type, VoxelType::F32);
    let raw = open(
        &p,
        &NiftiOptions {
            apply_scaling: false,
        },
    )
    .unwrap();
    assert_eq!(raw.header().voxel_type, VoxelType::I16);
    assert_eq!(raw.header().metadata["nifti.scaling"], "not applied");
}

#[test]
fn transform_choice_follows_itk() {
    let pick = |n: &str| {
        open(&root().join("nifti").join(n), &NiftiOptions::default())
            .unwrap()
            .header()
            .metadata["nifti.transform"]
            .clone()
    };
    assert_eq!(pick("nib_u8_both.nii"), "sform");
    assert_eq!(pick("nib_i16_sform.nii.gz"), "sform");
    assert_eq!(pick("nib_f32_qform.nii"), "qform");
    assert_eq!(pick("nib_u16_differ.nii"), "qform");
    assert_eq!(pick("nib_u16_sform_scanner.nii.gz"), "sform");
    assert_eq!(pick("nib_nocodes.nii"), "none");
    assert_eq!(pick("nib_close_codes2.nii"), "sform");
    assert_eq!(pick("nib_far_codes2.nii"), "qform");
    assert_eq!(pick("nib_iso_codes3.nii"), "sform");
}

#[test]
fn pair_opens_from_either_half() {
    let a = open(
        &root().join("nifti/nib_pair_i16.hdr"),
        &NiftiOptions::default(),
    )
    .unwrap();
    let b = open(
        &root().join("nifti/nib_pair_i16.img"),
        &NiftiOptions::default(),
    )
    .unwrap();
    assert_eq!(a.header(), b.header());
    assert!(a.data_path().ends_with("nib_pair_i16.img"));
    let a = open(
        &root().join("nifti/nib_pair_gz.hdr.gz"),
        &NiftiOptions::default(),
    )
    .unwrap();
    let b = open(
        &root().join("nifti/nib_pair_gz.img.gz"),
        &NiftiOptions::default(),
    )
    .unwrap();
    assert_eq!(a.header(), b.header());
    assert!(a.is_compressed());
    assert!(a.data_path().ends_with("nib_pair_gz.img.gz"));
}

#[test]
fn gzip_is_forward_only_and_uncompressed_is_random_access() {
    let p = root().join("nifti/nib_i16_sform.nii.gz");
    let mut s = open(&p, &NiftiOptions::default()).unwrap();
    assert!(s.is_compressed());
    let sb = s.header().slice_bytes() as usize;
    let mut one = vec![0u8; sb];
    assert!(matches!(
        s.read_slab(1..2, &mut one),
        Err(SourceError::OutOfOrder {
            expected: 0,
            got: 1
        })
    ));
    let p = root().join("nifti/nib_u8_both.nii");
    let mut s = open(&p, &NiftiOptions::default()).unwrap();
    assert!(!s.is_compressed());
    s.read_slab(2..3, &mut vec![0u8; s.header().slice_bytes() as usize])
        .unwrap();
    s.read_slab(0..1, &mut vec![0u8; s.header().slice_bytes() as usize])
        .unwrap();
}

#[test]
fn sniff_recognises_content() {
    for n in [
        "nib_u8_both.nii",
        "nib_i16_sform.nii.gz",
        "nib_pair_i16.hdr",
        "sitk_vec3_f32.nii.gz",
    ] {
        let b = std::fs::read(root().join("nifti").join(n)).unwrap();
        assert!(sniff(&b[..b.len().min(4096)]), "{n}");
    }
    assert!(!sniff(b""));
    assert!(!sniff(b"II*\0 not nifti"));
    assert!(!sniff(&[0u8; 400]));
    let raw = std::fs::read(root().join("nifti/nib_pair_i16.img")).unwrap();
    assert!(!sniff(&raw));
}

/// Each bad file fails with an error naming the file and (where one applies) the field, quickly.
#[test]
fn bad_inputs_fail_cleanly() {
    let cases = [
        ("nifti-empty.nii", "empty"),
        ("nifti-truncated-header.nii", "truncated"),
        ("nifti-truncated.nii", "truncated"),
        ("nifti-truncated.nii.gz", "truncated"),
        ("nifti-corrupt.nii.gz", "gzip"),
        ("nifti-huge-dims.nii", "limit"),
        ("nifti-datatype.nii", "`datatype`: code 32"),
        ("nifti-bitpix.nii", "`bitpix`"),
        ("nifti-dim0.nii", "`dim[0]`"),
        ("nifti-voxoffset.nii", "`vox_offset`"),
        ("nifti-negative-dim.nii", "`dim[1]`"),
    ];
    let dir = root().join("bad");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if name.starts_with("nifti-") {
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
        let err = match open(&path, &NiftiOptions::default()) {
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
