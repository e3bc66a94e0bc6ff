//! The offline CPU renderer behind `volbrick render`.
//!
//! Roles as in pbrt: a [`camera::Camera`] makes rays, a deterministic per-pixel sampler gives
//! each pixel its ray-start jitter, an [`integrator::Integrator`] (one enum variant per mode)
//! decides what happens along a ray, and the [`film::Film`] collects pixels and writes PNG/EXR.
//! Tiling and rayon parallelism live once in [`Renderer::render`]. Every pixel is computed
//! independently with no reduction across threads, so images are bit-identical for any thread
//! count.
//!
//! Per frame the renderer picks one level (LoD from the screen-space footprint), decides which
//! bricks the frame needs (inside the view frustum and clip planes, and able to contribute under
//! the transfer function / isovalue), loads the missing ones through a byte-capped cache, then
//! renders from the resident bricks only.
//!
//! Voxel values are component 0 converted to f32. NaN voxels are transparent: a sample whose
//! trilinear stencil has a NaN with non-zero weight is skipped by every mode.

#![allow(clippy::needless_range_loop)]

#[cfg(target_arch = "x86_64")]
pub mod args;
pub mod batch;
pub mod camera;
pub mod container;
pub mod film;
pub mod geometry;
pub mod integrator;
pub mod layout;
pub mod scene;
pub mod source;
pub mod tf;
pub mod tf_file;
pub mod volume;

use camera::Camera;
use film::Film;
use geometry::{add, cross, dot, length, normalize, scale, sub, LevelGeom, V3};
use integrator::{FrameCtx, Integrator, Light, PixelOut, Shading, SlicePlane};
use rayon::prelude::*;
use scene::{Lod, Mode, Projection, Scene, SliceOrientation};
use source::{brick_dims, BrickSource};
use std::collections::HashMap;
use volume::{cell_edge, BrickData, LevelView};

/// Renderer errors.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Bad scene or flag value.
    #[error("scene: {0}")]
    Scene(String),
    /// The volume cannot be rendered as described.
    #[error("volume: {0}")]
    Invalid(String),
    /// Reading a brick failed.
    #[error("brick read failed: {0}")]
    Read(String),
    /// Writing the image failed.
    #[error("output: {0}")]
    Output(String),
    /// The input cannot be opened as a container (the message names the file).
    #[error("{0}")]
    Input(String),
}

/// What one frame did (printed by `--stats`).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct FrameStats {
    /// Level rendered.
    pub level: usize,
    /// Bricks in that level.
    pub bricks_in_level: u64,
    /// Bricks outside the view frustum, clip planes or slice plane.
    pub culled: u64,
    /// Bricks skipped because they cannot contribute (TF / isovalue / window).
    pub skipped_empty: u64,
    /// Bricks the frame used (resident during the frame).
    pub touched: u64,
    /// Of those, already in the cache.
    pub cache_hits: u64,
    /// Bricks read from the source.
    pub read: u64,
    /// Bricks decoded (equal to `read`: the source decodes while reading).
    pub decoded: u64,
    /// Stored bytes read from the source.
    pub bytes_read: u64,
    /// Bricks evicted from the cache for this frame.
    pub evicted: u64,
    /// Passes over groups of screen tiles: 1 when the frame's bricks fit the cache; more when
    /// the frame is paged (each pass holds only the bricks its rays can meet).
    pub passes: u64,
    /// Bytes held by the cache after loading.
    pub cache_bytes: u64,
    /// Wall time of the frame (load + render), milliseconds.
    pub millis: u64,
    /// Of that, planning and making bricks resident, milliseconds.
    pub load_millis: u64,
    /// Whether the 8-wide path sampled the frame (`dvr`, `mip`, `iso`, `clearview` over u8,
    /// u16, i16 or f32 voxels on a CPU with AVX2; the image is the same to the bit either way).
    pub simd: bool,
    /// Pixels whose ray was traced: the others lie in tiles outside the screen rectangle of the
    /// level's sampled cells and take the empty pixel directly (their rays would sample nothing).
    pub rays: u64,
}

type Key = (usize, [u32; 3]);

/// Decoded-brick cache with a byte cap and the Tuvok paging policy: bricks not used by the
/// current frame go first, least recently used first (by frame, then by pass); then bricks
/// this frame already used but the current pass does not need, most recently used first. The
/// bricks of the pass being rendered are never evicted. Ties go by key, so the policy (and
/// every counter) is deterministic.
pub struct BrickCache {
    cap: u64,
    used: u64,
    /// Brick, frame of last use, pass sequence number of last use.
    map: HashMap<Key, (BrickData, u64, u64)>,
}

/// Eviction rank of a cached brick last used in frame `last_frame`, pass `last_seq`, when
/// frame `frame` needs room: smaller ranks go first.
fn evict_rank(frame: u64, last_frame: u64, last_seq: u64) -> (u8, u64) {
    if last_frame < frame {
        (0, last_seq) // between frames: least recently used first
    } else {
        (1, u64::MAX - last_seq) // within the frame: most recently used first
    }
}

impl BrickCache {
    /// An empty cache holding at most `cap` bytes.
    pub fn new(cap: u64) -> BrickCache {
        BrickCache {
            cap,
            used: 0,
            map: HashMap::new(),
        }
    }
    /// Bytes held.
    pub fn used(&self) -> u64 {
        self.used
    }
}

