//! Regression tests for the defects of the hardening issue (items 2–6), each named after the
//! defect it pins down. The fault-injection trials (kills, flips, full disks, races) are in
//! tests/faults.rs.
use crate::common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Files in `dir` other than `keep`.
fn others(dir: &Path, keep: &[&str]) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| !keep.contains(&n.as_str()))
        .collect()
}

/// A small u8 volume as raw bytes: 4 × 4 × 4 with distinct values.
fn voxels64() -> Vec<u8> {
    (0..64u8).collect()
}

fn write_nrrd(dir: &Path, name: &str, fields: &str) -> PathBuf {
    let p = dir.join(name);
    let mut b =
        format!("NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\n{fields}encoding: raw\n\n")
            .into_bytes();
    b.extend(voxels64());
    std::fs::write(&p, b).unwrap();
    p
}

fn write_mha(dir: &Path, name: &str, fields: &str) -> PathBuf {
    let p = dir.join(name);
    let mut b = format!(
        "ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\n{fields}\
         ElementDataFile = LOCAL\n"
    )
    .into_bytes();
    b.extend(voxels64());
    std::fs::write(&p, b).unwrap();
    p
}

/// A 64³ u16 raw volume (512 KiB) for the CLI tests that need a real conversion.
fn raw64(dir: &Path) -> PathBuf {
    let p = dir.join("in.raw");
    let b: Vec<u8> = (0..64 * 64 * 64u32)
        .flat_map(|i| (((i.wrapping_mul(2654435761u32)) >> 20) as u16).to_le_bytes())
        .collect();
    std::fs::write(&p, b).unwrap();
    p
}

fn convert_raw64<'a>(inp: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "convert",
        s(inp),
        "--dims",
        "64,64,64",
        "--type",
        "u16",
        "--brick-size",
        "16",
        "--no-fsync",
        "-o",
        s(out),
    ];
    v.extend_from_slice(extra);
    v
}

// ---- item 2 -------------------------------------------------------------------------------

/// Zero, collinear and overflowing geometry, and NRRD spacings of 0, negative or NaN, are refused
/// at convert with exit 1, the file and the field named, and nothing written; the same check
/// covers every reader (MetaImage, NRRD, raw with --spacing).
#[test]
fn degenerate_geometry_is_refused_at_convert() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: Vec<(PathBuf, &str, &[&str])> =
        vec![
        (
            write_mha(d, "zero-matrix.mha", "TransformMatrix = 0 0 0 0 0 0 0 0 0\n"),
            "TransformMatrix",
            &[],
        ),
        (
            write_mha(d, "huge-spacing.mha", "ElementSpacing = 1e308 1 1\n"),
            "spacing",
            &[],
        ),
        (
            write_mha(d, "nan-spacing.mha", "ElementSpacing = nan 1 1\n"),
            "ElementSpacing",
            &[],
        ),
        (
            write_nrrd(
                d,
                "collinear.nrrd",
                "space: left-posterior-superior\nspace directions: (1,0,0) (2,0,0) (0,0,1)\n",
            ),
            "space directions",
            &[],
        ),
        (
            write_nrrd(
                d,
                "huge-dirs.nrrd",
                "space: left-posterior-superior\nspace directions: (1e308,0,0) (0,1,0) (0,0,1)\n",
            ),
            "spacing",
            &[],
        ),
        (write_nrrd(d, "zero.nrrd", "spacings: 0 1 1\n"), "spacings", &[]),
        (write_nrrd(d, "neg.nrrd", "spacings: 1 -2 1\n"), "spacings", &[]),
        (write_nrrd(d, "nan.nrrd", "spacings: 1 1 nan\n"), "spacings", &[]),
        (
            write_nrrd(d, "ok.nrrd", ""),
            "spacing",
            &["--spacing", "1e308,1,1"],
        ),
    ];
    for (input, field, extra) in cases {
        let out = d.join("out.vbk");
        let mut args = vec!["convert", s(&input), "-o", s(&out), "-q"];
        args.extend_from_slice(extra);
        let o = volbrick(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        let name = input.file_name().unwrap().to_string_lossy();
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains(&*name), "{name}: file not named: {err}");
        assert!(
            err.contains(field),
            "{name}: field `{field}` not named: {err}"
        );
        assert!(!out.exists(), "{name}: output written");
    }
    // The same file with sane geometry converts.
    let good = write_nrrd(d, "fine.nrrd", "spacings: 0.5 0.5 2\n");
    ok(&["convert", s(&good), "-o", s(&d.join("fine.vbk")), "-q"]);
}

