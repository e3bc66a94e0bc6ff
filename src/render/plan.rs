//! Scene → frame plan: camera, level of detail, integrator and sampling resolved from the scene
//! with defaults from the data, every value validated once.

use super::camera::Camera;
use super::film;
use super::geometry::{add, cross, dot, length, normalize, scale, sub, V3};
use super::integrator::{Integrator, Light, Shading, SlicePlane};
use super::scene::{Lod, Mode, Projection, Scene, SliceOrientation};
use super::tf;
use super::{RenderError, Renderer};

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

impl Renderer<'_> {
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
}

/// The level a slice samples: a fixed `lod` (clamped to the `levels` of the pyramid), else
/// level 0.
pub(super) fn slice_level_of(lod: Lod, levels: usize) -> usize {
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