fn brick_bytes(d: [u64; 3], per_voxel: u64) -> u64 {
    d[0].saturating_mul(d[1])
        .saturating_mul(d[2])
        .saturating_mul(per_voxel)
}

/// Everything resolved for one frame.
pub struct FramePlan {
    /// Camera.
    pub camera: Camera,
    /// Integrator.
    pub integrator: Integrator,
    /// Level.
    pub level: usize,
    /// Clip planes as (unit normal, offset).
    pub clips: Vec<(V3, f64)>,
    /// Step (world).
    pub step: f64,
    /// Δ/Δ0.
    pub ratio: f64,
    /// Early termination ε.
    pub epsilon: f64,
    /// Empty-space skipping.
    pub skip: bool,
    /// Jitter.
    pub jitter: bool,
    /// Use the 8-wide sampling path where available.
    pub simd: bool,
    /// Background.
    pub background: [f64; 4],
    /// Image size.
    pub size: [u32; 2],
}

/// Most turntable frames one render writes (`--frames`, `frames`): a bound on a user-set count;
/// frames are rendered and written one at a time, so memory does not grow with it.
pub const MAX_FRAMES: u32 = 100_000;

/// The renderer: a source, a thread pool and a brick cache kept across frames.
pub struct Renderer<'a> {
    source: &'a dyn BrickSource,
    pool: rayon::ThreadPool,
    cache: BrickCache,
    frame_no: u64,
    /// Pass counter across all frames (orders uses for the paging policy).
    use_seq: u64,
    geoms: Vec<LevelGeom>,
}

pub(crate) fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Deterministic per-pixel jitter in [0, 1).
pub fn pixel_jitter(x: u32, y: u32) -> f64 {
    (splitmix(((y as u64) << 32) | x as u64) >> 11) as f64 / (1u64 << 53) as f64
}

