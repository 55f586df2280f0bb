//! The camera: look-at view and OpenGL-style perspective projection (right-handed, clip z in
//! [-w, w], window depth `z_ndc * 0.5 + 0.5`), with the auto-framing of `SCENE_SPEC.md`.
//!
//! Vertices are transformed *relative to the eye* (`clip = proj * rot * (p - eye)`), which is the
//! same matrix product as `proj * view * p` but keeps precision when the scene sits far from the
//! origin: `p - eye` is exact in f32 whenever the two are within a factor of two of each other.

use glam::{Mat4, Vec3};

use crate::error::{invalid, Result};
use crate::scene::Bounds;

/// A perspective camera.
///
/// ```
/// use tegula::glam::Vec3;
/// use tegula::Camera;
///
/// // Placed by hand: 2 units in front of the origin, looking at it.
/// let camera = Camera {
///     eye: Vec3::new(0.0, 0.0, 2.0),
///     target: Vec3::ZERO,
///     up: Vec3::Y,
///     fov_y_deg: 60.0,
///     near: 0.1,
///     far: 100.0,
/// };
/// camera.validate()?; // what Renderer::render checks first
/// assert!(Camera { near: 0.0, ..camera }.validate().is_err());
/// # Ok::<(), tegula::Error>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position, world space.
    pub eye: Vec3,
    /// Point looked at.
    pub target: Vec3,
    /// Up direction (need not be orthogonal to the view direction).
    pub up: Vec3,
    /// Vertical field of view in degrees, in (0, 180).
    pub fov_y_deg: f32,
    /// Near plane distance (> 0).
    pub near: f32,
    /// Far plane distance (> near).
    pub far: f32,
}

impl Camera {
    /// The framing of `SCENE_SPEC.md`: `eye = c + normalize(0, 0.35, 1) * r * 2.4`, looking at
    /// the bounds' centre `c`, fov 45°, near `r * 0.05`, far `r * 10`, where `r` is half the
    /// diagonal. `eye`/`target` override the computed ones; near and far stay tied to `r`.
    pub fn frame(bounds: &Bounds, eye: Option<Vec3>, target: Option<Vec3>) -> Result<Camera> {
        let c = bounds.center();
        let r = bounds.radius();
        if !(r.is_finite() && r > 0.0) {
            return Err(invalid!(
                "cannot frame the scene: its bounds {:?}..{:?} have radius {r}",
                bounds.min,
                bounds.max
            ));
        }
        let cam = Camera {
            eye: eye.unwrap_or(c + Vec3::new(0.0, 0.35, 1.0).normalize() * r * 2.4),
            target: target.unwrap_or(c),
            up: Vec3::Y,
            fov_y_deg: 45.0,
            near: r * 0.05,
            far: r * 10.0,
        };
        cam.validate()?;
        Ok(cam)
    }

