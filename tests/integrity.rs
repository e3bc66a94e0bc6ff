//! verify, truncation, determinism across thread counts, and bad raw input.
use crate::common;
use common::*;

fn make(dir: &std::path::Path, codec: &str, threads: &str, name: &str) -> std::path::PathBuf {
    let inp = dir.join("in.raw");
    if !inp.exists() {
        let d = [70usize, 40, 37];
        let b: Vec<u8> = (0..d.iter().product::<usize>())
            .flat_map(|i| {
                let (x, y, z) = (i % 70, (i / 70) % 40, i / 2800);
                let v = (((x as f64 / 9.0).sin() + (y as f64 / 7.0).cos()) * 1000.0
                    + z as f64 * 3.0) as i16;
                v.to_le_bytes()
            })
            .collect();
        std::fs::write(&inp, b).unwrap();
    }
    let out = dir.join(name);
    ok(&convert_args(&inp, codec, threads, &out));
    out
}

/// The `convert` arguments `make` uses.
fn convert_args<'a>(
    inp: &'a std::path::Path,
    codec: &'a str,
    threads: &'a str,
    out: &'a std::path::Path,
) -> Vec<&'a str> {
    vec![
        "convert",
        s(inp),
        "--dims",
        "70,40,37",
        "--type",
        "i16",
        "--brick-size",
        "16",
        "--codec",
        codec,
        "--threads",
        threads,
        "--no-fsync",
        "-q",
        "-o",
        s(out),
    ]
}

#[test]
fn thread_count_does_not_change_a_byte() {
    let dir = tempfile::tempdir().unwrap();
    for codec in ["none", "zstd:3"] {
        let a = make(dir.path(), codec, "1", &format!("t1-{codec}.vbk"));
        let b = make(dir.path(), codec, "2", &format!("t2-{codec}.vbk"));
        let c = make(dir.path(), codec, "7", &format!("t7-{codec}.vbk"));
        let (a, b, c) = (
            std::fs::read(a).unwrap(),
            std::fs::read(b).unwrap(),
            std::fs::read(c).unwrap(),
        );
        assert!(a == b && b == c, "{codec}: outputs differ across --threads");
    }
}

fn flip(path: &std::path::Path, at: u64) {
    let mut b = std::fs::read(path).unwrap();
    b[at as usize] ^= 0x40;
    std::fs::write(path, b).unwrap();
}

#[test]
fn verify_finds_one_flipped_byte_anywhere() {
    let dir = tempfile::tempdir().unwrap();
    let good = make(dir.path(), "zstd:3", "0", "good.vbk");
    let o = volbrick(&["verify", s(&good)]);
    assert_eq!(o.status.code(), Some(0));
    let j: serde_json::Value =
        serde_json::from_str(&ok(&["inspect", s(&good), "--json", "--bricks"])).unwrap();
    // A byte inside each of a few payloads, the exact brick reported.
    let bricks = j["levels"][0]["brick_list"].as_array().unwrap();
    for b in bricks
        .iter()
        .filter(|b| b["stored_bytes"].as_u64().unwrap() > 0)
        .step_by(5)
        .take(4)
    {
        let bad = dir.path().join("bad.vbk");
        std::fs::copy(&good, &bad).unwrap();
        flip(
            &bad,
            b["offset"].as_u64().unwrap() + b["stored_bytes"].as_u64().unwrap() / 2,
        );
        let o = volbrick(&["verify", s(&bad)]);
        assert_eq!(o.status.code(), Some(1));
        let out = String::from_utf8_lossy(&o.stderr);
        let g = &b["grid"];
        let want = format!("level 0 brick [{},{},{}]", g[0], g[1], g[2]);
        assert!(out.contains(&want), "verify did not name {want}:\n{out}");
        assert_eq!(
            out.lines().filter(|l| l.contains(" brick [")).count(),
            1,
            "{out}"
        );
        // Reading the brick fails too, naming the brick.
        let o = volbrick(&[
            "extract",
            s(&bad),
            "-o",
            s(&dir.path().join("x.raw")),
            "--force",
        ]);
        assert_eq!(o.status.code(), Some(1));
        assert!(String::from_utf8_lossy(&o.stderr).contains("checksum"));
    }
    // Header, brick index, metadata and superblock: locate them from the superblock.
    let bytes = std::fs::read(&good).unwrap();
    let u = |i: usize| u64::from_le_bytes(bytes[16 + 8 * i..24 + 8 * i].try_into().unwrap());
    for (what, at) in [
        ("header", u(0) + 3),
        ("brick index", u(2) + 136 * 2 + 20),
        ("metadata", u(4) + 10),
        ("superblock", 20),
    ] {
        let bad = dir.path().join("bad.vbk");
        std::fs::copy(&good, &bad).unwrap();
        flip(&bad, at);
        let o = volbrick(&["verify", s(&bad)]);
        assert_eq!(o.status.code(), Some(1), "{what}");
        let out = String::from_utf8_lossy(&o.stderr);
        assert!(
            out.contains(what) || out.contains("checksum"),
            "{what}: {out}"
        );
        let o = volbrick(&["inspect", s(&bad)]);
        assert_eq!(o.status.code(), Some(1), "inspect of a corrupt {what}");
    }
}

#[test]
fn truncated_files_give_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let good = make(dir.path(), "none", "0", "good.vbk");
    let bytes = std::fs::read(&good).unwrap();
    for keep in [0usize, 7, 50, 4096, bytes.len() / 2, bytes.len() - 1] {
        let bad = dir.path().join("trunc.vbk");
        std::fs::write(&bad, &bytes[..keep]).unwrap();
        let o = volbrick(&["verify", s(&bad)]);
        assert_eq!(o.status.code(), Some(1), "truncated to {keep}");
        let out = String::from_utf8_lossy(&o.stderr);
        assert!(
            out.contains("truncated") || out.contains("not a volbrick container"),
            "{keep}: {out}"
        );
    }
}

