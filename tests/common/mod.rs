//! Helpers shared by the integration tests: running the real binary, and a plainly written
//! reference implementation of the level rule of docs/cli-contract.md.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// Copies the folder `from` to `to`, recursively.
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dest = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_tree(&p, &dest);
        } else {
            std::fs::copy(&p, &dest).unwrap();
        }
    }
}

/// Runs the volbrick binary with `args`.
pub fn volbrick(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .args(args)
        .output()
        .expect("run volbrick")
}

/// Runs and asserts success, returning stdout.
pub fn ok(args: &[&str]) -> String {
    let o = volbrick(args);
    assert!(
        o.status.success(),
        "volbrick {:?} failed ({:?}):\n{}\n{}",
        args,
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Path as &str.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A 40³ u8 sphere converted with bricks of `brick`: 200 inside radius 14 of the centre, 20
/// outside, a 2-voxel linear ramp between (so the 110 isosurface lies at radius 14). Written as
/// `sphere.raw` and `sphere{brick}.vbk` in `dir`.
pub fn sphere(dir: &Path, brick: u32) -> std::path::PathBuf {
    let n = 40usize;
    let c = (n as f64 - 1.0) / 2.0;
    let mut v = Vec::with_capacity(n * n * n);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let r = ((x as f64 - c).powi(2) + (y as f64 - c).powi(2) + (z as f64 - c).powi(2))
                    .sqrt();
                let t = ((14.0 - r) / 2.0 + 0.5).clamp(0.0, 1.0);
                v.push((20.0 + 180.0 * t).round() as u8);
            }
        }
    }
    let raw = dir.join("sphere.raw");
    std::fs::write(&raw, &v).unwrap();
    let out = dir.join(format!("sphere{brick}.vbk"));
    let b = brick.to_string();
    ok(&[
        "convert",
        s(&raw),
        "-o",
        s(&out),
        "--dims",
        "40,40,40",
        "--type",
        "u8",
        "--brick-size",
        &b,
        "--quiet",
        "--no-fsync",
    ]);
    out
}

/// A voxel value for the reference: integers as i128, floats as f64.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum V {
    I(i128),
    F(f64),
}

/// Reference mean of a block, written independently of the library: integers pick the nearer of
/// floor and ceil of the exact rational mean (ties to the even one); floats ignore NaN and average
/// in f64 (callers keep block values in a range where the f64 sum is exact).
pub fn ref_mean(v: &[V]) -> V {
    match v[0] {
        V::I(_) => {
            let n = v.len() as i128;
            let sum: i128 = v
                .iter()
                .map(|x| if let V::I(i) = x { *i } else { unreachable!() })
                .sum();
            let fl = sum.div_euclid(n);
            let ce = fl + if sum.rem_euclid(n) == 0 { 0 } else { 1 };
            let dfl = (sum - fl * n).abs();
            let dce = (ce * n - sum).abs();
            V::I(if dfl < dce {
                fl
            } else if dce < dfl {
                ce
            } else if fl % 2 == 0 {
                fl
            } else {
                ce
            })
        }
        V::F(_) => {
            let xs: Vec<f64> = v
                .iter()
                .map(|x| if let V::F(f) = x { *f } else { unreachable!() })
                .filter(|f| !f.is_nan())
                .collect();
            if xs.is_empty() {
                return V::F(f64::NAN);
            }
            if xs.iter().all(|x| *x == 0.0 && x.is_sign_negative()) {
                return V::F(-0.0);
            }
            // Scale huge values by 2^-4 (exact) so the sum cannot overflow.
            let k = if xs.iter().any(|x| x.abs() > 2f64.powi(1000)) {
                16.0
            } else {
                1.0
            };
            let s: f64 = xs.iter().map(|x| x / k).sum();
            V::F(s / xs.len() as f64 * k)
        }
    }
}

