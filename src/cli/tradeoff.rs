//! `volbrick tradeoff INPUT [--knob NAME=V1,V2,…]… [scene flags]`: flags →
//! [`volbrick::tradeoff::run`] → table / JSON / plot.
use std::io::IsTerminal;
use std::path::PathBuf;
use volbrick::render_front::RenderArgs;
use volbrick::tradeoff::{self, Knob, TradeoffError};

/// Arguments of `volbrick tradeoff`.
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = knobs_help())]
pub struct TradeoffArgs {
    /// The container (.vbk), or a scan that convert reads (converted into the work folder).
    pub input: PathBuf,
    /// A knob and the values to try: NAME=V1,V2,… (repeatable; see below).
    #[arg(long, value_name = "NAME=V1,V2,…")]
    pub knob: Vec<Knob>,
    /// Compare against this image (.exr or .png) instead of a converged render.
    #[arg(long, value_name = "IMAGE")]
    pub reference: Option<PathBuf>,
    /// Runs per row (1-20); the table shows medians.
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub runs: u32,
    /// Print the result as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write time against error on log axes (PNG), the Pareto front marked, the default ringed.
    #[arg(long, value_name = "OUT.png")]
    pub plot: Option<PathBuf>,
    /// Keep the run's containers, scenes and images in this folder [default: a temporary
    /// folder, removed at the end].
    #[arg(long, value_name = "DIR")]
    pub work: Option<PathBuf>,
    /// Render threads (0 = all cores).
    #[arg(long, default_value = "0", value_parser = super::parse_threads)]
    pub threads: usize,
    /// Overwrite an existing --plot file.
    #[arg(long)]
    pub force: bool,
    /// No progress lines on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Render flags that set up the scene (volbrick render --help).
    #[arg(
        trailing_var_arg = true,
        allow_hyphen_values = true,
        value_name = "SCENE FLAGS"
    )]
    pub scene_flags: Vec<String>,
}

/// The text after the flags in `tradeoff --help`: every knob of [`volbrick::tradeoff::KNOBS`].
fn knobs_help() -> String {
    let mut s = String::from("Knobs (--knob NAME=V1,V2,…; every combination is measured):\n");
    for (name, meaning) in tradeoff::KNOBS {
        s.push_str(&format!("  {name:<18} {meaning}\n"));
    }
    s.push_str(
        "\nScene flags are render's (volbrick render --help), before or after the tradeoff \
         flags:\n  volbrick tradeoff ct.vbk --knob sampling-rate=0.25,0.5,1 --plot t.png --mode \
         dvr --size 256x256",
    );
    s
}

/// Moves tradeoff's own flags that came after a scene flag out of `a.scene_flags` (clap hands
/// everything after the first scene flag to `scene_flags`).
fn take_own_flags(a: &TradeoffArgs) -> anyhow::Result<TradeoffArgs> {
    let mut out = a.clone();
    out.scene_flags.clear();
    let mut it = a.scene_flags.iter().peekable();
    while let Some(f) = it.next() {
        let (name, inline) = match f.split_once('=') {
            Some((n, v)) if n.starts_with("--") => (n, Some(v.to_string())),
            _ => (f.as_str(), None),
        };
        let takes_value = matches!(
            name,
            "--knob" | "--reference" | "--runs" | "--plot" | "--work" | "--threads"
        );
        let is_switch = matches!(name, "--json" | "--force" | "--quiet" | "-q");
        if !takes_value && !is_switch {
            out.scene_flags.push(f.clone());
            continue;
        }
        let value = if takes_value {
            match inline.or_else(|| it.next().cloned()) {
                Some(v) => v,
                None => {
                    return Err(super::usage(format!(
                        "volbrick tradeoff: {name} needs a value"
                    )))
                }
            }
        } else {
            String::new()
        };
        let bad = |e: String| super::usage(format!("volbrick tradeoff: {name} {value}: {e}"));
        match name {
            "--knob" => out.knob.push(value.parse().map_err(bad)?),
            "--reference" => out.reference = Some(value.into()),
            "--runs" => {
                out.runs = value
                    .parse()
                    .map_err(|e: std::num::ParseIntError| bad(e.to_string()))?
            }
            "--plot" => out.plot = Some(value.into()),
            "--work" => out.work = Some(value.into()),
            "--threads" => out.threads = super::parse_threads(&value).map_err(bad)?,
            "--json" => out.json = true,
            "--force" => out.force = true,
            _ => out.quiet = true,
        }
    }
    Ok(out)
}

/// Runs `tradeoff`.
pub fn run(a: &TradeoffArgs) -> anyhow::Result<i32> {
    let a = &take_own_flags(a)?;
    let mut argv: Vec<std::ffi::OsString> = vec![a.input.clone().into()];
    argv.extend(["-o".into(), "tradeoff.exr".into()]);
    argv.extend(a.scene_flags.iter().map(Into::into));
    let r = RenderArgs::parse_args(argv).map_err(|e| {
        super::usage(format!(
            "volbrick tradeoff: scene flags: {}",
            e.to_string().trim_start_matches("error: ").trim()
        ))
    })?;
    let scene = r
        .scene()
        .map_err(|e| super::failed(format!("volbrick tradeoff: {e}")))?;
    {
        use volbrick::tempfiles::Output;
        let mut inputs: Vec<&std::path::Path> = vec![&a.input];
        inputs.extend(a.reference.as_deref());
        inputs.extend(r.scene.as_deref());
        inputs.extend(r.tf_file.as_deref());
        let mut outs: Vec<Output> = a
            .plot
            .iter()
            .map(|p| Output::file("--plot", p, a.force))
            .collect();
        outs.extend(a.work.iter().map(|w| Output::folder("--work", w)));
        super::check_outputs("tradeoff", &inputs, &outs, 1)?;
    }
    let scratch = match &a.work {
        Some(_) => None,
        None => Some(
            tempfile::Builder::new()
                .prefix("volbrick-tradeoff.")
                .tempdir()?,
        ),
    };
    let work = a
        .work
        .clone()
        .or_else(|| scratch.as_ref().map(|d| d.path().to_path_buf()))
        .expect("a work folder");
    if let Some(d) = &scratch {
        // removed on return, and by the interrupt handler
        volbrick::tempfiles::register(d.path())?;
    }
    let opts = tradeoff::Options {
        input: a.input.clone(),
        scene,
        knobs: a.knob.clone(),
        reference: a.reference.clone(),
        runs: a.runs,
        threads: a.threads,
        work,
        exe: std::env::current_exe()?,
    };
    let show = !a.quiet && (std::io::stderr().is_terminal() || std::env::var_os("CI").is_some());
    let progress = |s: &str| {
        if show {
            errln!("tradeoff: {s}");
        }
    };
    let t = tradeoff::run(&opts, &progress).map_err(|e| match e {
        TradeoffError::Usage(m) => super::usage(format!("volbrick tradeoff: {m}")),
        other => super::failed(format!("volbrick tradeoff: {other}")),
    })?;
    if let Some(p) = &a.plot {
        let title = a
            .input
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        volbrick::tempfiles::write_new(p, &tradeoff::plot::png(&t, &title), a.force)
            .map_err(|e| super::failed(format!("volbrick tradeoff: {e}")))?;
    }
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&t)?);
    } else {
        super::say(format_args!("{}", tradeoff::table(&t, &a.knob)));
    }
    Ok(0)
}
