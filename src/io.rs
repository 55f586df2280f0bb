//! Files: textures (PNG or JPEG, decoded to sRGB RGBA8), framebuffers read back for
//! comparison, and pixel masks. Every read is bounded ([`crate::limits::MAX_IMAGE_FILE_BYTES`])
//! and only of regular files, so a path to a device or a huge file is an error, not a hang.
//!
//! The image codecs are the `png` feature's (on by default). Without it every function here that
//! decodes or encodes an image, and [`Framebuffer::save_png`], returns [`Error::Image`] saying
//! so: the library then needs no image crate.

use std::path::Path;

use crate::error::{invalid, Error, Result};
use crate::scene::texture::Texture;
use crate::target::{validate_size, Framebuffer};

impl Framebuffer {
    /// Reads a render back: colour from a PNG, depth (optional) from raw little-endian f32.
    ///
    /// Without the `png` feature this returns [`Error::Image`] (the crate has no PNG decoder).
    pub fn load(png: impl AsRef<Path>, depth: Option<&Path>) -> Result<Framebuffer> {
        let png = png.as_ref();
        let (width, height, color) = decode_rgba8(png)?;
        validate_size(width, height)?;
        let depth = match depth {
            None => None,
            Some(p) => {
                let n = width as usize * height as usize;
                let b = read_regular_file(p, (n * 4) as u64).map_err(|e| Error::Io {
                    path: p.to_path_buf(),
                    source: e,
                })?;
                if b.len() != n * 4 {
                    return Err(invalid!(
                        "{}: {} bytes, {width}x{height} f32 needs {}",
                        p.display(),
                        b.len(),
                        n * 4
                    ));
                }
                Some(
                    b.chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                        .collect(),
                )
            }
        };
        Ok(Framebuffer {
            width,
            height,
            color,
            depth,
        })
    }
}

/// The error of every image read or write in a build without the `png` feature.
#[cfg(not(feature = "png"))]
pub(crate) fn without_png(path: &Path) -> Error {
    Error::Image {
        path: path.to_path_buf(),
        message: "tegula was built without the `png` feature: it cannot read or write PNG or JPEG \
                  files"
            .into(),
    }
}

/// Reads an image file (bounded, regular files only).
#[cfg(feature = "png")]
fn decode(path: &Path) -> Result<image::DynamicImage> {
    let bytes =
        read_regular_file(path, crate::limits::MAX_IMAGE_FILE_BYTES).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
    image::load_from_memory(&bytes).map_err(|e| Error::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// An image file as `(width, height, RGBA8 pixels)`.
#[cfg(feature = "png")]
fn decode_rgba8(path: &Path) -> Result<(u32, u32, Vec<[u8; 4]>)> {
    let img = decode(path)?.to_rgba8();
    let (w, h) = img.dimensions();
    Ok((w, h, img.pixels().map(|p| p.0).collect()))
}

#[cfg(not(feature = "png"))]
fn decode_rgba8(path: &Path) -> Result<(u32, u32, Vec<[u8; 4]>)> {
    Err(without_png(path))
}

/// Writes a pixel mask as an 8-bit gray PNG (255 = set).
///
/// Without the `png` feature this returns [`Error::Image`] and writes nothing.
pub fn save_mask(path: impl AsRef<Path>, width: u32, height: u32, mask: &[bool]) -> Result<()> {
    let path = path.as_ref();
    #[cfg(feature = "png")]
    {
        let g: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
        image::save_buffer(path, &g, width, height, image::ColorType::L8).map_err(|e| {
            Error::Image {
                path: path.to_path_buf(),
                message: e.to_string(),
            }
        })
    }
    #[cfg(not(feature = "png"))]
    {
        let _ = (width, height, mask);
        Err(without_png(path))
    }
}

/// Reads a mask written by [`save_mask`] (any pixel above 127 is set).
///
/// Without the `png` feature this returns [`Error::Image`].
pub fn load_mask(path: impl AsRef<Path>) -> Result<(u32, u32, Vec<bool>)> {
    let path = path.as_ref();
    #[cfg(feature = "png")]
    {
        let img = decode(path)?.to_luma8();
        let (w, h) = img.dimensions();
        Ok((w, h, img.pixels().map(|p| p.0[0] > 127).collect()))
    }
    #[cfg(not(feature = "png"))]
    Err(without_png(path))
}

/// Reads a file that must be a regular file of at most `max` bytes: a name in a hostile OBJ or
/// MTL may point at `/dev/zero`, a FIFO or a huge file, and must not hang or exhaust memory.
pub fn read_regular_file(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    use std::io::{Error as IoError, ErrorKind, Read};
    let f = std::fs::File::open(path)?;
    let meta = f.metadata()?;
    if !meta.is_file() {
        return Err(IoError::new(ErrorKind::InvalidInput, "not a regular file"));
    }
    if meta.len() > max {
        return Err(IoError::new(
            ErrorKind::InvalidInput,
            format!("{} bytes exceed the limit of {max}", meta.len()),
        ));
    }
    let mut buf = Vec::with_capacity(meta.len() as usize);
    f.take(max + 1).read_to_end(&mut buf)?;
    if buf.len() as u64 > max {
        return Err(IoError::new(
            ErrorKind::InvalidInput,
            "file grew past the limit",
        ));
    }
    Ok(buf)
}

/// Decodes an image file (PNG or JPEG) into a texture, refusing images beyond
/// [`crate::limits::MAX_TEXTURE_DIM`].
///
/// Without the `png` feature this returns [`Error::Image`] for every file. The OBJ loader
/// ([`crate::load_obj`]) treats that like any texture that cannot be read: one warning per
/// texture file in [`crate::Loaded::warnings`], and the materials that name it are drawn
/// without it (untextured, or not cut out for an alpha map).
pub fn load_texture(path: &Path) -> Result<Texture> {
    #[cfg(feature = "png")]
    {
        use crate::limits;
        let img_err = |m: String| Error::Image {
            path: path.to_path_buf(),
            message: m,
        };
        let bytes =
            read_regular_file(path, limits::MAX_IMAGE_FILE_BYTES).map_err(|e| Error::Io {
                path: path.to_path_buf(),
                source: e,
            })?;
        let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| Error::Io {
                path: path.to_path_buf(),
                source: e,
            })?;
        let mut lim = image::Limits::default();
        lim.max_image_width = Some(limits::MAX_TEXTURE_DIM);
        lim.max_image_height = Some(limits::MAX_TEXTURE_DIM);
        lim.max_alloc = Some(1 << 30);
        reader.limits(lim);
        let img = reader
            .decode()
            .map_err(|e| img_err(e.to_string()))?
            .to_rgba8();
        let (w, h) = img.dimensions();
        let texels: Vec<[u8; 4]> = img.pixels().map(|p| p.0).collect();
        Texture::new(w, h, texels, &path.display().to_string())
    }
    #[cfg(not(feature = "png"))]
    Err(without_png(path))
}
