//! `volbrick batch` and `volbrick batch-report`.
use super::bytes;
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::HashMap;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Mutex;
use volbrick::batch::report::{self, ReportLine};
use volbrick::batch::schedule::{self, Observer, OnExists, RunOptions};
use volbrick::batch::{self, shard, BatchError, Item, PlanOptions};
use volbrick::convert::flags::ConvertFlags;

/// Most items at once.
const MAX_JOBS: usize = 1024;

/// Arguments of `batch`.
#[derive(Args, Debug)]
pub struct BatchArgs {
    /// Folder to walk for inputs (every DICOM series, NRRD, MetaImage, NIfTI, TIFF stack); with
    /// --manifest, the base of relative inputs (default: the manifest's folder).
    pub root: Option<PathBuf>,
    /// Output folder; outputs mirror ROOT's folders under it, and the report
    /// (batch-report.jsonl, or batch-report.K-of-N.jsonl for a shard) is appended there.
    #[arg(short, long = "output", value_name = "OUT_DIR")]
    pub out_dir: PathBuf,
    /// Work list instead of a walk: CSV (header line: input,output,OPTION…) or JSON Lines
    /// (.jsonl), one item per line with any convert option by its flag name (docs/batch.md).
    #[arg(long, value_name = "FILE")]
    pub manifest: Option<PathBuf>,
    /// Items converted at once: a number, or auto (the cores). They share one pool of
    /// --threads compute threads, so the cores are never oversubscribed.
    #[arg(long, default_value = "auto", value_name = "N|auto")]
    pub jobs: String,
    /// Memory budget for the items running at once (e.g. 8G, 512M); an item starts only while
    /// the estimates fit. Default: half of the physical memory.
    #[arg(long, value_name = "SIZE")]
    pub max_memory: Option<String>,
    /// Do only shard K of N (K from 0), a deterministic partition balanced by bytes. Default:
    /// from SLURM_ARRAY_TASK_ID/MIN/COUNT, or JOB_COMPLETION_INDEX with --shards; else all.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Shard count for a Kubernetes Indexed Job (its completions); or VOLBRICK_SHARDS.
    #[arg(long, value_name = "N")]
    pub shards: Option<u64>,
    /// Print the work list (input, output, format, dims, type, estimated bytes, shard) and
    /// change nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// With --dry-run, print the work list as JSON Lines.
    #[arg(long)]
    pub json: bool,
    /// Re-check every brick checksum of outputs skipped as complete (else only the header,
    /// index and metadata checksums and the fingerprint are checked).
    #[arg(long)]
    pub verify_existing: bool,
    /// Output name template (fields {dir} {name} {format} {modality} {series_number}
    /// {description} {uid_hash}; `.vbk` is added). Default: {dir}/{name} for files,
    /// {dir}/{modality}_{series_number}_{description}_{uid_hash} for DICOM series.
    #[arg(long, value_name = "TEMPLATE")]
    pub name: Option<String>,
    /// A file at an output name that is not this item's output: skip (leave it), overwrite,
    /// or fail the item.
    #[arg(long, default_value = "fail", value_parser = clap::value_parser!(OnExists))]
    pub on_exists: OnExists,
    /// Stop starting items after the first failure (the running ones finish).
    #[arg(long)]
    pub fail_fast: bool,
    /// Leave out DICOM localizer parts (one slice, or ImageType LOCALIZER).
    #[arg(long)]
    pub skip_localizers: bool,
    /// Threads, progress, fsync and O_DIRECT (shared with `convert`).
    #[command(flatten)]
    pub run: super::run_flags::RunFlags,
    /// Convert options for every item (a manifest item's own options win).
    #[command(flatten)]
    pub flags: ConvertFlags,
}

/// Arguments of `batch-report`.
#[derive(Args, Debug)]
pub struct BatchReportArgs {
    /// The batch's output folder (or `s3://` prefix), or one report file of it (`.jsonl`)
    pub out_dir: PathBuf,
    /// Print the merged report as one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn usage(e: BatchError) -> anyhow::Result<i32> {
    match e {
        BatchError::Usage(m) => Err(super::usage(format!("volbrick batch: {m}"))),
        other => Err(other.into()),
    }
}

