//! The I/O contract, enumerated from the CLI definition itself (`volbrick __cli-table` walks the
//! clap command): every argument of every command is classified below as an input, an output
//! or neither, so a new flag that is not classified fails [`every_argument_is_classified`].
//! [`every_io_flag_keeps_the_contract`] then runs each input and output flag of each command
//! against: an existing output without `--force`; the output = an input; one path for two
//! outputs; a missing, a read-only and a full folder (`RLIMIT_FSIZE`); SIGTERM and SIGKILL at
//! seeded delays (after SIGKILL the next run must succeed and remove the leftovers); and
//! `/dev/zero`, a FIFO and a directory as each input. Every case must give the documented exit
//! code, a message naming the path, and leave nothing behind nor change any input.
use crate::common;
use std::collections::{BTreeMap, BTreeSet};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_volbrick");

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum In {
    /// A file.
    File,
    /// A file, or a folder the command reads as a whole (a DICOM series, an OME-Zarr store).
    FileOrDir,
    /// A folder.
    Dir,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Out {
    /// A file, published whole.
    File,
    /// A directory tree, published whole.
    Tree,
    /// A folder the command writes files into (it may exist).
    Folder,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    In(In),
    Out(Out),
    Other,
}

/// Every input and output argument, by command and clap id.
const IO: &[(&str, &str, Role)] = &[
    ("convert", "inputs", Role::In(In::FileOrDir)),
    ("convert", "output", Role::Out(Out::File)),
    ("list-series", "dir", Role::In(In::Dir)),
    ("inspect", "file", Role::In(In::File)),
    ("inspect", "map", Role::Out(Out::File)),
    ("inspect", "histogram", Role::Out(Out::File)),
    ("inspect", "html", Role::Out(Out::File)),
    ("verify", "file", Role::In(In::File)),
    ("extract", "file", Role::In(In::File)),
    // a file, or an OME-Zarr tree (the "extract-zarr" variant)
    ("extract", "output", Role::Out(Out::File)),
    ("compare", "reference", Role::In(In::File)),
    ("compare", "test", Role::In(In::File)),
    ("compare", "diff", Role::Out(Out::File)),
    ("batch", "root", Role::In(In::Dir)),
    ("batch", "manifest", Role::In(In::File)),
    ("batch", "out_dir", Role::Out(Out::Folder)),
    ("batch-report", "out_dir", Role::In(In::Dir)),
    ("render", "input", Role::In(In::FileOrDir)),
    ("render", "scene", Role::In(In::File)),
    ("render", "tf_file", Role::In(In::File)),
    ("render", "output", Role::Out(Out::File)),
    ("render", "progressive", Role::Out(Out::Tree)),
    ("regress", "suite", Role::In(In::File)),
    ("regress", "junit", Role::Out(Out::File)),
    ("regress", "html", Role::Out(Out::File)),
    ("regress", "markdown", Role::Out(Out::File)),
    ("regress", "out", Role::Out(Out::Folder)),
    ("tradeoff", "input", Role::In(In::FileOrDir)),
    ("tradeoff", "reference", Role::In(In::File)),
    ("tradeoff", "plot", Role::Out(Out::File)),
    ("tradeoff", "work", Role::Out(Out::Folder)),
];

/// Every other argument: neither reads nor names a file. (`regress --bless` writes goldens
/// inside the suite folder: covered by the bless variant and tests/io_defects.rs;
/// `tradeoff`'s scene flags are render's, whose inputs are covered under `render`.)
const OTHER: &[(&str, &str)] = &[
    ("convert", "format dims voxel_type endian header_bytes components spacing origin series keep_phi resample_tilt resample_spacing max_gap keep_2d allow_empty timestep brick_size filter halving codec no_shuffle force threads quiet progress no_fsync buffered_io fingerprint no_sign_request"),
    ("list-series", "json no_sign_request"),
    ("inspect", "json bricks level axis slice by verify force no_sign_request"),
    ("verify", "threads no_sign_request"),
    ("extract", "level region format ngff shard_bytes force skip_corrupt quiet no_sign_request"),
    ("compare", "metric threshold max_rmse max_abs max_mean_abs min_psnr min_ssim max_fraction max_flip pixel_tolerance linear ssim_window diff_always diff_scale force json no_sign_request"),
    ("batch", "jobs max_memory shard shards dry_run json verify_existing name on_exists fail_fast skip_localizers threads quiet progress no_fsync buffered_io format dims voxel_type endian header_bytes components spacing origin series keep_phi resample_tilt resample_spacing max_gap keep_2d allow_empty timestep brick_size filter halving codec no_shuffle no_sign_request"),
    ("batch-report", "json no_sign_request"),
    ("render", "mode size projection azimuth elevation distance fov look_at eye up ortho_height background tf tf_point tf_colors opacity_unit preintegrate shading light isovalue window window_greys volume_colors slice slice_index slice_point slice_normal interp context_iso focus_iso focus lens_radius curvature_weight clip sampling_rate lod lod_bias early_termination max_error budget adaptive_step no_skip no_jitter layout no_simd frames cache_mb depth threads skip_corrupt subframes json stats print_scene force quiet progress format series timestep no_sign_request"),
    ("regress", "bless filter jobs repeat platform_goldens progress quiet force no_sign_request"),
    ("tradeoff", "knob runs json threads force quiet scene_flags no_sign_request"),
];

fn cli_table() -> BTreeMap<String, Vec<String>> {
    let o = Command::new(BIN).arg("__cli-table").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v["commands"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["command"].as_str().unwrap().to_string(),
                c["args"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|a| a["id"].as_str().unwrap().to_string())
                    .collect(),
            )
        })
        .collect()
}

