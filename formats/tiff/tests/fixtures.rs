//! The TIFF reader against SimpleITK's (or, where SimpleITK cannot read the file, tifffile's)
//! reading of the same files (fixtures/tiff, made by fixtures/tiff/make_fixtures.py), plus the
//! bad-input folder.
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use volbrick_source::conformance::{check_geometry, check_reference, Reference};
use volbrick_source::VolumeSource;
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
        let num = |k: &str| -> Vec<f64> {
            f[k].as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        let dims: Vec<u64> = num("dims").iter().map(|&v| v as u64).collect();
        // `expected_spacing` equals SimpleITK's spacing except for ImageJ-calibrated files.
        let reference = Reference {
            dims: dims.try_into().unwrap(),
            components: f["components"].as_u64().unwrap() as u32,
            voxel_type: f["type"].as_str().unwrap().parse().unwrap(),
            spacing: f64s(&f["expected_spacing"]),
            origin: f64s(&f["origin"]),
            direction: num("direction").try_into().unwrap(),
            tol: 1e-6,
            voxels: std::fs::read(root().join("tiff").join(f["reference"].as_str().unwrap()))
                .unwrap(),
        };
        let open = || -> Box<dyn VolumeSource> {
            Box::new(open(&path, &TiffOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}")))
        };
        check_reference(name, open, &reference);
        if f["reader"] == "SimpleITK" && !name.starts_with("ij_") {
            let h = open().header().clone();
            check_geometry(
                name,
                &h,
                f64s(&f["spacing"]),
                f64s(&f["origin"]),
                h.direction,
                1e-6,
            );
        }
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

/// Regression (found by the tiff_file fuzz target; the fuzzer's 905-byte output): a later page
/// whose SampleFormat array is empty made the `tiff` crate (0.10.3, decoder/image.rs:153) index
/// out of bounds inside `next_image`, which was not guarded like the first page: a panic. Now an
/// error naming the file and the page.
#[test]
fn tiff_next_page_panic_is_an_error() {
    let path = root().join("bad/fuzz_tiff_next_page_panic.tif");
    let Err(err) = open(&path, &TiffOptions::default()) else {
        panic!("accepted");
    };
    let err = err.to_string();
    assert!(err.contains("fuzz_tiff_next_page_panic.tif"), "{err}");
    assert!(err.contains("page 1: malformed TIFF structure"), "{err}");
}

/// Deflate strips are zlib streams: a flip anywhere in a strip's bytes is an error naming the
/// file and the strip (the Adler-32 trailer, the block structure or the header check catch
/// it), unless it hit bits that do not take part in decoding (then the voxels are the
/// original ones). Strip positions come from the tiff crate's reading of the tags.
#[test]
fn deflate_strip_flips_are_errors() {
    use tiff::decoder::Decoder;
    use tiff::tags::Tag;
    let src = root().join("tiff/mp_i16_deflate.tif");
    let bytes = std::fs::read(&src).unwrap();
    let mut dec = Decoder::new(std::io::Cursor::new(&bytes)).unwrap();
    let mut strips = Vec::new();
    loop {
        let o = dec.get_tag_u64_vec(Tag::StripOffsets).unwrap();
        let c = dec.get_tag_u64_vec(Tag::StripByteCounts).unwrap();
        assert_eq!(dec.get_tag_u32(Tag::Compression).unwrap(), 8);
        strips.extend(o.into_iter().zip(c));
        if !dec.more_images() {
            break;
        }
        dec.next_image().unwrap();
    }
    let read = |p: &Path| -> Result<Vec<u8>, String> {
        let mut s = open(p, &TiffOptions::default()).map_err(|e| e.to_string())?;
        let h = s.header().clone();
        let mut buf = vec![0u8; (h.slice_bytes() * h.dims[2]) as usize];
        s.read_slab(0..h.dims[2], &mut buf)
            .map_err(|e| e.to_string())?;
        Ok(buf)
    };
    let want = read(&src).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let flipped = dir.path().join("flipped.tif");
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = |n: u64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed % n
    };
    let (mut errors, mut same) = (0, 0);
    for t in 0..200 {
        let (off, count) = strips[next(strips.len() as u64) as usize];
        let at = (off + next(count)) as usize;
        let mut b = bytes.clone();
        b[at] ^= 1 << next(8);
        std::fs::write(&flipped, &b).unwrap();
        match read(&flipped) {
            Err(e) => {
                assert!(e.contains("flipped.tif"), "trial {t}: {e}");
                errors += 1;
            }
            Ok(v) => {
                assert!(
                    v == want,
                    "trial {t}: flip at {at} accepted with different voxels"
                );
                same += 1;
            }
        }
    }
    eprintln!("deflate strip flips: 200 trials, {errors} errors, {same} identical voxels");
    assert!(errors >= 150, "{errors} errors");
}