impl<'a> Renderer<'a> {
    /// A renderer over `source` using `threads` worker threads (0 = all cores) and a cache of
    /// `cache_bytes`.
    pub fn new(
        source: &'a dyn BrickSource,
        threads: usize,
        cache_bytes: u64,
    ) -> Result<Renderer<'a>, RenderError> {
        let info = source.info();
        if info.levels.is_empty() {
            return Err(RenderError::Invalid("volume has no levels".into()));
        }
        if info.ghost < 1 || info.brick_size == 0 {
            return Err(RenderError::Invalid(format!(
                "renderer needs ghost ≥ 1 and brick_size > 0 (ghost {}, brick_size {})",
                info.ghost, info.brick_size
            )));
        }
        let mut geoms = Vec::new();
        for (i, l) in info.levels.iter().enumerate() {
            if l.dims.contains(&0) {
                return Err(RenderError::Invalid(format!(
                    "level {i} has a zero dimension"
                )));
            }
            for a in 0..3 {
                let want = l.dims[a].div_ceil(info.brick_size as u64);
                if want != l.brick_grid[a] as u64 {
                    return Err(RenderError::Invalid(format!(
                        "level {i}: brick_grid {:?} does not match dims {:?}",
                        l.brick_grid, l.dims
                    )));
                }
            }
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
            frame_no: 0,
            use_seq: 0,
            geoms,
        })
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
        &self.geoms[slice_level_of(scene.lod.unwrap_or_default(), self.geoms.len())]
    }

    /// Volume centre and bounding-sphere radius (level 0, world).
    fn bounds(&self) -> (V3, f64) {
        let g = &self.geoms[0];
        let n: V3 = std::array::from_fn(|a| g.dims[a] as f64);
        let c = g.world(std::array::from_fn(|a| 0.5 * (n[a] - 1.0)));
        let corners = g.box_corners([-0.5; 3], std::array::from_fn(|a| n[a] - 0.5));
        let r = corners
            .iter()
            .map(|&p| length(sub(p, c)))
            .fold(0.0, f64::max);
        (c, r.max(1e-9))
    }

    /// Resolves a scene into a frame plan (defaults from the data). `turn` ∈ [0, 1) adds that
    /// fraction of a full turn to the azimuth (turntable).
    pub fn plan(&self, scene: &Scene, turn: f64) -> Result<FramePlan, RenderError> {
        validate(scene)?;
        let info = self.source.info();
        let serr = |s: String| RenderError::Scene(s);
        let mode = scene.mode.unwrap_or_default();
        let (centre, radius) = self.bounds();
        let cam = &scene.camera;
        let projection = cam.projection.unwrap_or_default();
        let fov = cam.fov.unwrap_or(30.0);
        let target = cam.look_at.unwrap_or(centre);
        let up = cam.up.unwrap_or([0.0, 0.0, 1.0]);
        let eye = match cam.eye {
            Some(e) => {
                // turntable: rotate the explicit eye about the superior axis through the target
                let a = (360.0 * turn).to_radians();
                let q = sub(e, target);
                let r = [
                    q[0] * a.cos() - q[1] * a.sin(),
                    q[0] * a.sin() + q[1] * a.cos(),
                    q[2],
                ];
                add(target, r)
            }
            None => {
                let az = (cam.azimuth.unwrap_or(0.0) + 360.0 * turn).to_radians();
                let el = cam.elevation.unwrap_or(0.0).to_radians();
                let dir = [az.sin() * el.cos(), -az.cos() * el.cos(), el.sin()];
                let dist = cam.distance.unwrap_or(match projection {
                    Projection::Perspective => 1.05 * radius / (0.5 * fov.to_radians()).sin(),
                    Projection::Orthographic => 2.0 * radius,
                });
                add(target, scale(dir, dist))
            }
        };
        let ortho_h = cam.ortho_height.unwrap_or(2.1 * radius);
        let lod_sel = scene.lod.unwrap_or_default();
        let nlev = info.levels.len();
        if let Lod::Level(n) = lod_sel {
            if n >= nlev {
                return Err(serr(format!(
                    "lod {n} does not exist: the pyramid has {nlev} levels (0 to {})",
                    nlev - 1
                )));
            }
        }
        // slice plane and default size
        let mut size = scene.size;
        let mut slice_plane = None;
        let mut slice_level = 0usize;
        if mode == Mode::Slice {
            slice_level = slice_level_of(lod_sel, nlev);
            let g = &self.geoms[slice_level];
            let n: V3 = std::array::from_fn(|a| g.dims[a] as f64);
            let ori = scene.slice.orientation.unwrap_or_default();
            let (plane, dflt) = match ori {
                SliceOrientation::Arbitrary => {
                    let p = scene.slice.point.unwrap_or(centre);
                    let nn = normalize(scene.slice.normal.unwrap_or([0.0, 0.0, 1.0]))
                        .ok_or_else(|| serr("slice normal is zero".into()))?;
                    let u = normalize(cross(nn, [0.0, 0.0, 1.0]))
                        .or_else(|| normalize(cross([0.0, 1.0, 0.0], nn)))
                        .ok_or_else(|| serr("slice normal".into()))?;
                    let u = if dot(u, [1.0, 0.0, 0.0]) < 0.0 {
                        scale(u, -1.0)
                    } else {
                        u
                    };
                    let v = cross(nn, u);
                    let v = if dot(v, [0.0, 0.0, 1.0]) > 0.0 {
                        scale(v, -1.0)
                    } else {
                        v
                    };
                    let corners = g.box_corners([-0.5; 3], std::array::from_fn(|a| n[a] - 0.5));
                    let hu = corners
                        .iter()
                        .map(|&c| dot(sub(c, p), u).abs())
                        .fold(0.0, f64::max);
                    let hv = corners
                        .iter()
                        .map(|&c| dot(sub(c, p), v).abs())
                        .fold(0.0, f64::max);
                    let h = g.min_spacing();
                    let dw = ((2.0 * hu / h).ceil() as u32).clamp(1, 4096);
                    let dh = ((2.0 * hv / h).ceil() as u32).clamp(1, 4096);
                    let [w, hgt] = size.unwrap_or([dw, dh]);
                    let du = scale(u, 2.0 * hu / w as f64);
                    let dv = scale(v, 2.0 * hv / hgt as f64);
                    let o = add(p, add(scale(u, -hu), scale(v, -hv)));
                    let o = add(o, add(scale(du, 0.5), scale(dv, 0.5)));
                    (SlicePlane { origin: o, du, dv }, [dw, dh])
                }
                _ => {
                    // (image-right axis, image-down axis, normal axis, flip down axis)
                    let (a, b, c, flip) = match ori {
                        SliceOrientation::Axial => (0, 1, 2, false),
                        SliceOrientation::Coronal => (0, 2, 1, true),
                        _ => (1, 2, 0, true),
                    };
                    let idx = scene.slice.index.unwrap_or(((n[c] - 1.0) / 2.0).floor());
                    if !(0.0..=n[c] - 1.0).contains(&idx) {
                        return Err(serr(format!(
                            "slice.index {idx} is outside the volume: level {slice_level} has {} \
                             voxels along the slice normal (0 to {})",
                            n[c],
                            n[c] - 1.0
                        )));
                    }
                    let dflt = [g.dims[a].min(8192) as u32, g.dims[b].min(8192) as u32];
                    let [w, hgt] = size.unwrap_or(dflt);
                    // pixel centre i ↦ index (i + 0.5)·n/W − 0.5
                    let mut p0 = [0.0; 3];
                    p0[c] = idx;
                    p0[a] = 0.5 * n[a] / w as f64 - 0.5;
                    let mut pu = [0.0; 3];
                    pu[a] = n[a] / w as f64;
                    let mut pv = [0.0; 3];
                    if flip {
                        p0[b] = n[b] - 0.5 - 0.5 * n[b] / hgt as f64;
                        pv[b] = -n[b] / hgt as f64;
                    } else {
                        p0[b] = 0.5 * n[b] / hgt as f64 - 0.5;
                        pv[b] = n[b] / hgt as f64;
                    }
                    let o = g.world(p0);
                    let du = sub(g.world(add(p0, pu)), o);
                    let dv = sub(g.world(add(p0, pv)), o);
                    (SlicePlane { origin: o, du, dv }, dflt)
                }
            };
            size = Some(size.unwrap_or(dflt));
            slice_plane = Some(plane);
        }
        let [w, h] = size.unwrap_or([512, 512]);
        film::check_size(w, h).map_err(serr)?;
        let camera =
            Camera::look_at(eye, target, up, projection, fov, ortho_h, w, h).map_err(serr)?;

        // level of detail
        let level = match (mode, lod_sel) {
            (Mode::Slice, _) => slice_level,
            (_, Lod::Level(n)) => n.min(nlev - 1),
            (_, Lod::Auto) => {
                let d = length(sub(target, eye)).max(1e-9);
                let fp = camera.pixel_footprint(d) * 2f64.powf(scene.lod_bias.unwrap_or(0.0));
                let mut l = 0;
                for (i, g) in self.geoms.iter().enumerate() {
                    if g.min_spacing() <= fp * (1.0 + 1e-9) {
                        l = i;
                    }
                }
                l
            }
        };

        // shading and lights
        let sd = &scene.shading;
        let lights = match &scene.lights {
            None => vec![Light {
                to_light: None,
                color: [1.0; 3],
            }],
            Some(ls) => ls
                .iter()
                .map(|l| {
                    let to_light = if l.headlight {
                        None
                    } else {
                        Some(
                            normalize(scale(l.direction.unwrap_or([0.0, 1.0, 0.0]), -1.0))
                                .ok_or_else(|| serr("light direction is zero".into()))?,
                        )
                    };
                    Ok(Light {
                        to_light,
                        color: l.color.unwrap_or([1.0; 3]),
                    })
                })
                .collect::<Result<Vec<_>, RenderError>>()?,
        };
        let shading = Shading {
            ka: sd.ambient.unwrap_or(0.25),
            kd: sd.diffuse.unwrap_or(0.75),
            ks: sd.specular.unwrap_or(0.3),
            shininess: sd.shininess.unwrap_or(32.0),
            lights,
        };
        let shade_opt = if sd.enabled.unwrap_or(true) {
            Some(shading.clone())
        } else {
            None
        };
        let [vlo, vhi] = info.value_range;
        let window = match scene.window {
            Some([l, wdt]) => [l - 0.5 * wdt, l + 0.5 * wdt],
            None => [vlo, vhi],
        };
        let iso_default = tf::default_isovalue(info);
        let integrator = match mode {
            Mode::Dvr => {
                let t = match (&scene.tf.points, &scene.tf.preset) {
                    (Some(p), _) => tf::Tf1d::new(p.clone()).map_err(serr)?,
                    (None, Some(name)) => tf::Tf1d::preset(name, info).map_err(serr)?,
                    (None, None) => tf::default_tf(info),
                };
                Integrator::Dvr {
                    tf: t,
                    shading: shade_opt,
                    lut: None,
                }
            }
            Mode::Tf2d => Integrator::Tf2d {
                tf: match &scene.tf2d {
                    Some(wg) => tf::Tf2d {
                        widgets: wg.clone(),
                    },
                    None => tf::Tf2d::from_histogram(info),
                },
                shading: shade_opt,
            },
            Mode::Iso => Integrator::Iso {
                iso: scene.isovalue.unwrap_or(iso_default),
                color: scene.iso_color.unwrap_or([0.85, 0.85, 0.8]),
                shading,
            },
            Mode::Clearview => {
                let cv = &scene.clearview;
                let (dc, df) = tf::default_clearview_isos(info);
                let ctx_iso = cv.context_iso.unwrap_or(dc);
                let foc_iso = cv.focus_iso.unwrap_or(df);
                Integrator::ClearView {
                    context_iso: ctx_iso,
                    focus_iso: foc_iso,
                    focus_point: cv.focus_point.unwrap_or(centre),
                    lens_radius: cv.lens_radius.unwrap_or(0.5 * radius),
                    curvature_weight: cv.curvature_weight.unwrap_or(0.3),
                    context_color: cv.context_color.unwrap_or([0.9, 0.7, 0.6]),
                    focus_color: cv.focus_color.unwrap_or([0.95, 0.95, 0.85]),
                    shading,
                }
            }
            Mode::Mip => Integrator::Mip { window },
            Mode::Slice => Integrator::Slice {
                plane: slice_plane.ok_or_else(|| serr("slice plane".into()))?,
                window,
                nearest: match scene.slice.interpolation.as_deref() {
                    None | Some("linear") => false,
                    Some("nearest") => true,
                    Some(o) => {
                        return Err(serr(format!("slice interpolation `{o}` (nearest|linear)")))
                    }
                },
            },
        };
        let clips = scene
            .clip_planes
            .iter()
            .map(|c| {
                let n =
                    normalize(c.normal).ok_or_else(|| serr("clip plane normal is zero".into()))?;
                Ok((n, dot(n, c.point)))
            })
            .collect::<Result<Vec<_>, RenderError>>()?;
        let rate = scene.sampling_rate.unwrap_or(1.0);
        if !(rate > 0.0 && rate <= 1024.0) {
            return Err(serr(format!("sampling_rate {rate} must be in (0, 1024]")));
        }
        let step = self.geoms[level].min_spacing() / rate;
        let d0 = scene.tf.opacity_unit.unwrap_or(self.geoms[0].min_spacing());
        if d0.is_nan() || d0 <= 0.0 {
            return Err(serr("tf.opacity_unit must be > 0".into()));
        }
        let epsilon = scene.early_termination.unwrap_or(1e-3);
        let background = scene.background.unwrap_or([0.0, 0.0, 0.0, 1.0]);
        Ok(FramePlan {
            camera,
            integrator,
            level,
            clips,
            step,
            ratio: step / d0,
            epsilon,
            skip: scene.empty_space_skipping.unwrap_or(true),
            jitter: scene.jitter.unwrap_or(true),
            simd: scene.simd.unwrap_or(true),
            background,
            size: [w, h],
        })
    }

    /// Bricks of `level` the plan needs, sorted by grid index; also counts culled/skipped.
    fn needed(
        &self,
        plan: &FramePlan,
        level: usize,
        st: &mut FrameStats,
    ) -> Result<Vec<[u32; 3]>, RenderError> {
        let info = self.source.info();
        let g = &self.geoms[level];
        let grid = info.levels[level].brick_grid;
        let b = info.brick_size as u64;
        let count = grid[0] as usize * grid[1] as usize * grid[2] as usize;
        let mut metas = Vec::with_capacity(count);
        for k in 0..grid[2] {
            for j in 0..grid[1] {
                for i in 0..grid[0] {
                    let m = self.source.brick_meta(level, [i, j, k]).ok_or_else(|| {
                        RenderError::Invalid(format!("level {level} brick [{i},{j},{k}] missing"))
                    })?;
                    metas.push(m);
                }
            }
        }
        let at = |i: i64, j: i64, k: i64| (i + grid[0] as i64 * (j + grid[1] as i64 * k)) as usize;
        st.bricks_in_level = count as u64;
        let mut out = Vec::new();
        for k in 0..grid[2] as i64 {
            for j in 0..grid[1] as i64 {
                for i in 0..grid[0] as i64 {
                    let corners = lookup_box_corners(g, b, [i as u32, j as u32, k as u32]);
                    let culled = match &plan.integrator {
                        Integrator::Slice { plane, .. } => {
                            let nrm = cross(plane.du, plane.dv);
                            let s: Vec<f64> = corners
                                .iter()
                                .map(|&c| dot(sub(c, plane.origin), nrm))
                                .collect();
                            s.iter().all(|&x| x > 0.0) || s.iter().all(|&x| x < 0.0)
                        }
                        _ => {
                            plan.camera.all_outside(&corners)
                                || plan
                                    .clips
                                    .iter()
                                    .any(|&(n, off)| corners.iter().all(|&c| dot(n, c) > off))
                        }
                    };
                    if culled {
                        st.culled += 1;
                        continue;
                    }
                    if plan.skip {
                        let mut mn = f64::INFINITY;
                        let mut mx = f64::NEG_INFINITY;
                        for dk in -1..=1 {
                            for dj in -1..=1 {
                                for di in -1..=1 {
                                    let (x, y, z) = (i + di, j + dj, k + dk);
                                    if x < 0
                                        || y < 0
                                        || z < 0
                                        || x >= grid[0] as i64
                                        || y >= grid[1] as i64
                                        || z >= grid[2] as i64
                                    {
                                        continue;
                                    }
                                    let m = &metas[at(x, y, z)];
                                    mn = mn.min(m.min);
                                    mx = mx.max(m.max);
                                }
                            }
                        }
                        if !plan.integrator.brick_may_contribute(mn, mx) {
                            st.skipped_empty += 1;
                            continue;
                        }
                    }
                    out.push([i as u32, j as u32, k as u32]);
                }
            }
        }
        Ok(out)
    }

    fn working_set_bytes(&self, level: usize, bricks: &[[u32; 3]]) -> u64 {
        let info = self.source.info();
        let d = info.levels[level].dims;
        bricks
            .iter()
            .map(|&gr| {
                brick_bytes(
                    brick_dims(d, info.brick_size, info.ghost, gr),
                    self.source.resident_voxel_bytes(),
                )
            })
            .fold(0u64, |a, x| a.saturating_add(x))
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
        let mut plan = self.plan(scene, turn)?;
        let mut st = FrameStats {
            level: plan.level,
            ..Default::default()
        };
        plan.integrator.prepare(plan.ratio);
        let level = plan.level;
        let needed = self.needed(&plan, level, &mut st)?;
        // Over the cap the frame is paged (`tile_groups`) at the level the footprint chose: the
        // cap costs time, never accuracy.
        let paged = self.working_set_bytes(level, &needed) > self.cache.cap;
        self.frame_no += 1;
        let [w, h] = plan.size;
        let groups = if paged {
            self.tile_groups(&plan, level, &needed)?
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
                batch: plan.simd && batch_ok(&view) && plan.integrator.batch_eligible(&view),
            };
            st.simd |= ctx.batch;
            st.rays += render_tiles(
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
        let mut view = self.load(level, needed, st)?;
        if plan.skip && !matches!(plan.integrator, Integrator::Slice { .. }) {
            let integ = &plan.integrator;
            view.build_occupancy(Some(&|mn, mx| integ.brick_may_contribute(mn, mx)));
        }
        Ok(view)
    }

    /// Splits a frame whose bricks exceed the cache into passes: square groups of screen tiles,
    /// halved until every group's bricks fit, visited in serpentine order (neighbouring groups
    /// share bricks). A group holds every brick whose screen box (its ghost-padded box
    /// projected; the whole screen when it reaches behind the eye) overlaps the group, so each
    /// ray meets only resident bricks and the image is the same bits as an unpaged frame.
    fn tile_groups(
        &self,
        plan: &FramePlan,
        level: usize,
        needed: &[[u32; 3]],
    ) -> Result<Vec<TileGroup>, RenderError> {
        let [w, h] = plan.size;
        let (tx, ty) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let g = &self.geoms[level];
        let b = self.source.info().brick_size as u64;
        let rects: Vec<[u32; 4]> = needed
            .iter()
            .map(|&gi| {
                match plan.camera.screen_box(&lookup_box_corners(g, b, gi)) {
                    // Wholly behind the eye: no ray meets it (the frustum test keeps few such).
                    None => [1, 1, 0, 0],
                    Some([x0, y0, x1, y1]) => {
                        // One pixel of margin against rounding; off-screen parts clamp.
                        let t = |v: f64, n: u32| {
                            (v / TILE as f64).floor().clamp(0.0, (n - 1) as f64) as u32
                        };
                        [
                            t(x0 - 1.0, tx),
                            t(y0 - 1.0, ty),
                            t(x1 + 1.0, tx),
                            t(y1 + 1.0, ty),
                        ]
                    }
                }
            })
            .collect();
        let mut side = tx.max(ty);
        loop {
            side = side.div_ceil(2).max(1);
            let (sx, sy) = (tx.div_ceil(side), ty.div_ceil(side));
            let mut sets: Vec<Vec<[u32; 3]>> = vec![Vec::new(); (sx * sy) as usize];
            for (r, &gi) in rects.iter().zip(needed) {
                if r[0] > r[2] {
                    continue;
                }
                for gy in r[1] / side..=r[3] / side {
                    for gx in r[0] / side..=r[2] / side {
                        sets[(gy * sx + gx) as usize].push(gi);
                    }
                }
            }
            let worst = sets
                .iter()
                .map(|s| self.working_set_bytes(level, s))
                .max()
                .unwrap_or(0);
            if worst <= self.cache.cap {
                let mut groups = Vec::new();
                for gy in 0..sy {
                    for k in 0..sx {
                        let gx = if gy % 2 == 0 { k } else { sx - 1 - k };
                        let mut tiles = Vec::new();
                        for y in gy * side..((gy + 1) * side).min(ty) {
                            for x in gx * side..((gx + 1) * side).min(tx) {
                                tiles.push(y * tx + x);
                            }
                        }
                        groups.push((tiles, std::mem::take(&mut sets[(gy * sx + gx) as usize])));
                    }
                }
                return Ok(groups);
            }
            if side == 1 {
                return Err(RenderError::Invalid(format!(
                    "one {TILE}×{TILE}-pixel tile needs {} MiB of bricks of level {level}, over the cache cap of {} MiB (raise --cache-mb or pick a coarser --lod)",
                    worst.div_ceil(1 << 20),
                    self.cache.cap >> 20
                )));
            }
        }
    }

    /// Makes `needed` resident (evicting least recently used bricks of earlier frames) and builds
    /// the frame's level view.
    fn load(
        &mut self,
        level: usize,
        needed: &[[u32; 3]],
        st: &mut FrameStats,
    ) -> Result<LevelView, RenderError> {
        let info = self.source.info();
        let d = info.levels[level].dims;
        let grid = info.levels[level].brick_grid;
        let frame = self.frame_no;
        self.use_seq += 1;
        let seq = self.use_seq;
        let want: std::collections::HashSet<Key> = needed.iter().map(|&g| (level, g)).collect();
        let mut misses = Vec::new();
        for &g in needed {
            match self.cache.map.get_mut(&(level, g)) {
                Some(e) => {
                    e.1 = frame;
                    e.2 = seq;
                    st.cache_hits += 1;
                }
                None => misses.push(g),
            }
        }
        let miss_bytes: u64 = self.working_set_bytes(level, &misses);
        if self.cache.used.saturating_add(miss_bytes) > self.cache.cap {
            let mut cand: Vec<((u8, u64), Key)> = self
                .cache
                .map
                .iter()
                .filter(|(k, _)| !want.contains(k))
                .map(|(k, v)| (evict_rank(frame, v.1, v.2), *k))
                .collect();
            cand.sort();
            for (_, k) in cand {
                if self.cache.used.saturating_add(miss_bytes) <= self.cache.cap {
                    break;
                }
                if let Some((bd, _, _)) = self.cache.map.remove(&k) {
                    self.cache.used -= bd.bytes();
                    st.evicted += 1;
                }
            }
        }
        let src = self.source;
        let loaded: Vec<Result<BrickData, RenderError>> = self.pool.install(|| {
            misses
                .par_iter()
                .map(|&g| {
                    let bd = brick_dims(d, info.brick_size, info.ghost, g);
                    let v = src.read_voxels(level, g)?;
                    if v.len() as u64 != bd[0] * bd[1] * bd[2] {
                        return Err(RenderError::Read(format!(
                            "level {level} brick {g:?}: {} voxels, expected {:?}",
                            v.len(),
                            bd
                        )));
                    }
                    Ok(BrickData::new(
                        v,
                        [bd[0] as usize, bd[1] as usize, bd[2] as usize],
                        info.ghost as usize,
                        cell_edge(info.brick_size as i64) as usize,
                    ))
                })
                .collect()
        });
        for (&g, r) in misses.iter().zip(loaded) {
            let bd = r?;
            st.read += 1;
            st.decoded += 1;
            st.bytes_read += src
                .brick_meta(level, g)
                .map(|m| m.stored_bytes)
                .unwrap_or(0);
            self.cache.used += bd.bytes();
            self.cache.map.insert((level, g), (bd, frame, seq));
        }
        let mut bricks = vec![None; grid[0] as usize * grid[1] as usize * grid[2] as usize];
        for &g in needed {
            let i = g[0] as usize
                + grid[0] as usize * (g[1] as usize + grid[1] as usize * g[2] as usize);
            bricks[i] = self.cache.map.get(&(level, g)).map(|e| e.0.clone());
        }
        Ok(LevelView::new(
            self.geoms[level].clone(),
            info.brick_size as i64,
            info.ghost as i64,
            grid,
            bricks,
        ))
    }
}

