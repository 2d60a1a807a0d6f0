//! A look-at pinhole camera in the y-up world frame.
//!
//! Camera frame: `forward = normalize(target − eye)`, `right = normalize(forward × ŷ)`,
//! `up = right × forward` (right-handed, so +x of the image is `right`, and a view along −z
//! has +x to the right as in OpenGL). A point `p` has camera coordinates
//! `(x, y, z) = ((p − eye)·right, (p − eye)·up, (p − eye)·forward)`, in front when `z > 0`.
//!
//! **Pixel convention.** With `t = tan(fov_y / 2)` and aspect `a = W / H`, the point projects
//! to `px = W (1 + x / (z a t)) / 2`, `py = H (1 − y / (z t)) / 2`: row 0 is the top of the
//! image, and pixel (i, j) is sampled at its centre `(i + ½, j + ½)`.

use gilo_core::{GiloError, Result};
use glam::Vec3;

/// A pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// The centre of projection.
    pub eye: [f32; 3],
    /// The point the camera looks at.
    pub target: [f32; 3],
    /// The vertical field of view in degrees, in `(0, 180)`.
    pub fov_y_deg: f32,
}

/// The default vertical field of view in degrees.
pub const DEFAULT_FOV_Y_DEG: f32 = 45.0;

impl Camera {
    /// A camera at `eye` looking at `target`; errors on non-finite input, `eye == target`, a
    /// view straight up or down (the frame's `right` is undefined), or a field of view outside
    /// `(0, 180)` degrees.
    pub fn look_at(eye: [f32; 3], target: [f32; 3], fov_y_deg: f32) -> Result<Camera> {
        let (e, t) = (Vec3::from(eye), Vec3::from(target));
        if !(e.is_finite() && t.is_finite()) {
            return Err(GiloError::InvalidArgument(format!("camera {eye:?} → {target:?} is not finite")));
        }
        let forward = (t - e).normalize_or_zero();
        if forward == Vec3::ZERO || forward.cross(Vec3::Y).length() < 1e-6 {
            return Err(GiloError::InvalidArgument(format!(
                "camera {eye:?} → {target:?}: the eye equals the target or looks straight along y"
            )));
        }
        if !(fov_y_deg > 0.0 && fov_y_deg < 180.0) {
            return Err(GiloError::InvalidArgument(format!("field of view {fov_y_deg}° is not in (0, 180)")));
        }
        Ok(Camera { eye, target, fov_y_deg })
    }

    /// A camera that frames the bounding box `(lo, hi)` in a `width × height` image: it looks
    /// at the box's centre from the direction `(1, 0.6, 1.6)` (front right, above), at the
    /// distance where the box's bounding sphere just fits the narrower field of view, with a
    /// [`DEFAULT_FOV_Y_DEG`] vertical field of view.
    pub fn framing(bounds: ([f32; 3], [f32; 3]), width: u32, height: u32) -> Result<Camera> {
        let (lo, hi) = (Vec3::from(bounds.0), Vec3::from(bounds.1));
        let centre = (lo + hi) / 2.0;
        let radius = ((hi - lo).length() / 2.0).max(f32::MIN_POSITIVE.sqrt());
        let half_y = (DEFAULT_FOV_Y_DEG / 2.0).to_radians();
        let half_x = (half_y.tan() * width as f32 / height.max(1) as f32).atan();
        let distance = radius / half_y.min(half_x).sin();
        let eye = centre + Vec3::new(1.0, 0.6, 1.6).normalize() * distance;
        Camera::look_at(eye.to_array(), centre.to_array(), DEFAULT_FOV_Y_DEG)
    }

    /// The unit `(right, up, forward)` frame.
    pub fn frame(&self) -> [Vec3; 3] {
        let forward = (Vec3::from(self.target) - Vec3::from(self.eye)).normalize();
        let right = forward.cross(Vec3::Y).normalize();
        [right, right.cross(forward), forward]
    }

    /// Camera coordinates `(x, y, z)` of a world point (`z` is the depth along `forward`).
    pub fn to_camera(&self, p: [f32; 3]) -> Vec3 {
        let d = Vec3::from(p) - Vec3::from(self.eye);
        let [r, u, f] = self.frame();
        Vec3::new(d.dot(r), d.dot(u), d.dot(f))
    }

    /// The pixel coordinates `(px, py)` of camera coordinates `c` (`c.z > 0`) in a
    /// `width × height` image, by the module's convention.
    pub fn project(&self, c: Vec3, width: u32, height: u32) -> [f32; 2] {
        let t = (self.fov_y_deg / 2.0).to_radians().tan();
        let aspect = width as f32 / height as f32;
        [width as f32 * (1.0 + c.x / (c.z * aspect * t)) / 2.0, height as f32 * (1.0 - c.y / (c.z * t)) / 2.0]
    }

    /// The unit world direction of the ray through the centre of pixel `(i, j)`.
    pub fn ray_direction(&self, i: u32, j: u32, width: u32, height: u32) -> [f32; 3] {
        self.ray_direction_at(i as f32 + 0.5, j as f32 + 0.5, width, height)
    }

    /// The unit world direction of the ray through the image point `(px, py)` in pixel units
    /// (pixel `(i, j)` covers `[i, i + 1) × [j, j + 1)`), for jittered samples.
    pub fn ray_direction_at(&self, px: f32, py: f32, width: u32, height: u32) -> [f32; 3] {
        let t = (self.fov_y_deg / 2.0).to_radians().tan();
        let aspect = width as f32 / height as f32;
        let x = (2.0 * px / width as f32 - 1.0) * aspect * t;
        let y = (1.0 - 2.0 * py / height as f32) * t;
        let [r, u, f] = self.frame();
        (x * r + y * u + f).normalize().to_array()
    }
}