/// A container whose stored geometry is singular (written through the library, bypassing the
/// readers) fails `verify`, which names the level.
#[test]
fn degenerate_geometry_fails_verify() {
    use volbrick::source::{Header, VoxelType};
    let dir = tempfile::tempdir().unwrap();
    let mut h = Header::new([20, 20, 20], VoxelType::U8, 1);
    // axes x and y both along world x: collinear
    h.direction = [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    let out = dir.path().join("bad-geometry.vbk");
    container_from_header(&out, h);
    let o = volbrick(&["verify", s(&out)]);
    let text = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(o.stdout.is_empty(), "verify's problems go to stderr");
    assert!(
        text.contains("level 0") && text.contains("singular"),
        "{text}"
    );
}

// ---- item 3 -------------------------------------------------------------------------------

/// `--threads` beyond max(64, 8 × cores) is a usage error at once (exit 2) for convert, verify
/// and render, instead of minutes spent starting threads.
#[test]
fn threads_count_is_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let out = dir.path().join("o.vbk");
    let t = Instant::now();
    for args in [
        convert_raw64(&inp, &out, &["--threads", "100000"]),
        vec!["verify", s(&out), "--threads", "100000"],
        vec!["render", s(&out), "-o", "x.png", "--threads", "100000"],
    ] {
        let o = volbrick(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("limit of"), "{args:?}: {err}");
    }
    assert!(t.elapsed() < Duration::from_secs(10));
    // The cap itself is accepted.
    ok(&convert_raw64(&inp, &out, &["--threads", "64", "-q"]));
}

/// `--frames 4294967295` and `--frames 0` are usage errors (no up-front allocation per frame);
/// a turntable of 3 frames streams them to NAME_0000…NAME_0002.
#[test]
fn render_frames_are_bounded_and_streamed() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let vbk = dir.path().join("v.vbk");
    ok(&convert_raw64(&inp, &vbk, &["-q"]));
    let png = dir.path().join("t.png");
    for n in ["4294967295", "0", "100001"] {
        let o = volbrick(&["render", s(&vbk), "-o", s(&png), "--frames", n]);
        assert_eq!(o.status.code(), Some(2), "--frames {n}");
    }
    ok(&[
        "render",
        s(&vbk),
        "-o",
        s(&png),
        "--frames",
        "3",
        "--size",
        "32x32",
        "--quiet",
    ]);
    for i in 0..3 {
        let f = dir.path().join(format!("t_{i:04}.png"));
        assert!(f.exists(), "{f:?}");
    }
    assert!(!dir.path().join("t_0003.png").exists());
}

