//! The writer's row path (bricks cut straight into their place in the 16 MiB chunks, constant
//! bricks squeezed out afterwards) writes the same file as the brick path (each brick cut into
//! its own buffer, then appended), for both codecs and any thread count: rows with constant
//! bricks between noisy ones, float bricks of -0.0, NaN and ±Inf, and a file of several chunks.
use crate::common;
use common::MemSource;
use volbrick::container::{Codec, ContainerWriter, WriterOptions};
use volbrick::pyramid::{
    build, Brick, BrickLayout, BrickSink, BrickSize, BuildOptions, Filter, Plan, Summary,
};
use volbrick::source::{Header, VoxelType};

/// The writer seen only through `put_bricks` (the trait's default `put_row`).
struct ViaBricks<'a>(&'a mut ContainerWriter);

impl BrickSink for ViaBricks<'_> {
    type Error = volbrick::container::ContainerError;
    fn begin(&mut self, plan: &Plan) -> Result<(), Self::Error> {
        self.0.begin(plan)
    }
    fn put_bricks(&mut self, bricks: Vec<Brick>) -> Result<(), Self::Error> {
        self.0.put_bricks(bricks)
    }
    fn finish(&mut self, summary: &Summary) -> Result<(), Self::Error> {
        self.0.finish(summary)
    }
}

fn write(
    h: &Header,
    bytes: &[u8],
    brick: u32,
    codec: Codec,
    rows: bool,
    threads: usize,
) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.vbk");
    let opts = WriterOptions {
        codec,
        fsync: false,
        force: false,
        shuffle: true,
        direct_io: false,
    };
    let build_opts = BuildOptions {
        layout: BrickLayout::new(BrickSize::new(brick).unwrap(), 2).unwrap(),
        filter: Filter::Mean,
        ..Default::default()
    };
    let plan = Plan::new(h, &build_opts);
    let mut src = MemSource {
        h: h.clone(),
        bytes: bytes.to_vec(),
    };
    let mut w = ContainerWriter::create(&out, h, serde_json::Map::new(), opts).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        if rows {
            build(&mut src, &mut w, &plan, &|_| {}).unwrap();
        } else {
            build(&mut src, &mut ViaBricks(&mut w), &plan, &|_| {}).unwrap();
        }
    });
    drop(w);
    std::fs::read(&out).unwrap()
}

fn check(h: &Header, bytes: &[u8], brick: u32) {
    for codec in [Codec::None, Codec::Zstd(3)] {
        let want = write(h, bytes, brick, codec, false, 2);
        for threads in [1, 3] {
            let got = write(h, bytes, brick, codec, true, threads);
            assert_eq!(
                got.len(),
                want.len(),
                "{codec:?}, {threads} threads: length"
            );
            assert!(got == want, "{codec:?}, {threads} threads: bytes differ");
        }
    }
}

/// xorshift noise, the same on every run.
fn noise(seed: &mut u64) -> u64 {
    *seed ^= *seed << 13;
    *seed ^= *seed >> 7;
    *seed ^= *seed << 17;
    *seed
}

#[test]
fn u16_rows_with_constant_bricks_across_chunks() {
    // 300×260×72 u16 in 16³ bricks (20³ stored, 16 000 bytes): 19×17 bricks a row, about
    // 29 MB of level 0, so rows and bricks cross 16 MiB chunk boundaries; every third block of
    // 16³ voxels is constant, so constant bricks sit between noisy ones in every row.
    let (nx, ny, nz) = (300usize, 260usize, 72usize);
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut v = Vec::with_capacity(nx * ny * nz * 2);
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let block = x / 24 + y / 24 + z / 24;
                let val: u16 = if block % 3 == 0 {
                    1000
                } else {
                    (noise(&mut seed) >> 52) as u16
                };
                v.extend_from_slice(&val.to_le_bytes());
            }
        }
    }
    let h = Header::new([nx as u64, ny as u64, nz as u64], VoxelType::U16, 1);
    check(&h, &v, 16);
}

#[test]
fn f32_rows_with_signed_zeros_nan_and_inf() {
    let (nx, ny, nz) = (70usize, 50usize, 40usize);
    let mut seed = 7u64;
    let mut v = Vec::with_capacity(nx * ny * nz * 4);
    for z in 0..nz {
        for _y in 0..ny {
            for x in 0..nx {
                let val = match x / 20 {
                    0 => -0.0f32,
                    1 => (noise(&mut seed) >> 40) as f32 * 0.001,
                    2 if z % 2 == 0 => f32::NAN,
                    2 => f32::INFINITY,
                    _ => 5.5,
                };
                v.extend_from_slice(&val.to_le_bytes());
            }
        }
    }
    let h = Header::new([nx as u64, ny as u64, nz as u64], VoxelType::F32, 1);
    check(&h, &v, 16);
}
