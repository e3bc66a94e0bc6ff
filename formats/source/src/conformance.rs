//! The shared conformance suite: every [`VolumeSource`] implementation runs through these checks
//! in its own tests (`volbrick_source::conformance::check_source(...)`).
//!
//! The functions panic with a descriptive message on the first violation, so they are meant for
//! tests only.
use crate::{Header, VolumeSource, VoxelType};

/// Runs the call-order and content checks on a source.
///
/// `open` must return a fresh source each time it is called; `expected` is the whole volume as
/// little-endian bytes, x fastest (computed independently by the test, e.g. from a reference tool).
pub fn check_source<F>(label: &str, open: F, expected: &[u8])
where
    F: Fn() -> Box<dyn VolumeSource>,
{
    let src = open();
    let h = src.header().clone();
    h.validate(std::path::Path::new(label))
        .unwrap_or_else(|e| panic!("{label}: header invalid: {e}"));
    assert_eq!(
        h.total_bytes(),
        expected.len() as u64,
        "{label}: header size vs expected bytes"
    );
    let nz = h.dims[2];
    let sb = h.slice_bytes() as usize;

    // 1. One slab with everything.
    let mut src = open();
    let mut all = vec![0u8; expected.len()];
    src.read_slab(0..nz, &mut all)
        .unwrap_or_else(|e| panic!("{label}: whole read: {e}"));
    assert!(
        all == expected,
        "{label}: whole-volume read differs from the reference"
    );

    // 2. Slice by slice.
    let mut src = open();
    let mut one = vec![0u8; sb];
    for z in 0..nz {
        src.read_slab(z..z + 1, &mut one)
            .unwrap_or_else(|e| panic!("{label}: slice {z}: {e}"));
        let s = z as usize * sb;
        assert!(
            one == expected[s..s + sb],
            "{label}: slice {z} differs from the reference"
        );
    }

    // 3. Irregular slab heights 1, 2, 3, … (exercises slab boundaries inside compressed streams).
    let mut src = open();
    let mut z = 0u64;
    let mut step = 1u64;
    while z < nz {
        let z1 = (z + step).min(nz);
        let mut buf = vec![0u8; (z1 - z) as usize * sb];
        src.read_slab(z..z1, &mut buf)
            .unwrap_or_else(|e| panic!("{label}: slab {z}..{z1}: {e}"));
        assert!(
            buf == expected[z as usize * sb..z1 as usize * sb],
            "{label}: slab {z}..{z1} differs"
        );
        z = z1;
        step += 1;
    }

    // 4. Bad requests are errors, not panics.
    let mut src = open();
    let mut short = vec![0u8; sb.saturating_sub(1)];
    assert!(
        src.read_slab(0..1, &mut short).is_err(),
        "{label}: short buffer accepted"
    );
    let mut src = open();
    let mut past = vec![0u8; sb];
    assert!(
        src.read_slab(nz..nz + 1, &mut past).is_err(),
        "{label}: read past nz accepted"
    );

    // 5. Empty reads are fine.
    let mut src = open();
    src.read_slab(0..0, &mut [])
        .unwrap_or_else(|e| panic!("{label}: empty read: {e}"));
}

/// Asserts that the geometry of `h` matches a reference within `tol` (absolute, per number).
pub fn check_geometry(
    label: &str,
    h: &Header,
    spacing: [f64; 3],
    origin: [f64; 3],
    direction: [f64; 9],
    tol: f64,
) {
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol);
    assert!(
        close(&h.spacing, &spacing),
        "{label}: spacing {:?} vs reference {:?}",
        h.spacing,
        spacing
    );
    assert!(
        close(&h.origin, &origin),
        "{label}: origin {:?} vs reference {:?}",
        h.origin,
        origin
    );
    assert!(
        close(&h.direction, &direction),
        "{label}: direction {:?} vs reference {:?}",
        h.direction,
        direction
    );
}

/// What a reference tool (SimpleITK, pydicom, nibabel, ...) recorded about one fixture.
#[derive(Debug, Clone)]
pub struct Reference {
    /// Voxels per axis.
    pub dims: [u64; 3],
    /// Components per voxel.
    pub components: u32,
    /// The voxel type the reader must report.
    pub voxel_type: VoxelType,
    /// Spacing, origin and direction the reader must report, each within `tol`.
    pub spacing: [f64; 3],
    /// See `spacing`.
    pub origin: [f64; 3],
    /// See `spacing`.
    pub direction: [f64; 9],
    /// Absolute tolerance for the geometry.
    pub tol: f64,
    /// The whole volume in `voxel_type`, little-endian, x fastest.
    pub voxels: Vec<u8>,
}

