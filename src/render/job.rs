//! The one library call behind `volbrick render` (and `regress`): checked options → the
//! target's settings when the scene sets `max_error` or `budget` ([`super::target`]) → every
//! frame of the scene, single view or layout, rendered and handed out one at a time.
use super::film::Film;
use super::layout;
use super::renderer::Renderer;
use super::scene::Scene;
use super::scene_check::SceneError;
use super::stats::FrameStats;
use super::target::{self, Choice};
use super::volume_info::BrickSource;
use super::RenderError;

/// What a render is asked for, checked once ([`Scene::check`]) when it is made.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    scene: Scene,
    threads: usize,
}

impl RenderOptions {
    /// The options of a render of `scene` with `threads` workers (0 = all cores); the error
    /// names the scene field that is out of range.
    pub fn new(scene: Scene, threads: usize) -> Result<RenderOptions, SceneError> {
        scene.check()?;
        Ok(RenderOptions { scene, threads })
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Worker threads (0 = all cores).
    pub fn threads(&self) -> usize {
        self.threads
    }
}

/// The scene to render and, when it sets a target, the choice made for it.
pub struct Resolved {
    /// The scene with `lod` and `sampling_rate` chosen when it set a target.
    pub scene: Scene,
    /// The target's choice, if it set one.
    pub choice: Option<Choice>,
}

/// Renders every frame of `opts` from `src`: first the target's settings when the scene sets
/// one (handed to `start` before any frame), then each frame and its per-panel statistics
/// (`""` for a single view) to `each`, in order.
pub fn render(
    src: &dyn BrickSource,
    opts: &RenderOptions,
    start: impl FnOnce(&Resolved),
    mut each: impl FnMut(u32, Film, Vec<(&'static str, FrameStats)>) -> Result<(), RenderError>,
) -> Result<(), RenderError> {
    // the probes of a target use their own cache, so a frame's statistics are its own
    let resolved = resolve(src, opts)?;
    start(&resolved);
    let scene = &resolved.scene;
    let mut r = Renderer::new(src, opts.threads, scene.cache_bytes())?;
    let [w, h] = scene.image_size();
    let frames = scene.frames.unwrap_or(1);
    let panels = layout::panels(&r, scene, w, h)?;
    for i in 0..frames {
        let (film, stats) = match &panels {
            None => {
                let (film, st) = r.render(scene, i, frames)?;
                (film, vec![("", st)])
            }
            Some(p) => {
                let bg = scene.background.unwrap_or([0.0, 0.0, 0.0, 1.0]);
                layout::render_four(&mut r, p, bg, w, h, i, frames)?
            }
        };
        each(i, film, stats)?;
    }
    Ok(())
}

/// The scene `opts` asks for with the target's settings chosen (see [`target::resolve`]); the
/// scene as given when it sets no target.
pub fn resolve(src: &dyn BrickSource, opts: &RenderOptions) -> Result<Resolved, RenderError> {
    if opts.scene.max_error.is_none() && opts.scene.budget.is_none() {
        return Ok(Resolved {
            scene: opts.scene.clone(),
            choice: None,
        });
    }
    let mut r = Renderer::new(src, opts.threads, opts.scene.cache_bytes())?;
    let (scene, choice) = target::resolve(&mut r, &opts.scene)?;
    Ok(Resolved { scene, choice })
}