/// One level down: `vals` has dims `d` and `c` components; axes with size > 1 are halved when
/// `halve` says so. Returns the new values and dims.
pub fn ref_level(vals: &[V], d: [usize; 3], c: usize, halve: [bool; 3]) -> (Vec<V>, [usize; 3]) {
    let f: Vec<usize> = (0..3)
        .map(|a| if halve[a] && d[a] > 1 { 2 } else { 1 })
        .collect();
    let nd = [
        d[0].div_ceil(f[0]),
        d[1].div_ceil(f[1]),
        d[2].div_ceil(f[2]),
    ];
    let mut out = Vec::with_capacity(nd[0] * nd[1] * nd[2] * c);
    for z in 0..nd[2] {
        for y in 0..nd[1] {
            for x in 0..nd[0] {
                for ch in 0..c {
                    let mut block = Vec::new();
                    for zz in z * f[2]..((z + 1) * f[2]).min(d[2]) {
                        for yy in y * f[1]..((y + 1) * f[1]).min(d[1]) {
                            for xx in x * f[0]..((x + 1) * f[0]).min(d[0]) {
                                block.push(vals[((zz * d[1] + yy) * d[0] + xx) * c + ch]);
                            }
                        }
                    }
                    out.push(ref_mean(&block));
                }
            }
        }
    }
    (out, nd)
}

/// Decodes little-endian bytes of voxel type `t` into reference values.
pub fn decode(t: &str, b: &[u8]) -> Vec<V> {
    let w = match t {
        "u8" | "i8" => 1,
        "u16" | "i16" => 2,
        "u32" | "i32" | "f32" => 4,
        _ => 8,
    };
    b.chunks_exact(w)
        .map(|c| match t {
            "u8" => V::I(c[0] as i128),
            "i8" => V::I(c[0] as i8 as i128),
            "u16" => V::I(u16::from_le_bytes(c.try_into().unwrap()) as i128),
            "i16" => V::I(i16::from_le_bytes(c.try_into().unwrap()) as i128),
            "u32" => V::I(u32::from_le_bytes(c.try_into().unwrap()) as i128),
            "i32" => V::I(i32::from_le_bytes(c.try_into().unwrap()) as i128),
            "u64" => V::I(u64::from_le_bytes(c.try_into().unwrap()) as i128),
            "i64" => V::I(i64::from_le_bytes(c.try_into().unwrap()) as i128),
            "f32" => V::F(f32::from_le_bytes(c.try_into().unwrap()) as f64),
            "f64" => V::F(f64::from_le_bytes(c.try_into().unwrap())),
            _ => panic!("type {t}"),
        })
        .collect()
}

/// Compares decoded values: integers exactly; floats bit-exactly after rounding the reference
/// to the type (`f32` or `f64`), NaN equal to NaN.
pub fn assert_same(t: &str, got: &[V], want: &[V], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let same = match (g, w) {
            (V::I(a), V::I(b)) => a == b,
            (V::F(a), V::F(b)) => {
                if t == "f32" {
                    let (a, b) = (*a as f32, *b as f32);
                    (a.is_nan() && b.is_nan()) || a.to_bits() == b.to_bits()
                } else {
                    (a.is_nan() && b.is_nan()) || a.to_bits() == b.to_bits()
                }
            }
            _ => false,
        };
        assert!(same, "{what}: voxel {i}: got {g:?}, reference {w:?}");
    }
}

