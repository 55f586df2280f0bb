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
    /// Writes the colour as an RGB8 PNG (alpha dropped).
    ///
    /// Without the `png` feature this returns [`Error::Image`] and writes nothing.
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        #[cfg(not(feature = "png"))]
        return Err(without_png(path));
        #[cfg(feature = "png")]
        {
            let rgb: Vec<u8> = self.color.iter().flat_map(|p| [p[0], p[1], p[2]]).collect();
            codec::encode(path, self.width, self.height, png::ColorType::Rgb, &rgb)
        }
    }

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
fn without_png(path: &Path) -> Error {
    Error::Image {
        path: path.to_path_buf(),
        message: "tegula was built without the `png` feature: it cannot read or write PNG or JPEG \
                  files"
            .into(),
    }
}

/// An image file as `(width, height, RGBA8 pixels)`, of any size [`validate_size`] allows.
#[cfg(feature = "png")]
fn decode_rgba8(path: &Path) -> Result<(u32, u32, Vec<[u8; 4]>)> {
    codec::decode(path, crate::limits::MAX_TARGET_DIM)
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
        codec::encode(path, width, height, png::ColorType::Grayscale, &g)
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
        let (w, h, px) = codec::decode(path, crate::limits::MAX_TARGET_DIM)?;
        Ok((w, h, px.iter().map(|&p| codec::luma(p) > 127).collect()))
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
        let (w, h, texels) = codec::decode(path, crate::limits::MAX_TEXTURE_DIM)?;
        Texture::new(w, h, texels, &path.display().to_string())
    }
    #[cfg(not(feature = "png"))]
    Err(without_png(path))
}

/// The PNG and JPEG codecs (the `png` and `zune-jpeg` crates), decoding to RGBA8 as the `image`
/// crate's `to_rgba8` does: palettes and bit depths below 8 expanded, 16-bit channels rounded
/// to `(v + 128) / 257`, grey replicated into red, green and blue, alpha 255 where the file has
/// none.
#[cfg(feature = "png")]
mod codec {
    use std::path::Path;

    use crate::error::{Error, Result};
    use crate::io::read_regular_file;

    /// The most a decoder may allocate, whatever the file claims.
    const MAX_ALLOC: usize = 1 << 30;

    fn image_error(path: &Path, message: impl ToString) -> Error {
        Error::Image {
            path: path.to_path_buf(),
            message: message.to_string(),
        }
    }

