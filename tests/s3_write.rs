//! `volbrick` writing `s3://` outputs, against the real S3 server that `bash tests/s3/run.sh`
//! starts (SeaweedFS with signature checks; it sets `VOLBRICK_S3_TEST_*` and `AWS_*` and runs
//! these with `--ignored`). Without the server they are ignored, never passed; run without it
//! they fail saying so.
mod common;
#[path = "common/s3.rs"]
mod s3_common;
use s3_common::{client, url};

/// A key prefix of this test and run.
fn prefix(test: &str) -> String {
    s3_common::prefix("w", test)
}

use common::{ok, s};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use volbrick_s3::{S3Client, MIN_PART_SIZE};

/// Incompressible u16 voxels (a xorshift stream), `nx*ny*nz` of them, written to `path`.
fn noise(path: &std::path::Path, n: usize, seed: u64) {
    let mut x = seed | 1;
    let v: Vec<u8> = (0..n * 2)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect();
    std::fs::write(path, v).unwrap();
}

fn convert_args<'a>(inp: &'a str, dims: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "convert",
        inp,
        "--dims",
        dims,
        "--type",
        "u16",
        "--no-fsync",
        "-q",
        "-o",
        out,
    ]
}

fn volbrick_env(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_volbrick"));
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn convert_to_s3_is_the_local_container_byte_for_byte_and_never_overwrites_without_force() {
    let c = client();
    let p = prefix("convert");
    let dir = tempfile::tempdir().unwrap();
    // 256×256×160 u16 of noise: about 21 MB of level 0 stored raw, so the object takes two
    // 16 MiB parts and the superblock's part goes up last
    let inp = dir.path().join("noise.raw");
    noise(&inp, 256 * 256 * 160, 5);
    let local = dir.path().join("local.vbk");
    let key = format!("{p}ct.vbk");
    let remote = url(&key);
    ok(&convert_args(s(&inp), "256,256,160", s(&local)));
    ok(&convert_args(s(&inp), "256,256,160", &remote));
    let want = std::fs::read(&local).unwrap();
    assert!(want.len() as u64 > MIN_PART_SIZE && (want.len() as u64) < 2 * MIN_PART_SIZE);
    let info = c.head(&key).unwrap();
    assert_eq!(info.size, want.len() as u64);
    let got = c.get(&key, 1 << 30).unwrap();
    assert!(
        got[..] == want[..],
        "the object differs from the local container"
    );
    // a multipart object's entity tag ends in "-PARTS": two parts of at least 16 MiB
    let etag = info.etag.unwrap_or_default();
    assert!(
        etag.trim_matches('"').ends_with("-2"),
        "expected a two-part upload, the entity tag is {etag}"
    );
    assert!(c.list_uploads(&key).unwrap().is_empty());

    // no overwrite without --force: exit 1, "exists", the URL; the object is unchanged
    let small = common::sphere(dir.path(), 16);
    let o = common::volbrick(&[
        "convert",
        s(&dir.path().join("sphere.raw")),
        "--dims",
        "40,40,40",
        "--type",
        "u8",
        "-q",
        "-o",
        &remote,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("exists") && err.contains(&remote), "{err}");
    assert_eq!(c.head(&key).unwrap().size, want.len() as u64);
    // --force replaces it (with the small sphere's container, as converted locally)
    ok(&[
        "convert",
        s(&dir.path().join("sphere.raw")),
        "--dims",
        "40,40,40",
        "--type",
        "u8",
        "--brick-size",
        "16",
        "--no-fsync",
        "-q",
        "--force",
        "-o",
        &remote,
    ]);
    let small = std::fs::read(small).unwrap();
    assert!(c.get(&key, 1 << 30).unwrap()[..] == small[..]);
    assert!(c.list_uploads(&key).unwrap().is_empty());
}

/// Starts a convert of 64 MiB of noise to `remote` and waits until its multipart upload exists.
fn convert_until_uploading(
    c: &S3Client,
    inp: &str,
    remote: &str,
    key: &str,
) -> std::process::Child {
    let child = Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .args(convert_args(inp, "512,512,128", remote))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while c.list_uploads(key).unwrap().is_empty() {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "the convert started no upload"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn a_killed_convert_leaves_no_object_and_the_next_run_aborts_its_upload() {
    let c = client();
    let p = prefix("killed");
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("noise.raw");
    noise(&inp, 512 * 512 * 128, 9);
    let key = format!("{p}ct.vbk");
    let remote = url(&key);
    let mut child = convert_until_uploading(&c, s(&inp), &remote, &key);
    // SIGKILL: no handler, no destructor runs
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !c.exists(&key).unwrap(),
        "a killed upload must leave no object"
    );
    let stale = c.list_uploads(&key).unwrap();
    assert_eq!(stale.len(), 1, "{stale:?}");
    // the next run aborts the stale upload and succeeds
    ok(&convert_args(s(&inp), "512,512,128", &remote));
    assert!(c.list_uploads(&key).unwrap().is_empty());
    let local = dir.path().join("local.vbk");
    ok(&convert_args(s(&inp), "512,512,128", s(&local)));
    let want = std::fs::read(&local).unwrap();
    let info = c.head(&key).unwrap();
    assert_eq!(info.size, want.len() as u64);
    assert!(c.get(&key, 1 << 30).unwrap()[..] == want[..]);
    // parts of 16 MiB: as many as 16 MiB pieces of the object
    let parts = want.len().div_ceil(MIN_PART_SIZE as usize);
    let etag = info.etag.unwrap_or_default();
    assert!(
        etag.trim_matches('"').ends_with(&format!("-{parts}")),
        "expected {parts} parts of 16 MiB, the entity tag is {etag}"
    );
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn sigterm_aborts_the_upload() {
    let c = client();
    let p = prefix("sigterm");
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("noise.raw");
    noise(&inp, 512 * 512 * 128, 13);
    let key = format!("{p}ct.vbk");
    let remote = url(&key);
    let child = convert_until_uploading(&c, s(&inp), &remote, &key);
    let pid = libc::pid_t::try_from(child.id()).unwrap();
    // SAFETY: signalling the child this test spawned and has not reaped.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        !c.exists(&key).unwrap(),
        "an interrupted upload must leave no object"
    );
    assert!(
        c.list_uploads(&key).unwrap().is_empty(),
        "the signal handler must abort the upload"
    );
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn wrong_credentials_and_a_dead_endpoint_exit_1_naming_the_url_quickly() {
    let p = prefix("errors");
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("noise.raw");
    noise(&inp, 32 * 32 * 32, 3);
    let remote = url(&format!("{p}x.vbk"));
    let args = convert_args(s(&inp), "32,32,32", &remote);
    for env in [
        vec![("AWS_SECRET_ACCESS_KEY", "not-the-secret")],
        vec![("AWS_ENDPOINT_URL", "http://127.0.0.1:9")],
    ] {
        let t = Instant::now();
        let o = volbrick_env(&args, &env);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "{env:?} took {:?}",
            t.elapsed()
        );
        assert_eq!(o.status.code(), Some(1), "{env:?}: {err}");
        assert!(err.contains(&remote), "{env:?}: {err}");
    }
    assert!(!client().exists(&format!("{p}x.vbk")).unwrap());
}

/// Every file under `dir`, by its path relative to it.
fn tree(dir: &std::path::Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// Every object under the prefix `p`, by its key relative to it.
fn objects(c: &S3Client, p: &str) -> std::collections::BTreeMap<String, Vec<u8>> {
    c.list(p)
        .unwrap()
        .into_iter()
        .map(|e| {
            let data = c.get(&e.key, 1 << 30).unwrap().to_vec();
            (e.key[p.len()..].to_string(), data)
        })
        .collect()
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn extract_to_s3_writes_what_a_local_extract_writes() {
    let c = client();
    let p = prefix("extract");
    let dir = tempfile::tempdir().unwrap();
    let vbk = common::sphere(dir.path(), 16);
    // raw, attached NRRD, NIfTI (plain and gzipped), MetaImage, and detached NRRD and MetaImage
    // (header and voxels: two objects each)
    for name in [
        "l0.raw", "v.nrrd", "v.nii", "v.nii.gz", "m.mha", "d.nhdr", "m.mhd",
    ] {
        let local = dir.path().join(name);
        ok(&["extract", s(&vbk), "--level", "0", "-q", "-o", s(&local)]);
        ok(&[
            "extract",
            s(&vbk),
            "--level",
            "0",
            "-q",
            "-o",
            &url(&format!("{p}{name}")),
        ]);
    }
    let mut want = tree(dir.path());
    want.retain(|k, _| k != "sphere.raw" && !k.ends_with(".vbk"));
    assert_eq!(want.len(), 9, "{:?}", want.keys());
    assert_eq!(objects(&c, &p), want);
    // no overwrite without --force
    let o = common::volbrick(&["extract", s(&vbk), "-q", "-o", &url(&format!("{p}l0.raw"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("exists") && err.contains(&url(&format!("{p}l0.raw"))),
        "{err}"
    );

    // OME-Zarr: a tree of objects, each file of the local store one object
    let local = dir.path().join("s.ome.zarr");
    let remote = url(&format!("{p}s.ome.zarr"));
    ok(&["extract", s(&vbk), "-q", "-o", s(&local)]);
    ok(&["extract", s(&vbk), "-q", "-o", &remote]);
    let store = tree(&local);
    assert!(
        store.len() > 3 && store.contains_key(".zgroup"),
        "{:?}",
        store.keys()
    );
    assert_eq!(objects(&c, &format!("{p}s.ome.zarr/")), store);
    let o = common::volbrick(&["extract", s(&vbk), "-q", "-o", &remote]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("exists") && err.contains(&remote), "{err}");
    // --force replaces it (an NGFF 0.4 store: other objects; the old ones go)
    let local04 = dir.path().join("s04.ome.zarr");
    ok(&["extract", s(&vbk), "-q", "--ngff", "0.4", "-o", s(&local04)]);
    ok(&[
        "extract",
        s(&vbk),
        "-q",
        "--ngff",
        "0.4",
        "--force",
        "-o",
        &remote,
    ]);
    assert_eq!(objects(&c, &format!("{p}s.ome.zarr/")), tree(&local04));
    // nothing is staged on local disk: with no usable temporary folder, a sharded NGFF 0.5
    // store still goes up (replacing the 0.4 one), the objects of a local export
    let local05 = dir.path().join("s05.ome.zarr");
    ok(&["extract", s(&vbk), "-q", "--ngff", "0.5", "-o", s(&local05)]);
    let o = volbrick_env(
        &[
            "extract",
            s(&vbk),
            "-q",
            "--ngff",
            "0.5",
            "--force",
            "-o",
            &remote,
        ],
        &[("TMPDIR", "/nonexistent/volbrick-no-tmp")],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(objects(&c, &format!("{p}s.ome.zarr/")), tree(&local05));
}

/// An attached NRRD of u16 noise, `n`³.
fn noise_nrrd(path: &std::path::Path, n: usize, seed: u64) {
    let mut data = format!(
        "NRRD0004\ntype: uint16\ndimension: 3\nsizes: {n} {n} {n}\nencoding: raw\nendian: little\n\n"
    )
    .into_bytes();
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let raw = path.with_extension("tmp");
    noise(&raw, n * n * n, seed);
    data.extend(std::fs::read(&raw).unwrap());
    std::fs::remove_file(raw).unwrap();
    std::fs::write(path, data).unwrap();
}

fn report(c: &S3Client, key: &str) -> Vec<serde_json::Value> {
    match c.get(key, 1 << 30) {
        Ok(b) => String::from_utf8_lossy(&b)
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| serde_json::from_str(l).unwrap())
            .collect(),
        Err(e) if e.is_not_found() => Vec::new(),
        Err(e) => panic!("{e}"),
    }
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn batch_to_s3_killed_and_resumed_writes_what_a_local_batch_writes() {
    let c = client();
    let p = prefix("batch");
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("tree");
    for i in 0..6 {
        noise_nrrd(
            &root.join(format!("d{}/v{i}.nrrd", i % 2)),
            96,
            100 + i as u64,
        );
    }
    let local = dir.path().join("out");
    let args = |out: &str| -> Vec<String> {
        ["batch", s(&root), "-o", out, "--jobs", "1", "-q"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    };
    let o = Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .args(args(s(&local)))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut want = tree(&local);
    want.retain(|k, _| k.ends_with(".vbk"));
    assert_eq!(want.len(), 6);

    let remote = url(&p);
    let report_key = format!("{p}batch-report.jsonl");
    let mut child = Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .args(args(&remote))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while report(&c, &report_key).len() < 2 {
        assert!(t.elapsed() < Duration::from_secs(120), "no report lines");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the batch ended before it was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL: no handler runs
    child.wait().unwrap();
    // A completion the killed process had sent may still land on a busy server: list until
    // two listings half a second apart agree (at most 10 s).
    let vbks = || -> Vec<String> {
        c.list(&p)
            .unwrap()
            .into_iter()
            .filter(|e| e.key.ends_with(".vbk"))
            .map(|e| e.key)
            .collect()
    };
    let mut first = vbks();
    for _ in 0..20 {
        std::thread::sleep(Duration::from_millis(500));
        let again = vbks();
        if again == first {
            break;
        }
        first = again;
    }
    assert!(
        (2..6).contains(&first.len()),
        "the kill came midway: {first:?}"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .args(args(&remote))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut got = objects(&c, &p);
    assert!(got.contains_key("batch-plan.jsonl"), "{:?}", got.keys());
    got.retain(|k, _| k.ends_with(".vbk"));
    assert_eq!(got, want, "the objects differ from the local batch's files");
    for k in got.keys() {
        assert!(
            c.list_uploads(&format!("{p}{k}")).unwrap().is_empty(),
            "{k}"
        );
    }
    // the resumed run checked the finished items' fingerprints, left them, and converted each
    // other item once
    let lines = report(&c, &report_key);
    let last: Vec<&serde_json::Value> = lines.iter().rev().take(6).collect();
    let skipped = last
        .iter()
        .filter(|l| l["status"] == "skipped-complete")
        .count();
    let done = last.iter().filter(|l| l["status"] == "done").count();
    assert_eq!((skipped, done), (first.len(), 6 - first.len()), "{last:?}");
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn render_to_s3_writes_the_local_image() {
    let c = client();
    let p = prefix("render");
    let dir = tempfile::tempdir().unwrap();
    let vbk = common::sphere(dir.path(), 16);
    for name in ["r.png", "r.exr"] {
        let local = dir.path().join(name);
        let args = ["--mode", "mip", "--size", "64x48", "-q"];
        let mut l = vec!["render", s(&vbk), "-o", s(&local)];
        l.extend(args);
        ok(&l);
        let remote = url(&format!("{p}{name}"));
        let mut r = vec!["render", s(&vbk), "-o", &remote];
        r.extend(args);
        ok(&r);
        let want = std::fs::read(&local).unwrap();
        assert!(
            c.get(&format!("{p}{name}"), 1 << 30).unwrap()[..] == want[..],
            "{name}"
        );
        let o = common::volbrick(&r);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("exists") && err.contains(&remote), "{err}");
    }
}
