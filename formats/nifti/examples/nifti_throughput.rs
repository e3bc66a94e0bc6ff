//! Read throughput of the NIfTI reader on a synthetic volume.
//!
//! `cargo run --release -p volbrick-nifti --example nifti_throughput -- [X Y Z]` writes an i16 volume
//! (default 512×512×256) as `.nii` and `.nii.gz` into the temp folder and reads each back in
//! 16-slice slabs (the `.nii` twice: the second pass shows the warm page cache).
use flate2::write::GzEncoder;
use std::io::Write;
use std::time::Instant;
use volbrick_nifti::{open, NiftiOptions};
use volbrick_source::VolumeSource;

fn header(dims: [u64; 3]) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    let dim = [
        3i16,
        dims[0] as i16,
        dims[1] as i16,
        dims[2] as i16,
        1,
        1,
        1,
        1,
    ];
    for (i, d) in dim.iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&4i16.to_le_bytes());
    h[72..74].copy_from_slice(&16i16.to_le_bytes());
    for i in 0..4 {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&1f32.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h
}

fn main() {
    let a: Vec<u64> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let dims = if a.len() == 3 {
        [a[0], a[1], a[2]]
    } else {
        [512, 512, 256]
    };
    let dir = std::env::temp_dir().join(format!("vb-nifti-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let n = (dims[0] * dims[1] * dims[2]) as usize;
    let mut body = header(dims);
    body.reserve(n * 2);
    for i in 0..n {
        let v = ((i % 4093) as i16).wrapping_mul(7) ^ ((i / 9973) as i16);
        body.extend_from_slice(&v.to_le_bytes());
    }
    let raw = dir.join("v.nii");
    std::fs::write(&raw, &body).unwrap();
    let gz = dir.join("v.nii.gz");
    let mut e = GzEncoder::new(
        std::fs::File::create(&gz).unwrap(),
        flate2::Compression::fast(),
    );
    e.write_all(&body).unwrap();
    e.finish().unwrap();
    for p in [&raw, &raw, &gz] {
        let t = Instant::now();
        let mut s = open(p, &NiftiOptions::default()).unwrap();
        let h = s.header().clone();
        let mut buf = vec![0u8; (h.slice_bytes() * 16) as usize];
        let mut z = 0;
        while z < h.dims[2] {
            let z1 = (z + 16).min(h.dims[2]);
            let len = ((z1 - z) * h.slice_bytes()) as usize;
            s.read_slab(z..z1, &mut buf[..len]).unwrap();
            z = z1;
        }
        let secs = t.elapsed().as_secs_f64();
        let mib = h.total_bytes() as f64 / (1 << 20) as f64;
        println!(
            "{}: {:?} i16, {mib:.0} MiB in {secs:.3} s = {:.0} MiB/s",
            p.file_name().unwrap().to_string_lossy(),
            h.dims,
            mib / secs
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