    /// Reads a PNG or JPEG file (told apart by its first bytes) of at most `max_dim` pixels a
    /// side as `(width, height, RGBA8 pixels)`.
    pub(super) fn decode(path: &Path, max_dim: u32) -> Result<(u32, u32, Vec<[u8; 4]>)> {
        let bytes = read_regular_file(path, crate::limits::MAX_IMAGE_FILE_BYTES).map_err(|e| {
            Error::Io {
                path: path.to_path_buf(),
                source: e,
            }
        })?;
        if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
            decode_png(&bytes, max_dim).map_err(|m| image_error(path, m))
        } else if bytes.starts_with(&[0xff, 0xd8, 0xff]) {
            decode_jpeg(&bytes, max_dim).map_err(|m| image_error(path, m))
        } else {
            Err(image_error(path, "not a PNG or JPEG file"))
        }
    }

    /// `(width, height, RGBA8 pixels)`, or why not.
    type Decoded = std::result::Result<(u32, u32, Vec<[u8; 4]>), String>;

    fn too_large(w: u32, h: u32, max_dim: u32) -> Option<String> {
        (w > max_dim || h > max_dim).then(|| format!("{w}x{h} exceeds {max_dim} pixels a side"))
    }

    fn decode_png(bytes: &[u8], max_dim: u32) -> Decoded {
        use png::{BitDepth, ColorType};
        let limits = png::Limits { bytes: MAX_ALLOC };
        let mut dec = png::Decoder::new_with_limits(std::io::Cursor::new(bytes), limits);
        dec.set_transformations(png::Transformations::EXPAND);
        let mut reader = dec.read_info().map_err(|e| e.to_string())?;
        let (w, h) = (reader.info().width, reader.info().height);
        if let Some(m) = too_large(w, h, max_dim) {
            return Err(m);
        }
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| format!("{w}x{h} is too large to decode"))?;
        let mut buf = vec![0; size];
        let info = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
        buf.truncate(info.buffer_size());
        let channels = match info.color_type {
            ColorType::Grayscale => 1,
            ColorType::GrayscaleAlpha => 2,
            ColorType::Rgb => 3,
            ColorType::Rgba => 4,
            // EXPAND turns palettes into RGB or RGBA.
            ColorType::Indexed => return Err("a palette the decoder did not expand".into()),
        };
        let samples: Vec<u8> = match info.bit_depth {
            BitDepth::Eight => buf,
            // Big-endian 16-bit samples to 8 bits, rounded: round(v * 255 / 65535).
            BitDepth::Sixteen => buf
                .chunks_exact(2)
                .map(|c| ((u32::from(u16::from_be_bytes([c[0], c[1]])) + 128) / 257) as u8)
                .collect(),
            d => return Err(format!("{d:?}-bit samples the decoder did not expand")),
        };
        Ok((w, h, to_rgba(&samples, channels)))
    }

    fn decode_jpeg(bytes: &[u8], max_dim: u32) -> Decoded {
        use zune_core::bytestream::ZCursor;
        use zune_core::colorspace::ColorSpace;
        use zune_core::options::DecoderOptions;
        // The size is checked below, as for a PNG, rather than by the decoder's own limits.
        let options = DecoderOptions::default()
            .set_strict_mode(false)
            .set_max_width(usize::MAX)
            .set_max_height(usize::MAX);
        let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options);
        dec.decode_headers().map_err(|e| e.to_string())?;
        let (w, h) = dec.dimensions().ok_or("no dimensions in the headers")?;
        let (w, h) = (w as u32, h as u32);
        if let Some(m) = too_large(w, h, max_dim) {
            return Err(m);
        }
        // Grey stays grey (and is replicated below), everything else becomes RGB.
        let (out, channels) = match dec.input_colorspace() {
            Some(ColorSpace::Luma) => (ColorSpace::Luma, 1),
            Some(ColorSpace::LumaA) => (ColorSpace::LumaA, 2),
            Some(ColorSpace::RGBA) => (ColorSpace::RGBA, 4),
            _ => (ColorSpace::RGB, 3),
        };
        dec.set_options(options.jpeg_set_out_colorspace(out));
        let samples = dec.decode().map_err(|e| e.to_string())?;
        if samples.len() != (w * h) as usize * channels {
            return Err(format!("{} bytes decoded for {w}x{h}", samples.len()));
        }
        Ok((w, h, to_rgba(&samples, channels)))
    }

    /// Pixels of `channels` 8-bit samples (grey, grey + alpha, RGB or RGBA) as RGBA8.
    fn to_rgba(samples: &[u8], channels: usize) -> Vec<[u8; 4]> {
        samples
            .chunks_exact(channels)
            .map(|s| match *s {
                [g] => [g, g, g, 255],
                [g, a] => [g, g, g, a],
                [r, g, b] => [r, g, b, 255],
                [r, g, b, a] => [r, g, b, a],
                _ => unreachable!("1 to 4 channels"),
            })
            .collect()
    }

    /// Rec. 709 luma of a pixel's colour, rounded: `0.2126 r + 0.7152 g + 0.0722 b` (exact for
    /// grey, where it is the grey level).
    pub(super) fn luma(p: [u8; 4]) -> u8 {
        let y = 2126 * u32::from(p[0]) + 7152 * u32::from(p[1]) + 722 * u32::from(p[2]);
        ((y + 5000) / 10000) as u8
    }

    /// Writes 8-bit samples of `color` as a PNG: fast deflate and adaptive filtering per row.
    pub(super) fn encode(
        path: &Path,
        width: u32,
        height: u32,
        color: png::ColorType,
        samples: &[u8],
    ) -> Result<()> {
        let io = |e: std::io::Error| Error::Io {
            path: path.to_path_buf(),
            source: e,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
        enc.set_color(color);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        enc.set_filter(png::Filter::Adaptive);
        let mut w = enc.write_header().map_err(|e| image_error(path, e))?;
        w.write_image_data(samples)
            .map_err(|e| image_error(path, e))?;
        w.finish().map_err(|e| image_error(path, e))
    }
}