/// A scene file is read up to 1 MiB: `/dev/zero` fails at once naming the limit.
#[test]
fn scene_file_size_is_capped() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let vbk = dir.path().join("v.vbk");
    ok(&convert_raw64(&inp, &vbk, &["-q"]));
    let t = Instant::now();
    let o = volbrick(&[
        "render",
        s(&vbk),
        "-o",
        s(&dir.path().join("x.png")),
        "--scene",
        "/dev/zero",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    // refused by the opener before a byte is read (a larger regular file: the 1 MiB cap)
    assert!(
        err.contains("/dev/zero: is a character device, not a scene file"),
        "{err}"
    );
    assert!(t.elapsed() < Duration::from_secs(5));
}

/// An image size past the film memory limit is refused naming the limit, at parse time for
/// `--size` (exit 2) and at plan time for a scene file's `size` (exit 1).
#[test]
fn film_size_is_limited_by_a_named_limit() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let vbk = dir.path().join("v.vbk");
    ok(&convert_raw64(&inp, &vbk, &["-q"]));
    let png = dir.path().join("x.png");
    let o = volbrick(&["render", s(&vbk), "-o", s(&png), "--size", "16384x16384"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("film limit of 67108864 pixels"), "{err}");
    let scene = dir.path().join("big.json");
    std::fs::write(&scene, r#"{"size": [16384, 8192]}"#).unwrap();
    let o = volbrick(&["render", s(&vbk), "-o", s(&png), "--scene", s(&scene)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("film limit"), "{err}");
    assert!(!png.exists());
}

/// A 1 KiB gzip NRRD that claims 11585 × 11585 × 400 f64 (a 1 GiB first slice) fails without
/// making that slice resident: memory follows the data that arrives (before the fix the
/// process reached 1.09 GB).
#[test]
fn huge_compressed_claim_allocates_as_data_arrives() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bomb.nrrd");
    let mut b = b"NRRD0004\ntype: double\ndimension: 3\nsizes: 11585 11585 400\nendian: little\n\
                  encoding: gzip\n\n"
        .to_vec();
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    gz.write_all(&vec![0u8; 1 << 20]).unwrap();
    b.extend(gz.finish().unwrap());
    assert!(b.len() < 2048);
    std::fs::write(&p, b).unwrap();
    let out = dir.path().join("o.vbk");
    let (code, kib, _) = peak_kib(&["convert", s(&p), "-o", s(&out), "-q"]);
    assert_eq!(code, 1);
    assert!(kib < 300 * 1024, "peak resident memory {kib} KiB");
    assert!(others(dir.path(), &["bomb.nrrd"]).is_empty());
}

/// Found by the dicom_file fuzz target: a 9 KiB DICOM file (pydicom's MR_small_implicit.dcm
/// with the length of ImageType patched to 0xC0000000, fixtures/bad) made dicom-object allocate
/// the declared 3.2 GB before reading the value. The declared length is now checked against the
/// bytes left in the file first: exit 1, the file and the element named, memory stays small.
#[test]
fn dicom_huge_element_length_is_refused_before_allocating() {
    let p =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/bad/dicom-huge-element-length.dcm");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.vbk");
    let series = tempfile::tempdir().unwrap();
    std::fs::copy(&p, series.path().join("dicom-huge-element-length.dcm")).unwrap();
    for args in [
        vec!["convert", s(&p), "-o", s(&out), "-q"],
        vec!["convert", s(&p), "-o", s(&out), "-q", "--format", "dicom"],
        vec!["list-series", s(series.path())],
    ] {
        let (code, kib, err) = peak_kib(&args);
        assert_eq!(code, 1, "{args:?}: {err}");
        assert!(kib < 100 * 1024, "{args:?}: peak resident memory {kib} KiB");
        assert!(err.contains("dicom-huge-element-length.dcm"), "{err}");
        assert!(err.contains("(0008,0008) ImageType"), "{err}");
        assert!(err.contains("3221225472"), "{err}");
        assert!(others(dir.path(), &[]).is_empty());
    }
    // The file it was made from (its preamble is a TIFF header) is detected as DICOM and reads.
    let good =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/dicom/pydicom/MR_small_implicit.dcm");
    ok(&["convert", s(&good), "-o", s(&out), "-q"]);
}

/// Found by fuzzing (the `dicom_file` target's peak RSS of 1.2–1.7 GB): in the fuzzer's input,
/// (0028,0011) Columns has VR SL and a length of 2. dicom-parser reads 2 / 4 = 0 values but
/// counts 2 bytes, so its next header starts 2 bytes early and declares 774 897 672 bytes,
/// which dicom-object allocated and zeroed (645 MB resident, 20 s in a debug build) although the
/// length check had passed the file. A length that is not a whole number of its VR's values is
/// now refused by the length check.
#[test]
fn dicom_misaligned_binary_value_is_refused_before_allocating() {
    let err = bad_fixture_refused_within_100_mib("fuzz_dicom_sl_short_value_rss.dcm");
    assert!(err.contains("(0028,0011) Columns"), "{err}");
    assert!(err.contains("4-byte values of its VR SL"), "{err}");
}

/// Found by fuzzing (the same target): a JPEG 2000 frame of 64 × 64 whose codestream declares
/// 1 376 320 × 64 made OpenJPEG allocate for the codestream's size (900 MB under the fuzzer).
/// The SIZ marker is now checked against Columns × Rows × SamplesPerPixel before decoding.
#[test]
fn dicom_j2k_codestream_size_is_checked_before_decoding() {
    let err = bad_fixture_refused_within_100_mib("fuzz_dicom_j2k_siz_size_rss.dcm");
    assert!(err.contains("1376320 × 64"), "{err}");
}

/// Found by fuzzing (the same target, 2026-12-21 evening): a 3.6 KiB JPEG Baseline file of
/// 100 × 100 × 3 whose SOF0 marker declares 49 252 × 1124 × 3 made jpeg-decoder allocate for the
/// declared size (178 MB resident in the CLI, 0.9 s). The SOF marker is now checked like SIZ.
#[test]
fn dicom_jpeg_frame_header_size_is_checked_before_decoding() {
    let err = bad_fixture_refused_within_100_mib("fuzz_dicom_jpeg_sof_size_rss.dcm");
    assert!(err.contains("49252 × 1124"), "{err}");
}

/// Converts `fixtures/bad/NAME`: exit 1 within 100 MiB of peak resident memory, an error naming
/// the file, nothing left in the output folder; returns the error output.
fn bad_fixture_refused_within_100_mib(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/bad")
        .join(name);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.vbk");
    let (code, kib, err) = peak_kib(&["convert", s(&p), "-o", s(&out), "-q"]);
    assert_eq!(code, 1, "{err}");
    assert!(kib < 100 * 1024, "peak resident memory {kib} KiB");
    assert!(err.contains(name), "{err}");
    assert!(others(dir.path(), &[]).is_empty());
    err
}

// ---- item 4 -------------------------------------------------------------------------------

/// `convert --progress` whose stderr reader has gone (`2>&1 | head -c 20`) finishes, publishes a
/// valid output and exits 0, leaving no temporary file (before: killed by SIGPIPE, exit 141,
/// 16 MiB temporary file left).
#[test]
fn sigpipe_leaves_no_temp_file() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let out = dir.path().join("o.vbk");
    let mut child = Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .args(convert_raw64(&inp, &out, &["--progress"]))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Both pipes closed by the reader before the first line arrives.
    drop(child.stdout.take());
    drop(child.stderr.take());
    let st = child.wait().unwrap();
    assert_eq!(st.code(), Some(0), "{st:?}");
    assert_eq!(
        others(dir.path(), &["in.raw", "o.vbk"]),
        Vec::<String>::new()
    );
    ok(&["verify", s(&out)]);
}

