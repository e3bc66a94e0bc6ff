//! `volbrick render`: the offline CPU renderer (scene file + flags overriding each field). The
//! flags → a checked [`RenderRequest`] → the input → one library call; the flags live in
//! [`volbrick::render_front`], shared with `volbrick regress` and `volbrick tradeoff`.
use volbrick::render::job;
use volbrick::render_front::input::{self, Prepared};
pub use volbrick::render_front::RenderArgs;
use volbrick::render_front::{RenderRequest, RequestError};
use volbrick::tempfiles::Output;

/// Runs `render`; returns the exit code.
pub fn run(a: &RenderArgs) -> anyhow::Result<i32> {
    let req = RenderRequest::new(a).map_err(|e| match e {
        RequestError::Usage(m) => super::usage(format!("volbrick render: {m}")),
        RequestError::Scene(m) => super::failed(format!("volbrick render: {m}")),
    })?;
    if a.print_scene {
        outln!("{}", serde_json::to_string_pretty(req.options.scene())?);
    }
    // Checked before any work by the publisher (and again, without a race, by the no-replace
    // publish of each output): no output is an input or given twice, none exists without
    // --force.
    let mut inputs: Vec<&std::path::Path> = vec![&a.input];
    inputs.extend(a.scene.as_deref());
    inputs.extend(a.tf_file.as_deref());
    let mut outs: Vec<Output> = req
        .frame_paths
        .iter()
        .map(|p| Output::file("-o", p, a.force))
        .collect();
    if let Some((dir, _)) = &req.progressive {
        // whether an existing folder may be replaced is decided next, once it is known not to
        // be an input nor another output
        outs.push(Output::dir("--progressive", dir, true));
    }
    super::check_outputs("render", &inputs, &outs, 1)?;
    if let Some((dir, _)) = &req.progressive {
        progressive_replaceable(dir, a.force)
            .map_err(|m| super::failed(format!("volbrick render: --progressive {m}")))?;
    }
    // anything but a container is converted to one held in memory first
    let prepared = match input::prepare(a) {
        Ok(p) => p,
        Err(msg) => {
            return Err(super::failed(format!("volbrick render: {msg}")));
        }
    };
    // --max-error / --budget: probe renders choose the level and sampling rate
    let goal = {
        let scene = req.options.scene();
        match (scene.max_error, scene.budget) {
            (Some(e), _) => format!("max_error={e}"),
            (_, Some(n)) => format!("budget={n}"),
            _ => String::new(),
        }
    };
    let start = |src: &dyn volbrick::render::volume_info::BrickSource, r: &job::Resolved| {
        if let Some(c) = &r.choice {
            if a.stats {
                errln!("{}", c.stats_line(&goal));
            }
            if !c.met {
                errln!(
                    "volbrick render: {goal}: no setting is predicted to meet it; rendering the \
                     most accurate one (level {}, sampling rate {}, predicted RMSE {:.3e})",
                    c.level,
                    c.rate,
                    c.predicted
                );
            }
        }
        if let (Some(w), false) = (r.scene.window, a.quiet) {
            let warning = Some(src.info().value_range)
                .filter(|_| input::uses_window(&r.scene))
                .and_then(|range| input::window_warning(w, range));
            if let Some(msg) = warning {
                errln!("volbrick render: warning: {msg}");
            }
        }
    };
    if let Some((dir, n)) = &req.progressive {
        return progressive(a, &req, &prepared, start, dir, *n);
    }
    // frames are rendered and published one at a time (a film per frame in memory); a failure
    // names the frames already written
    let mut written: Vec<std::path::PathBuf> = Vec::new();
    let remote = matches!(volbrick_opener::backend::s3_url(&a.input), Ok(Some(_)));
    let frames = req.frame_paths.len();
    let result = input::with_source(&prepared, &a.input, a.skip_corrupt, |src| {
        job::render(
            src,
            &req.options,
            |r| start(src, r),
            |i, film, stats| {
                let out = &req.frame_paths[i as usize];
                film.write(out, a.depth, a.force)?;
                written.push(out.clone());
                if a.stats {
                    for (name, st) in stats {
                        let panel = if name.is_empty() {
                            String::new()
                        } else {
                            format!(" panel={name}")
                        };
                        // a container in object storage: the requests and bytes fetched so far
                        let remote = if remote {
                            let s = volbrick_opener::remote::stats();
                            format!(
                                " remote_requests={} remote_bytes={}",
                                s.requests, s.bytes_read
                            )
                        } else {
                            String::new()
                        };
                        errln!(
                            "stats frame={i}{panel} level={} bricks_in_level={} culled={} skipped_empty={} touched={} cache_hits={} read={} decoded={} bytes_read={} evicted={} passes={} cache_bytes={} load_ms={} ms={} simd={} rays={}{remote}",
                            st.level, st.bricks_in_level, st.culled, st.skipped_empty, st.touched, st.cache_hits,
                            st.read, st.decoded, st.bytes_read, st.evicted, st.passes, st.cache_bytes, st.load_millis, st.millis, st.simd as u8, st.rays
                        );
                    }
                }
                if !a.quiet && frames > 1 {
                    errln!("wrote {}", out.display());
                }
                Ok(())
            },
        )
    })
    .map(|r| r.1);
    let already = if written.is_empty() {
        String::new()
    } else {
        format!(
            "; already written: {}",
            written
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let skipped = match result {
        Ok(s) => s,
        Err(volbrick::render::RenderError::Input(msg)) => {
            return Err(super::failed(format!("volbrick render: {msg}{already}")));
        }
        Err(e) if !written.is_empty() => {
            return Err(super::failed(format!("volbrick: error: {e}{already}")))
        }
        Err(e @ volbrick::render::RenderError::Output(_)) => return Err(e.into()),
        Err(e) => {
            return Err(super::failed(format!(
                "volbrick render: {}: {e}",
                a.input.display()
            )))
        }
    };
    if !skipped.is_empty() {
        errln!(
            "volbrick render: --skip-corrupt: rendered without {} corrupt brick(s) of {}:",
            skipped.len(),
            a.input.display()
        );
        for (level, g, m) in &skipped {
            errln!("  level {level} brick [{},{},{}]: {m}", g[0], g[1], g[2]);
        }
    }
    Ok(0)
}

/// Whether the `--progressive` folder may be replaced: a missing or empty folder always; a
/// non-empty one only with `force` and only when it holds nothing but subframes (a previous
/// progressive run), so `--force` never deletes unrelated files.
fn progressive_replaceable(dir: &std::path::Path, force: bool) -> Result<bool, String> {
    match std::fs::read_dir(dir) {
        Ok(entries) => {
            let mut names = Vec::new();
            for e in entries {
                let e = e.map_err(|e| format!("{}: {e}", dir.display()))?;
                names.push(e.file_name().to_string_lossy().into_owned());
            }
            if names.is_empty() {
                return Ok(true);
            }
            if !force {
                return Err(format!(
                    "{} exists and is not empty (--force replaces a previous progressive folder)",
                    dir.display()
                ));
            }
            if let Some(n) = names.iter().find(|n| !n.starts_with("subframe_")) {
                return Err(format!(
                    "{}: holds {n}, not only subframes; --force replaces only a progressive folder",
                    dir.display()
                ));
            }
            Ok(true)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(force),
        Err(_) if dir.exists() => Err(format!("{} is not a folder", dir.display())),
        Err(e) => Err(format!("{}: {e}", dir.display())),
    }
}

/// `render --progressive DIR`: the subframes into DIR, the final one also to -o, the log on
/// stdout.
fn progressive(
    a: &RenderArgs,
    req: &RenderRequest,
    prepared: &Prepared,
    start: impl FnOnce(&dyn volbrick::render::volume_info::BrickSource, &job::Resolved),
    dir: &std::path::Path,
    n: u32,
) -> anyhow::Result<i32> {
    use volbrick::render::progressive;
    let ext = a
        .output
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let file = |i: u32| format!("subframe_{i}.{ext}");
    let name = |i: u32| dir.join(file(i));
    // The subframes go into a staged folder, published (no-replace, or swapped in over a
    // previous progressive folder) once all are written; nothing is left on failure.
    let replace = progressive_replaceable(dir, a.force)
        .map_err(|m| super::failed(format!("volbrick render: --progressive {m}")))?;
    let stage = volbrick::tempfiles::Staged::dir(dir, replace)
        .map_err(|e| super::failed(format!("volbrick render: --progressive {e}")))?;
    // the final image is staged inside the folder's stage too, and both are published at the
    // end: all or, should the second fail, an error that says which one was written
    let final_tmp = stage.path().join(format!(".final.{ext}"));
    let result = input::with_source(prepared, &a.input, a.skip_corrupt, |src| {
        let resolved = job::resolve(src, &req.options)?;
        start(src, &resolved);
        let scene = &resolved.scene;
        // errors name the published names, not the stage's
        let named = |e: volbrick::render::RenderError,
                     real: &std::path::Path,
                     staged: &std::path::Path| match e {
            volbrick::render::RenderError::Output(m) => volbrick::render::RenderError::Output(
                m.replace(&staged.display().to_string(), &real.display().to_string()),
            ),
            other => other,
        };
        progressive::render(src, scene, a.threads, n, |i, film, _| {
            let staged = stage.path().join(file(i));
            film.write(&staged, a.depth, false)
                .map_err(|e| named(e.into(), &name(i), &staged))?;
            if i + 1 == n {
                film.write(&final_tmp, a.depth, false)
                    .map_err(|e| named(e.into(), &a.output, &final_tmp))?;
            }
            Ok(())
        })
    });
    let (subs, skipped) = match result {
        Ok(r) => r,
        Err(
            e
            @ (volbrick::render::RenderError::Output(_) | volbrick::render::RenderError::Input(_)),
        ) => return Err(super::failed(format!("volbrick render: {e}"))),
        Err(e) => {
            return Err(super::failed(format!(
                "volbrick render: {}: {e}",
                a.input.display()
            )))
        }
    };
    let final_stage = volbrick::tempfiles::Staged::adopt_file(&final_tmp, &a.output, a.force)
        .map_err(|e| super::failed(format!("volbrick render: {e}")))?;
    if let Err(e) = volbrick::tempfiles::commit_all(vec![stage, final_stage]) {
        return Err(super::failed(format!("volbrick render: {e}")));
    }
    if a.json {
        let rows: Vec<serde_json::Value> = subs
            .iter()
            .map(|s| {
                serde_json::json!({
                    "index": s.index,
                    "file": name(s.index),
                    "size": s.size,
                    "level": s.level,
                    "sampling_rate": s.sampling_rate,
                    "frame_ms": s.millis,
                    "rmse_vs_final": s.rmse_vs_final,
                })
            })
            .collect();
        outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "subframes": rows }))?
        );
    } else {
        for s in &subs {
            outln!(
                "subframe {} {} size={}x{} level={} sampling_rate={} ms={} rmse_vs_final={:.4e}",
                s.index,
                name(s.index).display(),
                s.size[0],
                s.size[1],
                s.level,
                s.sampling_rate,
                s.millis,
                s.rmse_vs_final
            );
        }
    }
    if !skipped.is_empty() {
        errln!(
            "volbrick render: --skip-corrupt: rendered without {} corrupt brick(s) of {}",
            skipped.len(),
            a.input.display()
        );
    }
    Ok(0)
}
