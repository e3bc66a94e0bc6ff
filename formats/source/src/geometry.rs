//! The index → world matrix of a volume (`direction · diag(spacing)`) and the one test of
//! whether it can be used: readers, `convert` (for every pyramid level), `verify` and the
//! renderer all ask [`check`], so a volume one of them accepts the others accept too.

/// `direction · diag(spacing)` (row-major): index offset → world offset.
pub fn index_to_world(direction: &[f64; 9], spacing: [f64; 3]) -> [f64; 9] {
    let mut m = *direction;
    for r in 0..3 {
        for c in 0..3 {
            m[r * 3 + c] *= spacing[c];
        }
    }
    m
}

/// Inverse of a row-major 3×3 matrix, `None` when it is (nearly) singular or not finite:
/// `|det| ≤ 1e-12 · max|mᵢⱼ|³`.
pub fn invert(m: &[f64; 9]) -> Option<[f64; 9]> {
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let c00 = m[4] * m[8] - m[5] * m[7];
    let c01 = m[5] * m[6] - m[3] * m[8];
    let c02 = m[3] * m[7] - m[4] * m[6];
    let det = m[0] * c00 + m[1] * c01 + m[2] * c02;
    let scale = m.iter().fold(0.0f64, |a, &x| a.max(x.abs()));
    if !det.is_finite() || scale == 0.0 || det.abs() <= 1e-12 * scale.powi(3) {
        return None;
    }
    let inv_det = 1.0 / det;
    let inv = [
        c00 * inv_det,
        (m[2] * m[7] - m[1] * m[8]) * inv_det,
        (m[1] * m[5] - m[2] * m[4]) * inv_det,
        c01 * inv_det,
        (m[0] * m[8] - m[2] * m[6]) * inv_det,
        (m[2] * m[3] - m[0] * m[5]) * inv_det,
        c02 * inv_det,
        (m[1] * m[6] - m[0] * m[7]) * inv_det,
        (m[0] * m[4] - m[1] * m[3]) * inv_det,
    ];
    inv.iter().all(|v| v.is_finite()).then_some(inv)
}

/// Why `direction · diag(spacing)` cannot map indices to world positions and back, or `Ok`:
/// every spacing finite and positive, every direction entry finite, and the product invertible
/// with a finite inverse (no zero, collinear or coplanar axes; no spacing whose product
/// overflows or underflows).
pub fn check(direction: &[f64; 9], spacing: [f64; 3]) -> Result<(), String> {
    if let Some((i, s)) = spacing
        .iter()
        .enumerate()
        .find(|(_, s)| !(s.is_finite() && **s > 0.0))
    {
        return Err(format!(
            "spacing along axis {i} is {s}; it must be finite and positive"
        ));
    }
    if direction.iter().any(|v| !v.is_finite()) {
        return Err(format!("direction {direction:?} is not finite"));
    }
    if invert(&index_to_world(direction, spacing)).is_none() {
        return Err(format!(
            "direction × spacing is singular or not finite (zero, collinear or coplanar axes, or \
             a spacing too large or too small): direction {direction:?}, spacing {spacing:?}"
        ));
    }
    Ok(())
}
