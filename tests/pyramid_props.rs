//! Property tests of the pyramid builder through the library, with an in-memory source and sink:
//! every brick's core and ghost voxels equal the reference level (ghosts clamped at the border).
use crate::common;
use common::*;
use proptest::prelude::*;
use std::collections::HashMap;
use volbrick::pyramid::{
    build, Brick, BrickLayout, BrickSink, BrickSize, BuildOptions, Filter, Plan, Summary,
};
use volbrick::source::{Header, VoxelType};

#[derive(Default)]
struct MemSink {
    bricks: HashMap<(u32, [u32; 3]), Brick>,
    began: bool,
    finished: bool,
}

impl BrickSink for MemSink {
    type Error = std::convert::Infallible;
    fn begin(&mut self, _: &Plan) -> Result<(), Self::Error> {
        assert!(
            !self.began && self.bricks.is_empty(),
            "begin comes first, once"
        );
        self.began = true;
        Ok(())
    }
    fn finish(&mut self, _: &Summary) -> Result<(), Self::Error> {
        assert!(self.began && !self.finished, "finish comes last, once");
        self.finished = true;
        Ok(())
    }
    fn put_bricks(&mut self, bricks: Vec<Brick>) -> Result<(), Self::Error> {
        assert!(
            self.began && !self.finished,
            "bricks between begin and finish"
        );
        for b in bricks {
            assert!(
                self.bricks.insert((b.level, b.grid), b).is_none(),
                "brick written twice"
            );
        }
        Ok(())
    }
}

fn run_case(t: &str, vt: VoxelType, d: [usize; 3], c: usize, bytes: Vec<u8>, brick: u32) {
    let mut h = Header::new([d[0] as u64, d[1] as u64, d[2] as u64], vt, c as u32);
    h.spacing = [1.0, 1.0, 1.0];
    let mut src = MemSource {
        h,
        bytes: bytes.clone(),
    };
    let mut sink = MemSink::default();
    let opts = BuildOptions {
        layout: BrickLayout::new(BrickSize::new(brick).unwrap(), 2).unwrap(),
        filter: Filter::Mean,
        ..Default::default()
    };
    let plan = Plan::new(&src.h, &opts);
    let summary = build(&mut src, &mut sink, &plan, &|_| {}).unwrap();
    assert!(sink.finished);
    let mut vals = decode(t, &bytes);
    let mut dims = d;
    let w = vt.size();
    for (l, level) in plan.levels().iter().enumerate() {
        if l > 0 {
            let (mut nv, nd) = ref_level(&vals, dims, c, [true; 3]);
            if t == "f32" {
                nv.iter_mut().for_each(|v| {
                    if let V::F(f) = v {
                        *f = *f as f32 as f64;
                    }
                });
            }
            vals = nv;
            dims = nd;
        }
        assert_eq!(level.dims, [dims[0] as u64, dims[1] as u64, dims[2] as u64]);
        let b = brick as usize;
        let g = 2i64;
        let grid = [
            dims[0].div_ceil(b),
            dims[1].div_ceil(b),
            dims[2].div_ceil(b),
        ];
        for k in 0..grid[2] {
            for j in 0..grid[1] {
                for i in 0..grid[0] {
                    let br = &sink.bricks[&(l as u32, [i as u32, j as u32, k as u32])];
                    let bd = [
                        br.dims[0] as usize,
                        br.dims[1] as usize,
                        br.dims[2] as usize,
                    ];
                    let got = decode(t, &br.data);
                    assert_eq!(got.len(), bd[0] * bd[1] * bd[2] * c);
                    let _ = w;
                    for lz in 0..bd[2] {
                        for ly in 0..bd[1] {
                            for lx in 0..bd[0] {
                                let cl = |o: usize, lo: usize, n: usize| {
                                    ((o * b) as i64 - g + lo as i64).clamp(0, n as i64 - 1) as usize
                                };
                                let (x, y, z) =
                                    (cl(i, lx, dims[0]), cl(j, ly, dims[1]), cl(k, lz, dims[2]));
                                for ch in 0..c {
                                    let want = vals[((z * dims[1] + y) * dims[0] + x) * c + ch];
                                    let gv = got[((lz * bd[1] + ly) * bd[0] + lx) * c + ch];
                                    assert_same(
                                        t,
                                        &[gv],
                                        &[want],
                                        &format!(
                                            "level {l} brick {i},{j},{k} local {lx},{ly},{lz}"
                                        ),
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    assert_eq!(sink.bricks.len() as u64, summary.bricks);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, .. ProptestConfig::default() })]

    #[test]
    fn u16_random_volumes(dx in 1usize..40, dy in 1usize..24, dz in 1usize..40, c in 1usize..3, seed in any::<u64>()) {
        let n = dx * dy * dz * c;
        let mut x = seed | 1;
        let bytes: Vec<u8> = (0..n).flat_map(|_| { x ^= x << 13; x ^= x >> 7; x ^= x << 17; ((x >> 20) as u16).to_le_bytes() }).collect();
        run_case("u16", VoxelType::U16, [dx, dy, dz], c, bytes, 16);
    }

    #[test]
    fn i8_random_volumes(dx in 1usize..36, dy in 1usize..36, dz in 1usize..20, seed in any::<u64>()) {
        let n = dx * dy * dz;
        let mut x = seed | 1;
        let bytes: Vec<u8> = (0..n).map(|_| { x ^= x << 13; x ^= x >> 7; x ^= x << 17; (x >> 33) as u8 }).collect();
        run_case("i8", VoxelType::I8, [dx, dy, dz], 1, bytes, 16);
    }

    #[test]
    fn f32_random_volumes(dx in 1usize..30, dy in 1usize..30, dz in 1usize..30, vals in proptest::collection::vec(-1.0e6f32..1.0e6, 64)) {
        let n = dx * dy * dz;
        // Values with at most 12 significant bits keep the reference's f64 sums exact.
        let bytes: Vec<u8> = (0..n).flat_map(|i| ((vals[i % 64] / 256.0).round() * 256.0).to_le_bytes()).collect();
        run_case("f32", VoxelType::F32, [dx, dy, dz], 1, bytes, 16);
    }
}
