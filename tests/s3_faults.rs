//! Fault injection: the real `volbrick` binary talks to the real S3 server (SeaweedFS, started
//! by `bash tests/s3/run.sh`, which runs these with `--ignored`) through `tests/s3/faultproxy.py`,
//! a proxy that answers 503/500/SlowDown, cuts bodies, or stalls. Retried faults must give the
//! same results as no faults; a wrong secret must fail on the first answer; a stall must end in
//! an error naming the `s3://` URL within a bound. Without the server (or python3 for the proxy)
//! these fail, never pass. The credential-lookup test needs neither and always runs.
mod common;
#[path = "common/s3.rs"]
mod s3_common;
use s3_common::{client, endpoint, url};

/// A key prefix of this test and run.
fn prefix(test: &str) -> String {
    s3_common::prefix("faults", test)
}
use common::s;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_volbrick");

/// The longest a command may take when every request stalls: the client's stall bound (30 s)
/// per attempt, retried within 60 s, plus slack for a loaded machine.
const STALL_BOUND: Duration = Duration::from_secs(120);

/// The proxy process; killed when dropped.
struct Proxy {
    child: Child,
    port: u16,
    log: PathBuf,
    _dir: tempfile::TempDir,
}

impl Proxy {
    fn start(mode: &str, count: u32) -> Proxy {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("requests.log");
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/s3/faultproxy.py");
        let mut child = Command::new("python3")
            .arg(&script)
            .args(["--upstream", &endpoint(), "--mode", mode])
            .args(["--count", &count.to_string(), "--log", s(&log)])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start python3 {}: {e}", script.display()));
        let mut line = String::new();
        std::io::BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let port = line
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("faultproxy.py printed {line:?}, not its port"));
        Proxy {
            child,
            port,
            log,
            _dir: dir,
        }
    }

    fn endpoint(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    /// Every request the proxy saw: (method, path, fault or "-").
    fn seen(&self) -> Vec<(String, String, String)> {
        std::fs::read_to_string(&self.log)
            .unwrap_or_default()
            .lines()
            .map(|l| {
                let v: Vec<&str> = l.split(' ').collect();
                (v[0].into(), v[1].into(), v[2].into())
            })
            .collect()
    }

    fn faults(&self) -> usize {
        self.seen().iter().filter(|r| r.2 != "-").count()
    }
}

impl Drop for Proxy {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Runs volbrick with `env` set on top of the test's (the server's AWS_* from run.sh).
fn run(args: &[&str], env: &[(&str, &str)]) -> (Output, Duration) {
    let t = Instant::now();
    let mut cmd = Command::new(BIN);
    cmd.args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let o = cmd.output().unwrap();
    (o, t.elapsed())
}

fn ok(args: &[&str], env: &[(&str, &str)]) -> String {
    let (o, _) = run(args, env);
    assert!(
        o.status.success(),
        "{args:?} {env:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A deterministic u16 volume of 40³ voxels as raw bytes.
fn raw_bytes() -> Vec<u8> {
    raw_cube(40)
}

/// A deterministic u16 volume of `n`³ voxels as raw bytes.
fn raw_cube(n: usize) -> Vec<u8> {
    let mut b = Vec::with_capacity(n * n * n * 2);
    let mut x: u32 = 777;
    for z in 0..n {
        for y in 0..n {
            for i in 0..n {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                let d = ((i * i + y * y + z * z) as f64).sqrt() as u32;
                b.extend_from_slice(&((d * 41 + ((x >> 16) & 31)) as u16).to_le_bytes());
            }
        }
    }
    b
}

const DIMS: &str = "40,40,40";

fn convert_args<'a>(inp: &'a str, out: &'a str) -> Vec<&'a str> {
    convert_dims(inp, DIMS, out)
}

fn convert_dims<'a>(inp: &'a str, dims: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "convert",
        inp,
        "--dims",
        dims,
        "--type",
        "u16",
        "--brick-size",
        "16",
        "-o",
        out,
        "--quiet",
    ]
}

/// Puts a raw volume and its container (converted locally) under a fresh prefix.
/// Returns (prefix, raw URL, container URL).
fn setup(test: &str) -> (String, String, String) {
    let c = client();
    let d = tempfile::tempdir().unwrap();
    let raw = d.path().join("v.raw");
    std::fs::write(&raw, raw_bytes()).unwrap();
    let vbk = d.path().join("v.vbk");
    ok(&convert_args(s(&raw), s(&vbk)), &[]);
    let p = prefix(test);
    c.put(&format!("{p}v.raw"), raw_bytes().into(), true)
        .unwrap();
    c.put(
        &format!("{p}v.vbk"),
        std::fs::read(&vbk).unwrap().into(),
        true,
    )
    .unwrap();
    (
        p.clone(),
        url(&format!("{p}v.raw")),
        url(&format!("{p}v.vbk")),
    )
}

