//! The byte-shuffle zstd codec (format 2.0) and the O_DIRECT writer: what each writes, which
//! version label a file gets, and that the I/O mode never changes a byte.
use crate::common;
use common::*;
use std::path::{Path, PathBuf};

/// A smooth i16 field with noise-like low bits, 70×40×37.
fn input_i16(dir: &Path) -> PathBuf {
    let p = dir.join("in16.raw");
    let b: Vec<u8> = (0..70 * 40 * 37)
        .flat_map(|i: usize| {
            let (x, y, z) = (i % 70, (i / 70) % 40, i / 2800);
            let v = (((x as f64 / 9.0).sin() + (y as f64 / 7.0).cos()) * 1000.0
                + z as f64 * 3.0
                + ((i * 7919) % 13) as f64) as i16;
            v.to_le_bytes()
        })
        .collect();
    std::fs::write(&p, b).unwrap();
    p
}

fn convert(inp: &Path, dims: &str, t: &str, out: &Path, extra: &[&str]) {
    let mut a = vec![
        "convert",
        s(inp),
        "--dims",
        dims,
        "--type",
        t,
        "--brick-size",
        "16",
        "--no-fsync",
        "-q",
        "--force",
        "-o",
        s(out),
    ];
    a.extend_from_slice(extra);
    ok(&a);
}

fn inspect(p: &Path) -> serde_json::Value {
    serde_json::from_str(&ok(&["inspect", s(p), "--json", "--bricks"])).unwrap()
}

/// Per-brick codec names over all levels.
fn brick_codecs(j: &serde_json::Value) -> std::collections::BTreeSet<String> {
    j["levels"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|l| l["brick_list"].as_array().unwrap().iter())
        .map(|b| b["codec"].as_str().unwrap().to_string())
        .collect()
}

fn extract(p: &Path, level: &str, out: &Path) -> Vec<u8> {
    ok(&["extract", s(p), "--level", level, "-o", s(out), "--force"]);
    std::fs::read(out).unwrap()
}

#[test]
fn shuffled_zstd_is_format_2_and_decodes_to_the_same_voxels() {
    let dir = tempfile::tempdir().unwrap();
    let inp = input_i16(dir.path());
    let (a, b) = (dir.path().join("shuf.vbk"), dir.path().join("plain.vbk"));
    convert(&inp, "70,40,37", "i16", &a, &[]);
    convert(&inp, "70,40,37", "i16", &b, &["--no-shuffle"]);
    let (ja, jb) = (inspect(&a), inspect(&b));
    assert_eq!(ja["format_version"], "2.0");
    assert_eq!(ja["shuffle"], true);
    assert!(
        brick_codecs(&ja).contains("zstd-shuffle"),
        "{:?}",
        brick_codecs(&ja)
    );
    assert!(!brick_codecs(&ja).contains("zstd"));
    // Without the shuffle the file is a plain 1.0 container, readable by 1.x readers.
    assert_eq!(jb["format_version"], "1.0");
    assert_eq!(jb["shuffle"], false);
    assert!(brick_codecs(&jb).contains("zstd"));
    assert!(!brick_codecs(&jb).contains("zstd-shuffle"));
    for f in [&a, &b] {
        ok(&["verify", s(f)]);
    }
    // Level 0 is the input; every level decodes identically from both files.
    let raw = std::fs::read(&inp).unwrap();
    assert_eq!(extract(&a, "0", &dir.path().join("a0.raw")), raw);
    for l in ["0", "1", "2"] {
        assert_eq!(
            extract(&a, l, &dir.path().join("a.raw")),
            extract(&b, l, &dir.path().join("b.raw")),
            "level {l}"
        );
    }
    // The split byte planes compress better than the interleaved voxels on this field.
    let stored = |j: &serde_json::Value| j["levels"][0]["stored_bytes"].as_u64().unwrap();
    assert!(
        stored(&ja) < stored(&jb),
        "{} vs {}",
        stored(&ja),
        stored(&jb)
    );
}

