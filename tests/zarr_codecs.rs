//! OME-Zarr input in the codecs the field writes, and sharded NGFF 0.5 export.
//!
//! Input: every store of fixtures/zarr/codecs (written by zarr-python 3 and ome-zarr-py,
//! make_codecs.py there: blosc with lz4/zstd/zlib inside, gzip, zlib, zstd, crc32c, transpose,
//! Fortran order, big-endian `bytes`, `sharding_indexed`) converts to the voxels the script wrote
//! (expected/NAME.raw, saved by the script from its own array).
//! Export: `extract --ngff 0.5` writes `sharding_indexed` arrays, one shard per level by default
//! here, more with a small `--shard-bytes`; `convert` reads them back voxel for voxel, and the
//! store is byte-identical for 1 and 4 threads.
use crate::common;
use common::{ok, s, volbrick};
use std::path::{Path, PathBuf};

fn codecs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/zarr/codecs")
}

#[path = "../formats/zarr/tests/support/fixtures.rs"]
mod fixtures;
use fixtures::fixtures;

/// `convert IN` then `extract --level 0` as raw bytes.
fn level0(input: &Path, dir: &Path, tag: &str) -> Vec<u8> {
    let vbk = dir.join(format!("{tag}.vbk"));
    let raw = dir.join(format!("{tag}.raw"));
    ok(&["convert", s(input), "-o", s(&vbk), "--quiet", "--no-fsync"]);
    ok(&["extract", s(&vbk), "--level", "0", "-o", s(&raw)]);
    std::fs::read(&raw).unwrap()
}

#[test]
fn convert_reads_every_codec_fixture_as_its_script_wrote_it() {
    let t = tempfile::tempdir().unwrap();
    for (i, name) in fixtures(&codecs_dir()).iter().enumerate() {
        let want =
            std::fs::read(codecs_dir().join("expected").join(format!("{name}.raw"))).unwrap();
        let got = level0(&codecs_dir().join(name), t.path(), &format!("f{i}"));
        assert!(
            got == want,
            "{name}: voxels differ from expected/{name}.raw"
        );
    }
}

/// Every file under `d`, relative path → bytes, sorted.
fn tree(d: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v = Vec::new();
    fn walk(root: &Path, d: &Path, v: &mut Vec<(String, Vec<u8>)>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, v);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                v.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    walk(d, d, &mut v);
    v.sort();
    v
}

fn export(vbk: &Path, out: &Path, extra: &[&str], threads: &str) -> String {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .args(["extract", s(vbk), "-o", s(out), "--ngff", "0.5"])
        .args(extra)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    err
}

#[test]
fn ngff_05_export_is_sharded_reads_back_and_is_the_same_for_any_thread_count() {
    let t = tempfile::tempdir().unwrap();
    let vbk = common::sphere(t.path(), 16); // 40³ u8, bricks 16: a 3×3×3 chunk grid at level 0
    let raw = std::fs::read(t.path().join("sphere.raw")).unwrap();
    // default --shard-bytes (256 MiB): each level is one shard
    let one = t.path().join("one.ome.zarr");
    let msg = export(&vbk, &one, &[], "4");
    assert!(msg.contains(" shards)"), "{msg}");
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(one.join("0/zarr.json")).unwrap()).unwrap();
    let codec = &meta["codecs"][0];
    assert_eq!(codec["name"], "sharding_indexed", "{meta}");
    assert_eq!(
        codec["configuration"]["chunk_shape"],
        serde_json::json!([16, 16, 16])
    );
    assert_eq!(
        meta["chunk_grid"]["configuration"]["chunk_shape"],
        serde_json::json!([48, 48, 48])
    );
    let objects: Vec<String> = tree(&one.join("0/c")).into_iter().map(|(k, _)| k).collect();
    assert_eq!(objects, ["0/0/0"]);
    assert!(
        level0(&one, t.path(), "one") == raw,
        "default shards: voxels differ"
    );
    // 8 KiB per shard: 2 chunks of 4 KiB along x, so a 2×3×3 shard grid (the x edge clipped)
    let small = t.path().join("small.ome.zarr");
    let msg = export(&vbk, &small, &["--shard-bytes", "8K"], "4");
    assert!(msg.contains("shards"), "{msg}");
    let n = tree(&small.join("0/c")).len();
    assert_eq!(n, 18, "shards at level 0");
    assert!(
        level0(&small, t.path(), "small") == raw,
        "small shards: voxels differ"
    );
    // the same bytes with one thread
    let single = t.path().join("single.ome.zarr");
    export(&vbk, &single, &["--shard-bytes", "8K"], "1");
    assert!(
        tree(&single) == tree(&small),
        "1 and 4 threads wrote different stores"
    );
    // 0: one object per chunk (27 at level 0)
    let flat = t.path().join("flat.ome.zarr");
    export(&vbk, &flat, &["--shard-bytes", "0"], "4");
    assert_eq!(tree(&flat.join("0/c")).len(), 27);
    assert!(
        level0(&flat, t.path(), "flat") == raw,
        "unsharded: voxels differ"
    );
}

#[test]
fn shard_bytes_needs_ngff_05() {
    let t = tempfile::tempdir().unwrap();
    let vbk = common::sphere(t.path(), 16);
    let out = t.path().join("x.ome.zarr");
    let o = volbrick(&["extract", s(&vbk), "-o", s(&out), "--shard-bytes", "1M"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--shard-bytes needs --ngff 0.5"));
    assert!(!out.exists());
}
