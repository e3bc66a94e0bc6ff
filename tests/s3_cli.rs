//! The commands on `s3://` inputs, against the real S3 server (SeaweedFS) that
//! `bash tests/s3/run.sh` starts; it runs these with `--ignored`. Without the server they are
//! ignored, and run by hand without it they fail (never pass). Each compares the command's
//! result on an object with its result on the same local file, byte for byte.
mod common;
#[path = "common/s3.rs"]
mod s3_common;
use s3_common::{bucket, client};

/// A key prefix of this test and run.
fn prefix(test: &str) -> String {
    s3_common::prefix("cli", test)
}
use common::s;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};
use volbrick_s3::{S3Client, S3Options, S3Url};

const BIN: &str = env!("CARGO_BIN_EXE_volbrick");

/// Puts the local file `from` at `key`; returns its URL.
fn put(c: &S3Client, from: &Path, key: &str) -> String {
    let bytes = std::fs::read(from).unwrap();
    c.put(key, bytes.into(), true).unwrap();
    format!("s3://{}/{key}", bucket())
}

/// Runs volbrick with extra environment variables; fails the test past `bound`.
fn run_env(args: &[&str], env: &[(&str, &str)], bound: Duration) -> (Output, Duration) {
    let t = Instant::now();
    let mut cmd = Command::new(BIN);
    cmd.args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let o = cmd.output().unwrap();
    let took = t.elapsed();
    assert!(took < bound, "{args:?} took {took:?}, over {bound:?}");
    (o, took)
}

fn run(args: &[&str]) -> Output {
    run_env(args, &[], Duration::from_secs(300)).0
}

