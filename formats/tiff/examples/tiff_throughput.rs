//! Read throughput of the TIFF reader on a synthetic stack.
//!
//! `cargo run --release -p volbrick-tiff --example tiff_throughput -- [X Y Z]` writes a u16 stack
//! (default 512×512×256) as an uncompressed and an LZW multi-page TIFF into the temp folder and
//! reads each back in 16-slice slabs.
use std::time::Instant;
use tiff::encoder::{colortype, Compression, TiffEncoder};
use volbrick_source::VolumeSource;
use volbrick_tiff::{open, TiffOptions};

fn main() {
    let a: Vec<u32> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let (w, h, d) = if a.len() == 3 {
        (a[0], a[1], a[2])
    } else {
        (512, 512, 256)
    };
    let dir = std::env::temp_dir().join(format!("vb-tiff-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let page: Vec<Vec<u16>> = (0..d)
        .map(|z| {
            (0..w * h)
                .map(|i| ((i % 1021) as u16).wrapping_mul(3) ^ z as u16)
                .collect()
        })
        .collect();
    let plain = dir.join("plain.tif");
    let lzw = dir.join("lzw.tif");
    {
        let mut e = TiffEncoder::new(std::fs::File::create(&plain).unwrap()).unwrap();
        for p in &page {
            e.write_image::<colortype::Gray16>(w, h, p).unwrap();
        }
        let mut e = TiffEncoder::new(std::fs::File::create(&lzw).unwrap())
            .unwrap()
            .with_compression(Compression::Lzw);
        for p in &page {
            e.write_image::<colortype::Gray16>(w, h, p).unwrap();
        }
    }
    for p in [&plain, &lzw] {
        let t = Instant::now();
        let mut s = open(p, &TiffOptions::default()).unwrap();
        let hd = s.header().clone();
        let mut buf = vec![0u8; (hd.slice_bytes() * 16) as usize];
        let mut z = 0;
        while z < hd.dims[2] {
            let z1 = (z + 16).min(hd.dims[2]);
            let len = ((z1 - z) * hd.slice_bytes()) as usize;
            s.read_slab(z..z1, &mut buf[..len]).unwrap();
            z = z1;
        }
        let secs = t.elapsed().as_secs_f64();
        let mib = hd.total_bytes() as f64 / (1 << 20) as f64;
        println!(
            "{}: {:?} u16, {mib:.0} MiB in {secs:.3} s = {:.0} MiB/s",
            p.file_name().unwrap().to_string_lossy(),
            hd.dims,
            mib / secs
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
