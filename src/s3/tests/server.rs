//! Tests against a real S3 server (SeaweedFS, started by `bash tests/s3/run.sh`, which sets
//! `VOLBRICK_S3_TEST_ENDPOINT`, `VOLBRICK_S3_TEST_BUCKET` and the `AWS_*` variables and runs
//! these with `--ignored`). Without the server they are ignored, never passed.

mod proxy;

use std::io::{BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use bytes::Bytes;
use proxy::{Fault, Proxy};
use volbrick_s3::{
    ReaderOptions, S3Client, S3Error, S3Options, S3Url, WriterOptions, IO_SIZE, MIN_PART_SIZE,
};

const MIB: usize = 1 << 20;

fn endpoint() -> String {
    std::env::var("VOLBRICK_S3_TEST_ENDPOINT").expect(
        "VOLBRICK_S3_TEST_ENDPOINT is not set: these tests need the real S3 server that \
         `bash tests/s3/run.sh` starts",
    )
}

fn bucket() -> String {
    std::env::var("VOLBRICK_S3_TEST_BUCKET").unwrap_or_else(|_| "volbrick-test".into())
}

/// A key prefix of this test and run.
fn prefix(test: &str) -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    format!("{test}-{}-{t}/", std::process::id())
}

fn url(key: &str) -> S3Url {
    S3Url::new(&bucket(), key).unwrap()
}

/// The test server's configuration with some variables replaced.
fn env_with(over: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
    let over: Vec<(String, String)> = over
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    move |k: &str| match over.iter().find(|(o, _)| o == k) {
        Some((_, v)) => Some(v.clone()),
        None => std::env::var(k).ok(),
    }
}

fn client() -> S3Client {
    endpoint();
    S3Client::connect(&url(""), &S3Options::default()).unwrap()
}

fn quick() -> S3Options {
    S3Options {
        connect_timeout: Duration::from_secs(1),
        io_timeout: Duration::from_secs(1),
        request_timeout: Duration::from_secs(10),
        max_retries: 3,
        retry_timeout: Duration::from_secs(10),
        ..S3Options::default()
    }
}