fn role(cmd: &str, id: &str) -> Option<Role> {
    if let Some(r) = IO.iter().find(|(c, i, _)| *c == cmd && *i == id) {
        return Some(r.2);
    }
    OTHER
        .iter()
        .any(|(c, ids)| *c == cmd && ids.split_whitespace().any(|i| i == id))
        .then_some(Role::Other)
}

/// A new argument (or command) must be classified here before it can ship, and a classified
/// one that no longer exists must go: the table is the CLI.
#[test]
fn every_argument_is_classified() {
    let table = cli_table();
    let mut unclassified = Vec::new();
    let mut seen = BTreeSet::new();
    for (cmd, ids) in &table {
        for id in ids {
            seen.insert((cmd.clone(), id.clone()));
            if role(cmd, id).is_none() {
                unclassified.push(format!("{cmd} {id}"));
            }
        }
    }
    assert!(
        unclassified.is_empty(),
        "arguments not classified as input, output or other in tests/io_contract.rs \
         (add them to IO with a case, or to OTHER): {unclassified:?}"
    );
    let listed = IO.iter().map(|(c, i, _)| (*c, *i)).chain(
        OTHER
            .iter()
            .flat_map(|(c, ids)| ids.split_whitespace().map(move |i| (*c, i))),
    );
    let stale: Vec<String> = listed
        .filter(|(c, i)| !seen.contains(&(c.to_string(), i.to_string())))
        .map(|(c, i)| format!("{c} {i}"))
        .collect();
    assert!(stale.is_empty(), "classified but not in the CLI: {stale:?}");
    // every command with an input or output flag has a variant below
    for (cmd, _, _) in IO {
        assert!(
            variants().iter().any(|v| v.cmd == *cmd),
            "no contract variant runs `{cmd}`"
        );
    }
}

// ---- fixtures ----------------------------------------------------------------------------

struct Fx {
    dir: PathBuf,
    nrrd: PathBuf,
    vbk: PathBuf,
    zarr: PathBuf,
    a_png: PathBuf,
    b_png: PathBuf,
    scene: PathBuf,
    tf: PathBuf,
    suite: PathBuf,
    root: PathBuf,
    manifest: PathBuf,
    batch_out: PathBuf,
}