#[cfg(all(test, feature = "png"))]
mod tests {
    use super::*;

    /// A PNG of `color` at `depth` in a temporary file, written by the `png` crate directly.
    fn png_file(
        name: &str,
        (w, h): (u32, u32),
        color: png::ColorType,
        depth: png::BitDepth,
        palette: Option<(&[u8], &[u8])>,
        data: &[u8],
    ) -> std::path::PathBuf {
        let path =
            std::env::temp_dir().join(format!("tegula-io-{}-{name}.png", std::process::id()));
        let mut enc = png::Encoder::new(std::fs::File::create(&path).unwrap(), w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        if let Some((plte, trns)) = palette {
            enc.set_palette(plte.to_vec());
            enc.set_trns(trns.to_vec());
        }
        enc.write_header().unwrap().write_image_data(data).unwrap();
        path
    }

    #[test]
    fn sixteen_bit_grey_is_rounded_and_replicated() {
        // Big-endian 16-bit grey + alpha, the greys on both sides of the first rounding step.
        let v: [u16; 4] = [0, 128, 129, 65535];
        let data: Vec<u8> = v
            .iter()
            .flat_map(|&g| [g.to_be_bytes(), 0x8000u16.to_be_bytes()])
            .flatten()
            .collect();
        let p = png_file(
            "grey16",
            (4, 1),
            png::ColorType::GrayscaleAlpha,
            png::BitDepth::Sixteen,
            None,
            &data,
        );
        let t = load_texture(&p).unwrap();
        std::fs::remove_file(&p).ok();
        // round(v * 255 / 65535) = (v + 128) / 257: 0, 0, 1, 255; alpha 0x8000 -> 128.
        let want = [0u8, 0, 1, 255].map(|g| [g, g, g, 128]);
        assert_eq!(t.texels, want);
    }

    #[test]
    fn palettes_and_low_bit_depths_are_expanded_with_their_transparency() {
        // Two palette entries, the second half transparent; 2-bit indices 0, 1, 1, 0.
        let plte = [10, 20, 30, 200, 100, 50];
        let trns = [255, 128];
        let p = png_file(
            "palette",
            (4, 1),
            png::ColorType::Indexed,
            png::BitDepth::Two,
            Some((&plte, &trns)),
            &[0b00_01_01_00],
        );
        let t = load_texture(&p).unwrap();
        std::fs::remove_file(&p).ok();
        let (a, b) = ([10, 20, 30, 255], [200, 100, 50, 128]);
        assert_eq!(t.texels, [a, b, b, a]);
    }

    #[test]
    fn saved_framebuffers_and_masks_read_back_as_written() {
        let dir = std::env::temp_dir();
        let mut fb = Framebuffer::new(3, 2, false).unwrap();
        for (i, p) in fb.color.iter_mut().enumerate() {
            *p = [i as u8 * 40, 255 - i as u8, 7, 255];
        }
        let path = dir.join(format!("tegula-io-{}-fb.png", std::process::id()));
        fb.save_png(&path).unwrap();
        let back = Framebuffer::load(&path, None).unwrap();
        assert_eq!((back.width, back.height, &back.color), (3, 2, &fb.color));
        let mask = [true, false, false, true, true, false];
        save_mask(&path, 3, 2, &mask).unwrap();
        assert_eq!(load_mask(&path).unwrap(), (3, 2, mask.to_vec()));
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn files_that_are_neither_png_nor_jpeg_are_refused() {
        let path = std::env::temp_dir().join(format!("tegula-io-{}-gif.png", std::process::id()));
        std::fs::write(&path, b"GIF89a....").unwrap();
        let e = load_texture(&path).unwrap_err();
        std::fs::remove_file(&path).ok();
        assert!(matches!(e, Error::Image { .. }), "{e}");
        assert!(e.to_string().contains("not a PNG or JPEG"), "{e}");
    }
}
