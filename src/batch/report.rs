//! `batch-report.jsonl`: one JSON object per item, appended (and fsync'd) as each item ends, so
//! that a kill loses nothing; and the merge of every shard's report (`batch-report`).
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Name of the work list every run writes before it starts (all shards' items).
pub const PLAN_NAME: &str = "batch-plan.jsonl";

/// Item statuses.
pub mod status {
    /// Converted now.
    pub const DONE: &str = "done";
    /// The output exists and is complete (fingerprint matches).
    pub const SKIPPED_COMPLETE: &str = "skipped-complete";
    /// The conversion failed (or the input could not be opened).
    pub const FAILED: &str = "failed";
    /// Not a convertible input.
    pub const SKIPPED_UNKNOWN: &str = "skipped-unknown";
    /// A localizer left out by `--skip-localizers`.
    pub const SKIPPED_LOCALIZER: &str = "skipped-localizer";
    /// A DICOM object that is no volume (no image, or a screen capture without patient
    /// geometry); the reason is in `warnings`.
    pub const SKIPPED_NOT_VOLUME: &str = "skipped-not-volume";
    /// Another file is at the output name and `--on-exists skip` left it.
    pub const SKIPPED_EXISTING: &str = "skipped-existing";
    /// Not started: `--fail-fast` stopped the batch after another item failed.
    pub const NOT_STARTED: &str = "not-started";
}

/// One line of the report.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct ReportLine {
    /// The item's stable key (what sharding hashes).
    #[serde(default)]
    pub key: String,
    /// The input, as found or given.
    pub input: String,
    /// The output, relative to OUT_DIR (or absolute).
    #[serde(default)]
    pub output: String,
    /// `done`, `skipped-complete`, `failed`, `skipped-unknown`, `skipped-localizer`,
    /// `skipped-not-volume`, `skipped-existing`, `not-started`.
    pub status: String,
    /// The error, as `convert` prints it (null unless failed).
    #[serde(default)]
    pub error: Option<String>,
    /// Warnings (split series, localizer, stale output replaced, memory serialisation).
    #[serde(default)]
    pub warnings: Vec<String>,
    /// Wall-clock seconds of this item.
    #[serde(default)]
    pub seconds: f64,
    /// Bytes of the input files.
    #[serde(default)]
    pub input_bytes: u64,
    /// Bytes of the output file.
    #[serde(default)]
    pub output_bytes: u64,
    /// Dimensions.
    #[serde(default)]
    pub dims: Option<[u64; 3]>,
    /// Voxel type.
    #[serde(default, rename = "type")]
    pub voxel_type: Option<String>,
    /// Pyramid levels of the output.
    #[serde(default)]
    pub levels: Option<u64>,
    /// Reader.
    #[serde(default)]
    pub format: String,
    /// DICOM series id (what `convert --series` accepts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub series: Option<String>,
    /// The `convert` command line that makes the same output bytes (add `-o OUT
    /// --fingerprint`).
    #[serde(default)]
    pub command: Vec<String>,
    /// The shard that did it, `K/N`.
    #[serde(default)]
    pub shard: String,
    /// Estimated peak memory of the item, bytes.
    #[serde(default)]
    pub memory_estimate: u64,
    /// Unix time the item ended (orders lines of several runs).
    #[serde(default)]
    pub finished: f64,
}

impl ReportLine {
    /// True for statuses that count as success.
    pub fn ok(&self) -> bool {
        matches!(
            self.status.as_str(),
            status::DONE
                | status::SKIPPED_COMPLETE
                | status::SKIPPED_UNKNOWN
                | status::SKIPPED_LOCALIZER
                | status::SKIPPED_NOT_VOLUME
                | status::SKIPPED_EXISTING
        )
    }
}

/// An append-only report file, or, on object storage (which cannot append), an object
/// rewritten whole from time to time ([`rewrite_due`]) and at the end ([`ReportWriter::finish`]).
pub struct ReportWriter {
    path: PathBuf,
    file: Mutex<Appended>,
}

