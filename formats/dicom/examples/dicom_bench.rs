//! Measures the header scan (files/s) and end-to-end slab reading (MB/s) of a DICOM folder.
//!
//! `cargo run --release -p volbrick-dicom --example dicom_bench -- DIR [SLAB_SLICES]`
use std::time::Instant;
use volbrick_dicom::{open, scan, DicomOptions};
use volbrick_source::VolumeSource;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = std::path::PathBuf::from(args.next().ok_or("usage: dicom_bench DIR [SLAB]")?);
    let slab: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(16);
    let t = Instant::now();
    let series = scan(&dir)?;
    let dt = t.elapsed().as_secs_f64();
    let files: usize = series.iter().map(|s| s.files.len()).sum();
    println!(
        "scan: {files} files, {} series in {dt:.3} s = {:.0} files/s",
        series.len(),
        files as f64 / dt
    );
    let t = Instant::now();
    let mut src = open(&dir, &DicomOptions::default())?;
    let t_open = t.elapsed().as_secs_f64();
    let h = src.header().clone();
    let mut buf = vec![0u8; (slab * h.slice_bytes()) as usize];
    let mut z = 0;
    let mut sum = 0u64;
    while z < h.dims[2] {
        let z1 = (z + slab).min(h.dims[2]);
        let b = &mut buf[..((z1 - z) * h.slice_bytes()) as usize];
        src.read_slab(z..z1, b)?;
        sum = sum.wrapping_add(b.iter().map(|&x| x as u64).sum::<u64>());
        z = z1;
    }
    let dt = t.elapsed().as_secs_f64();
    let mb = h.total_bytes() as f64 / 1e6;
    println!(
        "open ({t_open:.3} s) + read all slabs of {slab}: {:?} {} -> {mb:.1} MB in {dt:.3} s = {:.0} MB/s (checksum {sum})",
        h.dims,
        h.voxel_type,
        mb / dt
    );
    Ok(())
}