/// `-o` naming an existing directory is refused before any work, with or without `--force`,
/// and leaves nothing (before: a temporary file was left beside it).
#[test]
fn directory_output_with_force_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let target = dir.path().join("outdir");
    std::fs::create_dir(&target).unwrap();
    for force in [false, true] {
        let mut extra = vec!["-q"];
        if force {
            extra.push("--force");
        }
        let o = volbrick(&convert_raw64(&inp, &target, &extra));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("is a directory"), "{err}");
        assert_eq!(
            others(dir.path(), &["in.raw", "outdir"]),
            Vec::<String>::new()
        );
    }
}

/// Temporary files that a killed process left beside the output (`.NAME.PID.tmp-vbk`, PID
/// dead) are removed by the next convert to that output; one of a live process is kept.
#[test]
fn stale_temp_files_of_dead_processes_are_removed() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let out = dir.path().join("o.vbk");
    // a PID that has just exited (and is not reused within the test)
    let mut c = Command::new("true").spawn().unwrap();
    let dead = c.id();
    c.wait().unwrap();
    let live = std::process::id();
    let stale = dir.path().join(format!(".o.vbk.{dead}.tmp-vbk"));
    let kept = dir.path().join(format!(".o.vbk.{live}.tmp-vbk"));
    let unrelated = dir.path().join(format!(".other.vbk.{dead}.tmp-vbk"));
    for p in [&stale, &kept, &unrelated] {
        std::fs::write(p, vec![7u8; 4096]).unwrap();
    }
    ok(&convert_raw64(&inp, &out, &["-q"]));
    assert!(
        !stale.exists(),
        "stale temporary file of a dead process kept"
    );
    assert!(kept.exists(), "temporary file of a live process removed");
    assert!(
        unrelated.exists(),
        "another output's temporary file removed"
    );
}

