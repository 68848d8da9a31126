use glam::Vec3;

use crate::Ray;

/// Why a camera could not be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error("camera target equals the eye position {0:?}")]
    TargetIsEye(Vec3),
    #[error("camera up vector {0:?} is zero or parallel to the view direction")]
    BadUp(Vec3),
    #[error("vertical field of view {0} degrees is outside (0, 180)")]
    BadFov(f32),
    #[error("camera has a non-finite coordinate")]
    NotFinite,
    #[error("image size {0}x{1} has a zero side")]
    ZeroImage(u32, u32),
}

/// A pinhole camera. The aspect ratio comes from the image size, so the
/// vertical field of view is kept and the horizontal one follows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    tan_half_fov: f32,
    width: u32,
    height: u32,
}

impl Camera {
    pub fn look_at(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        vfov_deg: f32,
        width: u32,
        height: u32,
    ) -> Result<Self, CameraError> {
        if !(eye.is_finite() && target.is_finite() && up.is_finite()) {
            return Err(CameraError::NotFinite);
        }
        if width == 0 || height == 0 {
            return Err(CameraError::ZeroImage(width, height));
        }
        if !(vfov_deg > 0.0 && vfov_deg < 180.0) {
            return Err(CameraError::BadFov(vfov_deg));
        }
        if target == eye {
            return Err(CameraError::TargetIsEye(eye));
        }
        let forward = direction(target - eye, || target * 0.5 - eye * 0.5);
        // An up vector of ordinary size as given (so rays stay bit for bit
        // what they were); a huge or tiny one scaled to its largest
        // component, so that neither its cross product nor the test below
        // overflows or underflows.
        let scaled = if (1e-12..=1e12).contains(&up.length_squared()) {
            up
        } else {
            up / up.abs().max_element()
        };
        let right = forward.cross(scaled);
        // False for NaN too (a zero up vector scales to NaN).
        let across = right.length_squared() >= 1e-12 * scaled.length_squared();
        if !across {
            return Err(CameraError::BadUp(up));
        }
        let right = right.normalize();
        Ok(Camera {
            eye,
            forward,
            right,
            up: right.cross(forward),
            tan_half_fov: (0.5 * vfov_deg.to_radians()).tan(),
            width,
            height,
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn forward(&self) -> Vec3 {
        self.forward
    }

    /// The orthonormal frame `(right, up, forward)` the rays are built in.
    pub fn frame(&self) -> (Vec3, Vec3, Vec3) {
        (self.right, self.up, self.forward)
    }

    /// The angle between the rays through neighbouring pixel centres at
    /// the image's centre, in radians: how fast a pixel's cone widens
    /// with distance (texture filtering reads it).
    pub fn pixel_angle(&self) -> f32 {
        2.0 * self.tan_half_fov / self.height as f32
    }

    /// The slopes `(sx, sy)` of the ray through image position `(x, y)`:
    /// its direction is `forward + sx * right + sy * up`, normalised. `sx`
    /// grows with `x` and `sy` falls with `y`, both linearly.
    pub fn slopes(&self, x: f32, y: f32) -> (f32, f32) {
        let aspect = self.width as f32 / self.height as f32;
        let sx = (2.0 * x / self.width as f32 - 1.0) * self.tan_half_fov * aspect;
        let sy = (1.0 - 2.0 * y / self.height as f32) * self.tan_half_fov;
        (sx, sy)
    }

    /// The primary ray through image position `(x, y)` in pixels, with
    /// `(0, 0)` the top-left corner of the image and `(0.5, 0.5)` the centre
    /// of the first pixel. The direction is normalised.
    pub fn ray(&self, x: f32, y: f32) -> Ray {
        let (sx, sy) = self.slopes(x, y);
        let dir = (self.forward + sx * self.right + sy * self.up).normalize();
        Ray::new(self.eye, dir)
    }
}

/// Nonzero `v` normalised. Where its squared length overflows or
/// underflows f32 (finite points very far apart or very close), it is
/// scaled to its largest component first; where `v` itself overflowed,
/// `halved()` gives the same direction at half the size. A direction of
/// ordinary size takes the plain path, so its rays do not change by a bit.
fn direction(v: Vec3, halved: impl FnOnce() -> Vec3) -> Vec3 {
    let l2 = v.length_squared();
    if v.is_finite() && l2.is_finite() && l2 >= f32::MIN_POSITIVE {
        return v.normalize();
    }
    let h = if v.is_finite() { v } else { halved() };
    (h / h.abs().max_element()).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_ray_looks_at_target_and_corners_span_the_fov() {
        let cam = Camera::look_at(Vec3::ZERO, -Vec3::Z, Vec3::Y, 90.0, 200, 100).expect("camera");
        let c = cam.ray(100.0, 50.0);
        assert!((c.dir - -Vec3::Z).length() < 1e-6);
        let top = cam.ray(100.0, 0.0);
        // 45 degrees up at the top edge for a 90 degree vertical fov.
        assert!((top.dir.y - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-5);
        // At the left edge, x = -aspect * tan(45 degrees) = -2 at depth 1.
        let left = cam.ray(0.0, 50.0).dir.normalize();
        let want = Vec3::new(-2.0, 0.0, -1.0).normalize();
        assert!((left - want).length() < 1e-5, "{left:?}");
    }

    #[test]
    fn bad_cameras_are_errors() {
        assert_eq!(
            Camera::look_at(Vec3::ONE, Vec3::ONE, Vec3::Y, 45.0, 1, 1),
            Err(CameraError::TargetIsEye(Vec3::ONE))
        );
        assert!(matches!(
            Camera::look_at(Vec3::ZERO, Vec3::Y, Vec3::Y, 45.0, 1, 1),
            Err(CameraError::BadUp(_))
        ));
        assert!(Camera::look_at(Vec3::ZERO, Vec3::X, Vec3::Y, 0.0, 1, 1).is_err());
        assert!(Camera::look_at(Vec3::ZERO, Vec3::X, Vec3::Y, 45.0, 0, 1).is_err());
        assert_eq!(
            Camera::look_at(Vec3::ZERO, Vec3::X, Vec3::ZERO, 45.0, 1, 1),
            Err(CameraError::BadUp(Vec3::ZERO))
        );
    }

    /// Finite but extreme positions and up vectors give the camera the
    /// plain ones give, not NaN rays (which render as background).
    #[test]
    fn extreme_finite_cameras_look_where_they_point() {
        let plain = Camera::look_at(Vec3::ZERO, Vec3::X, Vec3::Y, 45.0, 4, 4).expect("plain");
        for (eye, target, up) in [
            (Vec3::splat(-3e38), Vec3::new(3e38, -3e38, -3e38), Vec3::Y),
            (Vec3::ZERO, Vec3::new(1e-30, 0.0, 0.0), Vec3::Y),
            (Vec3::ZERO, Vec3::X, Vec3::new(0.0, 3e38, 0.0)),
            (Vec3::ZERO, Vec3::X, Vec3::new(0.0, 1e-30, 0.0)),
        ] {
            let cam = Camera::look_at(eye, target, up, 45.0, 4, 4).expect("camera");
            let (r, u, f) = cam.frame();
            let (pr, pu, pf) = plain.frame();
            for (a, b) in [(r, pr), (u, pu), (f, pf)] {
                assert!((a - b).length() < 1e-6, "{eye} {target} {up}: {a} vs {b}");
            }
            assert!(cam.ray(1.5, 2.5).dir.is_finite());
        }
    }
}