fn run_ok(args: &[&str]) {
    let o = Command::new(BIN).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A 24×20×16 u16 NRRD (header written here: the format is a few text lines).
fn write_nrrd(p: &Path) {
    let mut b =
        b"NRRD0004\ntype: uint16\ndimension: 3\nsizes: 24 20 16\nendian: little\nencoding: raw\n\n"
            .to_vec();
    b.extend((0..24 * 20 * 16u32).flat_map(|i| ((i * 37 % 1000) as u16).to_le_bytes()));
    std::fs::write(p, b).unwrap();
}

fn chmod(p: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(p, std::fs::Permissions::from_mode(mode)).unwrap();
}

fn fixtures(dir: &Path) -> Fx {
    let d = dir.join("fx");
    std::fs::create_dir_all(&d).unwrap();
    let root = d.join("root");
    std::fs::create_dir(&root).unwrap();
    let nrrd = root.join("v.nrrd");
    write_nrrd(&nrrd);
    let vbk = d.join("c.vbk");
    run_ok(&[
        "convert",
        s(&nrrd),
        "-o",
        s(&vbk),
        "--brick-size",
        "16",
        "--quiet",
        "--no-fsync",
    ]);
    let zarr = d.join("s.ome.zarr");
    run_ok(&["extract", s(&vbk), "-o", s(&zarr)]);
    let a_png = d.join("a.png");
    let b_png = d.join("b.png");
    run_ok(&[
        "render",
        s(&vbk),
        "-o",
        s(&a_png),
        "--size",
        "16x16",
        "--quiet",
    ]);
    run_ok(&[
        "render",
        s(&vbk),
        "-o",
        s(&b_png),
        "--size",
        "16x16",
        "--azimuth",
        "10",
        "--quiet",
    ]);
    let scene = d.join("scene.json");
    std::fs::write(&scene, r#"{"size": [16, 16]}"#).unwrap();
    let tf = d.join("tf.json");
    std::fs::write(
        &tf,
        r#"[{"Name":"x","RGBPoints":[0,0,0,0,1000,1,1,1],"Points":[0,0,0.5,0,1000,1,0.5,0]}]"#,
    )
    .unwrap();
    let suite_dir = d.join("suite");
    std::fs::create_dir(&suite_dir).unwrap();
    std::fs::copy(&a_png, suite_dir.join("g.png")).unwrap();
    let suite = suite_dir.join("suite.toml");
    std::fs::write(
        &suite,
        format!(
            "name = \"contract\"\n[defaults]\nargs = [\"--size\", \"16x16\"]\n[[case]]\nname = \"one\"\ninput = \"{}\"\ngolden = \"g.png\"\n",
            s(&vbk)
        ),
    )
    .unwrap();
    let manifest = d.join("m.csv");
    std::fs::write(&manifest, "input,output\nroot/v.nrrd,x1\n").unwrap();
    let batch_out = d.join("batch-out");
    run_ok(&["batch", s(&root), "-o", s(&batch_out), "-q", "--no-fsync"]);
    // readable by the unprivileged user of the read-only case
    for e in walk(dir) {
        chmod(&e, if e.is_dir() { 0o755 } else { 0o644 });
    }
    chmod(dir, 0o755);
    Fx {
        dir: d,
        nrrd,
        vbk,
        zarr,
        a_png,
        b_png,
        scene,
        tf,
        suite,
        root,
        manifest,
        batch_out,
    }
}

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir(d) {
        for e in rd.flatten() {
            let p = e.path();
            v.push(p.clone());
            if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
                v.extend(walk(&p));
            }
        }
    }
    v.sort();
    v
}

/// Every path under `d` with its bytes' hash: what "nothing changed" compares.
fn snapshot(d: &Path) -> BTreeMap<PathBuf, u64> {
    walk(d)
        .into_iter()
        .map(|p| {
            let h = if p.is_file() {
                std::fs::read(&p)
                    .map(|b| {
                        b.iter().fold(0xcbf29ce484222325u64, |h, x| {
                            (h ^ u64::from(*x)).wrapping_mul(0x100000001b3)
                        })
                    })
                    .unwrap_or(1)
            } else {
                0
            };
            (p, h)
        })
        .collect()
}

/// Hidden temporaries of the publisher anywhere under `d`.
fn temps(d: &Path) -> Vec<PathBuf> {
    walk(d)
        .into_iter()
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with('.')
                && (n.ends_with(".tmp")
                    || n.ends_with(".tmp-vbk")
                    || n.ends_with(".tmpdir")
                    || n.ends_with(".old"))
        })
        .collect()
}

// ---- invocations ---------------------------------------------------------------------------

