//! The container's 1D histogram (level 0, component 0) against a count made here from the input
//! voxels: every voxel exactly once, ghosts and coarser levels never, for any thread count.
use crate::common;
use common::*;
use std::path::Path;
use volbrick::container::reader::ContainerReader;

fn convert(inp: &Path, dims: &str, t: &str, comps: &str, out: &Path, threads: &str) {
    ok(&[
        "convert",
        s(inp),
        "--dims",
        dims,
        "--type",
        t,
        "--components",
        comps,
        "--brick-size",
        "16",
        "--threads",
        threads,
        "--no-fsync",
        "-q",
        "--force",
        "-o",
        s(out),
    ]);
}

/// Bins `values` the way the container says it binned them: equal bins over `range`.
fn expected(values: &[f64], range: [f64; 2], bins: usize) -> Vec<u64> {
    let w = (range[1] - range[0]) / bins as f64;
    let mut out = vec![0u64; bins];
    for &v in values {
        assert!(v >= range[0] && v < range[1], "{v} outside {range:?}");
        out[((v - range[0]) / w).floor() as usize] += 1;
    }
    out
}

#[test]
fn sixteen_bit_histogram_counts_each_level0_voxel_of_component_0_once() {
    let dir = tempfile::tempdir().unwrap();
    // 37×23×41, two components, brick 16: edges in every axis, several brick rows.
    let (nx, ny, nz, c) = (37usize, 23usize, 41usize, 2usize);
    let mut vals0 = Vec::new();
    let mut bytes = Vec::new();
    for i in 0..nx * ny * nz {
        let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
        let a = ((x * 7 + y * 13 + z * 3) % 700) as i16 - 300;
        let b = -32768i16 + (i % 5) as i16; // component 1 must not be counted
        vals0.push(a as f64);
        bytes.extend_from_slice(&a.to_le_bytes());
        bytes.extend_from_slice(&b.to_le_bytes());
    }
    let inp = dir.path().join("in.raw");
    std::fs::write(&inp, &bytes).unwrap();
    let mut first = None;
    for threads in ["1", "2", "3"] {
        let out = dir.path().join(format!("h{threads}.vbk"));
        convert(&inp, "37,23,41", "i16", &c.to_string(), &out, threads);
        let r = ContainerReader::open(&out).unwrap();
        let h = &r.header().histogram;
        assert_eq!(h.counts.iter().sum::<u64>(), (nx * ny * nz) as u64);
        assert_eq!(h.counts, expected(&vals0, h.range, h.counts.len()));
        // 659 distinct values (−300 … 358) fit 1024 bins: one bin per value.
        assert_eq!(h.range, [-300.0, 359.0]);
        assert_eq!(h.counts.len(), 659);
        match &first {
            None => first = Some(h.counts.clone()),
            Some(f) => assert_eq!(f, &h.counts, "threads {threads}"),
        }
    }
}

#[test]
fn eight_bit_and_float_histograms_match_a_direct_count() {
    let dir = tempfile::tempdir().unwrap();
    let (nx, ny, nz) = (33usize, 17usize, 19usize);
    let n = nx * ny * nz;
    let u8s: Vec<u8> = (0..n).map(|i| ((i * 37) % 251) as u8).collect();
    let inp = dir.path().join("u8.raw");
    std::fs::write(&inp, &u8s).unwrap();
    let out = dir.path().join("u8.vbk");
    convert(&inp, "33,17,19", "u8", "1", &out, "2");
    let r = ContainerReader::open(&out).unwrap();
    let h = &r.header().histogram;
    let v: Vec<f64> = u8s.iter().map(|&x| x as f64).collect();
    assert_eq!(h.counts, expected(&v, h.range, h.counts.len()));
    // f32 takes the adaptive bins of the statistics thread; NaN is not counted.
    let f: Vec<f32> = (0..n)
        .map(|i| {
            if i % 97 == 0 {
                f32::NAN
            } else {
                (i as f32 * 0.731).sin() * 1500.0
            }
        })
        .collect();
    let inp = dir.path().join("f.raw");
    std::fs::write(
        &inp,
        f.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>(),
    )
    .unwrap();
    let out = dir.path().join("f.vbk");
    convert(&inp, "33,17,19", "f32", "1", &out, "2");
    let r = ContainerReader::open(&out).unwrap();
    let h = &r.header().histogram;
    let v: Vec<f64> = f
        .iter()
        .filter(|x| !x.is_nan())
        .map(|&x| x as f64)
        .collect();
    assert_eq!(h.counts, expected(&v, h.range, h.counts.len()));
}
