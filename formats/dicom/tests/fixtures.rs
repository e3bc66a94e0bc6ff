//! Every fixture in fixtures/dicom against the voxels and geometry SimpleITK (or, where noted in
//! the reference, pydicom) recorded when `fixtures/dicom/make_fixtures.py` made it.
use serde_json::Value;
use std::io::Read;
use std::path::{Path, PathBuf};
use volbrick_dicom::{looks_like_dicom, open, scan, DicomOptions};
use volbrick_source::conformance::{check_geometry, check_source, threads_named_during};
use volbrick_source::{VolumeSource, VoxelType};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

fn cases() -> Vec<Value> {
    let s = std::fs::read_to_string(root().join("dicom/cases.json")).unwrap();
    serde_json::from_str::<Value>(&s)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

fn reference(name: &str) -> (Value, Vec<f64>) {
    let dir = root().join("dicom/refs");
    let j: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap())
            .unwrap();
    let mut gz = flate2::read::GzDecoder::new(
        std::fs::File::open(dir.join(format!("{name}.f64.gz"))).unwrap(),
    );
    let mut bytes = Vec::new();
    gz.read_to_end(&mut bytes).unwrap();
    let vals = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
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
        keep_phi: false,
        ..Default::default()
    }
}

fn to_bytes(vt: VoxelType, vals: &[f64]) -> Vec<u8> {
    let mut out = Vec::with_capacity(vals.len() * vt.size());
    for &v in vals {
        match vt {
            VoxelType::U8 => out.push(v as u8),
            VoxelType::I8 => out.push(v as i8 as u8),
            VoxelType::U16 => out.extend((v as u16).to_le_bytes()),
            VoxelType::I16 => out.extend((v as i16).to_le_bytes()),
            VoxelType::U32 => out.extend((v as u32).to_le_bytes()),
            VoxelType::I32 => out.extend((v as i32).to_le_bytes()),
            VoxelType::F32 => out.extend((v as f32).to_le_bytes()),
            VoxelType::F64 => out.extend(v.to_le_bytes()),
            other => panic!("unexpected type {other}"),
        }
    }
    out
}

#[test]
fn fixtures_match_references() {
    let mut checked = 0;
    for case in cases() {
        if case.get("error").is_some() {
            continue;
        }
        let name = case["name"].as_str().unwrap();
        let input = root().join("dicom").join(case["input"].as_str().unwrap());
        let o = opts(&case);
        let (r, ref_vals) = reference(name);
        let mut src = open(&input, &o).unwrap_or_else(|e| panic!("{name}: {e}"));
        let h = src.header().clone();
        let dims = arr::<3>(&r["dims"]);
        assert_eq!(h.dims.map(|d| d as f64), dims, "{name}: dims");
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
        check_geometry(
            name,
            &h,
            arr::<3>(&r["spacing"]),
            arr::<3>(&r["origin"]),
            arr::<9>(&r["direction"]),
            1e-6,
        );
        if let Some(order) = r.get("sorted_files").and_then(|v| v.as_array()) {
            let ours: Vec<String> = src
                .series()
                .files
                .iter()
                .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
                // A dropped exact duplicate may be either copy.
                .map(|n| match r.get("duplicate").and_then(|d| d.get(&n)) {
                    Some(orig) => orig.as_str().unwrap().to_string(),
                    None => n,
                })
                .collect();
            let theirs: Vec<String> = order
                .iter()
                .map(|v| v.as_str().unwrap().to_string())
                .collect();
            assert_eq!(ours, theirs, "{name}: slice order vs SimpleITK/GDCM");
        }
        let mut all = vec![0u8; h.total_bytes() as usize];
        src.read_slab(0..h.dims[2], &mut all)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let vt = h.voxel_type;
        let ours: Vec<f64> = all
            .chunks_exact(vt.size())
            .map(|c| vt.read_f64_le(c))
            .collect();
        assert_eq!(ours.len(), ref_vals.len(), "{name}: voxel count");
        let tol = case["tolerance"].as_f64().unwrap();
        let mut worst = 0f64;
        for (i, (a, b)) in ours.iter().zip(&ref_vals).enumerate() {
            let d = (a - b).abs();
            let lim = if tol < 1e-3 {
                tol * b.abs().max(1.0)
            } else {
                tol
            };
            assert!(d <= lim, "{name}: voxel {i}: ours {a}, reference {b}");
            worst = worst.max(d);
        }
        // The shared suite, against the reference voxels in our type (exact cases), or against
        // our own whole read (the lossy JPEG case, already checked within tolerance above).
        let expected = if tol == 0.0 {
            to_bytes(vt, &ref_vals)
        } else {
            all.clone()
        };
        if tol == 0.0 {
            assert!(expected == all, "{name}: bytes differ from the reference");
        }
        check_source(name, || Box::new(open(&input, &o).unwrap()), &expected);
        eprintln!(
            "{name}: ok ({} voxels, {vt}, worst diff {worst})",
            ours.len()
        );
        checked += 1;
    }
    assert!(checked >= 20, "only {checked} cases checked");
}

