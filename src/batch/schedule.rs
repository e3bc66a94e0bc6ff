//! Running the items: several at once within a memory budget, each one exactly a `convert`.
//!
//! **Threads.** All items share one rayon pool of `--threads` workers (default: the cores),
//! which is where the pyramid's compute runs; `--jobs` only sets how many items are in flight
//! (each adds a reader, a statistics and a writer thread, which mostly wait on I/O). So items ×
//! compute threads never exceeds the cores, whatever `--jobs` is.
//!
//! **Memory.** An item's peak is estimated by [`memory_estimate`] from its slice size and brick
//! size (the builder keeps a ring of planes per level, about two brick spans of level-0 planes
//! in all, plus the I/O buffers); docs/batch.md gives the measurements behind the constants.
//! An item starts only while the estimates of the running items plus its own fit in
//! `--max-memory`; an item larger than the budget runs alone, and the report says so.
//!
//! **Completion.** Before an item runs, its output is checked ([`check_existing`]): a
//! container whose checksums hold and whose recorded fingerprint equals the item's is
//! `skipped-complete`; this item's output with another fingerprint (a touched input, a changed
//! option) is converted again; anything else at that name follows `--on-exists`.
use super::fingerprint::Fingerprint;
use super::report::{status, ReportLine, ReportWriter};
use super::shard::Shard;
use super::{Item, Skipped};
use crate::container::{ContainerReader, WriterOptions};
use crate::convert::{canonical_command, convert, ConvertOptions};
use std::path::{Path, PathBuf};
use std::sync::{Condvar, Mutex};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// What to do with a file at an item's output name that is not this item's output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnExists {
    /// Leave it and report `skipped-existing`.
    Skip,
    /// Replace it.
    Overwrite,
    /// Fail the item, naming the file (the default).
    #[default]
    Fail,
}

impl std::str::FromStr for OnExists {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "skip" => Ok(OnExists::Skip),
            "overwrite" => Ok(OnExists::Overwrite),
            "fail" => Ok(OnExists::Fail),
            _ => Err(format!(
                "unknown --on-exists `{s}` (expected skip, overwrite or fail)"
            )),
        }
    }
}

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output folder.
    pub out_dir: PathBuf,
    /// Items at once (≥ 1).
    pub jobs: usize,
    /// Memory budget in bytes.
    pub max_memory: u64,
    /// Compute threads shared by all items (for the estimate of bricks in flight).
    pub threads: usize,
    /// This process's shard.
    pub shard: Shard,
    /// `--on-exists`.
    pub on_exists: OnExists,
    /// Stop starting items after the first failure.
    pub fail_fast: bool,
    /// Re-check every brick checksum of outputs that are skipped as complete.
    pub verify_existing: bool,
    /// fsync each output before its rename.
    pub fsync: bool,
    /// O_DIRECT bulk writes where possible.
    pub direct_io: bool,
}

/// What the runner tells the user interface.
pub trait Observer: Sync {
    /// An item starts converting.
    fn started(&self, item: &Item, memory: u64);
    /// Level-0 slices done of an item.
    fn progress(&self, item: &Item, done: u64, total: u64);
    /// An item ended (its line is already in the report).
    fn finished(&self, item: Option<&Item>, line: &ReportLine);
    /// A note for the log (memory serialisation).
    fn note(&self, msg: &str);
}

/// What the run did.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    /// Every line written, in the order written.
    pub lines: Vec<ReportLine>,
    /// Items that failed.
    pub failed: usize,
    /// Items not started because of `--fail-fast` (each has a `not-started` line).
    pub not_started: usize,
}

/// Fixed part of an item's peak memory: code, allocator and bookkeeping (measured,
/// docs/batch.md).
pub const BASE_MEMORY: u64 = 16 << 20;
/// Buffers that grow with the volume up to one 16 MiB I/O request: the read slabs in flight
/// and the writer's chunks, about eight in all (measured).
pub const IO_BUFFERS: u64 = 8;

