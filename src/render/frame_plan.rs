//! Scene → frame plan: camera, level of detail, integrator and sampling resolved from the scene
//! with defaults from the data, every value validated once.

use super::camera::Camera;
use super::film;
use super::geometry::LevelGeom;
use super::geometry::{add, dot, length, normalize, scale, sub, V3};
use super::integrators::{
    colour_pair::{ColourDvr, Pair2d},
    RayIntegrator, Setup,
};
use super::scene::{ColourValues, Lod, Mode, Projection, Scene, DEFAULT_SIZE};
use super::shading::{Light, Shading};
use super::slice::ColourSlice;
use super::slice::{self, Slice};
use super::tf::Widget;
use super::volume::LevelView;
use super::volume_info::ChannelKind;
use super::volume_info::{BrickSource, ValueMap};
use super::RenderError;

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
    /// Bound δ on the opacity of a cell sampled with long steps (0: off; [`super::integrators::dvr`]).
    pub adaptive_step: f64,
    /// Background.
    pub background: [f64; 4],
    /// Image size.
    pub size: [u32; 2],
}

/// `Integrator`, `for_each_mode!` and the construction of a frame's integrator, from the
/// registry ([`crate::modes`]).
macro_rules! integrator_enum {
    ($d:tt $($file:ident => $variant:ident($ty:ident),)*) => {
        /// The frame's mode: a ray integrator ([`super::integrators`], one file each, listed in
        /// [`crate::modes`]) or the slice ([`super::slice`], no rays).
        #[derive(Debug, Clone)]
        pub enum Integrator {
            $(
                #[doc = concat!("`", stringify!($file), "`.")]
                $variant(crate::integrators::$file::$ty),
            )*
            /// A slice sampled on a plane.
            Slice(Slice),
            /// `dvr` of an RGB(A) volume: emission–absorption of the volume's own colour (not
            /// a mode of its own: chosen by the channel kind, `colour_integrator`).
            ColourDvr(ColourDvr),
            /// `tf2d` of a two-component volume: a 2D TF over the two components (chosen by
            /// the channel kind, `colour_integrator`).
            Pair2d(Pair2d),
        }

        /// `for_each_mode!(integrator, i => ray_expr, s => slice_expr)`: `ray_expr` with `i`
        /// bound to the ray integrator (a different type in each arm), or `slice_expr` with `s`
        /// the slice.
        macro_rules! for_each_mode {
            ($d integ:expr, $d i:ident => $d ray:expr, $d s:ident => $d slice:expr) => {
                match $d integ {
                    $($crate::frame_plan::Integrator::$variant($d i) => $d ray,)*
                    $crate::frame_plan::Integrator::ColourDvr($d i) => $d ray,
                    $crate::frame_plan::Integrator::Pair2d($d i) => $d ray,
                    $crate::frame_plan::Integrator::Slice($d s) => $d slice,
                }
            };
        }

        /// The ray integrator of `mode` ([`RayIntegrator::setup`]) for a scalar volume; `None`
        /// for `slice`.
        fn ray_integrator(mode: Mode, s: &Setup) -> Option<Result<Integrator, RenderError>> {
            match mode {
                $(Mode::$variant => Some(
                    <crate::integrators::$file::$ty as RayIntegrator>::setup(s)
                        .map(Integrator::$variant),
                ),)*
                Mode::Slice => None,
            }
        }

        /// Whether layout four shows `mode` as its 3D view ([`RayIntegrator::VIEW_3D`]).
        pub fn view_3d(mode: Mode) -> bool {
            match mode {
                $(Mode::$variant => <crate::integrators::$file::$ty as RayIntegrator>::VIEW_3D,)*
                Mode::Slice => false,
            }
        }
    };
}
crate::modes::ray_modes!(integrator_enum $);
pub(crate) use for_each_mode;

/// The integrator of `mode` where the volume's channels choose it instead of the registry:
/// [`ColourDvr`] for `dvr` of an RGB(A) volume, [`Pair2d`] for `tf2d` of a two-component one;
/// `None` otherwise.
fn colour_integrator(mode: Mode, s: &Setup) -> Option<Result<Integrator, RenderError>> {
    match mode {
        Mode::Dvr if s.info.channels.is_colour() => {
            Some(ColourDvr::setup(s).map(Integrator::ColourDvr))
        }
        Mode::Tf2d if s.info.channels.kind == ChannelKind::Pair => {
            Some(Pair2d::setup(s).map(Integrator::Pair2d))
        }
        _ => None,
    }
}