#[derive(Clone, Debug)]
enum Arg {
    Lit(&'static str),
    P {
        id: &'static str,
        flag: Option<&'static str>,
        path: PathBuf,
    },
}

#[derive(Clone, Debug)]
struct Inv {
    cmd: &'static str,
    args: Vec<Arg>,
}

impl Inv {
    fn new(cmd: &'static str) -> Inv {
        Inv {
            cmd,
            args: vec![Arg::Lit(cmd)],
        }
    }
    fn lit(mut self, a: &[&'static str]) -> Inv {
        self.args.extend(a.iter().map(|x| Arg::Lit(x)));
        self
    }
    fn p(mut self, id: &'static str, flag: Option<&'static str>, path: PathBuf) -> Inv {
        self.args.push(Arg::P { id, flag, path });
        self
    }
    fn set(&mut self, id: &str, new: PathBuf) {
        for a in &mut self.args {
            if let Arg::P { id: i, path, .. } = a {
                if *i == id {
                    *path = new;
                    return;
                }
            }
        }
        panic!("{} has no {id}", self.cmd);
    }
    fn paths(&self, want: impl Fn(Role) -> bool) -> Vec<(&'static str, PathBuf, Role)> {
        self.args
            .iter()
            .filter_map(|a| match a {
                Arg::P { id, path, .. } => {
                    let r = role(self.cmd, id).expect("classified");
                    want(r).then(|| (*id, path.clone(), r))
                }
                Arg::Lit(_) => None,
            })
            .collect()
    }
    fn outputs(&self) -> Vec<(&'static str, PathBuf, Role)> {
        self.paths(|r| matches!(r, Role::Out(_)))
    }
    fn inputs(&self) -> Vec<(&'static str, PathBuf, Role)> {
        self.paths(|r| matches!(r, Role::In(_)))
    }
    fn argv(&self) -> Vec<String> {
        let mut v = Vec::new();
        for a in &self.args {
            match a {
                Arg::Lit(x) => v.push(x.to_string()),
                Arg::P { flag, path, .. } => {
                    v.extend(flag.map(str::to_string));
                    v.push(path.to_string_lossy().into_owned());
                }
            }
        }
        v
    }
}

struct Variant {
    cmd: &'static str,
    name: &'static str,
    /// The exit code of a failure ("exists", an unreadable input): 2 for compare and regress.
    code: i32,
    /// The invocation, writing into `w`.
    build: fn(&Fx, &Path) -> Inv,
    /// Output ids that are trees for this variant (extract -o X.ome.zarr).
    trees: &'static [&'static str],
    force: bool,
}

fn variants() -> Vec<Variant> {
    vec![
        Variant {
            cmd: "convert",
            name: "convert",
            code: 1,
            build: |f, w| {
                Inv::new("convert")
                    .p("inputs", None, f.nrrd.clone())
                    .lit(&["-q", "--no-fsync", "--brick-size", "16"])
                    .p("output", Some("-o"), w.join("out.vbk"))
            },
            trees: &[],
            force: true,
        },
        Variant {
            cmd: "convert",
            name: "convert-ome-zarr-input",
            code: 1,
            build: |f, w| {
                Inv::new("convert")
                    .p("inputs", None, f.zarr.clone())
                    .lit(&["-q", "--no-fsync", "--brick-size", "16"])
                    .p("output", Some("-o"), w.join("z.vbk"))
            },
            trees: &[],
            force: true,
        },
        Variant {
            cmd: "list-series",
            name: "list-series",
            code: 1,
            build: |f, _| Inv::new("list-series").p("dir", None, f.root.clone()),
            trees: &[],
            force: false,
        },
        Variant {
            cmd: "inspect",
            name: "inspect",
            code: 1,
            build: |f, w| {
                Inv::new("inspect")
                    .p("file", None, f.vbk.clone())
                    .p("map", Some("--map"), w.join("m.png"))
                    .p("histogram", Some("--histogram"), w.join("h.png"))
                    .p("html", Some("--html"), w.join("p.html"))
            },
            trees: &[],
            force: true,
        },
        Variant {
            cmd: "verify",
            name: "verify",
            code: 1,
            build: |f, _| Inv::new("verify").p("file", None, f.vbk.clone()),
            trees: &[],
            force: false,
        },
        Variant {
            cmd: "extract",
            name: "extract",
            code: 1,
            build: |f, w| {
                Inv::new("extract").p("file", None, f.vbk.clone()).p(
                    "output",
                    Some("-o"),
                    w.join("e.nrrd"),
                )
            },
            trees: &[],
            force: true,
        },
        Variant {
            cmd: "extract",
            name: "extract-ome-zarr",
            code: 1,
            build: |f, w| {
                Inv::new("extract").p("file", None, f.vbk.clone()).p(
                    "output",
                    Some("-o"),
                    w.join("e.ome.zarr"),
                )
            },
            trees: &["output"],
            force: true,
        },
        Variant {
            cmd: "compare",
            name: "compare",
            code: 2,
            build: |f, w| {
                Inv::new("compare")
                    .p("reference", None, f.a_png.clone())
                    .p("test", None, f.b_png.clone())
                    .lit(&["--diff-always"])
                    .p("diff", Some("--diff"), w.join("d.png"))
            },
            trees: &[],
            force: true,
        },
        Variant {
            cmd: "batch",
            name: "batch",
            code: 1,
            build: |f, w| {
                Inv::new("batch")
                    .p("root", None, f.root.clone())
                    .lit(&["-q", "--no-fsync"])
                    .p("out_dir", Some("-o"), w.join("out"))
            },
            trees: &[],
            force: false,
        },
        Variant {
            cmd: "batch",
            name: "batch-manifest",
            code: 1,
            build: |f, w| {
                Inv::new("batch")
                    .p("manifest", Some("--manifest"), f.manifest.clone())
                    .lit(&["-q", "--no-fsync"])
                    .p("out_dir", Some("-o"), w.join("out"))
            },
            trees: &[],
            force: false,
        },
        Variant {
            cmd: "batch-report",
            name: "batch-report",
            code: 1,
            build: |f, _| Inv::new("batch-report").p("out_dir", None, f.batch_out.clone()),
            trees: &[],
            force: false,
        },
        Variant {
            cmd: "render",
            name: "render",
            code: 1,
            build: |f, w| {
                Inv::new("render")
                    .p("input", None, f.vbk.clone())
                    .p("scene", Some("--scene"), f.scene.clone())
                    .p("tf_file", Some("--tf-file"), f.tf.clone())
                    .lit(&["--quiet"])
                    .p("output", Some("-o"), w.join("r.png"))
            },
            trees: &[],
            force: true,
        },
        Variant {
            cmd: "render",
            name: "render-progressive",
            code: 1,
            build: |f, w| {
                Inv::new("render")
                    .p("input", None, f.vbk.clone())
                    .lit(&["--size", "16x16", "--subframes", "2", "--quiet"])
                    .p("output", Some("-o"), w.join("final.png"))
                    .p("progressive", Some("--progressive"), w.join("prog"))
            },
            trees: &[],
            force: true,
        },
        Variant {
            cmd: "regress",
            name: "regress",
            code: 2,
            build: |f, w| {
                Inv::new("regress")
                    .p("suite", None, f.suite.clone())
                    .lit(&["--quiet"])
                    .p("junit", Some("--junit"), w.join("j.xml"))
                    .p("html", Some("--html"), w.join("r.html"))
                    .p("markdown", Some("--markdown"), w.join("r.md"))
                    .p("out", Some("--out"), w.join("rout"))
            },
            trees: &[],
            force: true,
        },
        Variant {
            cmd: "regress",
            name: "regress-bless",
            code: 2,
            build: |f, w| {
                // a copy of the suite without its golden, in the case's own folder: --bless
                // writes the golden there
                let sdir = w.join("suite");
                if !sdir.exists() {
                    std::fs::create_dir(&sdir).unwrap();
                    chmod(&sdir, 0o777);
                    let text = std::fs::read_to_string(&f.suite).unwrap();
                    std::fs::write(sdir.join("suite.toml"), text).unwrap();
                }
                Inv::new("regress")
                    .p("suite", None, sdir.join("suite.toml"))
                    .lit(&["--quiet", "--bless"])
                    .p("out", Some("--out"), w.join("rout"))
            },
            trees: &[],
            force: true,
        },
        Variant {
            cmd: "tradeoff",
            name: "tradeoff",
            code: 1,
            build: |f, w| {
                Inv::new("tradeoff")
                    .p("input", None, f.vbk.clone())
                    .p("reference", Some("--reference"), f.a_png.clone())
                    .lit(&["--knob", "sampling-rate=1", "--runs", "1", "-q"])
                    .p("plot", Some("--plot"), w.join("t.png"))
                    .p("work", Some("--work"), w.join("work"))
                    .lit(&["--size", "16x16"])
            },
            trees: &[],
            force: true,
        },
    ]
}

// ---- running -------------------------------------------------------------------------------

#[derive(Clone, Copy, Default)]
struct Limits {
    unprivileged: bool,
    fsize: Option<u64>,
}

struct Ran {
    code: Option<i32>,
    signal: Option<i32>,
    stderr: String,
    hung: bool,
}

/// The binary's copy that `nobody` can run (`common::reachable_binary`), set by the test that
/// makes unprivileged runs for as long as it holds the copy's folder.
static UNPRIVILEGED_BIN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

fn spawn(argv: &[String], lim: Limits) -> std::process::Child {
    let root = unsafe { libc::geteuid() } == 0;
    let bin = match UNPRIVILEGED_BIN.get() {
        Some(b) if lim.unprivileged && root => b.as_path(),
        _ => Path::new(BIN),
    };
    let mut c = Command::new(bin);
    c.args(argv)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // SAFETY: only async-signal-safe calls (setrlimit, signal, setgid, setuid) between fork
    // and exec.
    unsafe {
        c.pre_exec(move || {
            if let Some(n) = lim.fsize {
                let r = libc::rlimit {
                    rlim_cur: n,
                    rlim_max: n,
                };
                libc::setrlimit(libc::RLIMIT_FSIZE, &r);
                // a write past the limit then fails with EFBIG instead of killing the process
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            }
            if lim.unprivileged && root {
                libc::setgid(65534);
                libc::setuid(65534);
            }
            Ok(())
        });
    }
    c.spawn().unwrap()
}

fn finish(mut child: std::process::Child, timeout: Duration) -> Ran {
    use std::io::Read;
    use std::os::unix::process::ExitStatusExt;
    // both pipes drained while it runs; the message may be on either (`verify` reports on stdout)
    let drain = |p: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            if let Some(mut p) = p {
                let _ = p.read_to_string(&mut s);
            }
            s
        })
    };
    let err = drain(
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let out = drain(
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let t0 = Instant::now();
    let mut hung = false;
    let st = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if t0.elapsed() > timeout {
            hung = true;
            let _ = child.kill();
            break child.wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let stderr = err.join().unwrap() + &out.join().unwrap();
    Ran {
        code: st.code(),
        signal: st.signal(),
        stderr,
        hung,
    }
}

fn run(inv: &Inv, lim: Limits) -> Ran {
    finish(spawn(&inv.argv(), lim), Duration::from_secs(30))
}

/// A small seeded generator for the signal delays (xorshift; seed printed on failure).
struct Rng(u64);
impl Rng {
    fn below(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0 % n
    }
}

const SEED: u64 = 0x241d0;

struct Tally {
    cases: usize,
    by_case: BTreeMap<&'static str, usize>,
    violations: Vec<String>,
}

impl Tally {
    fn check(&mut self, case: &'static str, ok: bool, what: impl FnOnce() -> String) {
        self.cases += 1;
        *self.by_case.entry(case).or_default() += 1;
        if !ok {
            self.violations.push(what());
        }
    }
}

fn mkfifo(p: &Path) {
    let c = std::ffi::CString::new(s(p)).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
}

fn describe(v: &Variant, case: &str, inv: &Inv, r: &Ran) -> String {
    format!(
        "{} [{case}]: {:?} → code {:?} signal {:?}{}: {}",
        v.name,
        inv.argv(),
        r.code,
        r.signal,
        if r.hung { " (hung)" } else { "" },
        r.stderr.trim()
    )
}

/// Whether every file/tree output of `inv` is absent or whole: published only by a rename, an
/// output is never partial, so present means non-empty (what D2 broke: an empty store).
fn none_partial(inv: &Inv, v: &Variant) -> bool {
    inv.outputs().iter().all(|(id, p, r)| {
        let whole =
            matches!(r, Role::Out(Out::File) | Role::Out(Out::Tree)) || v.trees.contains(id);
        !whole
            || match std::fs::symlink_metadata(p) {
                Err(_) => true,
                Ok(m) if m.is_dir() => std::fs::read_dir(p).is_ok_and(|mut d| d.next().is_some()),
                Ok(m) => m.len() > 0,
            }
    })
}

fn any_published(inv: &Inv) -> bool {
    inv.outputs()
        .iter()
        .any(|(_, p, r)| *r != Role::Out(Out::Folder) && std::fs::symlink_metadata(p).is_ok())
}

/// Whether the file/tree outputs of `inv` are all absent (a failed command published none).
fn none_published(inv: &Inv, v: &Variant) -> bool {
    inv.outputs().iter().all(|(id, p, r)| {
        let whole =
            matches!(r, Role::Out(Out::File) | Role::Out(Out::Tree)) || v.trees.contains(id);
        !whole || std::fs::symlink_metadata(p).is_err()
    })
}

#[test]
fn every_io_flag_keeps_the_contract() {
    let (_reachable, bin) = common::reachable_binary("volbrick-io-contract-");
    UNPRIVILEGED_BIN.set(bin).unwrap();
    let top = tempfile::tempdir().unwrap();
    let fx = fixtures(top.path());
    let before = snapshot(&fx.dir);
    let mut t = Tally {
        cases: 0,
        by_case: BTreeMap::new(),
        violations: Vec::new(),
    };
    let mut entries = BTreeSet::new();
    let mut rng = Rng(SEED);
    let mut n = 0usize;
    let mut fresh = || {
        n += 1;
        let w = top.path().join(format!("w{n}"));
        std::fs::create_dir(&w).unwrap();
        chmod(&w, 0o777);
        w
    };
    for v in variants() {
        // the base invocation works and gives its normal code
        let w = fresh();
        let base = (v.build)(&fx, &w);
        let r = run(&base, Limits::default());
        let normal = r.code;
        t.check(
            "base",
            matches!(normal, Some(0) | Some(1)) && temps(&w).is_empty(),
            || describe(&v, "base", &base, &r),
        );
        let force: &[&'static str] = if v.force { &["--force"] } else { &[] };
        // a file input if there is one (a folder input, batch's ROOT, otherwise)
        let first_input = base
            .inputs()
            .into_iter()
            .find(|(_, p, _)| p.is_file())
            .or_else(|| base.inputs().into_iter().next())
            .map(|(_, p, _)| p);
        for (id, orig, role) in base.outputs() {
            entries.insert((v.cmd, id));
            let file = orig.file_name().unwrap().to_string_lossy().into_owned();
            let kind = match role {
                Role::Out(k) if v.trees.contains(&id) => {
                    let _ = k;
                    Out::Tree
                }
                Role::Out(k) => k,
                _ => unreachable!(),
            };
            // 1. an existing output without --force
            if kind != Out::Folder {
                let w = fresh();
                let mut inv = (v.build)(&fx, &w);
                let target = w.join(format!("exists-{file}"));
                if kind == Out::Tree {
                    std::fs::create_dir(&target).unwrap();
                    std::fs::write(target.join("keep"), b"precious").unwrap();
                } else {
                    std::fs::write(&target, b"precious").unwrap();
                }
                inv.set(id, target.clone());
                let snap = snapshot(&w);
                let r = run(&inv, Limits::default());
                t.check(
                    "exists without --force",
                    r.code == Some(v.code)
                        && r.stderr.contains(s(&target))
                        && r.stderr.contains("exists")
                        && snapshot(&w) == snap,
                    || describe(&v, "exists without --force", &inv, &r),
                );
            }
            // 2. the output is one of the inputs
            if let Some(inp) = &first_input {
                let w = fresh();
                let mut inv = (v.build)(&fx, &w).lit(force);
                inv.set(id, inp.clone());
                let r = run(&inv, Limits::default());
                t.check(
                    "output = input",
                    r.code == Some(2)
                        && r.stderr.contains(s(inp))
                        && snapshot(&fx.dir) == before
                        && temps(&fx.dir).is_empty(),
                    || describe(&v, "output = input", &inv, &r),
                );
            }
            // 3. one path for two outputs
            let others: Vec<PathBuf> = base
                .outputs()
                .into_iter()
                .filter(|(o, _, _)| *o != id)
                .map(|(_, p, _)| p)
                .collect();
            if let Some(other) = others.first() {
                let w = fresh();
                let mut inv = (v.build)(&fx, &w);
                let other = w.join(other.file_name().unwrap());
                inv.set(id, other.clone());
                let r = run(&inv, Limits::default());
                t.check(
                    "one path for two outputs",
                    r.code == Some(2)
                        && (r.stderr.contains("two outputs") || r.stderr.contains(s(&other)))
                        && walk(&w).is_empty(),
                    || describe(&v, "one path for two outputs", &inv, &r),
                );
            }
            // 4. a missing folder
            {
                let w = fresh();
                let mut inv = (v.build)(&fx, &w);
                let p = w.join("missing").join("sub").join(&file);
                inv.set(id, p.clone());
                let r = run(&inv, Limits::default());
                let ok = if kind == Out::Folder {
                    // a folder written into is created, like mkdir -p
                    r.code == normal && temps(&w).is_empty()
                } else {
                    r.code == Some(v.code)
                        && r.stderr.contains(s(&p))
                        && !w.join("missing").exists()
                };
                t.check("missing folder", ok, || {
                    describe(&v, "missing folder", &inv, &r)
                });
            }
            // 5. a read-only folder
            {
                let w = fresh();
                let ro = w.join("ro");
                std::fs::create_dir(&ro).unwrap();
                chmod(&ro, 0o555);
                let mut inv = (v.build)(&fx, &w);
                let p = ro.join(&file);
                inv.set(id, p.clone());
                let r = run(
                    &inv,
                    Limits {
                        unprivileged: true,
                        ..Default::default()
                    },
                );
                t.check(
                    "read-only folder",
                    r.code == Some(v.code)
                        && r.stderr.contains(s(&ro))
                        && walk(&ro).is_empty()
                        && temps(&w).is_empty(),
                    || describe(&v, "read-only folder", &inv, &r),
                );
            }
        }
        let has_outputs = !base.outputs().is_empty();
        if has_outputs {
            // 6. a full folder: every write past 16 bytes fails (EFBIG)
            let w = fresh();
            let inv = (v.build)(&fx, &w);
            let r = run(
                &inv,
                Limits {
                    fsize: Some(16),
                    ..Default::default()
                },
            );
            let names_one = inv
                .outputs()
                .iter()
                .any(|(_, p, _)| r.stderr.contains(s(p)));
            // regress: a case that cannot write its image is a failed case (exit 1)
            t.check(
                "full folder",
                (r.code == Some(v.code) || (v.cmd == "regress" && r.code == Some(1)))
                    && names_one
                    && temps(&w).is_empty()
                    && none_published(&inv, &v),
                || describe(&v, "full folder (RLIMIT_FSIZE)", &inv, &r),
            );
            // 7. SIGTERM at seeded delays: finished, or exit 130 with nothing left
            for _ in 0..4 {
                let w = fresh();
                let inv = (v.build)(&fx, &w);
                let delay = rng.below(150);
                let child = spawn(&inv.argv(), Limits::default());
                std::thread::sleep(Duration::from_millis(delay));
                // SAFETY: signalling the child this test spawned.
                unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
                let r = finish(child, Duration::from_secs(30));
                let finished = r.code == normal;
                let ok = temps(&w).is_empty()
                    && (finished
                        || ((r.code == Some(130) || r.signal == Some(libc::SIGTERM))
                            && none_partial(&inv, &v)));
                t.check("SIGTERM", ok, || {
                    describe(&v, &format!("SIGTERM after {delay} ms"), &inv, &r)
                        + &format!(" left {:?}", walk(&w))
                });
            }
            // 8. SIGKILL at seeded delays: only temporaries, which the next run removes
            for _ in 0..3 {
                let w = fresh();
                let inv = (v.build)(&fx, &w);
                let delay = rng.below(150);
                let mut child = spawn(&inv.argv(), Limits::default());
                std::thread::sleep(Duration::from_millis(delay));
                let _ = child.kill();
                let r = finish(child, Duration::from_secs(30));
                let killed = r.signal == Some(libc::SIGKILL);
                let mut ok = !killed || none_partial(&inv, &v);
                let mut again = None;
                if killed {
                    // killed after publishing: the rerun replaces the outputs
                    let rerun = if any_published(&inv) && v.force {
                        inv.clone().lit(&["--force"])
                    } else {
                        inv.clone()
                    };
                    let r2 = run(&rerun, Limits::default());
                    ok &= r2.code == normal && temps(&w).is_empty();
                    again = Some(r2);
                }
                t.check("SIGKILL + rerun", ok, || {
                    describe(
                        &v,
                        &format!("SIGKILL after {delay} ms, then again"),
                        &inv,
                        &r,
                    ) + &again
                        .map(|a| format!(" / rerun code {:?}: {}", a.code, a.stderr.trim()))
                        .unwrap_or_default()
                        + &format!(" left {:?}", temps(&w))
                });
            }
        }
        // 9. /dev/zero, a FIFO and a directory as each input
        for (id, _, role) in base.inputs() {
            entries.insert((v.cmd, id));
            let kind = match role {
                Role::In(k) => k,
                _ => unreachable!(),
            };
            let w = fresh();
            let fifo = w.join(format!("fifo-{id}"));
            mkfifo(&fifo);
            let dir = w.join(format!("dir-{id}"));
            std::fs::create_dir(&dir).unwrap();
            let mut bad = vec![PathBuf::from("/dev/zero"), fifo];
            if kind != In::Dir {
                bad.push(dir);
            }
            for b in bad {
                let mut inv = (v.build)(&fx, &w);
                inv.set(id, b.clone());
                let r = run(&inv, Limits::default());
                t.check(
                    "bad input (/dev/zero, FIFO, directory)",
                    !r.hung
                        && matches!(r.code, Some(1) | Some(2))
                        && r.stderr.contains(s(&b))
                        && none_published(&inv, &v)
                        && temps(&w).is_empty(),
                    || describe(&v, &format!("input {}", b.display()), &inv, &r),
                );
            }
        }
    }
    t.check("inputs unchanged", snapshot(&fx.dir) == before, || {
        "an input under fx/ changed".to_string()
    });
    // every classified flag was exercised by some variant
    for (c, i, _) in IO {
        t.check("flag exercised", entries.contains(&(*c, *i)), || {
            format!("{c} {i}: no variant passes this flag")
        });
    }
    let io_entries = IO.len();
    eprintln!(
        "io_contract: {io_entries} input/output flags, {} (command variant × flag) entries, {} cases run, {} violations (seed {SEED:#x})",
        entries.len(),
        t.cases,
        t.violations.len()
    );
    eprintln!("io_contract: cases by kind {:?}", t.by_case);
    assert!(
        t.violations.is_empty(),
        "{} of {} cases broke the contract:\n{}",
        t.violations.len(),
        t.cases,
        t.violations.join("\n")
    );
}