#[test]
fn bad_raw_input_exits_1_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("v.raw");
    std::fs::write(&inp, vec![0u8; 1000]).unwrap();
    let out = dir.path().join("o.vbk");
    let cases: [(&[&str], &str); 3] = [
        (
            &["--dims", "10,10,6", "--type", "u16"],
            "expected 1200 bytes",
        ),
        (&["--dims", "10,0,10", "--type", "u8"], "size 0"),
        (
            &["--dims", "4294967296,4294967296,4294967296", "--type", "u8"],
            "limit",
        ),
    ];
    for (flags, msg) in cases {
        let mut args = vec!["convert", s(&inp), "-o", s(&out), "-q"];
        args.extend_from_slice(flags);
        let o = volbrick(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{flags:?}: {err}");
        assert!(
            err.contains(msg),
            "{flags:?}: message should mention `{msg}`: {err}"
        );
        assert!(err.contains("v.raw"), "{flags:?}: names the file: {err}");
        assert!(!out.exists(), "{flags:?}: output left behind");
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .flatten()
            .filter(|e| e.file_name() != "v.raw")
            .collect();
        assert!(
            leftovers.is_empty(),
            "{flags:?}: temporary files left: {leftovers:?}"
        );
    }
    // Usage errors are exit 2.
    let o = volbrick(&[
        "convert",
        s(&inp),
        "-o",
        s(&out),
        "--dims",
        "1,2",
        "--type",
        "u8",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = volbrick(&[
        "convert",
        s(&inp),
        "-o",
        s(&out),
        "--brick-size",
        "48",
        "--dims",
        "10,10,10",
        "--type",
        "u8",
    ]);
    assert_eq!(o.status.code(), Some(2));
    // an unknown voxel type is a usage error found while parsing, too
    let o = volbrick(&[
        "convert",
        s(&inp),
        "-o",
        s(&out),
        "--dims",
        "10,10,10",
        "--type",
        "u12",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown voxel type"));
}

#[test]
fn existing_output_needs_force() {
    let dir = tempfile::tempdir().unwrap();
    let a = make(dir.path(), "none", "0", "a.vbk");
    let before = std::fs::read(&a).unwrap();
    let inp = dir.path().join("in.raw");
    let o = volbrick(&[
        "convert",
        s(&inp),
        "--dims",
        "70,40,37",
        "--type",
        "i16",
        "-o",
        s(&a),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert!(std::fs::read(&a).unwrap() == before);
    ok(&[
        "convert",
        s(&inp),
        "--dims",
        "70,40,37",
        "--type",
        "i16",
        "-o",
        s(&a),
        "-q",
        "--force",
        "--codec",
        "zstd:1",
    ]);
    assert!(std::fs::read(&a).unwrap() != before);
}

/// Flipping any single byte never makes the reader panic or allocate wildly: it either reports
/// a problem (opening fails, or `verify` finds it) or (for bytes that are only padding) every
/// level reads the original voxels. Both outcomes are counted and must occur.
#[test]
fn random_byte_flips_never_panic() {
    use std::sync::Arc;
    use volbrick::container::{ContainerReader, RegionSource};
    use volbrick::source::VolumeSource;
    fn voxels(path: &std::path::Path) -> Option<Vec<Vec<u8>>> {
        let r = Arc::new(ContainerReader::open(path).ok()?);
        (0..r.header().plan.levels().len())
            .map(|l| {
                let mut src = RegionSource::level(r.clone(), l).ok()?;
                let h = src.header().clone();
                let mut buf = vec![0u8; h.total_bytes() as usize];
                src.read_slab(0..h.dims[2], &mut buf).ok()?;
                Some(buf)
            })
            .collect()
    }
    let dir = tempfile::tempdir().unwrap();
    let good = make(dir.path(), "zstd:3", "0", "good.vbk");
    let want = voxels(&good).expect("the good container reads");
    let bytes = std::fs::read(&good).unwrap();
    let mut x = 0x2545F4914F6CDD1Du64;
    let bad = dir.path().join("flip.vbk");
    let (mut reported, mut unchanged) = (0, 0);
    for i in 0..300 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let mut b = bytes.clone();
        let at = (x % b.len() as u64) as usize;
        b[at] ^= 1 << (x >> 61);
        std::fs::write(&bad, &b).unwrap();
        let problem = match ContainerReader::open_lenient(&bad) {
            Err(_) => true,
            Ok(r) => !r.verify().ok(),
        };
        if problem {
            reported += 1;
        } else {
            assert!(
                voxels(&bad).as_ref() == Some(&want),
                "flip {i} at byte {at} passes verify but the voxels read differ"
            );
            unchanged += 1;
        }
    }
    assert_eq!(reported + unchanged, 300);
    assert!(
        reported > 0 && unchanged > 0,
        "{reported} reported, {unchanged} unchanged"
    );
}

/// The same conversion run by a copy of the binary under another name gives the same bytes
/// (provenance records the program as `volbrick`, not the path it was started from).
#[test]
fn output_does_not_depend_on_the_binary_path() {
    let dir = tempfile::tempdir().unwrap();
    let a = make(dir.path(), "zstd:3", "2", "a.vbk");
    let copy = dir.path().join("renamed-volbrick");
    std::fs::copy(env!("CARGO_BIN_EXE_volbrick"), &copy).unwrap();
    let b = dir.path().join("b.vbk");
    let inp = dir.path().join("in.raw");
    let st = std::process::Command::new(&copy)
        .args(convert_args(&inp, "zstd:3", "1", &b))
        .status()
        .unwrap();
    assert!(st.success());
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}