/// [`RayIntegrator::EMPTY_WITHOUT_SAMPLES`] of `I`.
fn empty_without_samples<I: RayIntegrator>(_: &I) -> bool {
    I::EMPTY_WITHOUT_SAMPLES
}

impl Integrator {
    /// Whether a brick with core-neighbourhood value range `[min, max]` can change a pixel.
    pub fn may_contribute(&self, min: f64, max: f64) -> bool {
        if min > max {
            return false; // all NaN: transparent under every mode
        }
        for_each_mode!(self, i => i.may_contribute(min, max), _s => true)
    }

    /// Whether the 8-wide kernel may sample this mode on `view`.
    pub fn simd_eligible(&self, view: &LevelView) -> bool {
        for_each_mode!(self, i => i.simd_eligible(view), s => s.simd_eligible(view))
    }

    /// Marks on `view` what the marcher needs from the mode for this frame
    /// ([`RayIntegrator::prepare_level`]; first clearing what an earlier frame marked).
    pub fn prepare_level(&self, view: &mut LevelView, step: f64, adaptive_step: f64) {
        view.faint.clear();
        view.long_step = 1;
        for_each_mode!(self, i => i.prepare_level(view, step, adaptive_step), _s => ())
    }

    /// Whether the mode casts rays (every mode but `slice`).
    pub fn casts_rays(&self) -> bool {
        for_each_mode!(self, _i => true, _s => false)
    }

    /// Whether a ray without samples gives the empty pixel (`slice`: no rays, so no).
    pub fn empty_without_samples(&self) -> bool {
        for_each_mode!(self, i => empty_without_samples(i), _s => false)
    }

    /// Whether a brick whose lookup box has world corners `corners` is culled: outside the view
    /// frustum or a clip plane (`camera`, `clips`), or, for a slice, off its plane.
    pub fn culls(&self, camera: &Camera, clips: &[(V3, f64)], corners: &[V3; 8]) -> bool {
        for_each_mode!(
            self,
            _i => camera.all_outside(corners)
                || clips
                    .iter()
                    .any(|&(n, off)| corners.iter().all(|&c| dot(n, c) > off)),
            s => s.culls(corners)
        )
    }
}

/// Volume centre and bounding-sphere radius (level 0, world).
fn bounds(geoms: &[LevelGeom]) -> (V3, f64) {
    let g = &geoms[0];
    let n: V3 = std::array::from_fn(|a| g.dims[a] as f64);
    let c = g.world(std::array::from_fn(|a| 0.5 * (n[a] - 1.0)));
    let corners = g.box_corners([-0.5; 3], std::array::from_fn(|a| n[a] - 0.5));
    let r = corners
        .iter()
        .map(|&p| length(sub(p, c)))
        .fold(0.0, f64::max);
    (c, r.max(1e-9))
}

/// `scene` with its data values in the sample units of `map` ([`ValueMap`]): the window, the
/// TF control points, the isovalues and the 2D TF widgets (values, and gradient magnitudes as
/// widths).
fn in_sample_units(scene: &Scene, map: &ValueMap) -> Scene {
    let v = |x: f64| map.to_sample(x);
    let w = |x: f64| map.to_sample_width(x);
    let mut s = scene.clone();
    s.window = s.window.map(|[l, wd]| [v(l), w(wd)]);
    if let Some(points) = s.tf.points.as_mut() {
        for p in points {
            p.value = v(p.value);
        }
    }
    s.isovalue = s.isovalue.map(v);
    s.clearview.context_iso = s.clearview.context_iso.map(v);
    s.clearview.focus_iso = s.clearview.focus_iso.map(v);
    if let Some(widgets) = s.tf2d.as_mut() {
        for wg in widgets {
            match wg {
                Widget::Rectangle {
                    value, gradient, ..
                } => {
                    *value = value.map(v);
                    *gradient = gradient.map(w);
                }
                Widget::Triangle {
                    value,
                    width,
                    gradient,
                    ..
                } => {
                    *value = v(*value);
                    *width = w(*width);
                    *gradient = gradient.map(w);
                }
                Widget::Gaussian {
                    value,
                    value_sigma,
                    gradient,
                    gradient_sigma,
                    ..
                } => {
                    *value = v(*value);
                    *value_sigma = w(*value_sigma);
                    *gradient = w(*gradient);
                    *gradient_sigma = w(*gradient_sigma);
                }
            }
        }
    }
    s
}

