//! The renderer: one source, a thread pool and a brick cache kept across frames; per frame it
//! resolves the plan ([`super::frame_plan`]), culls bricks ([`super::cull`]), makes them resident
//! ([`super::cache`]) and renders the tiles ([`super::tiles`]) pass by pass.

use super::cache::{tile_groups, working_set_bytes, BrickCache};
use super::cull;
use super::film::Film;
use super::frame_plan::{self, FramePlan};
use super::geometry::LevelGeom;
use super::integrators::FrameCtx;
use super::kernel;
use super::scene::Scene;
use super::slice;
use super::stats::FrameStats;
use super::tiles::{render_pass, TILE};
use super::volume::LevelView;
use super::volume_info::BrickSource;
use super::RenderError;

/// The renderer: a source, a thread pool and a brick cache kept across frames.
pub struct Renderer<'a> {
    source: &'a dyn BrickSource,
    pool: rayon::ThreadPool,
    cache: BrickCache,
    geoms: Vec<LevelGeom>,
}

impl<'a> Renderer<'a> {
    /// A renderer over `source` using `threads` worker threads (0 = all cores) and a cache of
    /// `cache_bytes`.
    pub fn new(
        source: &'a dyn BrickSource,
        threads: usize,
        cache_bytes: u64,
    ) -> Result<Renderer<'a>, RenderError> {
        // the plan's levels and brick grids are validated where it was made
        // (`Plan::from_levels`); what the renderer needs beyond it is checked here
        let info = source.info();
        let ghost = info.plan.layout().ghost();
        if ghost < 1 {
            return Err(RenderError::Invalid(format!(
                "renderer needs ghost ≥ 1 (ghost {ghost})"
            )));
        }
        let mut geoms = Vec::new();
        for (i, l) in info.plan.levels().iter().enumerate() {
            if l.dims.contains(&0) {
                return Err(RenderError::Invalid(format!(
                    "level {i} has a zero dimension"
                )));
            }
            volbrick_source::geometry::check_origin(l.origin, &info.direction, l.spacing, l.dims)
                .map_err(|m| RenderError::Invalid(format!("level {i}: {m}")))?;
            geoms.push(
                LevelGeom::new(l.dims, l.origin, l.spacing, &info.direction).ok_or_else(|| {
                    RenderError::Invalid(format!("level {i}: direction·spacing is singular"))
                })?,
            );
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| RenderError::Invalid(format!("thread pool: {e}")))?;
        Ok(Renderer {
            source,
            pool,
            cache: BrickCache::new(cache_bytes),
            geoms,
        })
    }

    /// The brick source.
    pub fn source(&self) -> &'a dyn BrickSource {
        self.source
    }

    /// Bytes held by the brick cache.
    pub fn cache_bytes(&self) -> u64 {
        self.cache.used()
    }

    /// Geometry of `level` (clamped to the coarsest level).
    pub fn level_geometry(&self, level: usize) -> &LevelGeom {
        &self.geoms[level.min(self.geoms.len() - 1)]
    }

    /// Geometry of the level `scene`'s slice samples (its `slice.index` counts voxels of it).
    pub fn slice_geometry(&self, scene: &Scene) -> &LevelGeom {
        &self.geoms[slice::level_of(scene.lod.unwrap_or_default(), self.geoms.len())]
    }

    /// Resolves a scene into a frame plan (defaults from the data). `turn` ∈ [0, 1) adds that
    /// fraction of a full turn to the azimuth (turntable).
    pub fn plan(&self, scene: &Scene, turn: f64) -> Result<FramePlan, RenderError> {
        frame_plan::resolve(self.source, &self.geoms, scene, turn)
    }

    /// Renders frame `index` of `frames` (turntable: azimuth advances 360°/frames per frame).
    pub fn render(
        &mut self,
        scene: &Scene,
        index: u32,
        frames: u32,
    ) -> Result<(Film, FrameStats), RenderError> {
        let start = std::time::Instant::now();
        let turn = if frames > 1 {
            index as f64 / frames as f64
        } else {
            0.0
        };
        let plan = self.plan(scene, turn)?;
        let mut st = FrameStats {
            level: plan.level,
            ..Default::default()
        };
        let level = plan.level;
        let needed = cull::needed(self.source, &self.geoms[level], &plan, level, &mut st)?;
        // Over the cap the frame is paged (`tile_groups`) at the level the footprint chose: the
        // cap costs time, never accuracy.
        let paged = working_set_bytes(self.source, level, &needed) > self.cache.cap;
        self.cache.begin_frame();
        let [w, h] = plan.size;
        let groups = if paged {
            tile_groups(
                self.source,
                &self.geoms[level],
                self.cache.cap,
                &plan,
                level,
                &needed,
            )?
        } else {
            vec![((0..w.div_ceil(TILE) * h.div_ceil(TILE)).collect(), needed)]
        };
        st.passes = groups.len() as u64;
        let mut film = Film::empty(w, h);
        let mut load_time = start.elapsed();
        for (tiles, bricks) in &groups {
            let t = std::time::Instant::now();
            let view = self.pass_view(&plan, level, bricks, &mut st)?;
            load_time += t.elapsed();
            let ctx = FrameCtx {
                view: &view,
                camera: &plan.camera,
                clips: &plan.clips,
                step: plan.step,
                ratio: plan.ratio,
                epsilon: plan.epsilon,
                skip: plan.skip,
                wide: kernel::choose(&view, plan.simd && plan.integrator.simd_eligible(&view)),
            };
            st.simd |= ctx.wide.is_some();
            st.rays += render_pass(
                &self.pool,
                &plan.integrator,
                &ctx,
                plan.jitter,
                tiles,
                &mut film,
            );
        }
        st.touched = groups
            .iter()
            .flat_map(|g| g.1.iter())
            .collect::<std::collections::HashSet<_>>()
            .len() as u64;
        st.load_millis = load_time.as_millis() as u64;
        let map = self.source.info().value_map;
        if !map.is_identity() {
            // the measured values (mip maximum, slice value) back in stored units, held in
            // f32's finite range
            for v in film.value.iter_mut().filter(|v| !v.is_nan()) {
                *v = (map.to_data(*v as f64) as f32).clamp(f32::MIN, f32::MAX);
            }
        }
        film.composite_background(plan.background);
        st.cache_bytes = self.cache.used;
        st.millis = start.elapsed().as_millis() as u64;
        Ok((film, st))
    }

    /// Loads one pass's bricks and builds its level view (with the empty-cell tables when
    /// skipping).
    fn pass_view(
        &mut self,
        plan: &FramePlan,
        level: usize,
        needed: &[[u32; 3]],
        st: &mut FrameStats,
    ) -> Result<LevelView, RenderError> {
        let mut view = self.cache.load(
            self.source,
            &self.pool,
            &self.geoms[level],
            level,
            needed,
            st,
        )?;
        if plan.skip && plan.integrator.casts_rays() {
            let integ = &plan.integrator;
            view.build_occupancy(Some(&|mn, mx| integ.may_contribute(mn, mx)));
        }
        plan.integrator
            .prepare_level(&mut view, plan.step, plan.adaptive_step);
        Ok(view)
    }
}

/// Whether this CPU has the 8-wide kernel.
#[cfg(test)]
pub(crate) fn simd_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        super::kernel::avx2::available()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