/// The level a slice samples: a fixed `lod` (clamped to the `levels` of the pyramid), else
/// level 0.
fn slice_level_of(lod: Lod, levels: usize) -> usize {
    match lod {
        Lod::Level(n) => n.min(levels - 1),
        Lod::Auto => 0,
    }
}

/// Rejects scene values no frame can be made from, naming the field: non-finite numbers
/// anywhere, a camera distance, orthographic height, lens radius or `fov` out of range, a zero
/// up vector, an early-termination threshold outside [0, 1), a negative window width, shading
/// coefficients or exponent below 0. (Sampling rate, opacity unit, light and clip normals and
/// TF points are checked where they are used.)
fn validate(sc: &Scene) -> Result<(), RenderError> {
    let bad = |m: String| Err(RenderError::Scene(m));
    let finite = |name: &str, v: &[f64]| -> Result<(), RenderError> {
        match v.iter().find(|x| !x.is_finite()) {
            Some(x) => bad(format!("{name} {x} is not a finite number")),
            None => Ok(()),
        }
    };
    let c = &sc.camera;
    let opt = |v: Option<f64>| v.into_iter().collect::<Vec<_>>();
    let opt3 = |v: Option<[f64; 3]>| v.map(|a| a.to_vec()).unwrap_or_default();
    finite("camera.azimuth", &opt(c.azimuth))?;
    finite("camera.elevation", &opt(c.elevation))?;
    finite("camera.distance", &opt(c.distance))?;
    finite("camera.fov", &opt(c.fov))?;
    finite("camera.ortho_height", &opt(c.ortho_height))?;
    finite("camera.look_at", &opt3(c.look_at))?;
    finite("camera.eye", &opt3(c.eye))?;
    finite("camera.up", &opt3(c.up))?;
    if let Some(f) = c.fov {
        if !(f > 0.0 && f < 179.0) {
            return bad(format!("camera.fov {f} must be in (0, 179) degrees"));
        }
    }
    if let Some(d) = c.distance {
        if d <= 0.0 {
            return bad(format!("camera.distance {d} must be > 0"));
        }
    }
    if let Some(h) = c.ortho_height {
        if h <= 0.0 {
            return bad(format!("camera.ortho_height {h} must be > 0"));
        }
    }
    if c.up == Some([0.0; 3]) {
        return bad("camera.up is the zero vector".into());
    }
    finite(
        "background",
        &sc.background.map(|b| b.to_vec()).unwrap_or_default(),
    )?;
    finite("isovalue", &opt(sc.isovalue))?;
    finite("iso_color", &opt3(sc.iso_color))?;
    let cv = &sc.clearview;
    finite("clearview.context_iso", &opt(cv.context_iso))?;
    finite("clearview.focus_iso", &opt(cv.focus_iso))?;
    finite("clearview.focus_point", &opt3(cv.focus_point))?;
    finite("clearview.lens_radius", &opt(cv.lens_radius))?;
    finite("clearview.curvature_weight", &opt(cv.curvature_weight))?;
    if let Some(r) = cv.lens_radius {
        if r <= 0.0 {
            return bad(format!("clearview.lens_radius {r} must be > 0"));
        }
    }
    if let Some([l, w]) = sc.window {
        finite("window", &[l, w])?;
        if w < 0.0 {
            return bad(format!("window width {w} must be ≥ 0"));
        }
    }
    finite("slice.index", &opt(sc.slice.index))?;
    if let Some(n) = sc.frames {
        if !(1..=MAX_FRAMES).contains(&n) {
            return bad(format!("frames {n} must be 1 to {MAX_FRAMES}"));
        }
    }
    if let Some([w, h]) = sc.size {
        film::check_size(w, h).map_err(RenderError::Scene)?;
    }
    finite("slice.point", &opt3(sc.slice.point))?;
    finite("slice.normal", &opt3(sc.slice.normal))?;
    finite("lod_bias", &opt(sc.lod_bias))?;
    finite("early_termination", &opt(sc.early_termination))?;
    if let Some(e) = sc.early_termination {
        if !(0.0..1.0).contains(&e) {
            return bad(format!("early_termination {e} must be in [0, 1)"));
        }
    }
    let sh = &sc.shading;
    for (name, v) in [
        ("shading.ambient", sh.ambient),
        ("shading.diffuse", sh.diffuse),
        ("shading.specular", sh.specular),
        ("shading.shininess", sh.shininess),
    ] {
        if let Some(x) = v {
            if !(x.is_finite() && x >= 0.0) {
                return bad(format!("{name} {x} must be a finite number ≥ 0"));
            }
        }
    }
    for l in sc.lights.iter().flatten() {
        finite("light direction", &opt3(l.direction))?;
        finite("light color", &opt3(l.color))?;
    }
    for p in &sc.clip_planes {
        finite("clip plane", &[p.point, p.normal].concat())?;
    }
    Ok(())
}