/// Resolves a scene into a frame plan (defaults from the data). `turn` ∈ [0, 1) adds that
/// fraction of a full turn to the azimuth (turntable).
pub fn resolve(
    source: &dyn BrickSource,
    geoms: &[LevelGeom],
    scene: &Scene,
    turn: f64,
) -> Result<FramePlan, RenderError> {
    scene.check()?;
    let info = source.info();
    let mapped;
    let scene = if info.value_map.is_identity() {
        scene
    } else {
        mapped = in_sample_units(scene, &info.value_map);
        &mapped
    };
    let serr = |s: String| RenderError::Scene(s);
    let mode = scene.mode.unwrap_or_default();
    let (centre, radius) = bounds(geoms);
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
    let nlev = info.plan.levels().len();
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
        slice_level = slice::level_of(lod_sel, nlev);
        let (plane, dflt) = slice::plane(scene, &geoms[slice_level], slice_level, centre, size)?;
        size = Some(size.unwrap_or(dflt));
        slice_plane = Some(plane);
    }
    let [w, h] = size.unwrap_or(DEFAULT_SIZE);
    film::check_size(w, h).map_err(serr)?;
    let camera = Camera::look_at(eye, target, up, projection, fov, ortho_h, w, h).map_err(serr)?;

    // level of detail
    let level = match (mode, lod_sel) {
        (Mode::Slice, _) => slice_level,
        (_, Lod::Level(n)) => n.min(nlev - 1),
        (_, Lod::Auto) => {
            let d = length(sub(target, eye)).max(1e-9);
            let fp = camera.pixel_footprint(d) * 2f64.powf(scene.lod_bias.unwrap_or(0.0));
            let mut l = 0;
            for (i, g) in geoms.iter().enumerate() {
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
    let [vlo, vhi] = info.value_range;
    let window = match scene.window {
        Some([l, wdt]) => [l - 0.5 * wdt, l + 0.5 * wdt],
        None => [vlo, vhi],
    };
    let greys = scene.window_greys.unwrap_or_default();
    let nearest = match scene.slice.interpolation.as_deref() {
        None | Some("linear") => false,
        Some("nearest") => true,
        Some(o) if mode == Mode::Slice => {
            return Err(serr(format!("slice interpolation `{o}` (nearest|linear)")))
        }
        Some(_) => false,
    };
    let clips = scene
        .clip_planes
        .iter()
        .map(|c| {
            let n = normalize(c.normal).ok_or_else(|| serr("clip plane normal is zero".into()))?;
            Ok((n, dot(n, c.point)))
        })
        .collect::<Result<Vec<_>, RenderError>>()?;
    let rate = scene.sampling_rate.unwrap_or(1.0);
    if !(rate > 0.0 && rate <= 1024.0) {
        return Err(serr(format!("sampling_rate {rate} must be in (0, 1024]")));
    }
    let step = geoms[level].min_spacing() / rate;
    let d0 = scene.tf.opacity_unit.unwrap_or(geoms[0].min_spacing());
    if d0.is_nan() || d0 <= 0.0 {
        return Err(serr("tf.opacity_unit must be > 0".into()));
    }
    let ratio = step / d0;
    let adaptive_step = scene.adaptive_step.unwrap_or(0.0);
    if !(0.0..1.0).contains(&adaptive_step) {
        return Err(serr(format!(
            "adaptive_step {adaptive_step} must be in [0, 1) (0: off)"
        )));
    }
    let display_colours = scene.volume_colors.unwrap_or_default() == ColourValues::Display;
    let setup = Setup {
        scene,
        info,
        centre,
        radius,
        window,
        shading: &shading,
        ratio,
        adaptive_step,
    };
    let integrator = match colour_integrator(mode, &setup).or_else(|| ray_integrator(mode, &setup))
    {
        Some(integrator) => integrator?,
        None => Integrator::Slice(Slice {
            plane: slice_plane.ok_or_else(|| serr("slice plane".into()))?,
            window,
            nearest,
            greys,
            colour: info.channels.is_colour().then(|| ColourSlice {
                channels: info.channels.clone(),
                display: display_colours,
            }),
        }),
    };
    let epsilon = scene.early_termination.unwrap_or(1e-3);
    let background = scene.background.unwrap_or([0.0, 0.0, 0.0, 1.0]);
    Ok(FramePlan {
        camera,
        integrator,
        level,
        clips,
        step,
        ratio,
        epsilon,
        skip: scene.empty_space_skipping.unwrap_or(true),
        jitter: scene.jitter.unwrap_or(true),
        simd: scene.simd.unwrap_or(true),
        adaptive_step,
        background,
        size: [w, h],
    })
}
