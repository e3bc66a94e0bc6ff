//! Throughput of the NRRD reader: a raw-encoded NRRD against the same bytes through
//! `RawSource`, and a gzip-encoded NRRD's decode rate (compare with `gzip -dc` on the `.gz`
//! file it writes, which holds the identical gzip stream).
//!
//! ```text
//! cargo run --release -p volbrick-nrrd --example nrrd_bench -- [DIR] [N]
//! gzip -dc DIR/vol.raw.gz > /dev/null     # same stream, for comparison
//! ```
//! Writes an N³ u16 volume (default 256) into DIR (default a temporary directory) and reads it
//! whole, 16 slices per slab, five times each; prints the best rate in MB/s (10^6 bytes of
//! decoded voxels per second, warm page cache).
use flate2::write::GzEncoder;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;
use volbrick_nrrd::{open, NrrdOptions};
use volbrick_raw::{RawOptions, RawSource};
use volbrick_source::aligned::read_stats;
use volbrick_source::endian::Endian;
use volbrick_source::{VolumeSource, VoxelType};

fn read_whole(src: &mut dyn VolumeSource) -> u64 {
    let h = src.header().clone();
    let slab = 16u64;
    let mut buf = vec![0u8; (slab * h.slice_bytes()) as usize];
    let mut sum = 0u64;
    let mut z = 0;
    while z < h.dims[2] {
        let z1 = (z + slab).min(h.dims[2]);
        let n = ((z1 - z) * h.slice_bytes()) as usize;
        src.read_slab(z..z1, &mut buf[..n]).expect("read");
        sum = sum.wrapping_add(
            buf[..n]
                .iter()
                .step_by(4093)
                .map(|&b| b as u64)
                .sum::<u64>(),
        );
        z = z1;
    }
    sum
}

fn best_rate<F: FnMut() -> Box<dyn VolumeSource>>(label: &str, bytes: u64, mut open: F) {
    let mut best = f64::MAX;
    let mut check = 0;
    let mut io = (0, 0);
    for _ in 0..5 {
        let before = read_stats();
        let t = Instant::now();
        let mut s = open();
        check = read_whole(&mut *s);
        best = best.min(t.elapsed().as_secs_f64());
        let after = read_stats();
        io = (
            after.requests - before.requests,
            after.aligned_requests - before.aligned_requests,
        );
    }
    println!(
        "{label:<28} {:>8.1} MB/s  ({:.3} s for {} MB, check {check}; aligned reads {}/{})",
        bytes as f64 / best / 1e6,
        best,
        bytes / 1_000_000,
        io.1,
        io.0
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tmp;
    let dir: PathBuf = match args.get(1) {
        Some(d) => PathBuf::from(d),
        None => {
            tmp = std::env::temp_dir().join(format!("nrrd-bench-{}", std::process::id()));
            tmp.clone()
        }
    };
    let n: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(256);
    std::fs::create_dir_all(&dir).expect("dir");
    // `reuse` as the third argument keeps the files of an earlier run (to compare builds on
    // the identical gzip stream).
    let reuse = args.get(3).is_some_and(|a| a == "reuse") && dir.join("vol_gz.nrrd").exists();
    if !reuse {
        write_files(&dir, n);
    }
    let bytes = n * n * n * 2;
    let raw = dir.join("vol.raw");
    let nrrd_raw = dir.join("vol.nrrd");
    let nrrd_gz = dir.join("vol_gz.nrrd");
    let gz_len = std::fs::metadata(dir.join("vol.raw.gz")).expect("gz").len();
    println!(
        "{n}^3 u16 = {} MB; gzip stream {} MB (ratio {:.2}); files in {}",
        bytes / 1_000_000,
        gz_len / 1_000_000,
        bytes as f64 / gz_len as f64,
        dir.display()
    );
    let opts = RawOptions {
        dims: [n, n, n],
        voxel_type: VoxelType::U16,
        endian: Endian::Little,
        header_bytes: 0,
        components: 1,
    };
    let p: &Path = &raw;
    best_rate("raw file via RawSource", bytes, || {
        Box::new(RawSource::open(p, &opts).expect("raw"))
    });
    best_rate("raw-encoded NRRD", bytes, || {
        Box::new(open(&nrrd_raw, &NrrdOptions::default()).expect("nrrd"))
    });
    best_rate("gzip-encoded NRRD", bytes, || {
        Box::new(open(&nrrd_gz, &NrrdOptions::default()).expect("nrrd gz"))
    });
    // The same gzip stream through the system's gzip, in the same run.
    let gz_path = dir.join("vol.raw.gz");
    let mut best = f64::MAX;
    for _ in 0..5 {
        let t = Instant::now();
        let ok = std::process::Command::new("gzip")
            .arg("-dc")
            .arg(&gz_path)
            .stdout(std::process::Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if !ok {
            println!("gzip -dc: not available");
            return;
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!(
        "{:<28} {:>8.1} MB/s  ({best:.3} s)",
        "gzip -dc > /dev/null",
        bytes as f64 / best / 1e6
    );
}

fn write_files(dir: &Path, n: u64) {
    // Constant shells plus a little noise: compresses about like a CT scan.
    let mut vol = Vec::with_capacity((n * n * n * 2) as usize);
    let mut rng = 0x2545F4914F6CDD1Du64;
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                // Shells of constant value plus 4 bits of noise.
                let shell = ((x * x + y * y + z * z) / 512) % 40;
                let v = (shell * 1000 + rng % 16) as u16;
                vol.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let raw = dir.join("vol.raw");
    std::fs::write(&raw, &vol).expect("write raw");
    let head = format!(
        "NRRD0004\ntype: uint16\ndimension: 3\nsizes: {n} {n} {n}\nendian: little\nencoding: raw\n\n"
    );
    let nrrd_raw = dir.join("vol.nrrd");
    let mut f = std::fs::File::create(&nrrd_raw).expect("create");
    f.write_all(head.as_bytes()).unwrap();
    f.write_all(&vol).unwrap();
    drop(f);
    let mut enc = GzEncoder::new(Vec::new(), flate2::Compression::new(6));
    enc.write_all(&vol).unwrap();
    let gz = enc.finish().unwrap();
    std::fs::write(dir.join("vol.raw.gz"), &gz).expect("write gz");
    let nrrd_gz = dir.join("vol_gz.nrrd");
    let mut f = std::fs::File::create(&nrrd_gz).expect("create");
    f.write_all(head.replace("encoding: raw", "encoding: gzip").as_bytes())
        .unwrap();
    f.write_all(&gz).unwrap();
    drop(f);
}