/// Estimated peak resident memory of converting `item` (bytes): `16 MiB + 8 × min(volume,
/// 16 MiB) + slice × (2 × (brick + 4) + 32) + 3 × threads × (brick + 4)³ × voxel` (a brick
/// raw, shuffled and encoded on each compute thread), where the
/// middle term (the builder's rings of planes over all levels, and the statistics planes) is
/// capped at the planes the volume has. Measured against `convert`'s peak RSS in
/// docs/batch.md: 2–13 % above it for volumes of 100 MiB and more.
pub fn memory_estimate(item: &Item, threads: usize) -> u64 {
    let [nx, ny, nz] = item.dims.unwrap_or([0, 0, 0]);
    let vb = item
        .voxel_type
        .as_deref()
        .and_then(|t| t.parse::<volbrick_source::VoxelType>().ok())
        .map(|t| t.size() as u64)
        .unwrap_or(2)
        * item.components.max(1) as u64;
    let slice = nx.saturating_mul(ny).saturating_mul(vb);
    let volume = slice.saturating_mul(nz);
    let span = item.flags.brick_size.get() as u64 + 2 * crate::pyramid::plan::GHOST_DEFAULT as u64;
    let planes = (2 * span).min(2 * nz) + 32;
    let brick = span.pow(3).saturating_mul(vb).saturating_mul(3);
    BASE_MEMORY
        .saturating_add(IO_BUFFERS.saturating_mul(volume.min(16 << 20)))
        .saturating_add(slice.saturating_mul(planes))
        .saturating_add(brick.saturating_mul(threads.max(1) as u64))
}

/// Half of the physical memory (`MemTotal`), the default `--max-memory`; 4 GiB if unknown.
pub fn default_max_memory() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1).map(str::to_string))
        })
        .and_then(|kb| kb.parse::<u64>().ok())
        .map(|kb| kb * 1024 / 2)
        .unwrap_or(4 << 30)
}

/// Parses `512M`, `8G`, `1.5GiB`, `1000000` (bytes; K/M/G/T are powers of 1024).
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let v: f64 = num
        .parse()
        .map_err(|_| format!("`{s}` is not a size (e.g. 512M, 8G)"))?;
    let mult: u64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1,
        "k" | "kb" | "kib" => 1 << 10,
        "m" | "mb" | "mib" => 1 << 20,
        "g" | "gb" | "gib" => 1 << 30,
        "t" | "tb" | "tib" => 1 << 40,
        u => return Err(format!("`{s}`: unknown unit `{u}` (K, M, G, T)")),
    };
    let b = v * mult as f64;
    if !(1.0..1e19).contains(&b) {
        return Err(format!("`{s}` is not a usable size"));
    }
    Ok(b as u64)
}

/// What to do with an item's output.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Convert; `force` replaces what is there; `warning` says why.
    Convert {
        /// Replace an existing file.
        force: bool,
        /// Why it is converted again, if it is.
        warning: Option<String>,
    },
    /// The output is complete.
    Complete {
        /// Its size.
        bytes: u64,
        /// Its level count.
        levels: u64,
    },
    /// `--on-exists skip`.
    SkipExisting(String),
    /// `--on-exists fail`.
    Fail(String),
}

fn recorded_series(meta: &serde_json::Value) -> Option<String> {
    let cmd: Vec<&str> = meta
        .get("provenance")?
        .get("command")?
        .as_array()?
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    let mut it = cmd.iter();
    while let Some(a) = it.next() {
        if *a == "--series" {
            return it.next().map(|s| s.to_string());
        }
        if let Some(v) = a.strip_prefix("--series=") {
            return Some(v.to_string());
        }
    }
    None
}

