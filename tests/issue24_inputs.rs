//! Issue 24, the parser-level defects (D3, D4, D9, D10, D11), each reproduced as the issue
//! describes it through the binary. The bad inputs are made here from fixtures written by
//! real tools (zarr-python's OME-Zarr stores, dcm_qa_nih's Siemens mosaic, the sample NRRD),
//! by mutating a copy.
use crate::common;
use common::{ok, s, sphere, volbrick};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn err(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A copy of `fixtures/zarr/NAME` at `dir/NAME`.
fn zarr_copy(name: &str, dir: &Path) -> PathBuf {
    let to = dir.join(name);
    common::copy_tree(&root().join("fixtures/zarr").join(name), &to);
    to
}

fn edit_json(path: &Path, f: impl FnOnce(&mut Value)) {
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// Every chunk file of a v2 array (`.`-separated keys) or a v3 array (`c/…`).
fn chunk_files(array: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut todo = vec![array.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            if p.is_dir() {
                todo.push(p);
            } else if !name.starts_with('.') && name != "zarr.json" {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Converts `input` (+ `extra`), expecting exit `code`; returns stderr. A panic (exit 101) or
/// a crash fails the test with its message, and a failed run must leave no output.
fn convert_code(input: &Path, dir: &Path, extra: &[&str], code: i32) -> String {
    let out = dir.join("out.vbk");
    let _ = std::fs::remove_file(&out);
    let mut args = vec!["convert", s(input), "-o", s(&out), "--quiet", "--force"];
    args.extend_from_slice(extra);
    let o = volbrick(&args);
    let e = err(&o);
    assert_eq!(o.status.code(), Some(code), "{args:?}: {e}");
    if code != 0 {
        assert!(!out.exists(), "a failed convert left {}", out.display());
    }
    e
}

// ---- D3: metadata fields sized or shaped by the file ------------------------------------------

/// The reproduction: `chunks[0]` (v2) or `chunk_shape[0]` (v3) of 2^63+16. Before, the
/// chunk's byte count wrapped (2^63+16 × 8 × 9 × 2 ≡ 2304 mod 2^64) and a chunk of that wrapped
/// size was copied out of bounds (a panic), or read as garbage.
#[test]
fn d3_huge_chunk_shape_is_refused_naming_the_field_not_a_panic() {
    let t = tempfile::tempdir().unwrap();
    let huge = Value::from((1u64 << 63) + 16);
    let v2 = zarr_copy("v04.ome.zarr", t.path());
    edit_json(&v2.join("0/.zarray"), |m| m["chunks"][0] = huge.clone());
    // every chunk rewritten to the wrapped size, so nothing but the shape check can stop it
    let wrapped = ((1u64 << 63) + 16).wrapping_mul(8 * 9 * 2) as usize;
    assert_eq!(wrapped, 2304);
    for f in chunk_files(&v2.join("0")) {
        std::fs::write(&f, zstd::encode_all(&vec![7u8; wrapped][..], 1).unwrap()).unwrap();
    }
    let e = convert_code(&v2, t.path(), &[], 1);
    assert!(
        e.contains("0/.zarray") && e.contains("`chunks`") && e.contains("limit"),
        "{e}"
    );
    let v3 = zarr_copy("v05.ome.zarr", t.path());
    edit_json(&v3.join("0/zarr.json"), |m| {
        m["chunk_grid"]["configuration"]["chunk_shape"][0] = huge.clone()
    });
    let e = convert_code(&v3, t.path(), &[], 1);
    assert!(
        e.contains("0/zarr.json") && e.contains("chunk_grid.configuration.chunk_shape"),
        "{e}"
    );
}

/// Every other field the reader uses is checked too, naming the file and the field.
#[test]
fn d3_every_metadata_field_is_validated_before_use() {
    let t = tempfile::tempdir().unwrap();
    type Edit = fn(&mut Value);
    let v2: &[(&str, Edit, &[&str])] = &[
        ("shape", |m| m["shape"][1] = Value::from(-3), &["`shape`"]),
        (
            "chunk 0",
            |m| m["chunks"][2] = Value::from(0),
            &["`chunks`"],
        ),
        (
            "chunk rank",
            |m| m["chunks"] = serde_json::json!([5, 8]),
            &["`chunks`"],
        ),
        ("dtype", |m| m["dtype"] = "<c16".into(), &["dtype", "<c16"]),
        (
            "fill range",
            |m| m["fill_value"] = Value::from(70000),
            &["`fill_value`", "range"],
        ),
        (
            "fill kind",
            |m| m["fill_value"] = "zero".into(),
            &["`fill_value`"],
        ),
        (
            "separator",
            |m| m["dimension_separator"] = "-".into(),
            &["`dimension_separator`"],
        ),
        (
            "compressor",
            |m| m["compressor"] = serde_json::json!({"id": "lzma"}),
            &["compressor.id", "lzma"],
        ),
        (
            "filters",
            |m| m["filters"] = serde_json::json!([{"id": "delta"}]),
            &["filters"],
        ),
        (
            "format",
            |m| m["zarr_format"] = Value::from(5),
            &["`zarr_format`"],
        ),
        ("order", |m| m["order"] = "Q".into(), &["`order`"]),
    ];
    for (what, edit, needles) in v2 {
        let d = t.path().join(what.replace(' ', "_"));
        let z = zarr_copy("v04.ome.zarr", &d);
        edit_json(&z.join("0/.zarray"), *edit);
        let e = convert_code(&z, &d, &[], 1);
        assert!(e.contains("0/.zarray"), "{what}: {e}");
        for n in *needles {
            assert!(e.contains(n), "{what}: `{n}` not in {e}");
        }
    }
    let v3: &[(&str, Edit, &[&str])] = &[
        (
            "codec",
            |m| m["codecs"][1] = serde_json::json!({"name": "transpose"}),
            &["codecs[1]", "transpose"],
        ),
        (
            "no bytes",
            |m| m["codecs"] = serde_json::json!([]),
            &["`codecs`"],
        ),
        (
            "endian",
            |m| m["codecs"][0]["configuration"]["endian"] = "middle".into(),
            &["codecs[0].configuration.endian"],
        ),
        (
            "separator",
            |m| m["chunk_key_encoding"]["configuration"]["separator"] = "|".into(),
            &["chunk_key_encoding.configuration.separator"],
        ),
        (
            "fill hex",
            |m| {
                m["data_type"] = "float32".into();
                m["fill_value"] = "0x12".into()
            },
            &["`fill_value`", "hexadecimal"],
        ),
        (
            "grid",
            |m| m["chunk_grid"]["name"] = "rectilinear".into(),
            &["chunk_grid"],
        ),
        (
            "extension",
            |m| m["future"] = serde_json::json!({}),
            &["extension field `future`"],
        ),
    ];
    for (what, edit, needles) in v3 {
        let d = t.path().join(format!("v3_{}", what.replace(' ', "_")));
        let z = zarr_copy("v05.ome.zarr", &d);
        edit_json(&z.join("0/zarr.json"), *edit);
        let e = convert_code(&z, &d, &[], 1);
        assert!(e.contains("0/zarr.json"), "{what}: {e}");
        for n in *needles {
            assert!(e.contains(n), "{what}: `{n}` not in {e}");
        }
    }
}

// ---- D4: decoding stops at the declared size --------------------------------------------------

/// One zstd frame of `n` zeros, compressed from a stream (nothing of size `n` is held).
fn zeros_frame(n: u64) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = zstd::stream::write::Encoder::new(&mut out, 1).unwrap();
    std::io::copy(&mut std::io::Read::take(std::io::repeat(0), n), &mut enc).unwrap();
    enc.finish().unwrap();
    out
}

/// The reproduction: a chunk made of three concatenated zstd frames of 1 GiB of zeros
/// (about 100 KB) made convert peak at 3.16 GB before it said the chunk had the wrong size. One
/// frame (36 KB, inside the bound on a zstd chunk's file size) must be stopped by the decoder,
/// one byte past the chunk's 720 bytes.
#[test]
fn d4_zstd_bomb_chunk_is_stopped_at_the_chunk_size() {
    let t = tempfile::tempdir().unwrap();
    let frame = zeros_frame(1 << 30);
    let mut peak = 0u64;
    for (name, chunk) in [("v04.ome.zarr", "0/0.0.0"), ("v05.ome.zarr", "0/c/0/0/0")] {
        for frames in [1, 3] {
            let d = t.path().join(format!("{name}-{frames}"));
            let z = zarr_copy(name, &d);
            std::fs::write(z.join(chunk), frame.repeat(frames)).unwrap();
            let out = d.join("out.vbk");
            let (code, kib, e) = common::peak_kib(&["convert", s(&z), "-o", s(&out), "--quiet"]);
            assert_eq!(code, 1, "{e}");
            assert!(!out.exists(), "a failed convert left {}", out.display());
            assert!(e.contains(chunk) && e.contains("chunk [0, 0, 0]"), "{e}");
            if frames == 1 {
                assert!(e.contains("decodes to more bytes"), "{e}");
            }
            peak = peak.max(kib as u64 * 1024);
        }
    }
    eprintln!("d4: largest convert RSS {:.1} MB", peak as f64 / 1e6);
    assert!(peak < 300 << 20, "a convert peaked at {peak} bytes");
}

/// A gzipped NIfTI whose stream holds more than the header declares is refused after one byte
/// more, not decoded to its end.
#[test]
fn d4_nifti_gzip_stream_longer_than_declared_is_refused() {
    use std::io::{Read, Write};
    let t = tempfile::tempdir().unwrap();
    let src = root().join("fixtures/nifti/nib_i16_be.nii.gz");
    let mut plain = Vec::new();
    flate2::read::MultiGzDecoder::new(std::fs::File::open(&src).unwrap())
        .read_to_end(&mut plain)
        .unwrap();
    // the fixture converts; with 1 MiB of zeros appended inside the stream it must not
    let bad = t.path().join("long.nii.gz");
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    gz.write_all(&plain).unwrap();
    gz.write_all(&vec![0u8; 1 << 20]).unwrap();
    std::fs::write(&bad, gz.finish().unwrap()).unwrap();
    convert_code(&src, t.path(), &[], 0);
    let e = convert_code(&bad, t.path(), &[], 1);
    assert!(
        e.contains("long.nii.gz") && e.contains("decodes to more than"),
        "{e}"
    );
}

// ---- D9: a store without any chunk ------------------------------------------------------------

/// Level 0 voxels of a container as u16.
fn voxels_u16(vbk: &Path, dir: &Path) -> Vec<u16> {
    let raw = dir.join("l0.raw");
    ok(&["extract", s(vbk), "--level", "0", "-o", s(&raw), "--force"]);
    std::fs::read(&raw)
        .unwrap()
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect()
}

/// The reproduction: a v2 store whose `dimension_separator` does not match its chunk
/// keys found no chunk and converted to an all-fill volume with exit 0. Now it is an error naming
/// the store, the expected keys and the separator; `--allow-empty` converts it (all fill).
#[test]
fn d9_separator_mismatch_finds_no_chunk_and_is_an_error() {
    let t = tempfile::tempdir().unwrap();
    let v2 = zarr_copy("v04.ome.zarr", t.path());
    edit_json(&v2.join("0/.zarray"), |m| {
        m["dimension_separator"] = "/".into()
    });
    let e = convert_code(&v2, t.path(), &[], 1);
    assert!(
        e.contains("v04.ome.zarr: no chunk")
            && e.contains("v04.ome.zarr/0/0/0/0")
            && e.contains("separator `.` exist")
            && e.contains("`dimension_separator`")
            && e.contains("--allow-empty"),
        "{e}"
    );
    // v3 keys `c/0/0/0` read as `c.0.0.0`
    let v3 = zarr_copy("v05.ome.zarr", t.path());
    edit_json(&v3.join("0/zarr.json"), |m| {
        m["chunk_key_encoding"]["configuration"]["separator"] = ".".into()
    });
    let e = convert_code(&v3, t.path(), &[], 1);
    assert!(
        e.contains("v05.ome.zarr/0/c.0.0.0")
            && e.contains("chunk_key_encoding.configuration.separator"),
        "{e}"
    );
    // --allow-empty applies to OME-Zarr only (a usage error elsewhere)
    let nrrd = root().join("fixtures/sample/ct_phantom.nrrd");
    let e = convert_code(&nrrd, t.path(), &["--allow-empty"], 2);
    assert!(e.contains("--allow-empty only applies to OME-Zarr"), "{e}");
    // --allow-empty: all voxels the fill value (0), exit 0
    convert_code(&v2, t.path(), &["--allow-empty"], 0);
    let v = voxels_u16(&t.path().join("out.vbk"), t.path());
    assert_eq!(v.len(), 20 * 17 * 13);
    assert!(v.iter().all(|&x| x == 0));
    // a store with no chunk files at all (and no other separator's either): no hint
    let empty = zarr_copy("v04.ome.zarr", &t.path().join("e"));
    for f in chunk_files(&empty.join("0")) {
        std::fs::remove_file(f).unwrap();
    }
    let e = convert_code(&empty, t.path(), &[], 1);
    assert!(e.contains("no chunk") && !e.contains("exist, but"), "{e}");
    // a few missing chunks still read as the fill value (the spec's rule)
    let some = zarr_copy("v04.ome.zarr", &t.path().join("s"));
    std::fs::remove_file(some.join("0/1.1.1")).unwrap();
    std::fs::remove_file(some.join("0/0.0.0")).unwrap();
    convert_code(&some, t.path(), &[], 0);
    let v = voxels_u16(&t.path().join("out.vbk"), t.path());
    let at = |x: usize, y: usize, z: usize| v[(z * 17 + y) * 20 + x];
    assert_eq!(at(0, 0, 0), 0);
    assert_eq!(at(10, 9, 6), 0);
    // the fixture's formula (x + 31y + 7z²) mod 65536
    assert_eq!(at(19, 16, 12), 19 + 31 * 16 + 7 * 144);
}

// ---- D10: exit codes and messages -------------------------------------------------------------

/// The reproduction: `convert v.nrrd --timestep 0` on a 3D NRRD exited 0.
#[test]
fn d10_timestep_on_a_3d_nrrd_is_a_usage_error() {
    let t = tempfile::tempdir().unwrap();
    let nrrd = root().join("fixtures/sample/ct_phantom.nrrd");
    let e = convert_code(&nrrd, t.path(), &["--timestep", "0"], 2);
    assert!(
        e.contains("ct_phantom.nrrd") && e.contains("--timestep") && e.contains("no time axis"),
        "{e}"
    );
    // a manifest's `timestep` column is the same option: the item fails, saying why
    let d = t.path().join("in");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::copy(&nrrd, d.join("v.nrrd")).unwrap();
    let m = d.join("m.csv");
    std::fs::write(&m, "input,output,timestep\nv.nrrd,x1,0\n").unwrap();
    let out = t.path().join("bout");
    let o = volbrick(&["batch", "--manifest", s(&m), "-o", s(&out), "-q"]);
    assert_eq!(o.status.code(), Some(1), "{}", err(&o));
    let line: Value = serde_json::from_str(
        std::fs::read_to_string(out.join("batch-report.jsonl"))
            .unwrap()
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    assert_eq!(line["status"], "failed");
    assert!(
        line["error"].as_str().unwrap().contains("no time axis"),
        "{line}"
    );
    assert!(!out.join("x1.vbk").exists());
}

/// The reproduction: one non-UTF-8 line made `batch-report` fail whole, naming neither
/// file nor line. Now that line is listed (file:line) and warned about; the others count.
#[test]
fn d10_batch_report_names_a_non_utf8_line_and_reads_the_rest() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("in");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::copy(
        root().join("fixtures/sample/ct_phantom.nrrd"),
        d.join("v.nrrd"),
    )
    .unwrap();
    let out = t.path().join("bout");
    ok(&["batch", s(&d), "-o", s(&out), "-q"]);
    let rp = out.join("batch-report.jsonl");
    let mut bytes = std::fs::read(&rp).unwrap();
    bytes.extend_from_slice(b"{\"input\": \"\xff\xfe\"}\n");
    std::fs::write(&rp, bytes).unwrap();
    let o = volbrick(&["batch-report", s(&out), "--json"]);
    let e = err(&o);
    assert_eq!(o.status.code(), Some(0), "{e}");
    let j: Value = serde_json::from_slice(&o.stdout).unwrap();
    let want = format!("{}:2 (not UTF-8)", rp.display());
    assert_eq!(j["unreadable_lines"], serde_json::json!([want]));
    assert_eq!(j["counts"]["done"], 1);
    assert!(e.contains(&want), "{e}");
}

/// The reproduction: `verify` printed its errors on stdout.
#[test]
fn d10_verify_errors_go_to_stderr() {
    let t = tempfile::tempdir().unwrap();
    let vbk = sphere(t.path(), 16);
    let o = volbrick(&["verify", s(&vbk)]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("OK"));
    let mut b = std::fs::read(&vbk).unwrap();
    b[20] ^= 0x40; // inside the superblock
    let bad = t.path().join("bad.vbk");
    std::fs::write(&bad, b).unwrap();
    let o = volbrick(&["verify", s(&bad)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let e = err(&o);
    assert!(e.contains("bad.vbk") && e.contains("superblock"), "{e}");
    let o = volbrick(&["verify", s(&t.path().join("missing.vbk"))]);
    assert_eq!(o.status.code(), Some(1));
    assert!(o.stdout.is_empty() && err(&o).contains("missing.vbk"));
}

/// A container with `origin`, written through the library (convert refuses such geometry).
fn container_with_origin(path: &Path, origin: [f64; 3]) {
    let mut h = volbrick::source::Header::new([20, 20, 20], volbrick::source::VoxelType::U8, 1);
    h.origin = origin;
    common::container_from_header(path, h);
}

/// The issue's reproduction: a `--origin 1e308` container failed to render with "camera eye
/// equals its look-at point", naming no file. Convert now refuses such an origin naming the
/// field and the flag; a container that has one anyway fails render naming the file and
/// `verify` reports it.
#[test]
fn d10_origin_beyond_float_precision_is_refused_naming_field_and_file() {
    let t = tempfile::tempdir().unwrap();
    let nrrd = root().join("fixtures/sample/ct_phantom.nrrd");
    for o in ["1e308,1e308,1e308", "1e308,0,0", "1e12,0,0"] {
        let e = convert_code(&nrrd, t.path(), &["--origin", o], 1);
        assert!(
            e.contains("ct_phantom.nrrd") && e.contains("`origin`: set by --origin"),
            "{o}: {e}"
        );
    }
    // an ordinary scanner origin still converts
    convert_code(&nrrd, t.path(), &["--origin", "-250.5,120,-1800"], 0);
    let vbk = t.path().join("far.vbk");
    container_with_origin(&vbk, [1e308; 3]);
    let o = volbrick(&["render", s(&vbk), "-o", s(&t.path().join("far.png"))]);
    let e = err(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("far.vbk") && e.contains("origin"), "{e}");
    assert!(!t.path().join("far.png").exists());
    let o = volbrick(&["verify", s(&vbk)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(o.stdout.is_empty());
    let e = err(&o);
    assert!(e.contains("level 0: origin") && e.contains("FAILED"), "{e}");
}

// ---- D11 --------------------------------------------------------------------------------------

/// The reproduction: a Siemens CSA `NumberOfImagesInMosaic` of 36 on a 216² mosaic with
/// AcquisitionMatrix 72×72 converted as 36×36×36 with exit 0 (dcm_qa_nih's mosaic holds 5 tiles
/// of 72×72 in a 3×3 grid).
#[test]
fn d11_mosaic_tiles_smaller_than_the_acquisition_matrix_are_refused() {
    let t = tempfile::tempdir().unwrap();
    let src = root().join("fixtures/dicom/scanner/mosaic/epi_pe_ap-00001.dcm");
    let mut b = std::fs::read(&src).unwrap();
    let name = b"NumberOfImagesInMosaic";
    let at = b.windows(name.len()).position(|w| w == name).unwrap();
    // the first item's value, after the 84-byte element header and the 16-byte item header
    let v = at + 84 + 16;
    assert_eq!(&b[v..v + 2], b"5 ", "the fixture's count");
    b[v..v + 2].copy_from_slice(b"36");
    let bad = t.path().join("mosaic36.dcm");
    std::fs::write(&bad, &b).unwrap();
    let e = convert_code(&bad, t.path(), &[], 1);
    assert!(
        e.contains("mosaic36.dcm")
            && e.contains("NumberOfImagesInMosaic")
            && e.contains("AcquisitionMatrix")
            && e.contains("36×36 tiles"),
        "{e}"
    );
    // the unchanged file converts as 72×72×5
    convert_code(&src, t.path(), &[], 0);
    let j: Value =
        serde_json::from_str(&ok(&["inspect", s(&t.path().join("out.vbk")), "--json"])).unwrap();
    assert_eq!(j["dims"], serde_json::json!([72, 72, 5]));
}

/// The reproduction: `list-series` printed a description's newline as is, so one series
/// took two lines of the table.
#[test]
fn d11_list_series_escapes_control_characters() {
    let t = tempfile::tempdir().unwrap();
    let src = root().join("fixtures/dicom/scanner/mosaic/epi_pe_ap-00001.dcm");
    let mut b = std::fs::read(&src).unwrap();
    // SeriesDescription (0008,103E) in explicit VR little endian: tag, "LO", 2-byte length
    let tag = [0x08u8, 0x00, 0x3E, 0x10, b'L', b'O'];
    let at = b.windows(6).position(|w| w == tag).unwrap();
    let len = u16::from_le_bytes([b[at + 6], b[at + 7]]) as usize;
    assert!(len >= 4);
    b[at + 9] = b'\n';
    b[at + 10] = 0x1b;
    let d = t.path().join("series");
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("a.dcm"), &b).unwrap();
    let text = ok(&["list-series", s(&d)]);
    assert_eq!(text.lines().count(), 2, "a header and one series:\n{text}");
    assert!(text.contains("\\n\\u{1b}"), "{text}");
    assert!(!text.contains('\u{1b}'));
    // JSON keeps the exact string (escaped by JSON itself)
    let j: Value = serde_json::from_str(&ok(&["list-series", s(&d), "--json"])).unwrap();
    assert!(j[0]["description"].as_str().unwrap().contains("\n\u{1b}"));
}

/// The reproduction: TF files with a negative opacity, colours above 1 or unsorted
/// points were accepted. Each is refused naming the file, the point and the field.
#[test]
fn d11_tf_files_with_values_outside_0_1_or_unsorted_points_are_refused() {
    let t = tempfile::tempdir().unwrap();
    let vbk = sphere(t.path(), 16);
    let pv = std::fs::read_to_string(root().join("fixtures/tf/paraview_sphere.json")).unwrap();
    let vp = std::fs::read_to_string(root().join("fixtures/tf/slicer_sphere.vp")).unwrap();
    let render = |name: &str, text: &str| -> String {
        let f = t.path().join(name);
        std::fs::write(&f, text).unwrap();
        let png = t.path().join("tf.png");
        let o = volbrick(&[
            "render",
            s(&vbk),
            "-o",
            s(&png),
            "--tf-file",
            s(&f),
            "--size",
            "32x32",
            "--force",
        ]);
        if o.status.code() == Some(0) {
            return String::new();
        }
        assert_eq!(o.status.code(), Some(1), "{name}: {}", err(&o));
        err(&o)
    };
    assert_eq!(render("ok.json", &pv), "", "the fixture renders");
    assert_eq!(render("ok.vp", &vp), "", "the fixture renders");
    let mut cases: Vec<(&str, String, Vec<&str>)> = Vec::new();
    let mut j: Value = serde_json::from_str(&pv).unwrap();
    j[0]["Points"][5] = Value::from(-0.2); // opacity of point 1
    cases.push((
        "neg.json",
        j.to_string(),
        vec!["`Points` point 1", "opacity -0.2"],
    ));
    let mut j: Value = serde_json::from_str(&pv).unwrap();
    j[0]["RGBPoints"][6] = Value::from(1.5); // green of point 1
    cases.push((
        "bright.json",
        j.to_string(),
        vec!["`RGBPoints` point 1", "green 1.5"],
    ));
    let mut j: Value = serde_json::from_str(&pv).unwrap();
    j[0]["RGBPoints"][8] = Value::from(5); // point 2's value below point 1's
    cases.push((
        "unsorted.json",
        j.to_string(),
        vec!["`RGBPoints` point 2", "sorted"],
    ));
    let lines: Vec<&str> = vp.lines().collect();
    let with_line = |i: usize, l: &str| {
        let mut v = lines.clone();
        v[i] = l;
        v.join("\n")
    };
    cases.push((
        "neg.vp",
        with_line(6, "8 20 0.0 100 -0.02 160 0.4 200 0.8"),
        vec!["line 7", "point 1", "opacity -0.02"],
    ));
    cases.push((
        "bright.vp",
        with_line(8, "12 20 0.3 0.1 0.1 120 0.8 0.6 4 200 1.0 0.95 0.9"),
        vec!["line 9", "point 1", "blue 4"],
    ));
    cases.push((
        "unsorted.vp",
        with_line(6, "8 20 0.0 160 0.02 100 0.4 200 0.8"),
        vec!["line 7", "point 2", "sorted"],
    ));
    for (name, text, needles) in &cases {
        let e = render(name, text);
        assert!(e.contains(name), "{name}: {e}");
        for n in needles {
            assert!(e.contains(n), "{name}: `{n}` not in {e}");
        }
    }
}
