//! `volbrick render`: the offline CPU renderer (scene file + flags overriding each field). The
//! flags live in [`volbrick::render::args`], shared with `volbrick regress`.
pub use volbrick::render::args::RenderArgs;

/// Runs `render`; returns the exit code.
pub fn run(a: &RenderArgs) -> anyhow::Result<i32> {
    if let Err(msg) = a.validate() {
        eprintln!("volbrick render: {msg}");
        return Ok(2);
    }
    let scene = match a.scene() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("volbrick render: {e}");
            return Ok(1);
        }
    };
    if a.print_scene {
        println!("{}", serde_json::to_string_pretty(&scene)?);
    }
    let frames = scene.frames.unwrap_or(1).max(1);
    let outs: Vec<_> = (0..frames).map(|i| a.frame_path(i, frames)).collect();
    if !a.force {
        if let Some(p) = outs.iter().find(|p| p.exists()) {
            eprintln!(
                "volbrick render: {} exists (use --force to overwrite)",
                p.display()
            );
            return Ok(1);
        }
    }
    // anything but a container is converted to a temporary one first (removed on return,
    // and by the interrupt handler)
    let prepared = match a.prepare_input() {
        Ok(p) => p,
        Err(msg) => {
            eprintln!("volbrick render: {msg}");
            return Ok(1);
        }
    };
    let result = volbrick::render::args::render_frames(
        prepared.path(),
        &a.input,
        &scene,
        a.threads,
        |i, film, stats| {
            let out = &outs[i as usize];
            film.write(out, a.depth)?;
            if a.stats {
                for (name, st) in stats {
                    let panel = if name.is_empty() {
                        String::new()
                    } else {
                        format!(" panel={name}")
                    };
                    eprintln!(
                        "stats frame={i}{panel} level={} bricks_in_level={} culled={} skipped_empty={} touched={} cache_hits={} read={} decoded={} bytes_read={} evicted={} passes={} cache_bytes={} load_ms={} ms={} simd={} rays={}",
                        st.level, st.bricks_in_level, st.culled, st.skipped_empty, st.touched, st.cache_hits,
                        st.read, st.decoded, st.bytes_read, st.evicted, st.passes, st.cache_bytes, st.load_millis, st.millis, st.simd as u8, st.rays
                    );
                }
            }
            if !a.quiet && frames > 1 {
                eprintln!("wrote {}", out.display());
            }
            Ok(())
        },
    );
    match result {
        Ok(()) => Ok(0),
        Err(volbrick::render::RenderError::Input(msg)) => {
            eprintln!("volbrick render: {msg}");
            Ok(1)
        }
        Err(e) => Err(e.into()),
    }
}
