//! Object chores for the S3 benchmarks (bench/s3_targets_bench.sh), run inside
//! `bash tests/s3/run.sh --exec …` (the test server's `AWS_*` environment):
//!
//! - `objects put FILE s3://BUCKET/KEY`: uploads FILE by multipart upload (16 MiB parts).
//! - `objects get s3://BUCKET/KEY`: a plain parallel download into memory, 16 MiB ranged GETs
//!   with 8 at once; prints `SECONDS BYTES`.
//! - `objects count s3://BUCKET/PREFIX/ [SUB]`: prints `OBJECTS BYTES` under the prefix, and
//!   the objects whose key (after the prefix) starts with SUB.

use std::io::{Read, Write};
use std::time::Instant;

use volbrick_s3::{S3Client, S3Options, S3Url, WriterOptions, IO_SIZE};

fn client(url: &S3Url) -> S3Client {
    S3Client::connect(url, &S3Options::default()).expect("a client of the test server")
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let url = |i: usize| S3Url::parse(&args[i]).expect("an s3:// URL");
    match args.first().map(String::as_str) {
        Some("put") => {
            let u = url(2);
            let c = client(&u);
            let mut f = std::fs::File::open(&args[1]).expect("the file");
            let size = f.metadata().unwrap().len();
            let mut w = c
                .writer(
                    u.key(),
                    WriterOptions {
                        size_hint: Some(size),
                        force: true,
                        ..Default::default()
                    },
                )
                .unwrap();
            let mut buf = vec![0u8; 16 << 20];
            loop {
                let n = f.read(&mut buf).unwrap();
                if n == 0 {
                    break;
                }
                w.write_all(&buf[..n]).unwrap();
            }
            w.finish().unwrap();
        }
        Some("get") => {
            let u = url(1);
            let c = client(&u);
            let t = Instant::now();
            let size = c.head(u.key()).unwrap().size;
            let ranges: Vec<_> = (0..size.div_ceil(IO_SIZE))
                .map(|i| i * IO_SIZE..((i + 1) * IO_SIZE).min(size))
                .collect();
            let mut got = 0u64;
            // 8 at once (the client's concurrency), in batches of 32 ranges (512 MiB)
            for part in ranges.chunks(32) {
                got += c
                    .read_ranges(u.key(), part)
                    .unwrap()
                    .iter()
                    .map(|b| b.len() as u64)
                    .sum::<u64>();
            }
            assert_eq!(got, size);
            println!("{:.3} {size}", t.elapsed().as_secs_f64());
        }
        Some("count") => {
            let u = url(1);
            let c = client(&u);
            let all = c.list(u.key()).unwrap();
            let sub = format!("{}{}", u.key(), args.get(2).map_or("", String::as_str));
            let n = all.iter().filter(|e| e.key.starts_with(&sub)).count();
            let bytes: u64 = all.iter().map(|e| e.size).sum();
            println!("{} {bytes} {n}", all.len());
        }
        _ => {
            eprintln!("usage: objects put FILE URL | get URL | count PREFIX_URL [SUB]");
            std::process::exit(2);
        }
    }
}
