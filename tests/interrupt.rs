//! An interrupted convert leaves nothing: neither the output nor its temporary file.
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn sigint_during_convert_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("big.raw");
    // 256×256×256 u16 with noise; zstd level 19 makes the conversion take seconds.
    let mut x = 0x9E3779B97F4A7C15u64;
    let bytes: Vec<u8> = (0..256 * 256 * 256)
        .flat_map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            ((x >> 52) as u16).to_le_bytes()
        })
        .collect();
    std::fs::write(&inp, bytes).unwrap();
    let out = dir.path().join("out.vbk");
    let mut child = Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .args([
            "convert",
            inp.to_str().unwrap(),
            "--dims",
            "256,256,256",
            "--type",
            "u16",
        ])
        .args(["--codec", "zstd:19", "-q", "-o", out.to_str().unwrap()])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the temporary file exists, then interrupt.
    let t0 = Instant::now();
    loop {
        let tmp = std::fs::read_dir(dir.path())
            .unwrap()
            .flatten()
            .any(|e| e.file_name().to_string_lossy().ends_with(".tmp-vbk"));
        if tmp || t0.elapsed() > Duration::from_secs(20) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let st = child.wait().unwrap();
    assert!(
        !st.success(),
        "convert finished before the interrupt; make the input bigger"
    );
    assert_eq!(st.code(), Some(130));
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != "big.raw")
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}
