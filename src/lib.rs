//! # tegula — a tile-based binning software rasterizer
//!
//! tegula renders triangle meshes on the CPU: vertices are transformed in parallel batches,
//! clipped in homogeneous space, snapped to fixed point and binned to screen tiles; rayon
//! workers then each own whole tiles, rasterize them with SIMD edge functions into a tile-local
//! depth and visibility buffer, fill an on-tile g-buffer with only the channels the scene needs,
//! shade it (deferred, with per-tile light culling) and resolve it into the caller's framebuffer.
//!
//! ```
//! use tegula::{Camera, Framebuffer, Renderer, RenderOptions, Scene};
//! use tegula::glam::Vec3;
//!
//! // One triangle facing the camera.
//! let scene = Scene::from_triangles(
//!     vec![Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)],
//!     vec![[0, 1, 2]],
//! )?;
//! let camera = Camera::frame(&scene.bounds.unwrap(), None, None)?;
//! let mut fb = Framebuffer::new(64, 48, true)?;
//! let mut renderer = Renderer::new(RenderOptions::default())?;
//! renderer.render(&scene, &camera, &mut fb)?;
//!
//! // The centre is covered and lit as SCENE_SPEC.md says: 0.8 * (0.15 + 0.85 * N·L).
//! let n_dot_l = Vec3::new(0.4, 1.0, 0.6).normalize().z;
//! let want = (255.0 * 0.8 * (0.15 + 0.85 * n_dot_l)).round() as u8;
//! assert_eq!(fb.pixel(32, 24), [want, want, want, 255]);
//! // A corner is background, at the far plane.
//! assert_eq!(fb.pixel(0, 0), [0, 0, 0, 255]);
//! assert_eq!(fb.depth.as_ref().unwrap()[0], 1.0);
//! # Ok::<(), tegula::Error>(())
//! ```
//!
//! ## Conventions
//! * World and view space are right-handed, y up; projection is OpenGL's (`perspective_rh_gl`,
//!   clip z in `[-w, w]`), window depth is `z_ndc / 2 + 1/2`, cleared to 1, test `LESS`.
//! * Window space has y **down**: row 0 of every buffer is the top of the image. Pixel centres
//!   sit at `+0.5`.
//! * Vertices snap to [`RenderOptions::subpixel_bits`] sub-pixel bits (8 by default); coverage
//!   follows the D3D/Vulkan top-left rule.
//! * Geometry is clipped against the near and far planes, and against a guard band of ±8192
//!   pixels around the target's centre in x and y (see [`limits`]).
//! * NaN/Inf vertices, out-of-range indices and zero-area triangles are dropped, never drawn and
//!   never a panic; they are counted in [`FrameStats`].
//!
//! ## The API
//! A [`Scene`] (built with [`SceneBuilder`] or loaded with [`load_obj`]) is drawn from a
//! [`Camera`] by a [`Renderer`] configured with [`RenderOptions`] into a [`Framebuffer`] or the
//! caller's own buffers ([`Target`]); every frame returns its [`FrameStats`]. [`Bvh`] and
//! [`Renderer::raytrace_into`] are the ray-cast reference the rasterizer is checked against,
//! [`compare`] and [`reference_error`] measure images. How the stages work and why is in
//! `docs/architecture.md`.

#![warn(missing_docs)]

/// The tests' pseudo-random numbers: xorshift64 from `seed` (not zero), the same sequence on
/// every run.
#[cfg(test)]
pub(crate) fn xorshift64(mut seed: u64) -> impl FnMut() -> u64 {
    move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    }
}

mod bins;
mod camera;
mod error;
mod front;
mod io;
pub mod limits;
mod options;
#[cfg(any(test, feature = "oracle"))]
#[doc(hidden)]
pub mod oracle;
mod reference;
mod renderer;
mod scene;
mod simd;
mod stats;
mod target;
mod tile;

pub use camera::Camera;
pub use error::{Error, Result};
pub use front::viewport::DepthFormat;
pub use glam;
pub use io::{load_mask, load_texture, save_mask};
pub use options::{auto_tile_size, RenderOptions, Shading};
pub use reference::compare::{compare, reference_error, Comparison, ReferenceError};
pub use reference::raycast::Bvh;
pub use renderer::Renderer;
pub use scene::obj::{load_obj, parse_obj, LoadOptions, Loaded};
pub use scene::texture::{Encoding, Filter, Texture};
pub use scene::{
    demo, face_normals, Bounds, DirectionalLight, Lights, Material, Normals, PointLight, Scene,
    SceneBuilder, TextureId,
};
pub use simd::Simd;
pub use stats::{FrameStats, FrontStats};
pub use target::{validate_size, Framebuffer, Target};

/// The README's examples, compiled and run as doctests.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
