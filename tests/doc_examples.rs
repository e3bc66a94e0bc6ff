//! The docs are tests: every shell example in README.md and docs/*.md runs, as written, against
//! the shipped fixtures, and its exit status and the output the doc shows are checked.
//!
//! The rules (README.md, "The docs are tests"):
//! - A fenced block labelled `sh`, `bash`, `shell` or `console`, or not labelled at all, is an
//!   example. Each command in it (a line; `\` continues it) runs with `bash` in a temporary
//!   folder that holds `fixtures/` and a copy of `tests/regress/`; the blocks of one file run
//!   in order in one folder, so a later example can use what an earlier one wrote.
//!   `volbrick` is the binary under test; `cargo run --`, `cargo run --release --` and
//!   `target/release/volbrick` are run as `volbrick`, and `/tmp/` is the folder's `tmp/`.
//! - A command must exit 0, or N where its comment starts with `exit N` (`# exit 1: …`).
//! - In a `console` block, `$ ` starts a command and the lines after it, up to the next one,
//!   are output it must print (stdout and stderr), in that order, other lines in between
//!   allowed; `[..]` in an expected line matches any text.
//! - A block that cannot run here (a cluster, a benchmark, a long job) has the line
//!   `_Not run by the doc tests: REASON._` right above it. These are counted and listed.
//! - Non-shell blocks carry their language (`text`, `toml`, `json`, `yaml`, `csv`, `rust`).
//!
//! `cargo test --test suite doc_examples:: -- --nocapture` prints how many commands ran and how many
//! blocks are marked not runnable.
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SHELL: [&str; 5] = ["", "sh", "bash", "shell", "console"];
const KNOWN: [&str; 8] = [
    "text", "toml", "json", "yaml", "csv", "rust", "html", "python",
];
const MARKER: &str = "_Not run by the doc tests: ";
/// The longest one command may take (debug-free test build, 2 cores).
const COMMAND_LIMIT: Duration = Duration::from_secs(120);

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn doc_files() -> Vec<PathBuf> {
    let mut v = vec![root().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .expect("docs/")
        .map(|e| e.expect("docs entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    v.extend(docs);
    v
}

/// A fenced block: where it starts, its label, the marker above it, its lines.
struct Block {
    line: usize,
    lang: String,
    not_run: Option<String>,
    body: Vec<(usize, String)>,
}

fn blocks(text: &str) -> Vec<Block> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let t = lines[i].trim_start();
        if !t.starts_with("```") {
            i += 1;
            continue;
        }
        let indent = lines[i].len() - t.len();
        let lang = t.trim_start_matches('`').trim().to_string();
        let not_run = lines[..i]
            .iter()
            .rev()
            .find(|l| !l.trim().is_empty())
            .map(|l| l.trim())
            .and_then(|l| l.strip_prefix(MARKER))
            .map(|r| r.trim_end_matches('_').trim_end_matches('.').to_string());
        let start = i + 1;
        let mut j = start;
        while j < lines.len() && lines[j].trim() != "```" {
            j += 1;
        }
        let body = (start..j)
            .map(|k| {
                let l = lines[k];
                let cut = l.len() - l.trim_start().len();
                (k + 1, l[cut.min(indent)..].to_string())
            })
            .collect();
        out.push(Block {
            line: i + 1,
            lang,
            not_run,
            body,
        });
        i = j + 1;
    }
    out
}

/// A command of a block: its line, its text, the exit status it must give, the output it must
/// print.
struct Example {
    line: usize,
    command: String,
    exit: i32,
    expect: Vec<String>,
}

fn expected_exit(command: &str) -> i32 {
    let mut rest = command;
    while let Some(at) = rest.find('#') {
        let after = rest[at + 1..].trim_start();
        if let Some(n) = after.strip_prefix("exit ") {
            let digits: String = n.chars().take_while(|c| c.is_ascii_digit()).collect();
            if let Ok(v) = digits.parse() {
                return v;
            }
        }
        rest = &rest[at + 1..];
    }
    0
}

fn examples(b: &Block) -> Vec<Example> {
    let console = b.lang == "console";
    let mut out: Vec<Example> = Vec::new();
    let mut pending: Option<(usize, String)> = None;
    for (n, l) in &b.body {
        if let Some((start, mut cmd)) = pending.take() {
            cmd.push('\n');
            cmd.push_str(l);
            if l.ends_with('\\') {
                pending = Some((start, cmd));
            } else {
                out.push(Example {
                    line: start,
                    exit: expected_exit(&cmd),
                    command: cmd,
                    expect: Vec::new(),
                });
            }
            continue;
        }
        let cmd = if console {
            match l.strip_prefix("$ ") {
                Some(c) => c.to_string(),
                None => {
                    if let Some(last) = out.last_mut() {
                        if !l.trim().is_empty() {
                            last.expect.push(l.clone());
                        }
                    }
                    continue;
                }
            }
        } else {
            let t = l.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            l.clone()
        };
        if cmd.ends_with('\\') {
            pending = Some((*n, cmd));
        } else {
            out.push(Example {
                line: *n,
                exit: expected_exit(&cmd),
                command: cmd,
                expect: Vec::new(),
            });
        }
    }
    out
}

/// The command as it runs here.
fn as_run(command: &str, dir: &Path) -> String {
    command
        .replace("cargo run --release --", "volbrick")
        .replace("cargo run -- ", "volbrick ")
        .replace("./target/release/volbrick", "volbrick")
        .replace("target/release/volbrick", "volbrick")
        .replace("/tmp/", &format!("{}/tmp/", dir.display()))
}

/// Whether `line` matches `pattern`, where `[..]` matches any text.
fn line_matches(pattern: &str, line: &str) -> bool {
    let parts: Vec<&str> = pattern.split("[..]").collect();
    let (first, rest) = parts.split_first().expect("split gives one part");
    let Some(mut at) = line.strip_prefix(first).map(|r| line.len() - r.len()) else {
        return false;
    };
    for (i, p) in rest.iter().enumerate() {
        let last = i + 1 == rest.len();
        if last {
            return line[at..].ends_with(p);
        }
        match line[at..].find(p) {
            Some(k) => at += k + p.len(),
            None => return false,
        }
    }
    at == line.len()
}

/// The expected lines, in order, among the output's lines; the first one not found.
fn missing_output<'a>(expect: &'a [String], output: &str) -> Option<&'a str> {
    let mut lines = output.lines();
    for e in expect {
        let e = e.trim_end();
        if !lines.any(|l| line_matches(e, l.trim_end())) {
            return Some(e);
        }
    }
    None
}