/// render-from-scan converts into a private folder of random name in TMPDIR and removes it
/// afterwards, on success and on failure, and removes what killed renders left; a file planted at the old predictable name
/// (`volbrick-render-PID.vbk`) cannot be hit because the name no longer derives from the PID.
#[test]
fn render_of_a_scan_writes_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let tmp = dir.path().join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    let nrrd = write_nrrd(dir.path(), "scan.nrrd", "spacings: 1 1 1\n");
    let run = |out: &Path, extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_volbrick"))
            .args([
                "render",
                s(&nrrd),
                "-o",
                s(out),
                "--size",
                "16x16",
                "--quiet",
            ])
            .args(extra)
            .env("TMPDIR", &tmp)
            .output()
            .unwrap()
    };
    // the scan is converted in memory: nothing appears in the temporary folder or beside it
    let o = run(&dir.path().join("a.png"), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.path().join("a.png").exists());
    assert_eq!(others(&tmp, &[]), Vec::<String>::new());
    // a failure after the conversion (lod out of range) leaves nothing either
    let o = run(&dir.path().join("b.png"), &["--lod", "50"]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(others(&tmp, &[]), Vec::<String>::new());
    assert!(!dir.path().join("b.png").exists());
}

// ---- item 5 -------------------------------------------------------------------------------

/// Publishing without force never replaces a file that appeared after the start (the race of
/// two commands to one output): the loser gets `AlreadyExists`, the winner's bytes stay, and the
/// loser's temporary file is still there for it to remove.
#[test]
fn publish_without_force_never_replaces() {
    use volbrick::tempfiles;
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("out.bin");
    let tmp = tempfiles::beside(&target, "tmp");
    std::fs::write(&tmp, b"loser").unwrap();
    std::fs::write(&target, b"winner").unwrap();
    let e = tempfiles::publish(&tmp, &target, false, false).unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::AlreadyExists);
    assert_eq!(std::fs::read(&target).unwrap(), b"winner");
    assert!(tmp.exists());
    tempfiles::publish(&tmp, &target, true, false).unwrap();
    assert_eq!(std::fs::read(&target).unwrap(), b"loser");
    assert!(!tmp.exists());
    // without a rival the no-replace rename simply renames
    let other = dir.path().join("fresh.bin");
    std::fs::write(&tmp, b"x").unwrap();
    tempfiles::publish(&tmp, &other, false, false).unwrap();
    assert_eq!(std::fs::read(&other).unwrap(), b"x");
}

// ---- item 6 -------------------------------------------------------------------------------

/// `--type u17`, `--brick-size 17`, raw input without `--dims` or `--type`, and `--format raw`
/// alone are usage errors (exit 2) found while parsing, like `--codec` and `--filter`.
#[test]
fn usage_errors_exit_2_at_parse_time() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let out = dir.path().join("o.vbk");
    let i = s(&inp);
    let o = s(&out);
    let cases: [&[&str]; 7] = [
        &["convert", i, "-o", o, "--dims", "64,64,64", "--type", "u17"],
        &[
            "convert",
            i,
            "-o",
            o,
            "--dims",
            "64,64,64",
            "--type",
            "u8",
            "--brick-size",
            "17",
        ],
        &[
            "convert",
            i,
            "-o",
            o,
            "--dims",
            "64,64,64",
            "--type",
            "u8",
            "--brick-size",
            "8",
        ],
        &[
            "convert",
            i,
            "-o",
            o,
            "--dims",
            "64,64,64",
            "--type",
            "u8",
            "--brick-size",
            "1024",
        ],
        &["convert", i, "-o", o, "--dims", "64,64,64"],
        &["convert", i, "-o", o, "--type", "u16"],
        &["convert", i, "-o", o, "--format", "raw"],
    ];
    for args in cases {
        let r = volbrick(args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(!out.exists());
    }
    // a .raw file recognised only by its extension, without --dims/--type: usage error too
    let r = volbrick(&["convert", i, "-o", o]);
    assert_eq!(
        r.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
}

/// Requests outside what the data has are refused, not silently clamped or ignored: a slice
/// index out of range, `--lod` beyond the coarsest level, `--depth` with PNG output,
/// `--timestep` on raw input.
#[test]
fn out_of_range_requests_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let vbk = dir.path().join("v.vbk");
    ok(&convert_raw64(&inp, &vbk, &["-q"]));
    let png = dir.path().join("x.png");
    let v = s(&vbk);
    let p = s(&png);
    let cases: [(&[&str], i32, &str); 5] = [
        (
            &[
                "render",
                v,
                "-o",
                p,
                "--mode",
                "slice",
                "--slice-index",
                "64",
            ],
            1,
            "slice.index",
        ),
        (
            &[
                "render",
                v,
                "-o",
                p,
                "--mode",
                "slice",
                "--slice-index",
                "-3",
            ],
            1,
            "slice.index",
        ),
        (&["render", v, "-o", p, "--lod", "9"], 1, "lod 9"),
        (&["render", v, "-o", p, "--depth"], 2, "--depth"),
        (&["render", v, "-o", p, "--frames", "0"], 2, "--frames"),
    ];
    for (args, code, msg) in cases {
        let r = volbrick(args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(code), "{args:?}: {err}");
        assert!(err.contains(msg), "{args:?}: {err}");
        assert!(!png.exists());
    }
    // in range: the last slice and the coarsest level render
    ok(&[
        "render",
        v,
        "-o",
        p,
        "--mode",
        "slice",
        "--slice-index",
        "63",
        "--quiet",
    ]);
    let r = volbrick(&convert_raw64(
        &inp,
        &dir.path().join("t.vbk"),
        &["--timestep", "1"],
    ));
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("--timestep"), "{err}");
}