/// World corners of brick `gi`'s lookup box (its core ± 1.5 voxels, as far as any sample that
/// uses the brick can lie), in [`LevelGeom::box_corners`] order.
fn lookup_box_corners(g: &LevelGeom, b: u64, gi: [u32; 3]) -> [V3; 8] {
    let lo: V3 = std::array::from_fn(|a| (gi[a] as u64 * b) as f64 - 1.5);
    let hi: V3 = std::array::from_fn(|a| (((gi[a] as u64 + 1) * b).min(g.dims[a])) as f64 + 0.5);
    g.box_corners(lo, hi)
}

/// Whether this CPU runs the 8-wide path ([`batch`]).
pub(crate) fn batch_ok_on_this_cpu() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        batch::available()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the 8-wide path ([`batch`]) runs on this CPU for `view`.
fn batch_ok(view: &LevelView) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        batch_ok_on_this_cpu() && batch::view_ok(view)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = view;
        false
    }
}

/// Edge of the square pixel tiles a frame is rendered (and paged) in.
const TILE: u32 = 16;

/// One pass of a frame: tile indices (row-major over the tile grid) and the bricks they need.
type TileGroup = (Vec<u32>, Vec<[u32; 3]>);

/// Screen rectangle `[x0, y0, x1, y1]` (continuous pixel coordinates) outside which no ray
/// takes a sample, for the integrators whose ray without samples gives [`PixelOut::EMPTY`]
/// (`dvr`, `tf2d`, `iso`, `clearview`; `mip` gives opaque black inside the level box and `slice`
/// casts no rays): the projection of the level's box of sampled cells (`occ_box`, within the
/// level box). An empty rectangle when nothing is sampled; `None` when every tile is traced
/// (also when empty-space skipping is off).
fn sampled_screen_rect(integ: &Integrator, ctx: &FrameCtx) -> Option<[f64; 4]> {
    let empty = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    if !ctx.skip {
        return None; // no empty-space skipping: every ray is traced (the reference it is tested against)
    }
    match integ {
        Integrator::Dvr { .. }
        | Integrator::Tf2d { .. }
        | Integrator::Iso { .. }
        | Integrator::ClearView { .. } => {}
        Integrator::Mip { .. } | Integrator::Slice { .. } => return None,
    }
    let Some((lo, hi)) = ctx.view.occ_box else {
        return Some(empty);
    };
    // rays sample only inside the level box [−½, n − ½] (see integrator::ray_interval)
    let g = &ctx.view.geom;
    let lo: V3 = std::array::from_fn(|a| lo[a].max(-0.5));
    let hi: V3 = std::array::from_fn(|a| hi[a].min(g.dims[a] as f64 - 0.5));
    if (0..3).any(|a| lo[a] > hi[a]) {
        return Some(empty);
    }
    Some(
        ctx.camera
            .screen_box(&g.box_corners(lo, hi))
            .unwrap_or(empty),
    )
}