#[test]
fn eight_bit_and_eight_byte_types_pick_the_right_codec() {
    let dir = tempfile::tempdir().unwrap();
    // u8: shuffling one byte is the identity, so plain zstd and a 1.0 file.
    let p8 = dir.path().join("u8.raw");
    let v8: Vec<u8> = (0..33 * 17 * 19)
        .map(|i: usize| ((i / 3) % 251) as u8)
        .collect();
    std::fs::write(&p8, &v8).unwrap();
    let o8 = dir.path().join("u8.vbk");
    convert(&p8, "33,17,19", "u8", &o8, &[]);
    let j = inspect(&o8);
    assert_eq!(j["format_version"], "1.0");
    assert!(!brick_codecs(&j).contains("zstd-shuffle"));
    assert_eq!(extract(&o8, "0", &dir.path().join("u8o.raw")), v8);
    // f64: eight byte planes.
    let p64 = dir.path().join("f64.raw");
    let v64: Vec<u8> = (0..33 * 17 * 19)
        .flat_map(|i: usize| ((i as f64 * 0.37).sin() * 1e3).to_le_bytes())
        .collect();
    std::fs::write(&p64, &v64).unwrap();
    let o64 = dir.path().join("f64.vbk");
    convert(&p64, "33,17,19", "f64", &o64, &[]);
    let j = inspect(&o64);
    assert_eq!(j["format_version"], "2.0");
    assert!(brick_codecs(&j).contains("zstd-shuffle"));
    assert_eq!(extract(&o64, "0", &dir.path().join("f64o.raw")), v64);
    ok(&["verify", s(&o64)]);
}

#[test]
fn a_1_x_file_claiming_the_shuffle_codec_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let inp = input_i16(dir.path());
    let a = dir.path().join("shuf.vbk");
    convert(&inp, "70,40,37", "i16", &a, &[]);
    let bytes = std::fs::read(&a).unwrap();
    // Relabel the 2.0 file as 1.0 (superblock checksum recomputed): codec 3 is unknown in 1.x.
    let err = verify_relabelled(&bytes, 1, &dir.path().join("as1.vbk"));
    assert!(err.contains("inconsistent"), "{err}");
    // A major version from the future is refused by name.
    let err = verify_relabelled(&bytes, 3, &dir.path().join("as3.vbk"));
    assert!(err.contains("3.0 is not supported"), "{err}");
}

/// Writes `bytes` with the superblock's major version set to `major` (and its checksum
/// recomputed) to `out`, runs `verify` on it, checks it fails, and returns what it printed.
fn verify_relabelled(bytes: &[u8], major: u16, out: &Path) -> String {
    use volbrick::container::format;
    let mut b = bytes.to_vec();
    b[8..10].copy_from_slice(&major.to_le_bytes());
    let n = format::SUPERBLOCK_LEN;
    let sum = format::checksum(&b[..n - 8]);
    b[n - 8..n].copy_from_slice(&sum.to_le_bytes());
    std::fs::write(out, &b).unwrap();
    let o = volbrick(&["verify", s(out)]);
    assert_eq!(o.status.code(), Some(1));
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn direct_and_buffered_writes_give_identical_files() {
    let dir = tempfile::tempdir().unwrap();
    let inp = input_i16(dir.path());
    // /dev/shm (tmpfs) exercises a second file system where it exists.
    let shm = Path::new("/dev/shm");
    let shm_dir = shm
        .is_dir()
        .then(|| tempfile::tempdir_in(shm).ok())
        .flatten();
    for codec in ["none", "zstd:3"] {
        let a = dir.path().join("direct.vbk");
        let b = dir.path().join("buffered.vbk");
        convert(&inp, "70,40,37", "i16", &a, &["--codec", codec]);
        convert(
            &inp,
            "70,40,37",
            "i16",
            &b,
            &["--codec", codec, "--buffered-io"],
        );
        let ba = std::fs::read(&a).unwrap();
        assert_eq!(ba, std::fs::read(&b).unwrap(), "codec {codec}");
        // The file ends exactly where the superblock says (no O_DIRECT padding left).
        let file_len = u64::from_le_bytes(ba[64..72].try_into().unwrap());
        assert_eq!(file_len, ba.len() as u64);
        if let Some(d) = &shm_dir {
            let c = d.path().join("shm.vbk");
            convert(&inp, "70,40,37", "i16", &c, &["--codec", codec]);
            assert_eq!(ba, std::fs::read(&c).unwrap(), "tmpfs, codec {codec}");
        }
    }
}
