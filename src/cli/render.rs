//! `volbrick render`: the offline CPU renderer (scene file + flags overriding each field). The
//! flags live in [`volbrick::render::args`], shared with `volbrick regress`.
pub use volbrick::render::args::RenderArgs;

/// Runs `render`; returns the exit code.
pub fn run(a: &RenderArgs) -> anyhow::Result<i32> {
    if let Err(msg) = a.validate() {
        return Err(super::usage(format!("volbrick render: {msg}")));
    }
    let scene = match a.scene() {
        Ok(s) => s,
        Err(e) => {
            return Err(super::failed(format!("volbrick render: {e}")));
        }
    };
    if a.print_scene {
        outln!("{}", serde_json::to_string_pretty(&scene)?);
    }
    let frames = scene.frames.unwrap_or(1);
    if !(1..=volbrick::render::MAX_FRAMES).contains(&frames) {
        return Err(super::failed(format!(
            "volbrick render: scene frames {frames} must be 1 to {}",
            volbrick::render::MAX_FRAMES
        )));
    }
    // Checked before any work (and again, without a race, by the no-replace publish of each
    // frame); frames are checked one at a time, never listed up front.
    for i in 0..frames {
        let p = a.frame_path(i, frames);
        if let Err(e) = volbrick::tempfiles::check_target(&p, a.force) {
            return Err(super::failed(format!(
                "volbrick render: {} {e}",
                p.display()
            )));
        }
    }
    // anything but a container is converted to one held in memory first
    let prepared = match a.prepare_input() {
        Ok(p) => p,
        Err(msg) => {
            return Err(super::failed(format!("volbrick render: {msg}")));
        }
    };
    // --max-error / --budget: probe renders choose the level and sampling rate
    let goal = match (scene.max_error, scene.budget) {
        (Some(e), _) => format!("max_error={e}"),
        (_, Some(n)) => format!("budget={n}"),
        _ => String::new(),
    };
    let (scene, choice) = volbrick::tradeoff::target::resolve_file(&prepared, &scene, a.threads)
        .map_err(|e| super::failed(format!("volbrick render: {e}")))?;
    if let Some(c) = &choice {
        if a.stats {
            errln!("{}", c.stats_line(&goal));
        }
        if !c.met {
            errln!(
                "volbrick render: {goal}: no setting is predicted to meet it; rendering the most \
                 accurate one (level {}, sampling rate {}, predicted RMSE {:.3e})",
                c.level,
                c.rate,
                c.predicted
            );
        }
    }
    let result = volbrick::render::args::render_frames(
        &prepared,
        &a.input,
        &scene,
        a.threads,
        a.skip_corrupt,
        |i, film, stats| {
            let out = &a.frame_path(i, frames);
            film.write(out, a.depth, a.force)?;
            if a.stats {
                for (name, st) in stats {
                    let panel = if name.is_empty() {
                        String::new()
                    } else {
                        format!(" panel={name}")
                    };
                    errln!(
                        "stats frame={i}{panel} level={} bricks_in_level={} culled={} skipped_empty={} touched={} cache_hits={} read={} decoded={} bytes_read={} evicted={} passes={} cache_bytes={} load_ms={} ms={} simd={} rays={}",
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
    );
    let skipped = match result {
        Ok(s) => s,
        Err(volbrick::render::RenderError::Input(msg)) => {
            return Err(super::failed(format!("volbrick render: {msg}")));
        }
        Err(e) => return Err(e.into()),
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