#[test]
fn error_cases_name_the_problem() {
    let mut checked = 0;
    for case in cases() {
        let Some(words) = case.get("error").and_then(|v| v.as_array()) else {
            continue;
        };
        let name = case["name"].as_str().unwrap();
        let input = root().join("dicom").join(case["input"].as_str().unwrap());
        let t = std::time::Instant::now();
        let e = match open(&input, &opts(&case)) {
            Ok(_) => panic!("{name}: opened, but must fail"),
            Err(e) => e.to_string(),
        };
        for w in words {
            let w = w.as_str().unwrap();
            assert!(e.contains(w), "{name}: error `{e}` does not mention `{w}`");
        }
        assert!(t.elapsed().as_secs() < 5, "{name}: too slow");
        eprintln!("{name}: {e}");
        checked += 1;
    }
    assert!(checked >= 5);
}

#[test]
fn scan_lists_both_series_from_headers() {
    let dir = root().join("dicom/series/two_series");
    let mut s = scan(&dir).unwrap();
    s.sort_by_key(|a| std::cmp::Reverse(a.slices));
    assert_eq!(s.len(), 2);
    assert_eq!(s[0].description, "first series");
    assert_eq!(s[0].dims, [24, 20, 4]);
    assert_eq!(s[0].modality, "CT");
    assert_eq!(s[1].description, "second series");
    assert_eq!(s[1].dims, [16, 16, 3]);
    assert_eq!(s[1].files.len(), 3);
    // The listed order is the slice order SimpleITK (GDCM) chose.
    let (r, _) = reference("two_series_b");
    let names: Vec<String> = s[1]
        .files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let want: Vec<String> = r["sorted_files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().into())
        .collect();
    assert_eq!(names, want);
    // Picking by id works.
    let src = open(
        &dir,
        &DicomOptions {
            series: Some(s[1].id.clone()),
            keep_phi: false,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(src.header().dims, [16, 16, 3]);
    // An unknown id lists the series.
    let e = open(
        &dir,
        &DicomOptions {
            series: Some("1.2.3".into()),
            keep_phi: false,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains(&s[0].uid) && e.contains("no series `1.2.3`"),
        "{e}"
    );
}

#[test]
fn duplicates_are_dropped() {
    let dir = root().join("dicom/series/duplicates");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 6);
    let src = open(&dir, &DicomOptions::default()).unwrap();
    assert_eq!(src.header().dims[2], 5);
    let s = scan(&dir).unwrap();
    assert_eq!(s[0].slices, 5);
}

#[test]
fn metadata_has_no_phi_by_default() {
    let dir = root().join("dicom/series/ct_shuffled");
    let src = open(&dir, &DicomOptions::default()).unwrap();
    let md = &src.header().metadata;
    let all: String = md.iter().map(|(k, v)| format!("{k}={v}\n")).collect();
    for secret in [
        "Doe",
        "PID-0012345",
        "19700101",
        "General Hospital",
        "ACC-998877",
        "free text",
        "patient",
    ] {
        assert!(!all.contains(secret), "metadata leaks `{secret}`:\n{all}");
    }
    assert_eq!(md["dicom.modality"], "CT");
    assert_eq!(md["dicom.series_description"], "ct_shuffled");
    assert_eq!(md["dicom.manufacturer"], "volbrick-fixtures");
    assert_eq!(md["dicom.rescale_intercept"], "-1024");
    assert_eq!(md["dicom.window_center"], "40");
    let src = open(
        &dir,
        &DicomOptions {
            series: None,
            keep_phi: true,
            ..Default::default()
        },
    )
    .unwrap();
    let md = &src.header().metadata;
    assert_eq!(md["dicom.patient_name"], "Doe^Jane");
    assert_eq!(md["dicom.patient_id"], "PID-0012345");
    assert_eq!(md["dicom.institution_name"], "General Hospital");
    assert_eq!(md["dicom.accession_number"], "ACC-998877");
}

#[test]
fn monochrome1_is_recorded_not_inverted() {
    let src = open(
        &root().join("dicom/series/rescale_int"),
        &DicomOptions::default(),
    )
    .unwrap();
    assert_eq!(src.header().metadata["dicom.photometric"], "MONOCHROME1");
    // The voxels equal pydicom's (not inverted), checked in fixtures_match_references.
    let (r, _) = reference("rescale_int");
    assert_eq!(r["voxels_from"], "pydicom");
}

fn bad(name: &str) -> PathBuf {
    root().join("bad").join(name)
}

fn open_and_read(p: &Path) -> Result<(), String> {
    let t = std::time::Instant::now();
    let r = (|| {
        let mut s = open(p, &DicomOptions::default())?;
        let h = s.header().clone();
        let mut buf = vec![0u8; h.total_bytes() as usize];
        s.read_slab(0..h.dims[2], &mut buf)
    })();
    assert!(t.elapsed().as_secs() < 5, "{}: too slow", p.display());
    r.map_err(|e| e.to_string())
}

/// The error of reading `fixtures/bad/NAME`, which must fail naming the file.
fn refused(name: &str) -> String {
    let e = open_and_read(&bad(name)).unwrap_err();
    assert!(e.contains(name), "{e}");
    e
}

#[test]
fn bad_inputs_fail_clearly() {
    let e = open_and_read(&bad("dicom-nodicom")).unwrap_err();
    assert!(e.contains("no DICOM image found"), "{e}");
    assert!(scan(&bad("dicom-nodicom")).is_err());
    refused("dicom-truncated.dcm");
    refused("dicom-truncated-header.dcm");
    let e = refused("dicom-absurd-dims.dcm");
    assert!(e.contains("limit"), "{e}");
    let e = refused("dicom-absurd-frames.dcm");
    assert!(e.contains("NumberOfFrames"), "{e}");
    // A non-DICOM file given directly.
    let e = open_and_read(&bad("dicom-nodicom/readme.txt")).unwrap_err();
    assert!(e.contains("not a DICOM"), "{e}");
}

#[test]
fn native_pixels_go_through_the_aligned_reader() {
    let before = volbrick_source::aligned::read_stats();
    let mut src = open(
        &root().join("dicom/series/oblique"),
        &DicomOptions::default(),
    )
    .unwrap();
    let h = src.header().clone();
    let mut buf = vec![0u8; h.total_bytes() as usize];
    src.read_slab(0..h.dims[2], &mut buf).unwrap();
    let after = volbrick_source::aligned::read_stats();
    // One aligned request per slice file at least (other tests may add to the counters).
    assert!(
        after.aligned_requests >= before.aligned_requests + h.dims[2],
        "{before:?} -> {after:?}"
    );
}

#[test]
fn read_slab_decodes_only_the_requested_files() {
    let tmp = tempfile::tempdir().unwrap();
    let src_dir = root().join("dicom/series/ct_shuffled");
    for e in std::fs::read_dir(&src_dir).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, tmp.path().join(p.file_name().unwrap())).unwrap();
    }
    // Files that are not DICOM are skipped.
    std::fs::write(tmp.path().join("notes.txt"), "scan notes\n").unwrap();
    std::fs::write(
        tmp.path().join("DICM-looking-but-short"),
        [0x08u8, 0x00, 0x10],
    )
    .unwrap();
    let mut src = open(tmp.path(), &DicomOptions::default()).unwrap();
    let files = src.series().files.clone();
    assert_eq!(files.len(), 10);
    let sb = src.header().slice_bytes() as usize;
    // Damage the last slice after opening: the first slices still read, the last one fails
    // with an error naming that file.
    let last = files.last().unwrap();
    let len = std::fs::metadata(last).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(last)
        .unwrap()
        .set_len(len - 100)
        .unwrap();
    let mut buf = vec![0u8; 3 * sb];
    src.read_slab(0..3, &mut buf).unwrap();
    let (_, want) = reference("ct_shuffled");
    let ours: Vec<f64> = buf
        .chunks_exact(2)
        .map(|c| i16::from_le_bytes([c[0], c[1]]) as f64)
        .collect();
    assert_eq!(ours, want[..ours.len()]);
    let n = files.len() as u64;
    let mut rest = vec![0u8; (n as usize - 3) * sb];
    let e = src.read_slab(3..n, &mut rest).unwrap_err().to_string();
    assert!(
        e.contains(last.file_name().unwrap().to_str().unwrap()),
        "{e}"
    );
}

#[test]
fn one_uid_with_two_sizes_is_split() {
    let dir = root().join("dicom/series/split_uid");
    let s = scan(&dir).unwrap();
    assert_eq!(s.len(), 2);
    assert_eq!(s[0].uid, s[1].uid);
    assert_eq!(s[0].id, s[0].uid);
    assert_eq!(s[1].id, format!("{}#2", s[1].uid));
    assert_eq!((s[0].dims, s[1].dims), ([24, 20, 3], [16, 16, 2]));
    let src = open(
        &dir,
        &DicomOptions {
            series: Some(s[1].id.clone()),
            keep_phi: false,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(src.header().dims, [16, 16, 2]);
    // The oblique part's direction is not the identity.
    assert!((src.header().direction[0] - 1.0).abs() > 1e-3);
}

#[test]
fn content_detection() {
    assert!(looks_like_dicom(&root().join("dicom/series/ct_shuffled")));
    assert!(looks_like_dicom(&root().join("dicom/pydicom/CT_small.dcm")));
    assert!(looks_like_dicom(
        &root().join("dicom/pydicom/MR_small_nometa.dcm")
    ));
    assert!(looks_like_dicom(&root().join("dicom/series/two_series")));
    assert!(!looks_like_dicom(&bad("dicom-nodicom")));
    assert!(!looks_like_dicom(&bad("dicom-nodicom/readme.txt")));
    assert!(!looks_like_dicom(&root().join("dicom/cases.json")));
}

/// Every file under `dir`, sorted by path.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn series_scanner_in_small_batches_equals_scan_from_full_headers() {
    // `scan` groups and sorts the full parsed headers; the scanner keeps only path, position
    // and a SOPInstanceUID hash per file, fed 3 files at a time. Both must list the same
    // series, parts, split reasons, slice counts and file order.
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(root().join("dicom/series"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    dirs.sort();
    dirs.push(root().join("dicom/series"));
    for dir in dirs {
        let want = scan(&dir).unwrap();
        let mut s = volbrick_dicom::SeriesScanner::default();
        for chunk in files_under(&dir).chunks(3) {
            assert!(s.add(chunk).is_empty(), "{}", dir.display());
        }
        assert_eq!(s.finish(), want, "{}", dir.display());
    }
}

/// Copies fixture `name` into `dir` with the 4-byte length that follows the first occurrence of
/// `header` replaced by `len` (little or big endian as `be` says).
fn patched(dir: &Path, name: &str, header: &[u8], len: u32, be: bool) -> PathBuf {
    let mut b = std::fs::read(root().join("dicom/pydicom").join(name)).unwrap();
    let i = b.windows(header.len()).position(|w| w == header).unwrap() + header.len();
    let l = if be {
        len.to_be_bytes()
    } else {
        len.to_le_bytes()
    };
    b[i..i + 4].copy_from_slice(&l);
    let p = dir.join(name);
    std::fs::write(&p, b).unwrap();
    p
}

/// Regression (found by the dicom_file fuzz target): dicom-object allocated an element's
/// declared length before reading it, so a 9 KiB file declaring 0xC0000000 bytes made it
/// allocate 3.2 GB. Every declared length (top-level elements, pixel data of every byte order,
/// items and fragments of encapsulated pixel data, a deflated data set) is now checked against
/// the bytes left, and the error names the file and the element.
#[test]
fn dicom_huge_element_length_is_refused_naming_the_element() {
    let dir = tempfile::tempdir().unwrap();
    let huge = 0xC000_0000u32;
    let cases = [
        (
            bad("dicom-huge-element-length.dcm"),
            "(0008,0008) ImageType",
        ),
        (
            patched(
                dir.path(),
                "MR_small.dcm",
                b"\xe0\x7f\x10\x00OW\x00\x00",
                huge,
                false,
            ),
            "(7FE0,0010) PixelData",
        ),
        (
            patched(
                dir.path(),
                "MR_small_bigendian.dcm",
                b"\x7f\xe0\x00\x10OW\x00\x00",
                huge,
                true,
            ),
            "(7FE0,0010) PixelData",
        ),
        (
            // the basic offset table item of the encapsulated pixel data
            patched(
                dir.path(),
                "JPGExtended.dcm",
                b"\xe0\x7f\x10\x00OB\x00\x00\xff\xff\xff\xff\xfe\xff\x00\xe0",
                huge,
                false,
            ),
            "(FFFE,E000)",
        ),
        (
            deflated_with_huge_pixel_length(dir.path()),
            "(7FE0,0010) PixelData",
        ),
    ];
    for (p, element) in cases {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let e = open_and_read(&p).unwrap_err();
        assert!(e.contains(&name), "{e}");
        assert!(e.contains(element), "{name}: {e}");
        assert!(e.contains("3221225472"), "{name}: {e}");
    }
}

/// Regression (fuzzing, `dicom_file`, out of memory): an element of another group inside the
/// file meta group, (0082,0002) where (0002,0002) was, ended the length check's walk of the
/// meta group before the transfer syntax, so the check let the file through; dicom-object reads
/// the meta group to its group length, went on, and allocated the 3 GB that an element after
/// the pixel data declares. The walk now reads the meta group as dicom-object does.
#[test]
fn dicom_off_group_meta_element_huge_length_is_refused() {
    let e = refused("fuzz_dicom_meta_off_group_oom.dcm");
    // the header at offset 7374 (12 bytes); 9413 - 7386 bytes are left
    assert!(e.contains("(670A,D80D)"), "{e}");
    assert!(e.contains("3087409421"), "{e}");
    assert!(e.contains("only 2027 bytes"), "{e}");
}

/// The fuzzer's input (pydicom's SC_rgb_rle_2frame.dcm mutated): (0028,0107) LargestImagePixelValue
/// has VR FD and a length of 2. dicom-parser reads 2 / 8 = 0 values, so its next header starts
/// 2 bytes early and reads 0xFFFF0000 as a length, which dicom-object allocated (4 GiB).
#[test]
fn dicom_binary_value_of_partial_length_is_refused() {
    let e = refused("fuzz_dicom_fd_short_value_oom.dcm");
    assert!(e.contains("(0028,0107) LargestImagePixelValue"), "{e}");
    assert!(e.contains("length of 2 bytes"), "{e}");
    assert!(e.contains("8-byte values of its VR FD"), "{e}");
}

/// The fuzzer's input (a JPEG 2000 MR file of the seed corpus mutated): its codestream's SIZ
/// declares 1 376 320 × 64 samples for a 64 × 64 frame, which OpenJPEG allocated (900 MB).
#[test]
fn dicom_j2k_codestream_larger_than_frame_is_refused() {
    refused_for_declared_size(
        "fuzz_dicom_j2k_siz_size_rss.dcm",
        "declares an image of 1376320 × 64 with 1 components",
        "are 64 × 64 × 1",
    );
}

/// Reads `fixtures/bad/NAME`, which must be refused for the `declared` image size of its
/// codestream against the `frame` size, in `PixelData`.
fn refused_for_declared_size(name: &str, declared: &str, frame: &str) {
    let e = refused(name);
    assert!(e.contains("PixelData"), "{e}");
    assert!(e.contains(declared), "{e}");
    assert!(e.contains(frame), "{e}");
}

/// The fuzzer's input (a 100 × 100 RGB JPEG Baseline file of the seed corpus mutated): its SOF0
/// marker declares 49 252 × 1124 × 3 samples, for which jpeg-decoder allocated 178 MB (12.6 GB
/// and 69 s with 65 535 × 65 535 there).
#[test]
fn dicom_jpeg_frame_header_larger_than_frame_is_refused() {
    refused_for_declared_size(
        "fuzz_dicom_jpeg_sof_size_rss.dcm",
        "the JPEG stream declares an image of 49252 × 1124 with 3 components (SOF0: X 49252, Y 1124, Nf 3)",
        "are 100 × 100 × 3",
    );
}

/// The JPEG-LS frame header (SOF55) takes the same check: pydicom's JPEG-LS MR file with its
/// 64 × 64 frame header patched to 4096 × 4096 is refused naming the marker; unpatched it reads.
#[test]
fn dicom_jpeg_ls_frame_header_is_checked_too() {
    let src = root().join("dicom/pydicom/MR_small_jpeg_ls_lossless.dcm");
    open_and_read(&src).unwrap();
    let mut b = std::fs::read(&src).unwrap();
    let i = b.windows(2).position(|w| w == [0xFF, 0xF7]).unwrap();
    // Lf(2) P(1) Y(2) X(2) Nf(1)
    assert_eq!(&b[i + 5..i + 9], &[0, 64, 0, 64]);
    b[i + 5..i + 9].copy_from_slice(&[0x10, 0, 0x10, 0]);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ls_4096.dcm");
    std::fs::write(&p, &b).unwrap();
    let e = open_and_read(&p).unwrap_err();
    assert!(e.contains("ls_4096.dcm"), "{e}");
    assert!(
        e.contains(
            "declares an image of 4096 × 4096 with 1 components (SOF55: X 4096, Y 4096, Nf 1)"
        ),
        "{e}"
    );
}

/// The fuzzer's input (an RGB RLE file of the seed corpus mutated): the RLE header of frame 0
/// declares 1 325 400 067 segments, for which dicom-rs allocated 5.3 GB before indexing past
/// the fragment. The count must be SamplesPerPixel × BitsAllocated / 8; the three RLE files of
/// pydicom still read.
#[test]
fn dicom_rle_segment_count_is_checked_before_decoding() {
    let e = refused("fuzz_dicom_rle_segment_count_oom.dcm");
    assert!(e.contains("PixelData"), "{e}");
    assert!(
        e.contains(
            "the RLE header declares 1325400067 segments; SamplesPerPixel × BitsAllocated / 8 is 3"
        ),
        "{e}"
    );
    for f in [
        "MR_small_RLE.dcm",
        "SC_rgb_rle.dcm",
        "SC_rgb_rle_2frame.dcm",
    ] {
        open_and_read(&root().join("dicom/pydicom").join(f)).unwrap();
    }
}

/// pydicom's image_dfl.dcm (deflated explicit VR little endian) with the PixelData length of
/// its inflated data set set to 0xC0000000, deflated again.
fn deflated_with_huge_pixel_length(dir: &Path) -> PathBuf {
    use std::io::Write;
    let b = std::fs::read(root().join("dicom/pydicom/image_dfl.dcm")).unwrap();
    // The meta group ends where the first non-0002 group would start: walk it.
    let mut p = 132;
    while u16::from_le_bytes([b[p], b[p + 1]]) == 2 {
        let vr = &b[p + 4..p + 6];
        p += if vr == b"OB" || vr == b"UN" {
            12 + u32::from_le_bytes(b[p + 8..p + 12].try_into().unwrap()) as usize
        } else {
            8 + u16::from_le_bytes([b[p + 6], b[p + 7]]) as usize
        };
    }
    let mut ds = Vec::new();
    flate2::read::DeflateDecoder::new(&b[p..])
        .read_to_end(&mut ds)
        .unwrap();
    let i = ds
        .windows(8)
        .position(|w| w == b"\xe0\x7f\x10\x00OB\x00\x00" || w == b"\xe0\x7f\x10\x00OW\x00\x00")
        .unwrap()
        + 8;
    ds[i..i + 4].copy_from_slice(&0xC000_0000u32.to_le_bytes());
    let mut z = flate2::write::DeflateEncoder::new(b[..p].to_vec(), flate2::Compression::fast());
    z.write_all(&ds).unwrap();
    let out = dir.join("image_dfl.dcm");
    std::fs::write(&out, z.finish().unwrap()).unwrap();
    out
}

/// Regression (found by the dicom_file fuzz target; the fuzzer's 2006-byte output): an RLE
/// Lossless segment that decodes to fewer bytes than Rows × Columns made dicom-rs's RLE decoder
/// (dicom-transfer-syntax-registry 0.10.1, rle_lossless.rs:223) index past the decoded segment:
/// a panic. The codec call is guarded: an error naming the file and the frame.
#[test]
fn dicom_rle_decoder_panic_is_an_error() {
    let e = refused("fuzz_dicom_rle_panic.dcm");
    assert!(e.contains("decoding frame 0 of the pixel data"), "{e}");
    assert!(e.contains("1.2.840.10008.1.2.5"), "{e}");
}

/// A JPEG Baseline frame wider than 128 pixels, where jpeg-decoder decodes in parallel: the
/// voxels are libjpeg-turbo's decoding of the same JPEG (`djpeg`) to within the IDCT rounding
/// of two decoders, and neither it nor corrupt copies of it start a thread of jpeg-decoder's
/// own (it runs on rayon here, whose scoped tasks end with the decode).
#[test]
fn jpeg_baseline_decodes_on_rayon_without_leftover_threads() {
    let dir = root().join("dicom/jpeg_baseline");
    let src = dir.join("wide_320x240.dcm");
    let pgm = std::fs::read(dir.join("wide_320x240.pgm")).unwrap();
    let header = b"P5\n320 240\n255\n";
    assert!(pgm.starts_with(header), "djpeg's PGM header");
    let want = &pgm[header.len()..];
    let bytes = std::fs::read(&src).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut failed = 0;
    // jpeg-decoder's own threads (without rayon): one per component, detached, outliving the
    // decode that started them ("worker thread for component N")
    let seen = threads_named_during("worker thread", || {
        for _ in 0..10 {
            let mut s = open(&src, &DicomOptions::default()).unwrap();
            let h = s.header().clone();
            assert_eq!((h.dims, h.voxel_type), ([320, 240, 1], VoxelType::U8));
            let mut got = vec![0u8; h.total_bytes() as usize];
            s.read_slab(0..1, &mut got).unwrap();
            let worst = got
                .iter()
                .zip(want)
                .map(|(&a, &b)| (a as i32 - b as i32).abs())
                .max()
                .unwrap();
            assert!(worst <= 2, "largest difference from djpeg: {worst}");
        }
        // corrupt copies: bytes of the entropy-coded data flipped (an error naming the file,
        // or other voxels)
        for k in 0..24 {
            let mut b = bytes.clone();
            let at = bytes.len() / 3 + k * (bytes.len() / 2) / 24;
            b[at] ^= 0x5a;
            let p = tmp.path().join(format!("flip{k}.dcm"));
            std::fs::write(&p, &b).unwrap();
            if let Err(e) = open_and_read(&p) {
                assert!(e.contains(&format!("flip{k}.dcm")), "{e}");
                failed += 1;
            }
        }
    });
    assert!(failed > 0, "no flip made the decode fail");
    assert_eq!(seen, Vec::<String>::new(), "jpeg-decoder's own threads");
}