fn recorded_inputs(meta: &serde_json::Value) -> Vec<String> {
    meta.get("provenance")
        .and_then(|p| p.get("inputs"))
        .and_then(|i| i.as_array())
        .map(|a| {
            a.iter()
                .filter_map(|x| x.get("name").and_then(|n| n.as_str()).map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}

/// Decides what to do with `item`'s output at `out` (see the module docs).
pub fn check_existing(item: &Item, out: &Path, o: &RunOptions) -> Decision {
    let remote = crate::tempfiles::is_remote(out);
    let present = if remote {
        // an object exists only once its upload completed
        match crate::tempfiles::object::check_remote(out, false, false) {
            Ok(()) => false,
            Err(crate::tempfiles::PublishError::Exists(_)) => true,
            Err(e) => return Decision::Fail(e.to_string()),
        }
    } else {
        std::fs::symlink_metadata(out).is_ok()
    };
    if !present {
        return Decision::Convert {
            force: false,
            warning: None,
        };
    }
    let foreign = |why: String| match o.on_exists {
        OnExists::Skip => Decision::SkipExisting(why),
        OnExists::Overwrite => Decision::Convert {
            force: true,
            warning: Some(format!("{why}; replaced (--on-exists overwrite)")),
        },
        OnExists::Fail => Decision::Fail(format!(
            "{why}; use --on-exists overwrite to replace it or --on-exists skip to leave it"
        )),
    };
    let r = match ContainerReader::open(out) {
        Ok(r) => r,
        // this build reads containers from local files only: an object that exists is a
        // complete upload of some run, left as it is (its fingerprint is not checked)
        Err(_) if remote => {
            return Decision::SkipExisting(format!(
                "{} exists (an object appears only complete; its fingerprint is not checked on \
                 object storage yet)",
                out.display()
            ))
        }
        Err(e) => {
            return foreign(format!(
                "{} exists and is not a complete container ({e})",
                out.display()
            ))
        }
    };
    let meta = &r.header().metadata;
    let inputs: Vec<String> = item
        .inputs
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if recorded_inputs(meta) != inputs || recorded_series(meta) != item.series {
        return foreign(format!(
            "{} exists and was made from another input ({})",
            out.display(),
            recorded_inputs(meta).join(", ")
        ));
    }
    let Some(have) = Fingerprint::from_metadata(meta) else {
        return foreign(format!(
            "{} exists but has no completion fingerprint (written by `convert` without \
             --fingerprint)",
            out.display()
        ));
    };
    let want = Fingerprint::compute(&canonical_command(&item.command()), &item.files);
    if have != want {
        return Decision::Convert {
            force: true,
            warning: Some(format!(
                "{} was made from other input files or options (fingerprint {} ≠ {}); \
                 converted again",
                out.display(),
                have.digest,
                want.digest
            )),
        };
    }
    if o.verify_existing {
        let rep = r.verify();
        if !rep.ok() {
            return Decision::Convert {
                force: true,
                warning: Some(format!(
                    "{} failed --verify-existing ({} bad bricks, {} structural problems); \
                     converted again",
                    out.display(),
                    rep.bad_bricks.len(),
                    rep.problems.len()
                )),
            };
        }
    }
    Decision::Complete {
        bytes: r.file_len(),
        levels: r.header().plan.levels().len() as u64,
    }
}

/// Removes the temporaries that an earlier, killed run left beside `out`
/// (`.NAME.PID-RANDOM.tmp-vbk`) — only those of dead processes: a live rival writing the same
/// output keeps its temporary, and the publisher's no-replace rename decides which run wins.
pub fn remove_stale_temps(out: &Path) {
    crate::tempfiles::remove_stale(out);
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// The report line of an item, before its result is known.
pub fn base_line(item: &Item, shard: Shard, memory: u64) -> ReportLine {
    ReportLine {
        key: item.key.clone(),
        input: item.input_label(),
        output: item.output.to_string_lossy().into_owned(),
        status: String::new(),
        error: None,
        warnings: item.warnings.clone(),
        seconds: 0.0,
        input_bytes: item.input_bytes,
        output_bytes: 0,
        dims: item.dims,
        voxel_type: item.voxel_type.clone(),
        levels: None,
        format: item.format.clone(),
        series: item.series.clone(),
        command: item.command(),
        shard: shard.label(),
        memory_estimate: memory,
        finished: 0.0,
    }
}

/// The report line of a skipped file.
pub fn skipped_line(s: &Skipped, shard: Shard) -> ReportLine {
    ReportLine {
        key: match &s.series {
            Some(id) => format!("dicom:{id}"),
            None => format!("skipped:{}", s.path.display()),
        },
        series: s.series.clone(),
        format: if s.series.is_some() {
            "dicom".into()
        } else {
            String::new()
        },
        input: s.path.to_string_lossy().into_owned(),
        status: s.status.to_string(),
        warnings: vec![s.reason.to_string()],
        input_bytes: std::fs::metadata(&s.path).map(|m| m.len()).unwrap_or(0),
        shard: shard.label(),
        finished: now(),
        ..Default::default()
    }
}

fn run_one(
    item: &Item,
    memory: u64,
    waited: bool,
    o: &RunOptions,
    obs: &dyn Observer,
) -> ReportLine {
    let t0 = Instant::now();
    let mut line = base_line(item, o.shard, memory);
    if waited {
        line.warnings.push(format!(
            "waited for memory: estimated {} MiB with --max-memory {} MiB",
            memory >> 20,
            o.max_memory >> 20
        ));
    }
    let out = o.out_dir.join(&item.output);
    let finish = |mut line: ReportLine| {
        line.seconds = t0.elapsed().as_secs_f64();
        line.finished = now();
        line
    };
    if let Some(e) = &item.error {
        line.status = status::FAILED.into();
        line.error = Some(e.clone());
        return finish(line);
    }
    if let Some(why) = &item.not_volume {
        line.status = status::SKIPPED_NOT_VOLUME.into();
        line.warnings.push(why.clone());
        return finish(line);
    }
    let force = match check_existing(item, &out, o) {
        Decision::Complete { bytes, levels } => {
            line.status = status::SKIPPED_COMPLETE.into();
            line.output_bytes = bytes;
            line.levels = Some(levels);
            return finish(line);
        }
        Decision::SkipExisting(why) => {
            line.status = status::SKIPPED_EXISTING.into();
            line.warnings.push(why);
            return finish(line);
        }
        Decision::Fail(why) => {
            line.status = status::FAILED.into();
            line.error = Some(why);
            return finish(line);
        }
        Decision::Convert { force, warning } => {
            line.warnings.extend(warning);
            force
        }
    };
    let content = match item.flags.resolve() {
        Ok(c) => c,
        Err(e) => {
            line.status = status::FAILED.into();
            line.error = Some(e);
            return finish(line);
        }
    };
    if let Some(dir) = out.parent().filter(|_| !crate::tempfiles::is_remote(&out)) {
        if let Err(e) = std::fs::create_dir_all(dir) {
            line.status = status::FAILED.into();
            line.error = Some(format!("{}: {e}", dir.display()));
            return finish(line);
        }
    }
    remove_stale_temps(&out);
    obs.started(item, memory);
    let opts = ConvertOptions {
        inputs: item.inputs.clone(),
        input: content.input,
        output: out,
        build: content.build,
        writer: WriterOptions {
            codec: content.codec,
            fsync: o.fsync,
            force,
            direct_io: o.direct_io,
            shuffle: content.shuffle,
        },
        command_line: item.command(),
        fingerprint: true,
    };
    match convert(&opts, &|d, t| obs.progress(item, d, t)) {
        Ok(r) => {
            line.status = status::DONE.into();
            line.output_bytes = r.write.file_len;
            line.levels = Some(r.plan.levels().len() as u64);
            line.dims = Some(r.header.dims);
            line.voxel_type = Some(r.header.voxel_type.to_string());
            line.format = r.format.to_string();
            line.warnings.extend(r.warnings);
        }
        // A manifest item (or a series that changed since discovery) that is no volume is
        // reported as such, not as a failure.
        Err(crate::convert::ConvertError::Source(volbrick_source::SourceError::Unsupported {
            feature,
            ..
        })) if feature.starts_with(volbrick_dicom::NOT_A_VOLUME) => {
            line.status = status::SKIPPED_NOT_VOLUME.into();
            line.warnings.push(feature);
        }
        Err(e) => {
            line.status = status::FAILED.into();
            line.error = Some(e.to_string());
        }
    }
    finish(line)
}

struct Queue<'a> {
    waiting: Vec<(&'a Item, u64, bool)>,
    used: u64,
    running: usize,
    stop: bool,
    noted: bool,
    /// The item whose failure stopped the batch (`--fail-fast`).
    stopped_by: Option<String>,
}

/// Runs `items` (this shard's) and reports `skipped` files, appending to `report`.
pub fn run(
    items: Vec<&Item>,
    skipped: &[Skipped],
    o: &RunOptions,
    report: &ReportWriter,
    obs: &dyn Observer,
) -> std::io::Result<Outcome> {
    let out = Mutex::new(Outcome::default());
    let record = |item: Option<&Item>, line: ReportLine| -> std::io::Result<()> {
        report.append(&line)?;
        obs.finished(item, &line);
        let mut g = out.lock().map_err(|_| std::io::Error::other("lock"))?;
        if line.status == status::FAILED {
            g.failed += 1;
        }
        g.lines.push(line);
        Ok(())
    };
    for s in skipped {
        record(None, skipped_line(s, o.shard))?;
    }
    let mut waiting: Vec<(&Item, u64, bool)> = items
        .into_iter()
        .map(|it| {
            let m = memory_estimate(it, o.threads);
            (it, m, false)
        })
        .collect();
    // Largest first (packs the budget best, and the long items start early); ties by key.
    waiting.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.key.cmp(&b.0.key)));
    let q = Mutex::new(Queue {
        waiting,
        used: 0,
        running: 0,
        stop: false,
        noted: false,
        stopped_by: None,
    });
    let cv = Condvar::new();
    let io_error: Mutex<Option<std::io::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..o.jobs.max(1) {
            scope.spawn(|| loop {
                let (item, mem, waited) = {
                    let Ok(mut g) = q.lock() else { return };
                    loop {
                        if g.stop || g.waiting.is_empty() {
                            return;
                        }
                        let fits = g.waiting.iter().position(|(_, m, _)| {
                            g.running == 0 || g.used.saturating_add(*m) <= o.max_memory
                        });
                        if let Some(i) = fits {
                            let (it, m, w) = g.waiting.remove(i);
                            g.used = g.used.saturating_add(m);
                            g.running += 1;
                            if m > o.max_memory {
                                obs.note(&format!(
                                    "{}: estimated {} MiB exceeds --max-memory {} MiB; it runs \
                                     alone",
                                    it.input_label(),
                                    m >> 20,
                                    o.max_memory >> 20
                                ));
                            }
                            break (it, m, w || m > o.max_memory);
                        }
                        if !g.noted {
                            g.noted = true;
                            obs.note(&format!(
                                "memory budget: {} item(s) running use an estimated {} MiB of \
                                 --max-memory {} MiB; the next item waits (fewer than --jobs \
                                 {} at once)",
                                g.running,
                                g.used >> 20,
                                o.max_memory >> 20,
                                o.jobs
                            ));
                        }
                        let used = g.used;
                        for w in g.waiting.iter_mut() {
                            if used.saturating_add(w.1) > o.max_memory {
                                w.2 = true;
                            }
                        }
                        g = match cv.wait(g) {
                            Ok(g) => g,
                            Err(_) => return,
                        };
                    }
                };
                let line = run_one(item, mem, waited, o, obs);
                let failed = line.status == status::FAILED;
                // Stop before the line is recorded, so no item starts after the failure.
                if failed && o.fail_fast {
                    if let Ok(mut g) = q.lock() {
                        g.stop = true;
                        g.stopped_by.get_or_insert_with(|| item.input_label());
                    }
                }
                if let Err(e) = record(Some(item), line) {
                    if let Ok(mut slot) = io_error.lock() {
                        slot.get_or_insert(e);
                    }
                    if let Ok(mut g) = q.lock() {
                        g.stop = true;
                    }
                }
                if let Ok(mut g) = q.lock() {
                    g.used = g.used.saturating_sub(mem);
                    g.running -= 1;
                }
                cv.notify_all();
            });
        }
    });
    if let Some(e) = io_error.into_inner().ok().flatten() {
        // what is pending still goes up (the error is the one to report)
        let _ = report.finish();
        return Err(e);
    }
    // Items `--fail-fast` left: each gets a `not-started` line naming the failure, so the
    // report accounts for every item (a later run does them).
    let (left, stopped_by) = q
        .into_inner()
        .map(|g| (g.waiting, g.stopped_by))
        .unwrap_or_default();
    for (item, mem, _) in &left {
        let mut line = base_line(item, o.shard, *mem);
        line.status = status::NOT_STARTED.into();
        line.warnings.push(format!(
            "not started: --fail-fast stopped the batch after {} failed",
            stopped_by.as_deref().unwrap_or("an item")
        ));
        line.finished = now();
        record(Some(item), line)?;
    }
    report.finish()?;
    let mut outcome = out.into_inner().unwrap_or_default();
    outcome.not_started = left.len();
    Ok(outcome)
}