fn ok(args: &[&str]) -> String {
    let o = run(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A deterministic u16 volume of `n`³ voxels written as raw; converted with bricks of `brick`.
fn container(dir: &Path, n: usize, brick: u32) -> (PathBuf, PathBuf) {
    let raw = dir.join("v.raw");
    let mut b = Vec::with_capacity(n * n * n * 2);
    let mut x: u32 = 12345;
    for z in 0..n {
        for y in 0..n {
            for i in 0..n {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                let r = (x >> 16) & 63;
                let d = ((i * i + y * y + z * z) as f64).sqrt() as u32;
                b.extend_from_slice(&((d * 37 + r) as u16).to_le_bytes());
            }
        }
    }
    std::fs::write(&raw, b).unwrap();
    let vbk = dir.join("v.vbk");
    let dims = format!("{n},{n},{n}");
    ok(&[
        "convert",
        s(&raw),
        "--dims",
        &dims,
        "--type",
        "u16",
        "--brick-size",
        &brick.to_string(),
        "-o",
        s(&vbk),
        "--quiet",
    ]);
    (raw, vbk)
}

/// `inspect --json` with the `file` field dropped (it names the input).
fn inspect_json(input: &str) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&ok(&["inspect", input, "--json"])).unwrap();
    assert_eq!(v["file"], input);
    v.as_object_mut().unwrap().remove("file");
    v
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn inspect_verify_render_and_extract_of_an_object_equal_the_local_results() {
    let c = client();
    let d = tempfile::tempdir().unwrap();
    let (_, vbk) = container(d.path(), 48, 16);
    let pre = prefix("container");
    let url = put(&c, &vbk, &format!("{pre}v.vbk"));

    assert_eq!(inspect_json(&url), inspect_json(s(&vbk)));

    let out = ok(&["verify", &url]);
    assert!(out.starts_with(&format!("{url}: OK (")), "{out}");

    for (name, extra) in [
        ("dvr", vec!["--mode", "dvr"]),
        ("mip", vec!["--mode", "mip", "--azimuth", "30"]),
    ] {
        let local = d.path().join(format!("{name}-local.png"));
        let remote = d.path().join(format!("{name}-remote.png"));
        let mut a = vec!["render", s(&vbk), "-o", s(&local), "--size", "96x80"];
        a.extend(&extra);
        ok(&a);
        let mut a = vec!["render", url.as_str(), "-o", s(&remote), "--size", "96x80"];
        a.extend(&extra);
        ok(&a);
        assert_eq!(
            std::fs::read(&local).unwrap(),
            std::fs::read(&remote).unwrap(),
            "{name}: the render of the object differs from the local render"
        );
    }

    for (level, ext) in [("0", "nrrd"), ("1", "raw")] {
        let local = d.path().join(format!("l{level}-local.{ext}"));
        let remote = d.path().join(format!("l{level}-remote.{ext}"));
        ok(&["extract", s(&vbk), "--level", level, "-o", s(&local)]);
        ok(&["extract", &url, "--level", level, "-o", s(&remote)]);
        assert_eq!(
            std::fs::read(&local).unwrap(),
            std::fs::read(&remote).unwrap(),
            "extract level {level}"
        );
    }
}

/// `key=value` of a stats line.
fn stat(line: &str, key: &str) -> u64 {
    line.split_whitespace()
        .find_map(|f| f.strip_prefix(&format!("{key}=")))
        .unwrap_or_else(|| panic!("no {key}= in {line}"))
        .parse()
        .unwrap()
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn a_zoomed_render_fetches_only_the_bricks_it_needs_in_few_requests() {
    let c = client();
    let d = tempfile::tempdir().unwrap();
    let (_, vbk) = container(d.path(), 128, 16);
    let url = put(&c, &vbk, &format!("{}v.vbk", prefix("zoom")));
    let info = inspect_json(s(&vbk));
    let file_bytes = info["file_bytes"].as_u64().unwrap();
    let bricks_bytes: u64 = info["levels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["stored_bytes"].as_u64().unwrap())
        .sum();
    // the superblock, header, index and metadata blocks (and any padding): the rest of the file
    let overhead = file_bytes - bricks_bytes;
    let local = d.path().join("local.png");
    let remote = d.path().join("remote.png");
    let view = ["--size", "64x64", "--fov", "12", "--lod", "0", "--stats"];
    let mut a = vec!["render", s(&vbk), "-o", s(&local)];
    a.extend(view);
    ok(&a);
    let mut a = vec!["render", url.as_str(), "-o", s(&remote)];
    a.extend(view);
    let o = run(&a);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    assert_eq!(
        std::fs::read(&local).unwrap(),
        std::fs::read(&remote).unwrap(),
        "the zoomed render of the object differs from the local render"
    );
    let line = err
        .lines()
        .find(|l| l.starts_with("stats frame=0"))
        .unwrap_or_else(|| panic!("no stats line in {err}"));
    let (read, bytes_read, level_bricks) = (
        stat(line, "read"),
        stat(line, "bytes_read"),
        stat(line, "bricks_in_level"),
    );
    let (requests, remote_bytes) = (stat(line, "remote_requests"), stat(line, "remote_bytes"));
    eprintln!("{line}\noverhead={overhead}");
    assert!(
        read > 8 && read < level_bricks,
        "a zoomed view reads some bricks: {line}"
    );
    assert!(
        remote_bytes as f64 <= 1.1 * bytes_read as f64 + overhead as f64,
        "fetched {remote_bytes} bytes for {bytes_read} bytes of bricks + {overhead}: {line}"
    );
    assert!(
        requests <= read,
        "{requests} requests for {read} bricks read: {line}"
    );
}

/// A failure case: what it is, the URL, the environment it runs with.
type Case<'a> = (&'a str, &'a String, Vec<(&'a str, &'a str)>);

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn missing_keys_and_buckets_wrong_credentials_and_a_dead_endpoint_exit_1_naming_the_url() {
    let c = client();
    let d = tempfile::tempdir().unwrap();
    let (_, vbk) = container(d.path(), 16, 16);
    let pre = prefix("errors");
    let good = put(&c, &vbk, &format!("{pre}v.vbk"));
    let missing_key = format!("s3://{}/{pre}none.vbk", bucket());
    let missing_bucket = "s3://volbrick-no-such-bucket/x.vbk".to_string();
    // a port nobody listens on
    let dead = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("http://{}", l.local_addr().unwrap())
    };
    let cases: Vec<Case> = vec![
        ("missing key", &missing_key, vec![]),
        ("missing bucket", &missing_bucket, vec![]),
        (
            "wrong secret",
            &good,
            vec![("AWS_SECRET_ACCESS_KEY", "not-the-secret")],
        ),
        (
            "dead endpoint",
            &good,
            vec![("AWS_ENDPOINT_URL", dead.as_str())],
        ),
    ];
    let out = d.path().join("o.png");
    for (what, url, env) in &cases {
        for args in [
            vec!["inspect", url.as_str(), "--json"],
            vec!["verify", url.as_str()],
            vec!["render", url.as_str(), "-o", s(&out), "--size", "8x8"],
            vec!["extract", url.as_str(), "-o", s(&out.with_extension("raw"))],
        ] {
            let (o, took) = run_env(&args, env, Duration::from_secs(90));
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(1), "{what}: {args:?}: {err}");
            assert!(err.contains(url.as_str()), "{what}: {args:?}: {err}");
            eprintln!("{what}: {args:?}: {took:?}: {}", err.trim());
        }
    }
    assert!(!out.exists());
}

/// The voxels of level `level` of the container `vbk` (`extract` to raw).
fn voxels(vbk: &Path, level: &str, dir: &Path) -> Vec<u8> {
    let out = dir.join(format!(
        "{}-l{level}.raw",
        vbk.file_stem().unwrap().to_string_lossy()
    ));
    ok(&[
        "extract",
        s(vbk),
        "--level",
        level,
        "-o",
        s(&out),
        "--force",
    ]);
    std::fs::read(&out).unwrap()
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn convert_of_raw_nrrd_metaimage_and_nifti_objects_equals_the_local_convert() {
    let c = client();
    let d = tempfile::tempdir().unwrap();
    let (raw, vbk) = container(d.path(), 64, 16);
    let pre = prefix("convert");
    // the other formats, written by `extract` from the same voxels
    let mut inputs = vec![(raw.clone(), vec!["--dims", "64,64,64", "--type", "u16"])];
    for ext in ["nrrd", "mha", "nii"] {
        let p = d.path().join(format!("v.{ext}"));
        ok(&["extract", s(&vbk), "--level", "0", "-o", s(&p)]);
        inputs.push((p, vec![]));
    }
    for (input, flags) in &inputs {
        let name = input.file_name().unwrap().to_string_lossy().into_owned();
        let url = put(&c, input, &format!("{pre}{name}"));
        let local = d.path().join(format!("{name}-local.vbk"));
        let remote = d.path().join(format!("{name}-remote.vbk"));
        let mut a = vec![
            "convert",
            s(input),
            "-o",
            s(&local),
            "--quiet",
            "--brick-size",
            "16",
        ];
        a.extend(flags);
        ok(&a);
        let mut a = vec![
            "convert",
            url.as_str(),
            "-o",
            s(&remote),
            "--quiet",
            "--brick-size",
            "16",
        ];
        a.extend(flags);
        ok(&a);
        for level in ["0", "1"] {
            assert_eq!(
                voxels(&local, level, d.path()),
                voxels(&remote, level, d.path()),
                "{name}: level {level} of the conversion of {url} differs from the local one"
            );
        }
        let (mut l, mut r) = (inspect_json(s(&local)), inspect_json(s(&remote)));
        for v in [&mut l, &mut r] {
            // provenance names the input (and so the metadata block and the file differ in
            // length by the URL's)
            v.as_object_mut().unwrap().remove("provenance");
            v.as_object_mut().unwrap().remove("file_bytes");
            // and NIfTI's source metadata names its data file
            if let Some(m) = v["source_metadata"].as_object_mut() {
                m.remove("nifti.data_file");
            }
        }
        assert_eq!(l, r, "{name}");
    }
}

/// One explicit VR little endian element.
fn element(out: &mut Vec<u8>, group: u16, elem: u16, vr: &[u8; 2], value: &[u8]) {
    let mut v = value.to_vec();
    if v.len() % 2 == 1 {
        v.push(if vr == b"UI" || vr == b"OB" { 0 } else { b' ' });
    }
    out.extend_from_slice(&group.to_le_bytes());
    out.extend_from_slice(&elem.to_le_bytes());
    out.extend_from_slice(vr);
    if matches!(vr, b"OB" | b"OW" | b"SQ" | b"UN" | b"UT") {
        out.extend_from_slice(&[0, 0]);
        out.extend_from_slice(&(v.len() as u32).to_le_bytes());
    } else {
        out.extend_from_slice(&(v.len() as u16).to_le_bytes());
    }
    out.extend_from_slice(&v);
}

/// Slice `z` of a synthetic CT series of 4×4 u16 slices, as a DICOM Part 10 file (explicit VR
/// little endian) written field by field after PS3.10 (meta group) and PS3.5 (encoding).
fn dicom_slice(z: usize) -> Vec<u8> {
    const CT: &[u8] = b"1.2.840.10008.5.1.4.1.1.2";
    const TS: &[u8] = b"1.2.840.10008.1.2.1";
    let sop = format!("1.2.826.0.1.3680043.9999.3.{}", z + 1);
    let mut meta = Vec::new();
    element(&mut meta, 2, 1, b"OB", &[0, 1]);
    element(&mut meta, 2, 2, b"UI", CT);
    element(&mut meta, 2, 3, b"UI", sop.as_bytes());
    element(&mut meta, 2, 0x10, b"UI", TS);
    element(&mut meta, 2, 0x12, b"UI", b"1.2.826.0.1.3680043.9999.0");
    let mut f = vec![0u8; 128];
    f.extend_from_slice(b"DICM");
    element(&mut f, 2, 0, b"UL", &(meta.len() as u32).to_le_bytes());
    f.extend_from_slice(&meta);
    let us = |v: u16| v.to_le_bytes();
    element(&mut f, 8, 0x16, b"UI", CT);
    element(&mut f, 8, 0x18, b"UI", sop.as_bytes());
    element(&mut f, 8, 0x60, b"CS", b"CT");
    element(&mut f, 8, 0x103E, b"LO", b"pagination");
    element(&mut f, 0x20, 0x0D, b"UI", b"1.2.826.0.1.3680043.9999.1");
    element(&mut f, 0x20, 0x0E, b"UI", b"1.2.826.0.1.3680043.9999.2");
    element(&mut f, 0x20, 0x11, b"IS", b"1");
    element(&mut f, 0x20, 0x13, b"IS", (z + 1).to_string().as_bytes());
    element(&mut f, 0x20, 0x32, b"DS", format!("0\\0\\{z}").as_bytes());
    element(&mut f, 0x20, 0x37, b"DS", b"1\\0\\0\\0\\1\\0");
    element(&mut f, 0x20, 0x52, b"UI", b"1.2.826.0.1.3680043.9999.4");
    element(&mut f, 0x28, 0x02, b"US", &us(1));
    element(&mut f, 0x28, 0x04, b"CS", b"MONOCHROME2");
    element(&mut f, 0x28, 0x10, b"US", &us(4));
    element(&mut f, 0x28, 0x11, b"US", &us(4));
    element(&mut f, 0x28, 0x30, b"DS", b"1\\1");
    element(&mut f, 0x28, 0x100, b"US", &us(16));
    element(&mut f, 0x28, 0x101, b"US", &us(16));
    element(&mut f, 0x28, 0x102, b"US", &us(15));
    element(&mut f, 0x28, 0x103, b"US", &us(0));
    let pixels: Vec<u8> = (0..16u16)
        .flat_map(|i| (i * 100 + z as u16).to_le_bytes())
        .collect();
    element(&mut f, 0x7FE0, 0x10, b"OW", &pixels);
    f
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn a_dicom_series_of_1001_objects_lists_and_converts_like_the_local_folder() {
    const SLICES: usize = 1001;
    let c = client();
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("series");
    std::fs::create_dir(&dir).unwrap();
    let pre = prefix("dicom");
    for z in 0..SLICES {
        let name = format!("slice{z:04}.dcm");
        let p = dir.join(&name);
        std::fs::write(&p, dicom_slice(z)).unwrap();
        put(&c, &p, &format!("{pre}series/{name}"));
    }
    let url = format!("s3://{}/{pre}series/", bucket());
    // more keys than one listing page (1,000) holds
    assert_eq!(c.list(&format!("{pre}series/")).unwrap().len(), SLICES);
    let local: serde_json::Value =
        serde_json::from_str(&ok(&["list-series", s(&dir), "--json"])).unwrap();
    let remote: serde_json::Value =
        serde_json::from_str(&ok(&["list-series", &url, "--json"])).unwrap();
    assert_eq!(local, remote);
    assert_eq!(remote[0]["slices"], SLICES as u64, "{remote}");
    assert_eq!(remote[0]["dims"], serde_json::json!([4, 4, SLICES]));
    let (lv, rv) = (d.path().join("local.vbk"), d.path().join("remote.vbk"));
    ok(&["convert", s(&dir), "-o", s(&lv), "--quiet"]);
    ok(&["convert", &url, "-o", s(&rv), "--quiet"]);
    let v = voxels(&rv, "0", d.path());
    assert_eq!(voxels(&lv, "0", d.path()), v);
    // slice z holds i * 100 + z at pixel i
    let at =
        |i: usize, z: usize| u16::from_le_bytes([v[(z * 16 + i) * 2], v[(z * 16 + i) * 2 + 1]]);
    assert_eq!((at(0, 0), at(5, 1000), at(15, 7)), (0, 1500, 1507));
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn no_sign_request_reads_a_public_bucket_anonymously_and_is_refused_by_a_private_one() {
    let public = std::env::var("VOLBRICK_S3_TEST_PUBLIC_BUCKET")
        .unwrap_or_else(|_| "volbrick-public".into());
    let d = tempfile::tempdir().unwrap();
    let (_, vbk) = container(d.path(), 16, 16);
    let key = format!("{}v.vbk", prefix("anonymous"));
    let pc = S3Client::connect(&S3Url::new(&public, "").unwrap(), &S3Options::default()).unwrap();
    pc.put(&key, std::fs::read(&vbk).unwrap().into(), true)
        .unwrap();
    let public_url = format!("s3://{public}/{key}");
    let private_url = put(&client(), &vbk, &key);
    // a wrong secret in the environment: unsigned requests do not use it
    let env = [("AWS_SECRET_ACCESS_KEY", "not-the-secret")];
    let bound = Duration::from_secs(60);
    for args in [
        vec!["--no-sign-request", "verify", public_url.as_str()],
        vec!["verify", public_url.as_str(), "--no-sign-request"],
    ] {
        let (o, _) = run_env(&args, &env, bound);
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(out.starts_with(&format!("{public_url}: OK (")), "{out}");
    }
    let (o, _) = run_env(&["verify", &public_url], &env, bound);
    assert_eq!(o.status.code(), Some(1), "signed with a wrong secret");
    let (o, _) = run_env(&["--no-sign-request", "verify", &private_url], &[], bound);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(&private_url), "{err}");
}

/// `(output path under dir, voxels of level 0)` of every container under `dir`, sorted.
fn batch_outputs(dir: &Path, scratch: &Path) -> Vec<(String, Vec<u8>)> {
    let mut stack = vec![dir.to_path_buf()];
    let mut v = Vec::new();
    while let Some(d) = stack.pop() {
        for p in std::fs::read_dir(&d).unwrap().flatten().map(|e| e.path()) {
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "vbk") {
                let name = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                v.push((name, voxels(&p, "0", scratch)));
            }
        }
    }
    v.sort();
    v
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn batch_of_an_s3_root_and_of_a_manifest_of_s3_urls_equals_the_local_batch() {
    let c = client();
    let d = tempfile::tempdir().unwrap();
    let (_, vbk) = container(d.path(), 24, 16);
    let root = d.path().join("root");
    std::fs::create_dir_all(root.join("series")).unwrap();
    ok(&[
        "extract",
        s(&vbk),
        "--level",
        "0",
        "-o",
        s(&root.join("a.nrrd")),
    ]);
    ok(&[
        "extract",
        s(&vbk),
        "--level",
        "0",
        "-o",
        s(&root.join("b.nii")),
    ]);
    for z in 0..5 {
        std::fs::write(root.join(format!("series/s{z}.dcm")), dicom_slice(z)).unwrap();
    }
    // two Zarr stores: a folder named `….zarr` and an OME-Zarr store in a folder of another name
    let codecs = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/zarr/codecs");
    let stores = [
        ("v3_sharded.zarr", "z/v3_sharded.zarr"),
        ("blosc_v04.ome.zarr", "scan"),
    ];
    for (name, at) in stores {
        common::copy_tree(&codecs.join(name), &root.join(at));
    }
    let pre = format!("{}root/", prefix("batch"));
    for (_, at) in stores {
        put_tree(&c, &root.join(at), &format!("{pre}{at}/"));
    }
    for rel in [
        "a.nrrd",
        "b.nii",
        "series/s0.dcm",
        "series/s1.dcm",
        "series/s2.dcm",
        "series/s3.dcm",
        "series/s4.dcm",
    ] {
        put(&c, &root.join(rel), &format!("{pre}{rel}"));
    }
    let url = format!("s3://{}/{pre}", bucket());
    let (lo, ro) = (d.path().join("local-out"), d.path().join("remote-out"));
    ok(&["batch", s(&root), "-o", s(&lo), "--quiet"]);
    ok(&["batch", &url, "-o", s(&ro), "--quiet"]);
    let local = batch_outputs(&lo, d.path());
    assert_eq!(
        local.len(),
        5,
        "{:?}",
        local.iter().map(|x| &x.0).collect::<Vec<_>>()
    );
    assert_eq!(local, batch_outputs(&ro, d.path()));
    // nothing inside a store is listed as an input of its own
    let report = std::fs::read_to_string(ro.join("batch-report.jsonl")).unwrap();
    assert!(!report.contains("skipped-unknown"), "{report}");
    assert_eq!(report.lines().count(), 5, "{report}");
    // each file item's input_bytes, as the local batch counts them
    let input_bytes = |dir: &Path| -> Vec<(String, u64)> {
        let mut v: Vec<(String, u64)> = std::fs::read_to_string(dir.join("batch-report.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .filter(|l| !l["key"].as_str().unwrap().contains(".zarr") && l["key"] != "scan")
            .map(|l| {
                (
                    l["output"].as_str().unwrap().to_string(),
                    l["input_bytes"].as_u64().unwrap(),
                )
            })
            .collect();
        v.sort();
        v
    };
    let local_bytes = input_bytes(&lo);
    assert_eq!(local_bytes.len(), 3, "{local_bytes:?}");
    assert!(local_bytes.iter().all(|(_, n)| *n > 0), "{local_bytes:?}");
    assert_eq!(input_bytes(&ro), local_bytes);
    // a manifest whose inputs are URLs
    let m = d.path().join("m.csv");
    std::fs::write(
        &m,
        format!("input,output\n{url}a.nrrd,a.vbk\n{url}series/,s.vbk\n"),
    )
    .unwrap();
    let mo = d.path().join("manifest-out");
    ok(&["batch", "--manifest", s(&m), "-o", s(&mo), "--quiet"]);
    let got = batch_outputs(&mo, d.path());
    assert_eq!(got.len(), 2);
    assert!(local.iter().any(|x| x.1 == got[0].1), "a.nrrd");
    assert!(local.iter().any(|x| x.1 == got[1].1), "the series");
    // run again: every item is complete; then one input object changes (same size, other
    // bytes, so another entity tag): that item alone is converted again
    // the report gains a line per item and run: the last run's are its last 5
    let statuses = || -> Vec<(String, String)> {
        let text = std::fs::read_to_string(ro.join("batch-report.jsonl")).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let mut v: Vec<(String, String)> = lines[lines.len().saturating_sub(5)..]
            .iter()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
            .map(|l| {
                let input = l["input"].as_str().unwrap().to_string();
                (input, l["status"].as_str().unwrap().to_string())
            })
            .collect();
        v.sort();
        v
    };
    ok(&["batch", &url, "-o", s(&ro), "--quiet"]);
    let again = statuses();
    assert_eq!(again.len(), 5, "{again:?}");
    assert!(
        again.iter().all(|(_, st)| st == "skipped-complete"),
        "{again:?}"
    );
    let mut changed = std::fs::read(root.join("a.nrrd")).unwrap();
    *changed.last_mut().unwrap() ^= 0x5a;
    c.put(&format!("{pre}a.nrrd"), changed.into(), true)
        .unwrap();
    ok(&["batch", &url, "-o", s(&ro), "--quiet"]);
    let after = statuses();
    for (input, st) in &after {
        let want = if input.ends_with("a.nrrd") {
            "done"
        } else {
            "skipped-complete"
        };
        assert_eq!(st, want, "{input}: {after:?}");
    }
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn a_regress_case_whose_input_is_an_object_matches_the_golden_rendered_locally() {
    let c = client();
    let d = tempfile::tempdir().unwrap();
    let (_, vbk) = container(d.path(), 32, 16);
    let url = put(&c, &vbk, &format!("{}v.vbk", prefix("regress")));
    std::fs::create_dir(d.path().join("g")).unwrap();
    let golden = d.path().join("g/mip.png");
    let args = ["--mode", "mip", "--size", "24x20", "--azimuth", "25"];
    let mut a = vec!["render", s(&vbk), "-o", s(&golden)];
    a.extend(args);
    ok(&a);
    let suite = d.path().join("SUITE.toml");
    std::fs::write(
        &suite,
        format!(
            "[defaults]\nchecks = {{ max-rmse = 0 }}\n\n[[case]]\nname = \"remote\"\ninput = \"{url}\"\nargs = {args:?}\ngolden = \"g/mip.png\"\n"
        ),
    )
    .unwrap();
    let text = ok(&["regress", s(&suite)]);
    assert!(
        text.lines()
            .any(|l| l.starts_with("pass") && l.contains("remote")),
        "{text}"
    );
}

/// Puts every file under the local folder `from` below the key prefix `to` (ending in `/`).
fn put_tree(c: &S3Client, from: &Path, to: &str) {
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if p.is_dir() {
            put_tree(c, &p, &format!("{to}{name}/"));
        } else {
            put(c, &p, &format!("{to}{name}"));
        }
    }
}

/// `convert` of `local` and of `remote` (the same input in the test bucket) give containers
/// with the same voxels at level 0, and the same `inspect --json` (levels and their checksums)
/// but for provenance.
fn same_convert(local: &Path, remote: &str, dir: &Path, tag: &str) {
    let a = dir.join(format!("{tag}-local.vbk"));
    let b = dir.join(format!("{tag}-remote.vbk"));
    for (input, out) in [(s(local), &a), (remote, &b)] {
        ok(&[
            "convert",
            input,
            "-o",
            s(out),
            "--quiet",
            "--brick-size",
            "16",
        ]);
    }
    assert_eq!(
        voxels(&a, "0", dir),
        voxels(&b, "0", dir),
        "{tag}: level 0 of the conversion of {remote} differs from the local one"
    );
    let (mut l, mut r) = (inspect_json(s(&a)), inspect_json(s(&b)));
    for v in [&mut l, &mut r] {
        for k in ["provenance", "file_bytes"] {
            v.as_object_mut().unwrap().remove(k);
        }
        if let Some(m) = v["source_metadata"].as_object_mut() {
            m.remove("nifti.data_file");
        }
    }
    assert_eq!(l, r, "{tag}");
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn convert_of_tiff_nifti_pair_and_zarr_objects_equals_the_local_convert() {
    let c = client();
    let d = tempfile::tempdir().unwrap();
    let fx = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    let pre = prefix("more-inputs");
    // multi-page TIFFs (LZW strips; an ImageJ file) and a folder of slices (a prefix)
    for name in ["mp_u16_lzw.tif", "ij_u16.tif", "mp_f32_tiled_deflate.tif"] {
        let local = fx.join("tiff").join(name);
        let url = put(&c, &local, &format!("{pre}{name}"));
        same_convert(&local, &url, d.path(), name);
    }
    let slices = fx.join("tiff/slices");
    put_tree(&c, &slices, &format!("{pre}slices/"));
    same_convert(
        &slices,
        &s3_common::url(&format!("{pre}slices/")),
        d.path(),
        "tiff slices",
    );
    // NIfTI pairs, named by either half
    for (hdr, img) in [
        ("nib_pair_i16.hdr", "nib_pair_i16.img"),
        ("nib_pair_gz.hdr.gz", "nib_pair_gz.img.gz"),
    ] {
        for f in [hdr, img] {
            put(&c, &fx.join("nifti").join(f), &format!("{pre}{f}"));
        }
        for f in [hdr, img] {
            let url = s3_common::url(&format!("{pre}{f}"));
            same_convert(&fx.join("nifti").join(f), &url, d.path(), f);
        }
    }
    // OME-Zarr stores by zarr-python / ome-zarr-py: NGFF 0.5 sharded (inner chunks read by
    // range), 0.4 with blosc, a plain v3 gzip array; named with and without a trailing `/`
    for (store, spelled) in [
        ("sharded_v05.ome.zarr", "sharded_v05.ome.zarr"),
        ("blosc_v04.ome.zarr", "blosc_v04.ome.zarr/"),
        ("v3_gzip.zarr", "v3_gzip.zarr/"),
    ] {
        let local = fx.join("zarr/codecs").join(store);
        put_tree(&c, &local, &format!("{pre}{store}/"));
        let url = s3_common::url(&format!("{pre}{spelled}"));
        same_convert(&local, &url, d.path(), store);
    }
    // volbrick's own sharded export, converted back from the bucket
    let (_, vbk) = container(d.path(), 48, 16);
    let zarr = d.path().join("own.ome.zarr");
    ok(&["extract", s(&vbk), "-o", s(&zarr), "--ngff", "0.5"]);
    put_tree(&c, &zarr, &format!("{pre}own.ome.zarr/"));
    same_convert(
        &zarr,
        &s3_common::url(&format!("{pre}own.ome.zarr")),
        d.path(),
        "own export",
    );
}