/// Runs `command` with bash in `dir`; its exit status (or None past the limit) and output.
fn run(command: &str, dir: &Path, bin: &Path) -> (Option<i32>, String) {
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let out_file = dir.join(".doc-test-output");
    let out = std::fs::File::create(&out_file).expect("output file");
    let err = out.try_clone().expect("output file");
    let mut child = Command::new("bash")
        .arg("-c")
        .arg(command)
        .current_dir(dir)
        .env("PATH", path)
        .env_remove("VOLBRICK_BLESS")
        .env_remove("CI")
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .expect("bash");
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s.code();
        }
        if t0.elapsed() > COMMAND_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let text = String::from_utf8_lossy(&std::fs::read(&out_file).unwrap_or_default()).into_owned();
    let _ = std::fs::remove_file(&out_file);
    (status, text)
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for e in std::fs::read_dir(from).expect("read_dir") {
        let e = e.expect("entry");
        let target = to.join(e.file_name());
        if e.file_type().expect("type").is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).expect("copy");
        }
    }
}

/// What one doc file gave: commands run, blocks marked not runnable (with reasons), failures.
#[derive(Default)]
struct Tally {
    commands: usize,
    blocks: usize,
    not_run: Vec<String>,
    failures: Vec<String>,
}

fn run_doc(doc: &Path, bin: &Path) -> Tally {
    let rel = doc
        .strip_prefix(root())
        .unwrap_or(doc)
        .display()
        .to_string();
    let text = std::fs::read_to_string(doc).expect("read doc");
    let work = tempfile::tempdir().expect("tempdir");
    let dir = work.path();
    // a copy, so that no example can change the repository's fixtures
    copy_dir(&root().join("fixtures"), &dir.join("fixtures"));
    copy_dir(&root().join("tests/regress"), &dir.join("tests/regress"));
    let _ = std::fs::remove_dir_all(dir.join("tests/regress/regress-out"));
    std::fs::create_dir_all(dir.join("tmp")).expect("tmp");
    let mut t = Tally::default();
    for b in blocks(&text) {
        let shell = SHELL.contains(&b.lang.as_str());
        if !shell {
            if !KNOWN.contains(&b.lang.as_str()) {
                t.failures.push(format!(
                    "{rel}:{}: block labelled `{}`: use sh/console for examples or one of {KNOWN:?}",
                    b.line, b.lang
                ));
            }
            continue;
        }
        if let Some(why) = &b.not_run {
            t.not_run.push(format!("{rel}:{}: {why}", b.line));
            continue;
        }
        t.blocks += 1;
        for ex in examples(&b) {
            t.commands += 1;
            let cmd = as_run(&ex.command, dir);
            let (code, output) = run(&cmd, dir, bin);
            let shown = || {
                let tail: Vec<&str> = output.lines().rev().take(15).collect();
                tail.into_iter().rev().collect::<Vec<_>>().join("\n    ")
            };
            match code {
                None => t.failures.push(format!(
                    "{rel}:{}: `{}` ran past {COMMAND_LIMIT:?}",
                    ex.line, ex.command
                )),
                Some(c) if c != ex.exit => t.failures.push(format!(
                    "{rel}:{}: `{}` exited {c}, the doc says {}:\n    {}",
                    ex.line,
                    ex.command,
                    ex.exit,
                    shown()
                )),
                Some(_) => {
                    if let Some(line) = missing_output(&ex.expect, &output) {
                        t.failures.push(format!(
                            "{rel}:{}: `{}` did not print the line the doc shows\n    `{line}`\n  it printed:\n    {}",
                            ex.line,
                            ex.command,
                            shown()
                        ));
                    }
                }
            }
        }
    }
    t
}

