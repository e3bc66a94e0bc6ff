//! Blinn-Phong shading with directional lights: the parameters of a frame and their per-ray
//! constants (light and half vectors depend only on the ray direction).

use super::geometry::{add, dot, normalize, scale, V3};

/// A directional light: unit vector *towards* the light (None = headlight) and colour.
#[derive(Debug, Clone)]
pub struct Light {
    /// Towards the light; `None` for a headlight.
    pub to_light: Option<V3>,
    /// Linear RGB.
    pub color: V3,
}

/// Blinn-Phong parameters and lights.
#[derive(Debug, Clone)]
pub struct Shading {
    /// Ambient.
    pub ka: f64,
    /// Diffuse.
    pub kd: f64,
    /// Specular.
    pub ks: f64,
    /// Exponent.
    pub shininess: f64,
    /// Lights.
    pub lights: Vec<Light>,
}

impl Shading {
    /// Shades `base` with the (unnormalised) world gradient `g`, two-sided, for a ray travelling
    /// along `view`. A zero (or non-finite) gradient returns `base` unshaded — never NaN.
    pub fn shade(&self, base: V3, g: V3, view: V3) -> V3 {
        self.for_ray(view).shade(base, g)
    }

    /// The per-ray constants of [`Shading::shade`] for a ray travelling along `view` (light and
    /// half vectors depend only on the ray direction).
    pub fn for_ray(&self, view: V3) -> RayShading<'_> {
        let v = scale(view, -1.0);
        let lights = self
            .lights
            .iter()
            .map(|l| {
                let ld = l.to_light.unwrap_or(v);
                (ld, normalize(add(ld, v)), l.color)
            })
            .collect();
        let n = self.shininess;
        RayShading {
            s: self,
            v,
            lights,
            int_shininess: (n.fract() == 0.0 && (0.0..=4096.0).contains(&n)).then_some(n as i32),
        }
    }
}

/// `x^e` for `e ≥ 0` by square-and-multiply, inline (the same multiplications in the same order
/// as `f64::powi`'s runtime routine, without the call).
#[inline(always)]
fn powi_inline(mut x: f64, mut e: i32) -> f64 {
    let mut r = 1.0;
    loop {
        if e & 1 != 0 {
            r *= x;
        }
        e /= 2;
        if e == 0 {
            break;
        }
        x *= x;
    }
    r
}

/// [`Shading`] prepared for one ray direction.
pub struct RayShading<'a> {
    s: &'a Shading,
    /// Towards the eye.
    pub(crate) v: V3,
    /// Per light: towards the light, half vector (None when degenerate), colour.
    pub(crate) lights: Vec<(V3, Option<V3>, V3)>,
    /// The exponent when it is a small whole number (repeated multiplication instead of powf).
    pub(crate) int_shininess: Option<i32>,
}

impl RayShading<'_> {
    /// The shading coefficients.
    pub(crate) fn params(&self) -> &Shading {
        self.s
    }

    /// Two-sided Blinn-Phong of `base` with world gradient `g` (zero/non-finite → `base`).
    #[inline]
    pub fn shade(&self, base: V3, g: V3) -> V3 {
        let Some(mut n) = normalize(g) else {
            return base;
        };
        let v = self.v;
        if dot(n, v) < 0.0 {
            n = scale(n, -1.0);
        }
        let sh = self.s;
        let mut c = scale(base, sh.ka);
        for &(ld, h, color) in &self.lights {
            let diff = dot(n, ld).max(0.0);
            let spec = match h {
                Some(h) if diff > 0.0 => {
                    let x = dot(n, h).max(0.0);
                    match self.int_shininess {
                        Some(e) => powi_inline(x, e),
                        None => x.powf(sh.shininess),
                    }
                }
                _ => 0.0,
            };
            for k in 0..3 {
                c[k] += color[k] * (sh.kd * diff * base[k] + sh.ks * spec);
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inline integer power equals `f64::powi` to the bit.
    #[test]
    fn powi_inline_equals_powi() {
        for &x in &[0.0, 1e-300, 0.1, 0.5, 0.73, 0.999999, 1.0, 1.3] {
            for e in [0, 1, 2, 3, 5, 8, 17, 32, 100, 4096] {
                assert_eq!(powi_inline(x, e).to_bits(), x.powi(e).to_bits(), "{x}^{e}");
            }
        }
    }
}