/// Deterministic bytes: a xorshift stream seeded by `seed`.
fn pattern(len: usize, seed: u64) -> Vec<u8> {
    let mut x = seed | 1;
    (0..len)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn round_trip_put_get_ranges_list() {
    let c = client();
    let p = prefix("roundtrip");
    let data = pattern(300_000, 7);
    let key = format!("{p}a/obj.bin");
    c.put(&key, Bytes::from(data.clone()), false).unwrap();
    assert_eq!(c.head(&key).unwrap().size, data.len() as u64);
    assert_eq!(&c.get(&key, 1 << 20).unwrap()[..], &data[..]);
    let e = c.get(&key, 1000).unwrap_err().to_string();
    assert!(e.contains(&c.url(&key)) && e.contains("limit"), "{e}");
    assert_eq!(
        &c.read_range(&key, 1000..2000).unwrap()[..],
        &data[1000..2000]
    );
    let mut buf = vec![0u8; 77];
    c.read_at(&key, 299_923, &mut buf).unwrap();
    assert_eq!(&buf[..], &data[299_923..]);
    // vectored: neighbours and strangers, out of order, one empty
    let ranges = vec![
        5000..6000,
        0..10,
        10..4000,
        250_000..300_000,
        7..7,
        100..200,
    ];
    let got = c.read_ranges(&key, &ranges).unwrap();
    for (r, g) in ranges.iter().zip(&got) {
        assert_eq!(&g[..], &data[r.start as usize..r.end as usize]);
    }
    // a range past the end is an error naming the URL
    let e = c
        .read_range(&key, 299_000..400_000)
        .unwrap_err()
        .to_string();
    assert!(e.contains(&c.url(&key)), "{e}");

    c.put(
        &format!("{p}a/b/deep.txt"),
        Bytes::from_static(b"deep"),
        false,
    )
    .unwrap();
    c.put(&format!("{p}top.txt"), Bytes::from_static(b"top"), false)
        .unwrap();
    let all = c.list(&p).unwrap();
    let keys: Vec<&str> = all.iter().map(|e| e.key.as_str()).collect();
    assert_eq!(
        keys,
        vec![
            format!("{p}a/b/deep.txt"),
            format!("{p}a/obj.bin"),
            format!("{p}top.txt")
        ]
    );
    assert_eq!(all[1].size, data.len() as u64);
    let (dirs, objs) = c.list_dir(&p).unwrap();
    assert_eq!(dirs, vec![format!("{p}a/")]);
    assert_eq!(objs.len(), 1);
    assert_eq!(objs[0].key, format!("{p}top.txt"));

    // no overwrite without force; force replaces
    let e = c.put(&key, Bytes::from_static(b"x"), false).unwrap_err();
    assert!(matches!(e, S3Error::Exists { .. }), "{e}");
    assert!(e.to_string().contains("exists") && e.to_string().contains(&c.url(&key)));
    c.put(&key, Bytes::from_static(b"replaced"), true).unwrap();
    assert_eq!(&c.get(&key, 100).unwrap()[..], b"replaced");
    c.delete(&key).unwrap();
    assert!(!c.exists(&key).unwrap());
    let s = c.stats();
    assert!(
        s.requests > 10 && s.bytes_read >= 300_000 && s.bytes_written >= 300_000,
        "{s:?}"
    );
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn listing_paginates_past_1000_keys() {
    let c = client();
    let p = prefix("paginate");
    let n = 1_100;
    std::thread::scope(|s| {
        for t in 0..8 {
            let (c, p) = (c.clone(), p.clone());
            s.spawn(move || {
                for i in (t..n).step_by(8) {
                    c.put(
                        &format!("{p}slice{i:05}.dcm"),
                        Bytes::from(format!("{i}")),
                        false,
                    )
                    .unwrap();
                }
            });
        }
    });
    let all = c.list(&p).unwrap();
    assert_eq!(all.len(), n);
    for (i, e) in all.iter().enumerate() {
        assert_eq!(e.key, format!("{p}slice{i:05}.dcm"));
        assert_eq!(e.size, format!("{i}").len() as u64);
    }
    let (dirs, objs) = c.list_dir(&p).unwrap();
    assert!(dirs.is_empty());
    assert_eq!(objs.len(), n);
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn multipart_upload_of_40_mib_then_sequential_and_ranged_reads() {
    let c = client();
    let key = format!("{}big.raw", prefix("multipart"));
    let data = pattern(40 * MIB, 11);
    let mut w = c.writer(&key, WriterOptions::default()).unwrap();
    // odd-sized writes cross the part boundaries
    for chunk in data.chunks(MIB + 7) {
        w.write_all(chunk).unwrap();
    }
    assert_eq!(
        w.parts_started(),
        2,
        "two full 16 MiB parts sent while writing"
    );
    let id = w.upload_id().unwrap().to_string();
    assert_eq!(c.list_uploads(&key).unwrap(), vec![id]);
    assert!(
        !c.exists(&key).unwrap(),
        "the object must not exist before completion"
    );
    assert_eq!(w.finish().unwrap(), data.len() as u64);
    assert!(c.list_uploads(&key).unwrap().is_empty());
    assert_eq!(c.head(&key).unwrap().size, data.len() as u64);

    let before = c.stats();
    let mut r = c.reader(&key).unwrap();
    assert_eq!(r.len(), data.len() as u64);
    let mut back = Vec::new();
    r.read_to_end(&mut back).unwrap();
    assert!(back == data, "the sequential read differs");
    let after = c.stats();
    // HEAD + ceil(40 / 16) ranges
    assert_eq!(after.requests - before.requests, 1 + 3);
    // seeks across the chunk boundary
    let at = IO_SIZE - 3;
    r.seek(SeekFrom::Start(at)).unwrap();
    let mut six = [0u8; 6];
    r.read_exact(&mut six).unwrap();
    assert_eq!(&six[..], &data[at as usize..at as usize + 6]);
    r.seek(SeekFrom::End(-4)).unwrap();
    let mut tail = Vec::new();
    r.read_to_end(&mut tail).unwrap();
    assert_eq!(&tail[..], &data[data.len() - 4..]);
    assert!(r.seek(SeekFrom::Current(-(data.len() as i64) - 1)).is_err());
    // a small chunk reader with read-ahead gives the same bytes
    let mut r = c
        .reader_with(
            &key,
            ReaderOptions {
                chunk: 3 * MIB as u64 + 1,
                read_ahead: 3,
                keep: 0,
            },
        )
        .unwrap();
    let mut back = Vec::new();
    r.read_to_end(&mut back).unwrap();
    assert!(back == data);
    // nothing kept: a range read to its end is freed, and a seek back fetches it again
    let before = c.stats().requests;
    r.seek(SeekFrom::Start(5)).unwrap();
    let mut six = [0u8; 6];
    r.read_exact(&mut six).unwrap();
    assert_eq!(&six[..], &data[5..11]);
    assert!(c.stats().requests > before);
    // ranges read before are kept: seeking back and forth between them sends no request
    let mut r = c
        .reader_with(
            &key,
            ReaderOptions {
                chunk: MIB as u64,
                read_ahead: 0,
                keep: 2,
            },
        )
        .unwrap();
    let before = c.stats().requests;
    let end = data.len() as u64;
    let mut one = [0u8; 1];
    for at in [0, end - 1, 5, end - 2, 7] {
        r.seek(SeekFrom::Start(at)).unwrap();
        r.read_exact(&mut one).unwrap();
        assert_eq!(one[0], data[at as usize], "at {at}");
    }
    assert_eq!(c.stats().requests - before, 2);

    // bricks spread over the object: coalesced into at most 16 MiB requests
    let ranges: Vec<_> = (0..160u64)
        .map(|i| i * 256 * 1024..(i + 1) * 256 * 1024)
        .collect();
    let before = c.stats();
    let got = c.read_ranges(&key, &ranges).unwrap();
    assert_eq!(c.stats().requests - before.requests, 3);
    for (r, g) in ranges.iter().zip(&got) {
        assert!(g[..] == data[r.start as usize..r.end as usize]);
    }
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn owned_parts_go_up_as_they_are_and_match_copied_writes() {
    let c = client();
    let key = format!("{}owned.raw", prefix("owned"));
    let data = pattern(40 * MIB, 5);
    let p = MIN_PART_SIZE as usize;
    let mut w = c
        .writer(
            &key,
            WriterOptions {
                hold_first_part: true,
                ..WriterOptions::default()
            },
        )
        .unwrap();
    // a whole part taken from inside a larger buffer (the held first part), a second one,
    // then a partial one copied
    let mut first = vec![0u8; 3];
    first.extend_from_slice(&data[..p]);
    first.extend_from_slice(&[9; 5]);
    w.write_owned(first, 3..3 + p).unwrap();
    w.write_owned(data[p..2 * p].to_vec(), 0..p).unwrap();
    assert_eq!(w.parts_started(), 2);
    w.write_owned(data[2 * p..].to_vec(), 0..data.len() - 2 * p)
        .unwrap();
    assert!(
        w.write_owned(vec![0; 4], 2..9).is_err(),
        "a range past the buffer"
    );
    let _ = w.abort();
    let mut w = c
        .writer(
            &key,
            WriterOptions {
                hold_first_part: true,
                ..WriterOptions::default()
            },
        )
        .unwrap();
    w.write_owned(data[..p].to_vec(), 0..p).unwrap();
    w.write_owned(data[p..].to_vec(), 0..data.len() - p)
        .unwrap();
    w.patch_first(1, &[0xAB, 0xCD]).unwrap();
    assert_eq!(w.finish().unwrap(), data.len() as u64);
    let mut want = data.clone();
    want[1..3].copy_from_slice(&[0xAB, 0xCD]);
    let got = c.get(&key, data.len() as u64).unwrap();
    assert!(
        got[..] == want[..],
        "the object differs from the bytes written"
    );
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn small_writer_is_one_put_and_existing_objects_are_refused() {
    let c = client();
    let p = prefix("small");
    let key = format!("{p}report.json");
    let mut w = c.writer(&key, WriterOptions::default()).unwrap();
    w.write_all(b"{\"ok\": true}").unwrap();
    assert!(w.upload_id().is_none());
    w.finish().unwrap();
    assert_eq!(&c.get(&key, 100).unwrap()[..], b"{\"ok\": true}");
    let e = c.writer(&key, WriterOptions::default()).unwrap_err();
    assert!(matches!(e, S3Error::Exists { .. }), "{e}");
    let mut w = c
        .writer(
            &key,
            WriterOptions {
                force: true,
                ..Default::default()
            },
        )
        .unwrap();
    w.write_all(b"2").unwrap();
    w.finish().unwrap();
    assert_eq!(&c.get(&key, 100).unwrap()[..], b"2");
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn completion_is_conditional_when_another_writer_won() {
    let c = client();
    let key = format!("{}race.vbk", prefix("race"));
    let a_data = pattern(20 * MIB, 1);
    let b_data = pattern(20 * MIB, 2);
    // both open while the key is free
    let mut a = c.writer(&key, WriterOptions::default()).unwrap();
    let mut b = c.writer(&key, WriterOptions::default()).unwrap();
    a.write_all(&a_data).unwrap();
    b.write_all(&b_data).unwrap();
    b.finish().unwrap();
    let e = a.finish().unwrap_err();
    assert!(matches!(e, S3Error::Exists { .. }), "{e}");
    let back = c.get(&key, 64 << 20).unwrap();
    assert!(
        back[..] == b_data[..],
        "the first completed object must stay"
    );
    assert!(
        c.list_uploads(&key).unwrap().is_empty(),
        "the losing upload is aborted"
    );

    // the same for small objects, whose single PUT carries `If-None-Match: *`
    let small = format!("{key}.json");
    let mut a = c.writer(&small, WriterOptions::default()).unwrap();
    let mut b = c.writer(&small, WriterOptions::default()).unwrap();
    a.write_all(b"first").unwrap();
    b.write_all(b"second").unwrap();
    a.finish().unwrap();
    let e = b.finish().unwrap_err();
    assert!(matches!(e, S3Error::Exists { .. }), "{e}");
    assert_eq!(&c.get(&small, 100).unwrap()[..], b"first");
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn dropped_or_failed_writer_leaves_no_object_and_no_upload() {
    let c = client();
    let key = format!("{}dropped.vbk", prefix("drop"));
    let mut w = c.writer(&key, WriterOptions::default()).unwrap();
    w.write_all(&pattern(MIN_PART_SIZE as usize + 5, 3))
        .unwrap();
    assert!(w.upload_id().is_some());
    assert_eq!(c.list_uploads(&key).unwrap().len(), 1);
    drop(w);
    assert!(c.list_uploads(&key).unwrap().is_empty());
    assert!(!c.exists(&key).unwrap());
    let mut w = c.writer(&key, WriterOptions::default()).unwrap();
    w.write_all(&pattern(MIN_PART_SIZE as usize + 5, 3))
        .unwrap();
    w.abort().unwrap();
    assert!(c.list_uploads(&key).unwrap().is_empty());
    assert!(!c.exists(&key).unwrap());
}

/// The parent kills (SIGKILL) a child of this test binary in the middle of an upload; no object
/// appears, and the next writer of the key aborts the upload the child left.
#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn killed_upload_leaves_no_object_and_the_next_writer_aborts_it() {
    if let Ok(key) = std::env::var("VOLBRICK_S3_CHILD_KEY") {
        // the child: send two parts, say so, then wait to be killed
        let c = client();
        let mut w = c.writer(&key, WriterOptions::default()).unwrap();
        w.write_all(&pattern(2 * MIN_PART_SIZE as usize + 1, 9))
            .unwrap();
        println!("UPLOADING {}", w.upload_id().unwrap());
        std::io::stdout().flush().unwrap();
        std::thread::sleep(Duration::from_secs(60));
        panic!("the child was not killed");
    }
    let c = client();
    let key = format!("{}killed.vbk", prefix("killed"));
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "killed_upload_leaves_no_object_and_the_next_writer_aborts_it",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("VOLBRICK_S3_CHILD_KEY", &key)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut id = None;
    for line in BufReader::new(child.stdout.take().unwrap()).lines() {
        let line = line.unwrap();
        // libtest may print "test NAME ... " before it on the same line
        if let Some(at) = line.find("UPLOADING ") {
            id = Some(line[at + "UPLOADING ".len()..].trim().to_string());
            break;
        }
    }
    let id = id.expect("the child did not start its upload");
    // SIGKILL: no destructor, no signal handler runs
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !c.exists(&key).unwrap(),
        "a killed upload must leave no object"
    );
    assert_eq!(c.list_uploads(&key).unwrap(), vec![id]);
    let mut w = c.writer(&key, WriterOptions::default()).unwrap();
    assert_eq!(w.stale_aborted(), 1);
    assert!(c.list_uploads(&key).unwrap().is_empty());
    w.write_all(b"second writer").unwrap();
    w.finish().unwrap();
    assert_eq!(&c.get(&key, 100).unwrap()[..], b"second writer");
}

fn assert_quick_error(t: Instant, e: &S3Error, url: &str, bound: Duration) -> String {
    let msg = e.to_string();
    assert!(t.elapsed() < bound, "took {:?}: {msg}", t.elapsed());
    assert!(msg.contains(url), "{url} missing from: {msg}");
    msg
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn errors_name_the_url_and_come_within_a_bound() {
    let ten = Duration::from_secs(10);
    let c = client();
    let p = prefix("errors");
    let key = format!("{p}present.bin");
    c.put(&key, Bytes::from_static(b"x"), false).unwrap();

    // wrong secret: refused at once (no retry on 403)
    let proxy = Proxy::start(&endpoint());
    let pe = proxy.endpoint();
    let env = env_with(&[
        ("AWS_SECRET_ACCESS_KEY", "not-the-secret"),
        ("AWS_ENDPOINT_URL", &pe),
    ]);
    let bad = S3Client::connect_with_env(&url(&key), &quick(), &env).unwrap();
    let t = Instant::now();
    let e = bad.head(&key).unwrap_err();
    assert_quick_error(t, &e, &bad.url(&key), ten);
    let e = bad.read_range(&key, 0..1).unwrap_err();
    assert!(matches!(e, S3Error::Denied { .. }), "{e}");
    assert_quick_error(t, &e, &bad.url(&key), ten);
    assert_eq!(
        proxy.seen(),
        2,
        "an authentication error must not be retried"
    );

    // missing key
    let t = Instant::now();
    let missing = format!("{p}missing.bin");
    let e = c.head(&missing).unwrap_err();
    assert!(e.is_not_found(), "{e}");
    assert_quick_error(t, &e, &c.url(&missing), ten);
    let e = c.reader(&missing).unwrap_err();
    assert_quick_error(t, &e, &c.url(&missing), ten);

    // missing bucket
    let nb = S3Url::new("volbrick-no-such-bucket", "k.vbk").unwrap();
    let other = S3Client::connect(&nb, &quick()).unwrap();
    let t = Instant::now();
    let e = other.read_range("k.vbk", 0..10).unwrap_err();
    assert!(e.is_not_found(), "{e}");
    assert_quick_error(t, &e, &nb.to_string(), ten);
    let e = other.list("").unwrap_err();
    let msg = assert_quick_error(t, &e, "s3://volbrick-no-such-bucket/", ten);
    assert!(msg.contains("NoSuchBucket") || e.is_not_found(), "{msg}");

    // a dead endpoint: retried within the bounds, then an error naming the URL
    let dead = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("http://{}", l.local_addr().unwrap())
    };
    let env = env_with(&[("AWS_ENDPOINT_URL", &dead)]);
    let d = S3Client::connect_with_env(&url(&key), &quick(), &env).unwrap();
    let t = Instant::now();
    let e = d.head(&key).unwrap_err();
    assert_quick_error(t, &e, &d.url(&key), ten);
    let t = Instant::now();
    let e = d
        .writer(&format!("{p}out.vbk"), WriterOptions::default())
        .unwrap_err();
    assert_quick_error(t, &e, &d.url(&format!("{p}out.vbk")), ten);
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn faults_are_retried_and_a_stall_ends_in_a_timeout() {
    let c = client();
    let p = prefix("faults");
    let key = format!("{p}obj.bin");
    let data = pattern(3 * MIB, 5);
    c.put(&key, Bytes::from(data.clone()), false).unwrap();
    let proxy = Proxy::start(&endpoint());
    let pe = proxy.endpoint();
    let env = env_with(&[("AWS_ENDPOINT_URL", &pe)]);
    let f = S3Client::connect_with_env(&url(&key), &quick(), &env).unwrap();

    // two 503s, then success
    proxy.plan(&[Fault::Status503, Fault::Status503]);
    assert_eq!(f.head(&key).unwrap().size, data.len() as u64);
    assert_eq!(proxy.seen(), 3);

    // a response cut in the middle of its body, then success
    proxy.plan(&[Fault::DropMidBody]);
    let n = proxy.seen();
    let got = f.read_range(&key, 0..data.len() as u64).unwrap();
    assert!(got[..] == data[..]);
    assert!(proxy.seen() >= n + 2, "the cut body was fetched again");

    // a stall once is retried
    proxy.plan(&[Fault::Stall(Duration::from_secs(5))]);
    let got = f.read_range(&key, 10..20).unwrap();
    assert_eq!(&got[..], &data[10..20]);

    // a server that always stalls ends in a clear timeout error within the bounds
    proxy.plan(&[Fault::Stall(Duration::from_secs(30)); 10]);
    let t = Instant::now();
    let e = f.read_range(&key, 0..10).unwrap_err();
    let msg = assert_quick_error(t, &e, &f.url(&key), Duration::from_secs(15));
    assert!(
        msg.to_lowercase().contains("timed out") || msg.to_lowercase().contains("timeout"),
        "{msg}"
    );

    // writes through faults: a 503 on a part and on the completion are retried (a client with
    // a longer I/O bound: the server may take over a second to store a 16 MiB part)
    let fw = S3Client::connect_with_env(
        &url(&key),
        &S3Options {
            io_timeout: Duration::from_secs(20),
            request_timeout: Duration::from_secs(60),
            ..quick()
        },
        &env,
    )
    .unwrap();
    proxy.plan(&[]);
    let big = format!("{p}big.bin");
    let body = pattern(17 * MIB, 8);
    let mut w = fw.writer(&big, WriterOptions::default()).unwrap();
    let n = proxy.methods().len();
    proxy.plan_for(&[("PUT", Fault::Status503), ("POST", Fault::Status503)]);
    w.write_all(&body).unwrap();
    w.finish().unwrap();
    assert!(c.get(&big, 64 << 20).unwrap()[..] == body[..]);
    let methods = proxy.methods()[n..].to_vec();
    // create, complete (503), complete again; part 1 (503), part 1 again, part 2
    let count = |m: &str| methods.iter().filter(|x| *x == m).count();
    assert_eq!((count("POST"), count("PUT")), (3, 3), "{methods:?}");
}

#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn no_sign_request_reads_a_public_bucket_anonymously() {
    let public = std::env::var("VOLBRICK_S3_TEST_PUBLIC_BUCKET")
        .expect("VOLBRICK_S3_TEST_PUBLIC_BUCKET is set by tests/s3/run.sh");
    let key = format!("{}open.bin", prefix("anonymous"));
    let data = pattern(100_000, 4);
    let signed =
        S3Client::connect(&S3Url::new(&public, &key).unwrap(), &S3Options::default()).unwrap();
    signed.put(&key, Bytes::from(data.clone()), false).unwrap();
    // no credentials at all, and no metadata service: --no-sign-request needs none
    let env = env_with(&[
        ("AWS_ACCESS_KEY_ID", ""),
        ("AWS_SECRET_ACCESS_KEY", ""),
        ("HOME", "/nonexistent"),
        ("AWS_EC2_METADATA_DISABLED", "true"),
    ]);
    let opts = S3Options {
        no_sign_request: true,
        ..quick()
    };
    let anon =
        S3Client::connect_with_env(&S3Url::new(&public, &key).unwrap(), &opts, &env).unwrap();
    assert_eq!(anon.head(&key).unwrap().size, data.len() as u64);
    assert!(anon.read_range(&key, 500..900).unwrap()[..] == data[500..900]);
    let mut back = Vec::new();
    anon.reader(&key).unwrap().read_to_end(&mut back).unwrap();
    assert!(back == data);
    // the same anonymous client is refused by the private bucket, naming the URL
    let private = S3Client::connect_with_env(&url("x.bin"), &opts, &env).unwrap();
    let t = Instant::now();
    let e = private.read_range("x.bin", 0..1).unwrap_err();
    assert!(matches!(e, S3Error::Denied { .. }), "{e}");
    assert_quick_error(t, &e, &private.url("x.bin"), Duration::from_secs(10));
    // and without --no-sign-request the same environment has no credentials
    let e = S3Client::connect_with_env(&url("x.bin"), &quick(), &env).unwrap_err();
    assert!(matches!(e, S3Error::NoCredentials { .. }), "{e}");
}

/// `hold_first_part`: the first part stays in memory until `finish`, so `patch_first` can still
/// change it (a header at offset 0 written last); large and small objects come out patched.
#[test]
#[ignore = "needs the S3 server of tests/s3/run.sh"]
fn held_first_part_is_patched_and_uploaded_last() {
    let c = client();
    let p = prefix("held");
    for (name, len) in [
        ("big.bin", 2 * MIN_PART_SIZE as usize + 12_345),
        ("small.bin", 5_000),
    ] {
        let key = format!("{p}{name}");
        let mut want = pattern(len, 21);
        let opts = WriterOptions {
            hold_first_part: true,
            ..WriterOptions::default()
        };
        let mut w = c.writer(&key, opts).unwrap();
        w.write_all(&want).unwrap();
        // parts after the first went up already; the first did not
        assert!(!c.exists(&key).unwrap());
        w.patch_first(0, b"HEADER!").unwrap();
        w.patch_first(100, b"xyz").unwrap();
        let past = w
            .patch_first(len as u64 + 1, b"no")
            .unwrap_err()
            .to_string();
        assert!(past.contains(&c.url(&key)), "{past}");
        want[..7].copy_from_slice(b"HEADER!");
        want[100..103].copy_from_slice(b"xyz");
        assert_eq!(w.finish().unwrap(), len as u64);
        assert!(c.get(&key, 1 << 30).unwrap()[..] == want[..], "{name}");
        assert!(c.list_uploads(&key).unwrap().is_empty());
    }
}