#[test]
fn every_documented_command_runs_as_written() {
    let bin_file = PathBuf::from(env!("CARGO_BIN_EXE_volbrick"));
    let bin = tempfile::tempdir().expect("tempdir");
    std::os::unix::fs::symlink(&bin_file, bin.path().join("volbrick")).expect("symlink");
    let t0 = Instant::now();
    // two files at a time (CI has two cores; most commands are short and single-threaded)
    let docs = doc_files();
    let tallies: Vec<Tally> = docs
        .chunks(docs.len().div_ceil(2))
        .map(|chunk| chunk.to_vec())
        .collect::<Vec<_>>()
        .into_iter()
        .map(|chunk| {
            let bin = bin.path().to_path_buf();
            std::thread::spawn(move || chunk.iter().map(|d| run_doc(d, &bin)).collect::<Vec<_>>())
        })
        .collect::<Vec<_>>()
        .into_iter()
        .flat_map(|h| h.join().expect("doc thread"))
        .collect();
    let commands: usize = tallies.iter().map(|t| t.commands).sum();
    let blocks: usize = tallies.iter().map(|t| t.blocks).sum();
    let not_run: Vec<&String> = tallies.iter().flat_map(|t| &t.not_run).collect();
    let failures: Vec<&String> = tallies.iter().flat_map(|t| &t.failures).collect();
    let summary = format!(
        "doc examples: {commands} commands in {blocks} blocks ran in {:.1} s; {} blocks marked \
         not runnable:\n  {}",
        t0.elapsed().as_secs_f64(),
        not_run.len(),
        not_run
            .iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>()
            .join("\n  ")
    );
    eprintln!("{summary}");
    assert!(commands > 0, "no example found");
    assert!(
        failures.is_empty(),
        "{} doc example(s) fail as written:\n{}\n\n{summary}",
        failures.len(),
        failures
            .iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// Paths into the repository that any block names (a CI job's suite, a script, a fixture) exist,
/// and every `cargo test --test suite NAME::` in the docs and the suite file names a test that exists.
#[test]
fn paths_and_test_names_in_the_docs_exist() {
    let mut bad = Vec::new();
    let mut files = doc_files();
    files.push(root().join("tests/regress/suite.toml"));
    for doc in files {
        let rel = doc
            .strip_prefix(root())
            .unwrap_or(&doc)
            .display()
            .to_string();
        let text = std::fs::read_to_string(&doc).expect("read");
        for (n, line) in text.lines().enumerate() {
            for word in line.split(|c: char| c.is_whitespace() || "`'\"(),;".contains(c)) {
                let w = word.trim_end_matches(['.', ':']);
                let repo_path = ["tests/", "fixtures/", "bench/", "docs/", ".ci/"]
                    .iter()
                    .any(|p| w.starts_with(p));
                let placeholder = w.chars().any(|c| "<>*{}[]$…".contains(c))
                    || w.contains("TARGET")
                    || w.contains("/target/");
                if repo_path && !placeholder && !root().join(w).exists() {
                    bad.push(format!("{rel}:{}: `{w}` does not exist", n + 1));
                }
            }
            let mut rest = line;
            while let Some(at) = rest.find("cargo test --test ") {
                let word = |t: &str| -> String {
                    t.chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                        .collect()
                };
                let after = &rest[at + 18..];
                let name = word(after);
                if name == "suite" {
                    // `cargo test --test suite MODULE::…`: a module of tests/main.rs
                    let module = word(after[5..].trim_start());
                    let main = std::fs::read_to_string(root().join("tests/main.rs")).unwrap();
                    if !main.lines().any(|l| l == format!("mod {module};")) {
                        bad.push(format!(
                            "{rel}:{}: `cargo test --test suite {module}`: tests/main.rs has no `mod {module};`",
                            n + 1
                        ));
                    }
                } else if !root().join(format!("tests/{name}.rs")).exists() {
                    bad.push(format!(
                        "{rel}:{}: `cargo test --test {name}`: no tests/{name}.rs",
                        n + 1
                    ));
                }
                rest = &rest[at + 18..];
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn the_harness_reads_blocks_exits_and_output_as_documented() {
    let doc = "text\n\n_Not run by the doc tests: needs a cluster._\n```sh\nsbatch x\n```\n\
               ```console\n$ volbrick verify a.vbk   # exit 1: corrupt\na.vbk: level 0 brick [..]: payload checksum mismatch\n$ ls \\\n  x\n```\n";
    let b = blocks(doc);
    assert_eq!(b.len(), 2);
    assert_eq!(b[0].not_run.as_deref(), Some("needs a cluster"));
    let ex = examples(&b[1]);
    assert_eq!(ex.len(), 2);
    assert_eq!(ex[0].exit, 1);
    assert_eq!(ex[0].expect.len(), 1);
    assert_eq!(ex[1].command, "ls \\\n  x");
    assert_eq!(ex[1].exit, 0);
    assert!(line_matches(
        "a.vbk: level 0 brick [..]: payload checksum mismatch",
        "a.vbk: level 0 brick [1,0,0]: payload checksum mismatch"
    ));
    assert!(!line_matches("a [..] c", "a b d"));
    assert!(line_matches("[..]ok", "all ok"));
    assert_eq!(
        missing_output(&["b".into(), "a".into()], "a\nb\n"),
        Some("a"),
        "order matters"
    );
    assert_eq!(expected_exit("volbrick x   # every item"), 0);
    assert_eq!(expected_exit("volbrick x   # exit 2: usage"), 2);
}