/// `inspect --json` of `input` with `env`.
fn inspect(input: &str, env: &[(&str, &str)]) -> serde_json::Value {
    serde_json::from_str(&ok(&["inspect", input, "--json"], env)).unwrap()
}

fn object(key: &str) -> Vec<u8> {
    client().get(key, 1 << 30).unwrap().to_vec()
}

/// Checks that inspect, verify and convert through a proxy in `mode` (faulting its first
/// `count` matching requests) give what they give without the proxy, and that the faults
/// happened.
fn same_results_through(mode: &str, count: u32) {
    let (p, raw, vbk) = setup(mode);
    let want_inspect = inspect(&vbk, &[]);
    let direct = format!("{p}direct.vbk");
    ok(&convert_args(&raw, &url(&direct)), &[]);

    let px = Proxy::start(mode, count);
    let e = px.endpoint();
    let env = [("AWS_ENDPOINT_URL", e.as_str())];
    assert_eq!(inspect(&vbk, &env), want_inspect, "inspect through {mode}");
    assert_eq!(px.faults(), count as usize, "{mode}: {:?}", px.seen());
    drop(px);

    let px = Proxy::start(mode, count);
    let e = px.endpoint();
    let env = [("AWS_ENDPOINT_URL", e.as_str())];
    let out = ok(&["verify", &vbk], &env);
    assert!(out.starts_with(&format!("{vbk}: OK (")), "{mode}: {out}");
    assert_eq!(px.faults(), count as usize, "{mode}: {:?}", px.seen());
    drop(px);

    let px = Proxy::start(mode, count);
    let e = px.endpoint();
    let env = [("AWS_ENDPOINT_URL", e.as_str())];
    let via = format!("{p}via-proxy.vbk");
    ok(&convert_args(&raw, &url(&via)), &env);
    assert_eq!(px.faults(), count as usize, "{mode}: {:?}", px.seen());
    assert_eq!(object(&via), object(&direct), "convert through {mode}");
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn answers_503_are_retried_and_give_the_same_results() {
    same_results_through("503", 3);
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn answers_500_are_retried_and_give_the_same_results() {
    same_results_through("500", 3);
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn slowdown_throttling_is_retried_and_gives_the_same_results() {
    same_results_through("slowdown", 3);
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn connections_reset_mid_body_are_resumed_and_give_the_same_results() {
    same_results_through("reset", 2);
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn a_wrong_secret_fails_on_the_first_answer_without_retries() {
    let (_, _, vbk) = setup("secret");
    let px = Proxy::start("pass", 0);
    let e = px.endpoint();
    let (o, took) = run(
        &["inspect", &vbk, "--json"],
        &[
            ("AWS_ENDPOINT_URL", e.as_str()),
            ("AWS_SECRET_ACCESS_KEY", "not-the-secret"),
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(&vbk), "{err}");
    assert_eq!(px.seen().len(), 1, "requests: {:?}", px.seen());
    assert!(took < Duration::from_secs(10), "took {took:?}");
    eprintln!("wrong secret: exit 1 after {took:?}, 1 request: {err}");
}

/// A command through a proxy in a stalling mode ends with exit 1 naming the URL within
/// [`STALL_BOUND`].
fn stall_ends_in_an_error(mode: &str, args: &[&str], shown: &str) {
    let px = Proxy::start(mode, 0);
    let e = px.endpoint();
    let (o, took) = run(args, &[("AWS_ENDPOINT_URL", e.as_str())]);
    let err = String::from_utf8_lossy(&o.stderr);
    eprintln!(
        "{mode}: {args:?} exit {:?} after {took:?}, {} requests: {err}",
        o.status.code(),
        px.seen().len()
    );
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(shown), "{err}");
    assert!(took < STALL_BOUND, "{mode}: took {took:?}");
    assert!(px.faults() >= 1, "{:?}", px.seen());
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn a_server_that_never_answers_ends_in_an_error_naming_the_url() {
    let (_, _, vbk) = setup("stall");
    stall_ends_in_an_error("stall", &["inspect", &vbk, "--json"], &vbk);
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn a_body_that_stops_midway_ends_in_an_error_naming_the_url() {
    let (_, _, vbk) = setup("stallbody");
    stall_ends_in_an_error("stall-body", &["verify", &vbk], &vbk);
}

/// No keys, no profile, no web identity or container endpoint, and a metadata service that is
/// a closed port or a listener that never answers: the lookup fails within seconds, listing
/// what it tried. Needs no server.
#[test]
fn no_credentials_and_no_metadata_service_fail_within_seconds_saying_what_was_tried() {
    let home = tempfile::tempdir().unwrap();
    let closed = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    // accepts connections (the kernel's backlog) and never answers
    let blackhole = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let hole = blackhole.local_addr().unwrap().port();
    let target = "s3://volbrick-nocreds/some/key.vbk";
    for port in [closed, hole] {
        let imds = format!("http://127.0.0.1:{port}");
        let mut cmd = Command::new(BIN);
        cmd.args(["inspect", target]);
        for (k, _) in std::env::vars() {
            if k.starts_with("AWS_") {
                cmd.env_remove(k);
            }
        }
        cmd.env("HOME", home.path())
            .env("AWS_EC2_METADATA_SERVICE_ENDPOINT", &imds);
        let t = Instant::now();
        let o = cmd.output().unwrap();
        let took = t.elapsed();
        let err = String::from_utf8_lossy(&o.stderr);
        eprintln!(
            "metadata at {imds}: exit {:?} after {took:?}: {err}",
            o.status.code()
        );
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(took < Duration::from_secs(5), "took {took:?}: {err}");
        for want in [
            target,
            "no AWS credentials",
            "AWS_ACCESS_KEY_ID",
            "profile 'default'",
            "AWS_WEB_IDENTITY_TOKEN_FILE",
            &format!("instance metadata service at {imds}"),
            "--no-sign-request",
        ] {
            assert!(err.contains(want), "missing {want:?} in: {err}");
        }
    }
    drop(blackhole);
}

/// What the proxy saw, as "N requests (M GET, K HEAD, …)".
fn tally(px: &Proxy) -> (usize, String) {
    let seen = px.seen();
    let mut by: std::collections::BTreeMap<&str, usize> = Default::default();
    for r in &seen {
        *by.entry(r.0.as_str()).or_default() += 1;
    }
    let parts: Vec<String> = by.iter().map(|(m, n)| format!("{n} {m}")).collect();
    (seen.len(), parts.join(", "))
}

/// `remote_requests=N remote_bytes=B` of a `render --stats` line.
fn remote_stats(stderr: &str) -> (usize, u64) {
    let field = |name: &str| -> u64 {
        let at = stderr
            .rfind(name)
            .unwrap_or_else(|| panic!("no {name} in {stderr}"));
        stderr[at + name.len()..]
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    (field("remote_requests=") as usize, field("remote_bytes="))
}

/// Requests of a convert (S3 in and out) and of renders, counted at the proxy; the counts
/// `render --stats` prints must be the proxy's. Prints the figures of docs/object-storage.md
/// ("Costs"): `bash tests/s3/run.sh --test s3_faults costs -- --nocapture`.
#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn costs_of_a_convert_and_of_renders_counted_at_the_proxy() {
    let c = client();
    let p = prefix("costs");
    let raw = raw_cube(128);
    c.put(&format!("{p}v.raw"), raw.clone().into(), true)
        .unwrap();
    let d = tempfile::tempdir().unwrap();

    let px = Proxy::start("pass", 0);
    let e = px.endpoint();
    let env = [("AWS_ENDPOINT_URL", e.as_str())];
    let out = format!("{p}v.vbk");
    ok(
        &convert_dims(&url(&format!("{p}v.raw")), "128,128,128", &url(&out)),
        &env,
    );
    let stored = c.head(&out).unwrap().size;
    let (n, by) = tally(&px);
    eprintln!(
        "COST convert s3 raw ({} bytes, 128³ u16, bricks of 16) -> s3 vbk ({stored} bytes): {n} requests ({by})",
        raw.len()
    );
    assert!(n >= 3, "{:?}", px.seen());
    drop(px);

    for (name, view) in [
        ("full view", vec!["--size", "256x256"]),
        (
            "zoomed",
            vec!["--size", "64x64", "--fov", "12", "--lod", "0"],
        ),
    ] {
        let px = Proxy::start("pass", 0);
        let e = px.endpoint();
        let png = d.path().join("r.png");
        let u = url(&out);
        let mut a = vec!["render", u.as_str(), "-o", s(&png), "--force", "--stats"];
        a.extend(&view);
        let (o, _) = run(&a, &[("AWS_ENDPOINT_URL", e.as_str())]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        let (req, bytes) = remote_stats(&err);
        let (n, by) = tally(&px);
        eprintln!("COST render {name}: remote_requests={req} remote_bytes={bytes}; proxy: {n} requests ({by}); {}", err.lines().find(|l| l.starts_with("stats ")).unwrap_or(""));
        assert_eq!(
            req,
            n,
            "render --stats and the proxy disagree: {err} {:?}",
            px.seen()
        );
        assert!(bytes <= stored, "{bytes} > {stored}");
    }
}

/// An NRRD file of `n`³ u16 voxels (raw encoding).
fn nrrd_bytes(n: usize, seed: u32) -> Vec<u8> {
    let mut b = format!(
        "NRRD0004\ntype: uint16\ndimension: 3\nsizes: {n} {n} {n}\nencoding: raw\nendian: little\n\n"
    )
    .into_bytes();
    let mut x = seed;
    for _ in 0..n * n * n {
        x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
        b.extend_from_slice(&(((x >> 16) & 1023) as u16).to_le_bytes());
    }
    b
}

/// The cluster example of docs/object-storage.md: two Kubernetes-style shards
/// (`JOB_COMPLETION_INDEX` with `--shards 2`) read an `s3://` ROOT and write an `s3://`
/// OUT_DIR from an empty working folder (no shared volume); together they write what one
/// local batch of the same tree writes, and `batch-report` of the prefix says all done.
#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn indexed_job_shards_batch_from_s3_to_s3_as_a_local_batch() {
    let c = client();
    let p = prefix("shards");
    let d = tempfile::tempdir().unwrap();
    let tree = d.path().join("tree");
    for i in 0..4u32 {
        let rel = format!("d{}/v{i}.nrrd", i % 2);
        let bytes = nrrd_bytes(24, 50 + i);
        std::fs::create_dir_all(tree.join(format!("d{}", i % 2))).unwrap();
        std::fs::write(tree.join(&rel), &bytes).unwrap();
        c.put(&format!("{p}in/{rel}"), bytes.into(), true).unwrap();
    }
    let local = d.path().join("out");
    ok(&["batch", s(&tree), "-o", s(&local), "-q"], &[]);

    let empty = tempfile::tempdir().unwrap();
    let (root, out) = (url(&format!("{p}in/")), url(&format!("{p}out/")));
    for k in ["0", "1"] {
        let o = Command::new(BIN)
            .args(["batch", &root, "-o", &out, "--shards", "2", "-q"])
            .env("JOB_COMPLETION_INDEX", k)
            .current_dir(empty.path())
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "shard {k}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    assert_eq!(std::fs::read_dir(empty.path()).unwrap().count(), 0);
    // the containers differ only in the input named by their provenance: compare the voxels
    // (one level: 24³ fits one brick)
    let x = d.path().join("x");
    std::fs::create_dir(&x).unwrap();
    for rel in ["d0/v0.vbk", "d1/v1.vbk", "d0/v2.vbk", "d1/v3.vbk"] {
        let remote = url(&format!("{p}out/{rel}"));
        let want = local.join(rel);
        for level in ["0"] {
            let (a, b) = (x.join("a.raw"), x.join("b.raw"));
            for (from, to) in [(remote.as_str(), &a), (s(&want), &b)] {
                ok(
                    &[
                        "extract",
                        from,
                        "--level",
                        level,
                        "-o",
                        s(to),
                        "--force",
                        "-q",
                    ],
                    &[],
                );
            }
            let same = std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap();
            assert!(same, "{rel} level {level}: the voxels differ");
        }
    }
    // each shard's report (batch-report.K-of-2.jsonl) says its items are done; together all 4
    let mut done = Vec::new();
    for k in 0..2 {
        let text = object(&format!("{p}out/batch-report.{k}-of-2.jsonl"));
        for line in String::from_utf8(text).unwrap().lines() {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            assert_eq!(v["status"], "done", "{line}");
            assert_eq!(v["shard"], format!("{k}/2"), "{line}");
            done.push(v["output"].as_str().unwrap().to_string());
        }
    }
    done.sort();
    assert_eq!(done, ["d0/v0.vbk", "d0/v2.vbk", "d1/v1.vbk", "d1/v3.vbk"]);
    // `batch-report` of the prefix merges both reports and the plan; of one report object, it
    // reads that report (and finds the other shard's items missing)
    let all: serde_json::Value = serde_json::from_str(&ok(
        &["batch-report", &url(&format!("{p}out/")), "--json"],
        &[],
    ))
    .unwrap();
    assert_eq!(all["ok"], true, "{all}");
    assert_eq!(all["counts"]["done"], 4, "{all}");
    assert_eq!(all["counts"]["missing"], 0, "{all}");
    assert_eq!(all["reports"].as_array().unwrap().len(), 2, "{all}");
    let one_url = url(&format!("{p}out/batch-report.0-of-2.jsonl"));
    let (o, _) = run(&["batch-report", &one_url, "--json"], &[]);
    assert_eq!(o.status.code(), Some(1), "items of shard 1 are missing");
    let one: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(one["counts"]["done"], 2, "{one}");
    assert_eq!(one["counts"]["missing"], 2, "{one}");
}