/// A container written through the library (bypassing convert's geometry checks) for a 20³ u8
/// volume with header `h` (its dims must be 20³), 16³ bricks, uncompressed.
#[allow(dead_code)]
pub fn container_from_header(path: &Path, h: volbrick::source::Header) {
    use volbrick::container::{ContainerWriter, WriterOptions};
    use volbrick::pyramid::{self, BrickLayout, BrickSize, BuildOptions, Plan};
    use volbrick::source::{Header, SourceError, VolumeSource};
    struct Mem(Header, Vec<u8>);
    impl VolumeSource for Mem {
        fn header(&self) -> &Header {
            &self.0
        }
        fn read_slab(
            &mut self,
            z: std::ops::Range<u64>,
            buf: &mut [u8],
        ) -> Result<(), SourceError> {
            let sb = self.0.slice_bytes() as usize;
            buf.copy_from_slice(&self.1[z.start as usize * sb..z.end as usize * sb]);
            Ok(())
        }
        fn format_name(&self) -> &'static str {
            "mem"
        }
    }
    assert_eq!(h.dims, [20, 20, 20]);
    let build = BuildOptions {
        layout: BrickLayout::new(BrickSize::new(16).unwrap(), 2).unwrap(),
        ..Default::default()
    };
    let plan = Plan::new(&h, &build);
    let opts = WriterOptions {
        codec: volbrick::container::Codec::None,
        fsync: false,
        force: false,
        shuffle: false,
        direct_io: false,
    };
    let mut w = ContainerWriter::create(path, &h, Default::default(), opts).unwrap();
    let mut src = Mem(h, (0..8000u32).map(|i| (i % 251) as u8).collect());
    pyramid::build(&mut src, &mut w, &plan, &|_| {}).unwrap();
}

/// A fresh folder of mode 0755 directly under /tmp (not under $TMPDIR, which may sit in a
/// private folder), holding a copy of the binary: a test that drops privileges runs that copy,
/// which another user reaches without the checkout or its parents being readable by them (a
/// clone under a 0700 home folder).
pub fn reachable_binary(prefix: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::Builder::new()
        .prefix(prefix)
        .tempdir_in("/tmp")
        .unwrap();
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let bin = dir.path().join("volbrick");
    std::fs::copy(env!("CARGO_BIN_EXE_volbrick"), &bin).unwrap();
    std::fs::set_permissions(&bin, std::fs::Permissions::from_mode(0o755)).unwrap();
    (dir, bin)
}

/// A volume held in memory, read slab by slab as a file reader would be (the builder's tests).
pub struct MemSource {
    pub h: volbrick::source::Header,
    pub bytes: Vec<u8>,
}

impl volbrick::source::VolumeSource for MemSource {
    fn header(&self) -> &volbrick::source::Header {
        &self.h
    }
    fn read_slab(
        &mut self,
        z: std::ops::Range<u64>,
        buf: &mut [u8],
    ) -> Result<(), volbrick::source::SourceError> {
        volbrick::source::check_slab_request(&self.h, &z, buf.len())?;
        let sb = self.h.slice_bytes() as usize;
        buf.copy_from_slice(&self.bytes[z.start as usize * sb..z.end as usize * sb]);
        Ok(())
    }
    fn format_name(&self) -> &'static str {
        "memory"
    }
}

/// Exit code, peak resident memory (KiB) and stderr of running volbrick with `args`.
///
/// Linux starts a child's peak at its parent's (exec keeps the larger of the old and the new
/// memory's peak), and the test process holds every test's data, so volbrick runs as the
/// grandchild of a small python3 process (on the image) that reports `wait4`'s peak for it.
pub fn peak_kib(args: &[&str]) -> (i32, i64, String) {
    const WAIT: &str = r#"
import os, sys
pid = os.fork()
if pid == 0:
    os.execv(sys.argv[2], sys.argv[2:])
_, st, ru = os.wait4(pid, 0)
sys.stderr.write("\n%s %d\n" % (sys.argv[1], ru.ru_maxrss))
sys.exit(os.waitstatus_to_exitcode(st) % 256)
"#;
    const TAG: &str = "volbrick-test-peak-kib";
    let o = std::process::Command::new("python3")
        .args(["-c", WAIT, TAG, env!("CARGO_BIN_EXE_volbrick")])
        .args(args)
        .stdout(std::process::Stdio::null())
        .output()
        .expect("peak_kib runs volbrick under python3 (part of the machine image)");
    let mut err = String::from_utf8_lossy(&o.stderr).into_owned();
    let at = err
        .rfind(&format!("\n{TAG} "))
        .unwrap_or_else(|| panic!("python3 did not report the peak: {err}"));
    let kib = err[at + TAG.len() + 2..].trim().parse().expect("peak KiB");
    err.truncate(at);
    (o.status.code().unwrap_or(-1), kib, err)
}