enum Appended {
    File(std::fs::File),
    /// The object's lines so far (an earlier run's first), PUT whole when [`rewrite_due`].
    Object(ObjectReport),
}

struct ObjectReport {
    lines: Vec<u8>,
    /// Bytes in `lines` when it was last PUT.
    put_bytes: usize,
    /// When it was last PUT (or read back).
    put_at: std::time::Instant,
}

/// The largest report object read back to be appended to.
const MAX_REMOTE_REPORT: u64 = 1 << 30;

/// The longest an `s3://` report goes without a rewrite while lines arrive.
pub const REPORT_REWRITE_SECONDS: u64 = 5;

/// Whether an `s3://` report of `total` bytes, `pending` of them not yet PUT, `since` seconds
/// after its last PUT, is rewritten now: once the pending lines are an eighth of the report
/// (so the bytes PUT over a whole batch stay within about 9 times the final report, not its
/// square), or after [`REPORT_REWRITE_SECONDS`]. A kill loses at most those pending lines;
/// the next run redoes their items (or finds their outputs complete).
pub fn rewrite_due(pending: usize, total: usize, since: std::time::Duration) -> bool {
    pending > 0
        && (pending.saturating_mul(8) >= total
            || since >= std::time::Duration::from_secs(REPORT_REWRITE_SECONDS))
}

