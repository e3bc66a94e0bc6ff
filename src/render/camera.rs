//! Cameras: pinhole perspective and orthographic, built from the scene's orbit or look-at.

use super::geometry::{add, cross, dot, length, normalize, scale, sub, V3};
use super::scene::Projection;

/// A camera producing world-space rays for continuous pixel coordinates.
#[derive(Debug, Clone)]
pub struct Camera {
    /// Eye position (for orthographic: the centre of the image plane).
    pub eye: V3,
    /// Unit view direction.
    pub forward: V3,
    /// Unit image-right direction.
    pub right: V3,
    /// Unit image-up direction.
    pub up: V3,
    /// Projection.
    pub projection: Projection,
    /// tan(fov/2) (perspective).
    pub tan_half: f64,
    /// Half the view height in world units (orthographic).
    pub half_height: f64,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Distance from the eye to the point looked at.
    pub focus_distance: f64,
}

impl Camera {
    /// Builds a camera looking from `eye` at `target` with approximate `up`.
    #[allow(clippy::too_many_arguments)]
    pub fn look_at(
        eye: V3,
        target: V3,
        up: V3,
        projection: Projection,
        fov_deg: f64,
        ortho_height: f64,
        width: u32,
        height: u32,
    ) -> Result<Camera, String> {
        let view = sub(target, eye);
        if !length(view).is_finite() {
            return Err(format!(
                "camera eye {eye:?} is too far from its look-at point {target:?}: their distance \
                 is not a finite number"
            ));
        }
        let fwd = normalize(view).ok_or("camera eye equals its look-at point")?;
        let right = normalize(cross(fwd, up))
            .or_else(|| normalize(cross(fwd, [0.0, 1.0, 0.0])))
            .or_else(|| normalize(cross(fwd, [1.0, 0.0, 0.0])))
            .ok_or("camera up vector is parallel to the view direction")?;
        let up2 = cross(right, fwd);
        if !(fov_deg > 0.0 && fov_deg < 179.0) {
            return Err(format!("fov {fov_deg} must be in (0, 179) degrees"));
        }
        Ok(Camera {
            eye,
            forward: fwd,
            right,
            up: up2,
            projection,
            tan_half: (fov_deg.to_radians() * 0.5).tan(),
            half_height: 0.5 * ortho_height,
            width,
            height,
            focus_distance: length(sub(target, eye)),
        })
    }

    /// Ray (origin, unit direction) through continuous pixel position (x right, y down).
    pub fn ray(&self, px: f64, py: f64) -> (V3, V3) {
        let aspect = self.width as f64 / self.height as f64;
        let sx = (2.0 * px / self.width as f64 - 1.0) * aspect;
        let sy = 1.0 - 2.0 * py / self.height as f64;
        match self.projection {
            Projection::Perspective => {
                let d = add(
                    self.forward,
                    add(
                        scale(self.right, sx * self.tan_half),
                        scale(self.up, sy * self.tan_half),
                    ),
                );
                let d = normalize(d).unwrap_or(self.forward);
                (self.eye, d)
            }
            Projection::Orthographic => {
                let o = add(
                    self.eye,
                    add(
                        scale(self.right, sx * self.half_height),
                        scale(self.up, sy * self.half_height),
                    ),
                );
                (o, self.forward)
            }
        }
    }

    /// World size of one pixel at distance `d` from the eye.
    pub fn pixel_footprint(&self, d: f64) -> f64 {
        match self.projection {
            Projection::Perspective => 2.0 * d * self.tan_half / self.height as f64,
            Projection::Orthographic => 2.0 * self.half_height / self.height as f64,
        }
    }

    /// Pixel-space bounding box `[x0, y0, x1, y1]` (continuous pixel coordinates, x right, y
    /// down, as [`Camera::ray`] takes them) of the part in front of the eye of the box with
    /// `corners` (in [`LevelGeom::box_corners`](super::geometry::LevelGeom::box_corners) order:
    /// bit a of the index picks the high end on axis a). Every ray that meets the box starts at
    /// a pixel inside it. Where the box reaches through the eye plane of a perspective camera,
    /// its projection is unbounded on the sides where it crosses: those bounds are infinite.
    /// `None` when the box lies wholly behind the eye.
    pub fn screen_box(&self, corners: &[V3; 8]) -> Option<[f64; 4]> {
        let aspect = self.width as f64 / self.height as f64;
        let (w, h) = (self.width as f64, self.height as f64);
        let inf = f64::INFINITY;
        let mut b = [inf, inf, -inf, -inf];
        let cam: Vec<V3> = corners
            .iter()
            .map(|&p| {
                let q = sub(p, self.eye);
                [dot(q, self.right), dot(q, self.up), dot(q, self.forward)]
            })
            .collect();
        let to_px = |sx: f64, sy: f64| ((sx / aspect + 1.0) * 0.5 * w, (1.0 - sy) * 0.5 * h);
        let grow = |px: f64, py: f64, b: &mut [f64; 4]| {
            *b = [b[0].min(px), b[1].min(py), b[2].max(px), b[3].max(py)];
        };
        if self.projection == Projection::Orthographic {
            for &[x, y, _] in &cam {
                let (px, py) = to_px(x / self.half_height, y / self.half_height);
                grow(px, py, &mut b);
            }
            return Some(b);
        }
        let mut any_front = false;
        for &[x, y, z] in &cam {
            if z > 0.0 {
                any_front = true;
                let (px, py) = to_px(x / (z * self.tan_half), y / (z * self.tan_half));
                grow(px, py, &mut b);
            }
        }
        if !any_front {
            return None;
        }
        // Edges that cross the eye plane: points just in front of it project towards infinity
        // in the direction of their (x, y); screen y grows downwards.
        for c in 0..8usize {
            for a in 0..3 {
                let d = c | (1 << a);
                if d == c {
                    continue;
                }
                let (p, q) = (cam[c], cam[d]);
                if (p[2] > 0.0) == (q[2] > 0.0) {
                    continue;
                }
                let t = p[2] / (p[2] - q[2]);
                let x = p[0] + t * (q[0] - p[0]);
                let y = p[1] + t * (q[1] - p[1]);
                if x >= 0.0 {
                    b[2] = inf;
                }
                if x <= 0.0 {
                    b[0] = -inf;
                }
                if y >= 0.0 {
                    b[1] = -inf;
                }
                if y <= 0.0 {
                    b[3] = inf;
                }
            }
        }
        Some(b)
    }

    /// True when every point in `pts` lies outside one and the same frustum side plane.
    pub fn all_outside(&self, pts: &[V3]) -> bool {
        let aspect = self.width as f64 / self.height as f64;
        let mut out = [true; 5];
        for &p in pts {
            let q = sub(p, self.eye);
            let x = dot(q, self.right);
            let y = dot(q, self.up);
            let z = dot(q, self.forward);
            let (hx, hy) = match self.projection {
                Projection::Perspective => (z * self.tan_half * aspect, z * self.tan_half),
                Projection::Orthographic => (self.half_height * aspect, self.half_height),
            };
            let tests = [
                x <= hx,
                x >= -hx,
                y <= hy,
                y >= -hy,
                self.projection == Projection::Orthographic || z >= 0.0,
            ];
            for (o, t) in out.iter_mut().zip(tests) {
                if t {
                    *o = false;
                }
            }
        }
        out.iter().any(|&o| o)
    }
}
