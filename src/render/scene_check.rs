//! The one check of a scene's values, made before any work: every user-set count bounded
//! (frames, image size, cache cap, the `max_error`/`budget` target) and every number a frame
//! is made from finite and in range. The front end runs it once on the flags and the scene
//! file together (so an error can name the flag that set the field); the frame planner runs
//! the same function for library callers that hand it a scene directly.
use super::scene::{Layout, Mode, Scene};

/// Most turntable frames one render writes (`--frames`, `frames`): a bound on a user-set count;
/// frames are rendered and written one at a time, so memory does not grow with it.
pub const MAX_FRAMES: u32 = 100_000;

/// Largest `--budget` accepted (work units).
pub const MAX_BUDGET: f64 = 1e18;

/// Largest brick cache cap, MiB (`--cache-mb`, `cache_mb`): 2^30 MiB, so its byte count fits
/// a u64 with room to spare.
pub const MAX_CACHE_MB: u64 = 1 << 30;

/// A scene value no frame can be made from: the scene field (dotted, as in the scene file)
/// and the message, which names it too.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct SceneError {
    /// The scene field, e.g. `camera.fov` or `frames`.
    pub field: &'static str,
    /// What is wrong, starting with the field's name.
    pub message: String,
}

impl From<SceneError> for super::RenderError {
    fn from(e: SceneError) -> super::RenderError {
        super::RenderError::Scene(e.message)
    }
}

impl Scene {
    /// Rejects scene values no frame can be made from, naming the field: a count out of its
    /// bounds (frames, size, cache_mb, budget), a `max_error` that is not a positive finite
    /// RMSE or a target given with what it chooses, non-finite numbers anywhere, a camera
    /// distance, orthographic height, lens radius or `fov` out of range, a zero up vector, an
    /// early-termination threshold outside [0, 1), a negative window width, shading
    /// coefficients or exponent below 0. (Sampling rate, opacity unit, light and clip normals
    /// and TF points are checked where they are used, against the volume.)
    pub fn check(&self) -> Result<(), SceneError> {
        let sc = self;
        let bad = |field: &'static str, message: String| Err(SceneError { field, message });
        let finite = |name: &'static str, v: &[f64]| -> Result<(), SceneError> {
            match v.iter().find(|x| !x.is_finite()) {
                Some(x) => bad(name, format!("{name} {x} is not a finite number")),
                None => Ok(()),
            }
        };
        if let Some(n) = sc.frames {
            if !(1..=MAX_FRAMES).contains(&n) {
                return bad("frames", format!("frames {n} must be 1 to {MAX_FRAMES}"));
            }
        }
        if let Some([w, h]) = sc.size {
            volbrick_film::film::check_size(w, h).or_else(|m| bad("size", m))?;
        }
        if let Some(m) = sc.cache_mb {
            if m > MAX_CACHE_MB {
                return bad(
                    "cache_mb",
                    format!("cache_mb {m} must be at most {MAX_CACHE_MB} MiB"),
                );
            }
        }
        check_target(sc)?;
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
                return bad(
                    "camera.fov",
                    format!("camera.fov {f} must be in (0, 179) degrees"),
                );
            }
        }
        if let Some(d) = c.distance {
            if d <= 0.0 {
                return bad(
                    "camera.distance",
                    format!("camera.distance {d} must be > 0"),
                );
            }
        }
        if let Some(h) = c.ortho_height {
            if h <= 0.0 {
                return bad(
                    "camera.ortho_height",
                    format!("camera.ortho_height {h} must be > 0"),
                );
            }
        }
        if c.up == Some([0.0; 3]) {
            return bad("camera.up", "camera.up is the zero vector".into());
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
                return bad(
                    "clearview.lens_radius",
                    format!("clearview.lens_radius {r} must be > 0"),
                );
            }
        }
        if let Some([l, w]) = sc.window {
            finite("window", &[l, w])?;
            if w < 0.0 {
                return bad("window", format!("window width {w} must be ≥ 0"));
            }
        }
        finite("slice.index", &opt(sc.slice.index))?;
        finite("slice.point", &opt3(sc.slice.point))?;
        finite("slice.normal", &opt3(sc.slice.normal))?;
        finite("lod_bias", &opt(sc.lod_bias))?;
        finite("early_termination", &opt(sc.early_termination))?;
        if let Some(e) = sc.early_termination {
            if !(0.0..1.0).contains(&e) {
                return bad(
                    "early_termination",
                    format!("early_termination {e} must be in [0, 1)"),
                );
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
                    return bad(name, format!("{name} {x} must be a finite number ≥ 0"));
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
}

/// `max_error` / `budget`: at most one, in range, and not given with what they choose.
fn check_target(scene: &Scene) -> Result<(), SceneError> {
    let (e, n) = (scene.max_error, scene.budget);
    if e.is_none() && n.is_none() {
        return Ok(());
    }
    let field = if e.is_some() { "max_error" } else { "budget" };
    let bad = |field: &'static str, message: String| Err(SceneError { field, message });
    if e.is_some() && n.is_some() {
        return bad(
            "max_error",
            "max_error and budget: give one target, not both".into(),
        );
    }
    if let Some(e) = e {
        if !(e.is_finite() && e > 0.0) {
            return bad(
                "max_error",
                format!("max_error {e} must be a positive finite RMSE"),
            );
        }
    }
    if let Some(n) = n {
        if !(n.is_finite() && (1.0..=MAX_BUDGET).contains(&n)) {
            return bad(
                "budget",
                format!("budget {n} must be 1 to {MAX_BUDGET:e} work units"),
            );
        }
    }
    if scene.sampling_rate.is_some() || scene.lod.is_some() || scene.lod_bias.is_some() {
        return bad(
            field,
            "max_error/budget choose sampling_rate and lod themselves: leave those out".into(),
        );
    }
    if scene.mode == Some(Mode::Slice) {
        return bad(
            field,
            "max_error/budget: slice has no sampling rate or level to choose".into(),
        );
    }
    if scene.layout == Some(Layout::Four) {
        return bad(
            field,
            "max_error/budget apply to one view, not layout four".into(),
        );
    }
    Ok(())
}