impl ReportWriter {
    /// Opens (creates) `path` for appending; a last line cut by a kill is ended first. An
    /// `s3://` report is read back, then rewritten whole (through the publisher, so each
    /// version is complete) when [`rewrite_due`] and by [`ReportWriter::finish`].
    pub fn open(path: &Path) -> std::io::Result<ReportWriter> {
        if crate::tempfiles::is_remote(path) {
            let mut lines = crate::tempfiles::object::read_existing(path, MAX_REMOTE_REPORT)
                .map_err(std::io::Error::other)?
                .unwrap_or_default();
            if lines.last().is_some_and(|&b| b != b'\n') {
                lines.push(b'\n');
            }
            let put_bytes = lines.len();
            return Ok(ReportWriter {
                path: path.to_path_buf(),
                file: Mutex::new(Appended::Object(ObjectReport {
                    lines,
                    put_bytes,
                    put_at: std::time::Instant::now(),
                })),
            });
        }
        let mut file = crate::tempfiles::open_append(path)?;
        let len = file.metadata()?.len();
        if len > 0 {
            use std::os::unix::fs::FileExt;
            let mut last = [0u8; 1];
            file.read_exact_at(&mut last, len - 1)?;
            if last[0] != b'\n' {
                file.write_all(b"\n")?;
            }
        }
        Ok(ReportWriter {
            path: path.to_path_buf(),
            file: Mutex::new(Appended::File(file)),
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one line and makes it durable: fdatasync for a file; for an object, a rewrite
    /// when [`rewrite_due`] (else at the next one, or at [`ReportWriter::finish`]).
    pub fn append(&self, line: &ReportLine) -> std::io::Result<()> {
        let mut s = serde_json::to_string(line).map_err(std::io::Error::other)?;
        s.push('\n');
        let mut f = self
            .file
            .lock()
            .map_err(|_| std::io::Error::other("report lock poisoned"))?;
        match &mut *f {
            Appended::File(f) => {
                f.write_all(s.as_bytes())?;
                f.sync_data()
            }
            Appended::Object(o) => {
                o.lines.extend_from_slice(s.as_bytes());
                let pending = o.lines.len() - o.put_bytes;
                if rewrite_due(pending, o.lines.len(), o.put_at.elapsed()) {
                    o.put(&self.path)?;
                }
                Ok(())
            }
        }
    }

    /// Writes what is pending (an `s3://` report's last lines); a file's lines are already
    /// durable. Every run ends with it, so the final object holds every line.
    pub fn finish(&self) -> std::io::Result<()> {
        let mut f = self
            .file
            .lock()
            .map_err(|_| std::io::Error::other("report lock poisoned"))?;
        match &mut *f {
            Appended::File(_) => Ok(()),
            Appended::Object(o) if o.lines.len() > o.put_bytes => o.put(&self.path),
            Appended::Object(_) => Ok(()),
        }
    }
}

impl ObjectReport {
    fn put(&mut self, path: &Path) -> std::io::Result<()> {
        crate::tempfiles::write_new(path, &self.lines, true).map_err(std::io::Error::other)?;
        self.put_bytes = self.lines.len();
        self.put_at = std::time::Instant::now();
        Ok(())
    }
}

/// One planned item (a line of `batch-plan.jsonl`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PlanLine {
    /// Stable key.
    pub key: String,
    /// Input.
    pub input: String,
    /// Output.
    pub output: String,
    /// Shard index of N.
    pub shard: u64,
    /// Number of shards.
    pub shards: u64,
    /// Estimated bytes.
    pub est_bytes: u64,
}

/// Writes the plan through the publisher (a staged file, renamed over any earlier plan: shards
/// that run at once write the same bytes; dead writers' temporaries are removed first).
pub fn write_plan(out_dir: &Path, plan: &[PlanLine]) -> std::io::Result<()> {
    let target = out_dir.join(PLAN_NAME);
    let mut bytes = Vec::new();
    for p in plan {
        serde_json::to_writer(&mut bytes, p).map_err(std::io::Error::other)?;
        bytes.push(b'\n');
    }
    crate::tempfiles::write_new(&target, &bytes, true).map_err(|e| match e {
        crate::tempfiles::PublishError::Io { source, .. } => source,
        other => std::io::Error::other(other.to_string()),
    })
}

/// The merged state of every report under OUT_DIR.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Merged {
    /// Report files read.
    pub reports: Vec<String>,
    /// The last line of each item (by key; by input where a line has no key), by end time.
    pub items: Vec<ReportLine>,
    /// Planned items that have no line in any report.
    pub missing: Vec<PlanLine>,
    /// Items converted (`done`) in more than one line, with the count.
    pub converted_more_than_once: BTreeMap<String, u64>,
    /// Lines that could not be parsed (`file:line`).
    pub unreadable_lines: Vec<String>,
    /// Count of items per status.
    pub counts: BTreeMap<String, u64>,
}

impl Merged {
    /// True when every planned item ended well and nothing is missing.
    pub fn ok(&self) -> bool {
        self.missing.is_empty() && self.items.iter().all(ReportLine::ok)
    }
}

fn item_key(l: &ReportLine) -> String {
    if l.key.is_empty() {
        format!("{}|{}", l.input, l.series.clone().unwrap_or_default())
    } else {
        l.key.clone()
    }
}

/// Reads `batch-plan.jsonl` and every `batch-report*.jsonl` in `out_dir` (a folder, or an
/// `s3://` prefix, listed page by page); or, when `out_dir` names one report file (`.jsonl`,
/// local or an object), that report and the plan beside it.
pub fn merge(out_dir: &Path) -> std::io::Result<Merged> {
    let mut m = Merged::default();
    let one_report = out_dir.to_string_lossy().ends_with(".jsonl")
        && !crate::opener::is_dir(out_dir)
        && (crate::tempfiles::is_remote(out_dir) || out_dir.is_file());
    let (names, out_dir) = if one_report {
        let dir = out_dir.parent().unwrap_or(Path::new(".")).to_path_buf();
        (vec![out_dir.to_path_buf()], dir)
    } else {
        // sorted by path (files_in)
        let names: Vec<PathBuf> = crate::opener::files_in(out_dir)
            .map_err(crate::opener::OpenError::into_io)?
            .into_iter()
            .filter(|p| {
                p.file_name()
                    .map(|n| n.to_string_lossy())
                    .is_some_and(|n| n.starts_with("batch-report") && n.ends_with(".jsonl"))
            })
            .collect();
        (names, out_dir.to_path_buf())
    };
    let out_dir = out_dir.as_path();
    let mut last: BTreeMap<String, ReportLine> = BTreeMap::new();
    let mut done: BTreeMap<String, u64> = BTreeMap::new();
    for p in &names {
        m.reports.push(p.to_string_lossy().into_owned());
        let bytes =
            crate::opener::read(p, crate::opener::Kind::Report).map_err(std::io::Error::other)?;
        // line by line: one damaged line (not UTF-8, not JSON) is listed, the others still count
        for (i, line) in bytes.split(|&b| b == b'\n').enumerate() {
            let Ok(line) = std::str::from_utf8(line) else {
                m.unreadable_lines
                    .push(format!("{}:{} (not UTF-8)", p.display(), i + 1));
                continue;
            };
            if line.trim().is_empty() {
                continue;
            }
            match serde_json::from_str::<ReportLine>(line) {
                Ok(l) => {
                    let k = item_key(&l);
                    if l.status == status::DONE {
                        *done.entry(k.clone()).or_default() += 1;
                    }
                    match last.get(&k) {
                        Some(prev) if prev.finished > l.finished => {}
                        _ => {
                            last.insert(k, l);
                        }
                    }
                }
                Err(_) => m
                    .unreadable_lines
                    .push(format!("{}:{}", p.display(), i + 1)),
            }
        }
    }
    let plan_path = out_dir.join(PLAN_NAME);
    let plan = match crate::opener::read(&plan_path, crate::opener::Kind::Report) {
        Ok(b) => Some(b),
        Err(e) if e.is_not_found() => None,
        Err(e) => return Err(std::io::Error::other(e)),
    };
    if let Some(bytes) = plan {
        for (i, line) in bytes.split(|&b| b == b'\n').enumerate() {
            let Ok(line) = std::str::from_utf8(line) else {
                m.unreadable_lines
                    .push(format!("{}:{} (not UTF-8)", plan_path.display(), i + 1));
                continue;
            };
            if line.trim().is_empty() {
                continue;
            }
            match serde_json::from_str::<PlanLine>(line) {
                Ok(p) => {
                    if !last.contains_key(&p.key) {
                        m.missing.push(p);
                    }
                }
                Err(_) => m
                    .unreadable_lines
                    .push(format!("{}:{}", plan_path.display(), i + 1)),
            }
        }
    }
    m.converted_more_than_once = done.into_iter().filter(|(_, n)| *n > 1).collect();
    m.items = last.into_values().collect();
    for l in &m.items {
        *m.counts.entry(l.status.clone()).or_default() += 1;
    }
    // always present, 0 included (docs/cli-contract.md lists it)
    m.counts.insert("missing".into(), m.missing.len() as u64);
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn an_object_report_is_rewritten_a_bounded_number_of_times() {
        // n lines of 400 bytes arriving quickly: the rewrites and the bytes they PUT
        let (line, n) = (400usize, 10_000usize);
        let (mut total, mut put_bytes, mut puts, mut written) = (0usize, 0usize, 0u64, 0usize);
        for _ in 0..n {
            total += line;
            if rewrite_due(total - put_bytes, total, Duration::ZERO) {
                puts += 1;
                written += total;
                put_bytes = total;
            }
        }
        // the end (`finish`) writes the rest
        if total > put_bytes {
            puts += 1;
            written += total;
        }
        // geometric growth: about log(n) / log(9/8) rewrites, at most ~9x the final bytes
        assert!(puts <= 80, "{puts} rewrites");
        assert!(written <= 9 * total, "{written} bytes for {total}");
        // rewritten whole per line, it would have been n rewrites and n²/2 lines
        assert!(written * 500 < line * n * (n + 1) / 2);
        // slow items: at most every REPORT_REWRITE_SECONDS, and never with nothing pending
        let late = Duration::from_secs(REPORT_REWRITE_SECONDS);
        assert!(!rewrite_due(1, 1000, late - Duration::from_millis(1)));
        assert!(rewrite_due(1, 1000, late));
        assert!(!rewrite_due(0, 1000, late));
        assert!(rewrite_due(1, 1, Duration::ZERO));
    }
}