/// Renders the listed 16×16 tiles in parallel into `film`; each pixel depends only on its
/// coordinates. Tiles wholly outside the screen rectangle of the sampled cells
/// ([`sampled_screen_rect`]) are not traced: they keep the empty pixel `film` starts with
/// (every tile belongs to one pass), which is what their rays would give. Returns the number
/// of pixels traced.
fn render_tiles(
    pool: &rayon::ThreadPool,
    integ: &Integrator,
    ctx: &FrameCtx,
    jitter: bool,
    tiles: &[u32],
    film: &mut Film,
) -> u64 {
    let (w, h) = (film.width, film.height);
    let tx = w.div_ceil(TILE);
    let bounds = |t: u32| {
        let (x0, y0) = ((t % tx) * TILE, (t / tx) * TILE);
        (x0, y0, (x0 + TILE).min(w), (y0 + TILE).min(h))
    };
    let rect = sampled_screen_rect(integ, ctx);
    // None: a tile left untraced (the film already holds the empty pixel there)
    let px: Vec<Option<Vec<PixelOut>>> = pool.install(|| {
        tiles
            .par_iter()
            .map(|&t| {
                let (x0, y0, x1, y1) = bounds(t);
                if let Some(r) = rect {
                    // pixel centres x0 + ½ … x1 − ½ (and y) against the rectangle grown by a
                    // pixel for rounding; NaN bounds compare false and keep the tile
                    if (x1 as f64 - 0.5) < r[0] - 1.0
                        || (x0 as f64 + 0.5) > r[2] + 1.0
                        || (y1 as f64 - 0.5) < r[1] - 1.0
                        || (y0 as f64 + 0.5) > r[3] + 1.0
                    {
                        return None;
                    }
                }
                let mut out = Vec::with_capacity(((x1 - x0) * (y1 - y0)) as usize);
                for y in y0..y1 {
                    for x in x0..x1 {
                        let u = if jitter { pixel_jitter(x, y) } else { 0.5 };
                        out.push(integ.li(ctx, x as f64 + 0.5, y as f64 + 0.5, u));
                    }
                }
                Some(out)
            })
            .collect()
    });
    let mut rays = 0u64;
    for (&t, px) in tiles.iter().zip(px) {
        let Some(px) = px else { continue };
        rays += px.len() as u64;
        let (x0, y0, x1, y1) = bounds(t);
        let mut it = px.into_iter();
        for y in y0..y1 {
            for x in x0..x1 {
                if let Some(p) = it.next() {
                    let i = (y * w + x) as usize;
                    film.rgba[i] = p.rgba;
                    film.depth[i] = p.depth;
                    film.value[i] = p.value;
                }
            }
        }
    }
    rays
}

#[cfg(test)]
mod tests;
