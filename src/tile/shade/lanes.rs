//! The lighting arithmetic in eight lanes shared by the deferred and the fused shaders: loads of
//! eight pixels from a g-buffer plane and the directional-light term
//! `albedo · (ambient + Σ max(N·L, 0) · colour)`.

use glam::Vec3;

use crate::scene::Scene;
use crate::simd::F8;

/// The 8 values of `plane` from index `i` (zero past its end).
#[inline(always)]
pub(crate) fn group8<F: F8>(plane: &[f32], i: usize) -> F {
    F::new(
        plane
            .get(i..i + 8)
            .and_then(|v| v.try_into().ok())
            .unwrap_or([0.0; 8]),
    )
}

/// A vector in every lane, one `F` per component.
#[inline(always)]
pub(crate) fn splat3<F: F8>(v: Vec3) -> [F; 3] {
    [F::splat(v.x), F::splat(v.y), F::splat(v.z)]
}

/// The directional shader's colour of 8 pixels: ambient plus each directional light's
/// `max(0, n·l)` term, times the albedo (`albedo`, or the diffuse colour of each lane's
/// material, or of material 0 where the layout has no material ids), plus the materials'
/// emission where any material emits.
#[inline(always)]
pub(crate) fn lit<F: F8>(
    scene: &Scene,
    n: [F; 3],
    albedo: Option<[F; 3]>,
    materials: Option<[u16; 8]>,
    any_emissive: bool,
) -> [F; 3] {
    // Splatted per group rather than collected once: no allocation per tile, and a broadcast
    // costs next to nothing beside the group's arithmetic.
    let mut diffuse = splat3::<F>(scene.lights.ambient);
    for light in &scene.lights.directional {
        let (d, c) = (splat3::<F>(light.direction), splat3::<F>(light.color));
        // `0.max(x)` is `0 < x ? x : 0`: NaN gives 0, as `f32::max` does.
        let ndl = F::splat(0.0).max(n[0] * d[0] + n[1] * d[1] + n[2] * d[2]);
        for k in 0..3 {
            diffuse[k] = diffuse[k] + c[k] * ndl;
        }
    }
    let material = |m: usize| scene.materials.get(m);
    let mut albedo = match (albedo, materials) {
        (Some(a), _) => a,
        (None, Some(ids)) => {
            let d = ids.map(|m| material(m as usize).map_or(Vec3::ZERO, |m| m.diffuse));
            [
                F::new(d.map(|v| v.x)),
                F::new(d.map(|v| v.y)),
                F::new(d.map(|v| v.z)),
            ]
        }
        (None, None) => splat3::<F>(material(0).map_or(Vec3::ZERO, |m| m.diffuse)),
    };
    for k in 0..3 {
        albedo[k] = albedo[k] * diffuse[k];
    }
    if any_emissive {
        let ids = materials.unwrap_or([0; 8]);
        let em = ids.map(|m| material(m as usize).map_or(Vec3::ZERO, |m| m.emissive));
        for k in 0..3 {
            albedo[k] = F::new(em.map(|v| v[k])) + albedo[k];
        }
    }
    albedo
}