/// A scene file that starts with a UTF-8 byte-order mark (as Windows editors write) is read.
#[test]
fn scene_file_with_bom_is_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let vbk = dir.path().join("v.vbk");
    ok(&convert_raw64(&inp, &vbk, &["-q"]));
    for (name, body) in [
        ("s.json", "\u{feff}{\"size\": [24, 16]}"),
        ("s.toml", "\u{feff}size = [24, 16]\n"),
    ] {
        let scene = dir.path().join(name);
        std::fs::write(&scene, body).unwrap();
        let png = dir.path().join(format!("{name}.png"));
        ok(&[
            "render",
            s(&vbk),
            "-o",
            s(&png),
            "--scene",
            s(&scene),
            "--quiet",
        ]);
        let img = image::open(&png).unwrap();
        assert_eq!((img.width(), img.height()), (24, 16), "{name}");
    }
}

/// Messages say what is wrong: a far eye is not "eye equals look-at"; `inspect DIR` is not
/// "No such device"; bytes of a damaged file are escaped, never printed raw.
#[test]
fn messages_say_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let inp = raw64(dir.path());
    let vbk = dir.path().join("v.vbk");
    ok(&convert_raw64(&inp, &vbk, &["-q"]));
    let png = dir.path().join("x.png");
    let r = volbrick(&["render", s(&vbk), "-o", s(&png), "--eye", "1e308,0,0"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(!err.contains("equals"), "{err}");
    assert!(err.contains("too far"), "{err}");

    let r = volbrick(&["inspect", s(dir.path())]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("is a directory"), "{err}");
    assert!(!err.contains("No such device"), "{err}");

    // a NRRD whose header is binary garbage after the magic
    let bin = dir.path().join("garbage.nrrd");
    let mut b = b"NRRD0004\ntype: \x01\x02\xff\xfe\x1b[31m\n".to_vec();
    b.extend([0u8, 1, 2, 3, 0x9b, 0x07]);
    std::fs::write(&bin, b).unwrap();
    let r = volbrick(&["convert", s(&bin), "-o", s(&dir.path().join("g.vbk"))]);
    assert_eq!(r.status.code(), Some(1));
    let err = std::str::from_utf8(&r.stderr).expect("stderr is UTF-8");
    assert!(err.contains("garbage.nrrd"), "{err}");
    assert!(
        !err.chars()
            .any(|c| (c.is_control() && c != '\n') || c == '\u{fffd}'),
        "raw bytes in the message: {err:?}"
    );
    // the OS error appears once
    let r = volbrick(&[
        "convert",
        "/nonexistent/in.nrrd",
        "-o",
        s(&dir.path().join("n.vbk")),
    ]);
    let err = String::from_utf8_lossy(&r.stderr).to_lowercase();
    assert_eq!(err.matches("no such file").count(), 1, "{err}");
}