/// Checks a reader against a [`Reference`]: dims, components, type and geometry of the header,
/// every voxel byte of one whole read, then [`check_source`]'s call-order checks.
pub fn check_reference<F>(label: &str, open: F, r: &Reference)
where
    F: Fn() -> Box<dyn VolumeSource>,
{
    let mut src = open();
    let h = src.header().clone();
    assert_eq!(h.dims, r.dims, "{label}: dims");
    assert_eq!(h.components, r.components, "{label}: components");
    assert_eq!(h.voxel_type, r.voxel_type, "{label}: voxel type");
    check_geometry(label, &h, r.spacing, r.origin, r.direction, r.tol);
    let mut all = vec![0u8; r.voxels.len()];
    assert_eq!(h.total_bytes(), all.len() as u64, "{label}: bytes");
    src.read_slab(0..h.dims[2], &mut all)
        .unwrap_or_else(|e| panic!("{label}: whole read: {e}"));
    assert!(all == r.voxels, "{label}: voxels differ from the reference");
    check_source(label, open, &r.voxels);
}

/// The records of `dir/references.json`: an object from fixture name to what the reference
/// tool recorded (`file`, `dims`, `components`, `voxel_type`, `spacing`, `origin`, `direction`,
/// `raw`: the voxels, paths relative to `dir`; reader options as each reader's tests read them).
pub fn json_references(dir: &std::path::Path) -> serde_json::Map<String, serde_json::Value> {
    let path = dir.join("references.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    match serde_json::from_str(&text) {
        Ok(serde_json::Value::Object(m)) => m,
        Ok(_) => panic!("{}: not a JSON object", path.display()),
        Err(e) => panic!("{}: {e}", path.display()),
    }
}

/// The [`Reference`] one record of [`json_references`] describes (fixture `name`, files
/// relative to `dir`), with a geometry tolerance of 1e-9.
pub fn reference_from_json(dir: &std::path::Path, name: &str, r: &serde_json::Value) -> Reference {
    fn nums<const N: usize>(name: &str, key: &str, r: &serde_json::Value) -> [f64; N] {
        let a = r[key]
            .as_array()
            .filter(|a| a.len() == N)
            .unwrap_or_else(|| panic!("{name}: `{key}` is not an array of {N} numbers"));
        std::array::from_fn(|i| {
            a[i].as_f64()
                .unwrap_or_else(|| panic!("{name}: `{key}`[{i}] is not a number"))
        })
    }
    let text = |key: &str| {
        r[key]
            .as_str()
            .unwrap_or_else(|| panic!("{name}: `{key}` is not a string"))
    };
    let raw = dir.join(text("raw"));
    Reference {
        dims: nums::<3>(name, "dims", r).map(|v| v as u64),
        components: r["components"]
            .as_u64()
            .and_then(|c| u32::try_from(c).ok())
            .unwrap_or_else(|| panic!("{name}: `components` is not a count")),
        voxel_type: text("voxel_type")
            .parse()
            .unwrap_or_else(|e| panic!("{name}: `voxel_type`: {e}")),
        spacing: nums(name, "spacing", r),
        origin: nums(name, "origin", r),
        direction: nums(name, "direction", r),
        tol: 1e-9,
        voxels: std::fs::read(&raw).unwrap_or_else(|e| panic!("{}: {e}", raw.display())),
    }
}

/// Little-endian voxels a reference tool wrote, as f64, by their NumPy dtype string (`|u1`,
/// `<u2`, `<i2`, `<i4`, `<f4`, `<f8`, …); `label` names the reference in a panic.
pub fn dtype_values(label: &str, dtype: &str, b: &[u8]) -> Vec<f64> {
    fn each<const N: usize>(b: &[u8], f: impl Fn([u8; N]) -> f64) -> Vec<f64> {
        b.chunks_exact(N)
            .map(|c| f(c.try_into().unwrap()))
            .collect()
    }
    match dtype {
        "|u1" | "<u1" => b.iter().map(|&v| v as f64).collect(),
        "|i1" | "<i1" => b.iter().map(|&v| v as i8 as f64).collect(),
        "<u2" => each(b, |c| u16::from_le_bytes(c) as f64),
        "<i2" => each(b, |c| i16::from_le_bytes(c) as f64),
        "<i4" => each(b, |c| i32::from_le_bytes(c) as f64),
        "<f4" => each(b, |c| f32::from_le_bytes(c) as f64),
        "<f8" => each(b, f64::from_le_bytes),
        other => panic!("{label}: dtype {other}"),
    }
}

/// Runs `f` while another thread watches this process's threads (Linux `/proc/self/task`) and
/// returns the names seen that start with `prefix` (the kernel keeps 15 bytes of a name), also
/// in the 50 ms after `f` returns. For dependencies that start threads they never join.
pub fn threads_named_during(prefix: &str, f: impl FnOnce()) -> Vec<String> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let stop = AtomicBool::new(false);
    std::thread::scope(|sc| {
        let watcher = sc.spawn(|| {
            let mut seen = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                let tasks = std::fs::read_dir("/proc/self/task").expect("/proc/self/task");
                for t in tasks.flatten() {
                    if let Ok(n) = std::fs::read_to_string(t.path().join("comm")) {
                        let n = n.trim_end().to_string();
                        if n.starts_with(prefix) && !seen.contains(&n) {
                            seen.push(n);
                        }
                    }
                }
            }
            seen
        });
        f();
        std::thread::sleep(std::time::Duration::from_millis(50));
        stop.store(true, Ordering::Relaxed);
        watcher.join().expect("thread watcher")
    })
}