    /// Checks for a usable camera: finite values, eye != target, up not along the view
    /// direction, 0 < fov < 180, 0 < near < far.
    pub fn validate(&self) -> Result<()> {
        let finite = self.eye.is_finite()
            && self.target.is_finite()
            && self.up.is_finite()
            && self.fov_y_deg.is_finite()
            && self.near.is_finite()
            && self.far.is_finite();
        if !finite {
            return Err(invalid!("camera has a non-finite value: {self:?}"));
        }
        let dir = self.target - self.eye;
        if dir.length_squared() <= f32::MIN_POSITIVE || dir.normalize_or_zero() == Vec3::ZERO {
            return Err(invalid!("camera eye and target coincide ({})", self.eye));
        }
        if dir.normalize().cross(self.up.normalize_or_zero()).length() < 1e-6 {
            return Err(invalid!(
                "camera up {} is parallel to the view direction",
                self.up
            ));
        }
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 180.0)
            || (self.fov_y_deg.to_radians() * 0.5).tan() <= 0.0
        {
            return Err(invalid!(
                "field of view {}° must lie in (0, 180)",
                self.fov_y_deg
            ));
        }
        if self.near.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(invalid!("near plane {} must be > 0", self.near));
        }
        if !(self.view().is_finite() && self.projection(1.0).is_finite()) {
            return Err(invalid!(
                "camera {self:?} gives a non-finite view or projection"
            ));
        }
        if self.far.partial_cmp(&self.near) != Some(std::cmp::Ordering::Greater)
            || (self.far - self.near) <= self.far * f32::EPSILON
        {
            return Err(invalid!(
                "far plane {} must be > near plane {}",
                self.far,
                self.near
            ));
        }
        Ok(())
    }

    /// The world-to-view matrix (`look_at_rh`).
    pub fn view(&self) -> Mat4 {
        Mat4::look_at_rh(self.eye, self.target, self.up)
    }

    /// The projection matrix (`perspective_rh_gl`) for an aspect ratio `width / height`.
    pub fn projection(&self, aspect: f32) -> Mat4 {
        Mat4::perspective_rh_gl(self.fov_y_deg.to_radians(), aspect, self.near, self.far)
    }

    /// `projection * rotation part of view`: applied to `p - eye` it gives clip coordinates.
    pub fn eye_relative_clip(&self, aspect: f32) -> Mat4 {
        let mut rot = self.view();
        rot.w_axis = glam::Vec4::W;
        self.projection(aspect) * rot
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good() -> Camera {
        Camera {
            eye: Vec3::new(0.0, 0.0, 5.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_y_deg: 45.0,
            near: 0.1,
            far: 100.0,
        }
    }

    #[test]
    fn degenerate_cameras_are_refused() {
        assert!(good().validate().is_ok());
        let cases: Vec<(&str, Camera)> = vec![
            (
                "fov 0",
                Camera {
                    fov_y_deg: 0.0,
                    ..good()
                },
            ),
            (
                "fov 180",
                Camera {
                    fov_y_deg: 180.0,
                    ..good()
                },
            ),
            (
                "fov 200",
                Camera {
                    fov_y_deg: 200.0,
                    ..good()
                },
            ),
            (
                "fov -10",
                Camera {
                    fov_y_deg: -10.0,
                    ..good()
                },
            ),
            (
                "fov tiny",
                Camera {
                    fov_y_deg: 1e-40,
                    ..good()
                },
            ),
            (
                "near 0",
                Camera {
                    near: 0.0,
                    ..good()
                },
            ),
            (
                "near < 0",
                Camera {
                    near: -1.0,
                    ..good()
                },
            ),
            (
                "near = far",
                Camera {
                    near: 100.0,
                    ..good()
                },
            ),
            (
                "near > far",
                Camera {
                    near: 200.0,
                    ..good()
                },
            ),
            (
                "eye = target",
                Camera {
                    target: good().eye,
                    ..good()
                },
            ),
            (
                "up along view",
                Camera {
                    up: Vec3::Z,
                    ..good()
                },
            ),
            (
                "up zero",
                Camera {
                    up: Vec3::ZERO,
                    ..good()
                },
            ),
            (
                "nan eye",
                Camera {
                    eye: Vec3::new(f32::NAN, 0.0, 0.0),
                    ..good()
                },
            ),
            (
                "inf far",
                Camera {
                    far: f32::INFINITY,
                    ..good()
                },
            ),
            (
                "overflowing view",
                Camera {
                    eye: Vec3::splat(3e38),
                    target: Vec3::splat(-3e38),
                    ..good()
                },
            ),
        ];
        for (what, c) in cases {
            assert!(
                matches!(c.validate(), Err(crate::Error::InvalidParameter(_))),
                "{what}: {:?}",
                c.validate()
            );
        }
    }

    #[test]
    fn framing_follows_the_spec() {
        let b = Bounds {
            min: Vec3::ZERO,
            max: Vec3::splat(2.0),
        };
        let c = Camera::frame(&b, None, None).unwrap();
        let r = 3f32.sqrt();
        assert!(
            (c.eye - (Vec3::ONE + Vec3::new(0.0, 0.35, 1.0).normalize() * r * 2.4)).length() < 1e-5
        );
        assert_eq!(c.target, Vec3::ONE);
        assert!((c.near - r * 0.05).abs() < 1e-6 && (c.far - r * 10.0).abs() < 1e-5);
        // A single point cannot be framed.
        let p = Bounds {
            min: Vec3::ONE,
            max: Vec3::ONE,
        };
        assert!(Camera::frame(&p, None, None).is_err());
    }
}