struct Ui {
    multi: Option<MultiProgress>,
    overall: Option<ProgressBar>,
    bars: Mutex<HashMap<String, ProgressBar>>,
    partial: Mutex<HashMap<String, u64>>,
    plain: bool,
    total: u64,
    count: Mutex<u64>,
}

impl Ui {
    fn new(show_bar: bool, plain: bool, items: u64, bytes_total: u64) -> Ui {
        let (multi, overall) = if show_bar {
            let m = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
            let b = m.add(ProgressBar::new(bytes_total.max(1)));
            b.set_style(
                ProgressStyle::with_template(
                    "[{bar:30}] {msg} {binary_bytes}/{binary_total_bytes} \
                     {binary_bytes_per_sec} eta {eta}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b.set_message(format!("0/{items} items"));
            (Some(m), Some(b))
        } else {
            (None, None)
        };
        Ui {
            multi,
            overall,
            bars: Mutex::new(HashMap::new()),
            partial: Mutex::new(HashMap::new()),
            plain,
            total: items,
            count: Mutex::new(0),
        }
    }
    fn println(&self, s: &str) {
        match &self.multi {
            Some(m) => {
                let _ = m.println(s);
            }
            None => errln!("{s}"),
        }
    }
}

impl Observer for Ui {
    fn started(&self, item: &Item, memory: u64) {
        if let Some(m) = &self.multi {
            let b = m.add(ProgressBar::new_spinner());
            b.set_style(
                ProgressStyle::with_template("  {spinner} {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner()),
            );
            b.set_message(format!(
                "{} → {} (≈{} memory)",
                item.input_label(),
                item.output.display(),
                bytes(memory)
            ));
            b.enable_steady_tick(std::time::Duration::from_millis(200));
            if let Ok(mut g) = self.bars.lock() {
                g.insert(item.key.clone(), b);
            }
        }
    }
    fn progress(&self, item: &Item, done: u64, total: u64) {
        if let (Some(o), true) = (&self.overall, total > 0) {
            let now = item.est_bytes.saturating_mul(done) / total;
            if let Ok(mut g) = self.partial.lock() {
                let prev = g.insert(item.key.clone(), now).unwrap_or(0);
                o.inc(now.saturating_sub(prev));
            }
            if let Ok(g) = self.bars.lock() {
                if let Some(b) = g.get(&item.key) {
                    b.set_prefix(format!("{}%", done * 100 / total));
                }
            }
        }
    }
    fn finished(&self, item: Option<&Item>, line: &ReportLine) {
        let n = {
            let Ok(mut c) = self.count.lock() else { return };
            if item.is_some() {
                *c += 1;
            }
            *c
        };
        if let Some(it) = item {
            if let Ok(mut g) = self.bars.lock() {
                if let Some(b) = g.remove(&it.key) {
                    b.finish_and_clear();
                }
            }
            if let Some(o) = &self.overall {
                let prev = self
                    .partial
                    .lock()
                    .ok()
                    .and_then(|mut g| g.remove(&it.key))
                    .unwrap_or(0);
                o.inc(it.est_bytes.saturating_sub(prev));
                o.set_message(format!("{n}/{} items", self.total));
            }
        }
        if self.plain || self.multi.is_some() {
            let what = match &line.error {
                Some(e) => format!(": {e}"),
                None if line.status == report::status::SKIPPED_UNKNOWN
                    || line.status == report::status::SKIPPED_LOCALIZER
                    || line.status == report::status::SKIPPED_NOT_VOLUME
                    || line.status == report::status::NOT_STARTED =>
                {
                    format!(": {}", line.warnings.join("; "))
                }
                None => format!(" → {} ({:.2} s)", line.output, line.seconds),
            };
            let pos = if item.is_some() {
                format!("[{n}/{}] ", self.total)
            } else {
                String::new()
            };
            self.println(&format!("{pos}{} {}{what}", line.status, line.input));
            if item.is_some() && line.status != report::status::NOT_STARTED {
                for w in &line.warnings {
                    self.println(&format!("    warning: {w}"));
                }
            }
        }
    }
    fn note(&self, msg: &str) {
        if self.plain || self.multi.is_some() {
            self.println(&format!("note: {msg}"));
        }
    }
}

fn jobs(s: &str) -> Result<usize, String> {
    if s == "auto" {
        return Ok(std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1));
    }
    match s.parse::<usize>() {
        Ok(n) if (1..=MAX_JOBS).contains(&n) => Ok(n),
        _ => Err(format!("--jobs `{s}`: expected auto or 1 to {MAX_JOBS}")),
    }
}

/// Runs `batch`.
pub fn run(a: &BatchArgs) -> anyhow::Result<i32> {
    if let Err(e) = a.flags.resolve() {
        return Err(super::usage(format!("volbrick batch: {e}")));
    }
    // the output folder (written into) must not be the manifest or ROOT itself
    super::check_outputs(
        "batch",
        &a.manifest
            .iter()
            .chain(a.root.iter())
            .map(|p| p.as_path())
            .collect::<Vec<_>>(),
        &[volbrick::tempfiles::Output::folder("-o", &a.out_dir)],
        1,
    )?;
    let jobs_n = match jobs(&a.jobs) {
        Ok(n) => n,
        Err(e) => return usage(BatchError::Usage(e)),
    };
    let max_memory = match &a.max_memory {
        Some(s) => match schedule::parse_size(s) {
            Ok(v) => v,
            Err(e) => return usage(BatchError::Usage(format!("--max-memory {e}"))),
        },
        None => schedule::default_max_memory(),
    };
    let shard = match shard::resolve(a.shard.as_deref(), a.shards, &|k| std::env::var(k).ok()) {
        Ok(s) => s,
        Err(e) => return usage(e),
    };
    if a.run.threads > 0 {
        super::set_threads(a.run.threads);
    }
    let threads = if a.run.threads > 0 {
        a.run.threads
    } else {
        rayon::current_num_threads()
    };
    let popts = PlanOptions {
        root: a.root.clone(),
        manifest: a.manifest.clone(),
        out_dir: a.out_dir.clone(),
        flags: a.flags.clone(),
        template: a.name.clone(),
        skip_localizers: a.skip_localizers,
    };
    let plan = match batch::plan(&popts, shard) {
        Ok(p) => p,
        Err(e) => return usage(e),
    };
    let mine = plan.mine();
    if a.dry_run {
        print_work_list(&plan, &mine, threads, a.json)?;
        return Ok(0);
    }
    let ropts = RunOptions {
        out_dir: a.out_dir.clone(),
        jobs: jobs_n.min(mine.len().max(1)),
        max_memory,
        threads,
        shard,
        on_exists: a.on_exists,
        fail_fast: a.fail_fast,
        verify_existing: a.verify_existing,
        fsync: !a.run.no_fsync,
        direct_io: !a.run.buffered_io,
    };
    let tty = std::io::stderr().is_terminal();
    let bar = !a.run.quiet && (tty || a.run.progress);
    let plain = !a.run.quiet && !bar;
    let total_bytes: u64 = mine.iter().map(|i| i.est_bytes).sum();
    let ui = Ui::new(bar, plain, mine.len() as u64, total_bytes);
    if !a.run.quiet {
        ui.println(&format!(
            "volbrick batch: {} items ({}) of {} in shard {}, {} skipped files; {} at once, {} \
             compute threads, --max-memory {}",
            mine.len(),
            bytes(total_bytes),
            plan.work.items.len(),
            shard.label(),
            plan.my_skipped().len(),
            ropts.jobs,
            threads,
            bytes(max_memory)
        ));
    }
    let outcome = batch::execute(&plan, &ropts, &ui)?;
    if let Some(o) = &ui.overall {
        o.finish_and_clear();
    }
    if !a.run.quiet {
        summary(&outcome.lines);
        if outcome.not_started > 0 {
            outln!(
                "  {} items not started (--fail-fast after a failure)",
                outcome.not_started
            );
        }
        outln!(
            "  report: {}",
            a.out_dir.join(shard.report_name()).display()
        );
    }
    Ok(if outcome.failed > 0 || outcome.not_started > 0 {
        1
    } else {
        0
    })
}

fn print_work_list(
    plan: &batch::Plan,
    mine: &[&Item],
    threads: usize,
    json: bool,
) -> anyhow::Result<()> {
    if json {
        for it in mine {
            let v = serde_json::json!({
                "key": it.key,
                "input": it.input_label(),
                "output": it.output.to_string_lossy(),
                "format": it.format,
                "series": it.series,
                "dims": it.dims,
                "type": batch::discovery::voxel_type(it),
                "estimated_bytes": it.est_bytes,
                "memory_estimate": schedule::memory_estimate(it, threads),
                "shard": plan.shard.label(),
                "error": it.error,
                "warnings": it.warnings,
                "command": it.command(),
            });
            outln!("{v}");
        }
        for s in plan.my_skipped() {
            outln!(
                "{}",
                serde_json::json!({"input": s.path.to_string_lossy(), "status": s.status,
                    "reason": s.reason})
            );
        }
        return Ok(());
    }
    outln!(
        "{:<40} {:<40} {:<9} {:<14} {:<5} {:>10}",
        "input",
        "output",
        "format",
        "dims",
        "type",
        "bytes"
    );
    for it in mine {
        outln!(
            "{:<40} {:<40} {:<9} {:<14} {:<5} {:>10}{}",
            it.input_label(),
            it.output.display(),
            it.format,
            it.dims
                .map(|d| format!("{}×{}×{}", d[0], d[1], d[2]))
                .unwrap_or_else(|| "?".into()),
            batch::discovery::voxel_type(it).unwrap_or_else(|| "?".into()),
            bytes(it.est_bytes),
            it.error
                .as_ref()
                .map(|e| format!("  (will fail: {e})"))
                .unwrap_or_default()
        );
        if let Some(s) = &it.series {
            outln!("    series {s}");
        }
        for w in &it.warnings {
            outln!("    warning: {w}");
        }
    }
    for s in plan.my_skipped() {
        outln!("{:<40} {}: {}", s.path.display(), s.status, s.reason);
    }
    Ok(())
}

fn summary(lines: &[ReportLine]) {
    let mut by: std::collections::BTreeMap<&str, (u64, u64, u64, f64)> = Default::default();
    for l in lines {
        let e = by.entry(l.status.as_str()).or_default();
        e.0 += 1;
        e.1 += l.input_bytes;
        e.2 += l.output_bytes;
        e.3 += l.seconds;
    }
    outln!(
        "  {:<18} {:>6} {:>12} {:>12} {:>9}",
        "status",
        "items",
        "input",
        "output",
        "seconds"
    );
    for (s, (n, i, o, t)) in &by {
        outln!(
            "  {:<18} {:>6} {:>12} {:>12} {:>9.2}",
            s,
            n,
            bytes(*i),
            bytes(*o),
            t
        );
    }
    for l in lines.iter().filter(|l| l.status == report::status::FAILED) {
        outln!(
            "  failed: {}: {}",
            l.input,
            l.error.as_deref().unwrap_or("")
        );
    }
}

/// Runs `batch-report`.
pub fn run_report(a: &BatchReportArgs) -> anyhow::Result<i32> {
    let m = match report::merge(&a.out_dir) {
        Ok(m) => m,
        Err(e) => anyhow::bail!("{}: {e}", a.out_dir.display()),
    };
    if m.reports.is_empty() {
        anyhow::bail!(
            "{}: no batch-report*.jsonl here (is it a batch's OUT_DIR?)",
            a.out_dir.display()
        );
    }
    for l in &m.unreadable_lines {
        errln!("volbrick batch-report: warning: skipped the unreadable line {l}");
    }
    if a.json {
        let v = serde_json::json!({
            "ok": m.ok(),
            "reports": m.reports,
            "counts": m.counts,
            "items": m.items,
            "missing": m.missing,
            "failed": m.items.iter().filter(|l| l.status == report::status::FAILED).collect::<Vec<_>>(),
            "converted_more_than_once": m.converted_more_than_once,
            "unreadable_lines": m.unreadable_lines,
        });
        outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        outln!(
            "{} reports, {} items",
            m.reports.len(),
            m.items.len() + m.missing.len()
        );
        summary(&m.items);
        for p in &m.missing {
            outln!(
                "  missing: {} → {} (shard {}/{}: no report line)",
                p.input,
                p.output,
                p.shard,
                p.shards
            );
        }
        for (k, n) in &m.converted_more_than_once {
            outln!("  converted {n} times: {k}");
        }
        for l in &m.unreadable_lines {
            outln!("  unreadable line: {l}");
        }
        outln!("  {}", if m.ok() { "OK" } else { "NOT COMPLETE" });
    }
    Ok(if m.ok() { 0 } else { 1 })
}
