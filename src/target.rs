//! Stage 7, resolve: finished tiles into the caller's framebuffer, and the framebuffer's file
//! formats (PNG colour, raw little-endian f32 depth).
//!
//! The target is split into disjoint per-tile row slices up front, so tile workers write their
//! pixels in parallel without locks and without `unsafe`.

use crate::binning::TileGrid;
use crate::error::{invalid, Error, Result};
use crate::limits::MAX_TARGET_DIM;
use std::path::Path;

/// A borrowed render target: RGBA8 colour, and window depth on request.
#[derive(Debug)]
pub struct Target<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` RGBA8 pixels, row 0 = top.
    pub color: &'a mut [[u8; 4]],
    /// `width * height` window depths in [0, 1] (1 = nothing drawn), if wanted.
    pub depth: Option<&'a mut [f32]>,
}

/// Checks a target size against the limits without allocating anything.
pub fn validate_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(invalid!("target size {width}x{height} is empty"));
    }
    if width > MAX_TARGET_DIM || height > MAX_TARGET_DIM {
        return Err(invalid!(
            "target size {width}x{height} exceeds the supported {MAX_TARGET_DIM}x{MAX_TARGET_DIM}"
        ));
    }
    Ok(())
}

impl<'a> Target<'a> {
    /// Wraps caller-owned buffers; fails if the sizes disagree or exceed the limits.
    pub fn new(
        width: u32,
        height: u32,
        color: &'a mut [[u8; 4]],
        depth: Option<&'a mut [f32]>,
    ) -> Result<Target<'a>> {
        validate_size(width, height)?;
        let n = width as usize * height as usize;
        if color.len() != n {
            return Err(invalid!(
                "colour buffer has {} pixels, {width}x{height} needs {n}",
                color.len()
            ));
        }
        if let Some(d) = &depth {
            if d.len() != n {
                return Err(invalid!(
                    "depth buffer has {} pixels, {width}x{height} needs {n}",
                    d.len()
                ));
            }
        }
        Ok(Target {
            width,
            height,
            color,
            depth,
        })
    }
}

/// An owned framebuffer: the convenient way to get a [`Target`].
#[derive(Clone, Debug, PartialEq)]
pub struct Framebuffer {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGBA8 pixels, row 0 = top.
    pub color: Vec<[u8; 4]>,
    /// Window depth per pixel, if requested.
    pub depth: Option<Vec<f32>>,
}

impl Framebuffer {
    /// Allocates a framebuffer; the size is checked before anything is allocated.
    pub fn new(width: u32, height: u32, with_depth: bool) -> Result<Framebuffer> {
        validate_size(width, height)?;
        let n = width as usize * height as usize;
        Ok(Framebuffer {
            width,
            height,
            color: vec![[0, 0, 0, 255]; n],
            depth: with_depth.then(|| vec![1.0; n]),
        })
    }

    /// Borrows it as a render target.
    pub fn target(&mut self) -> Target<'_> {
        Target {
            width: self.width,
            height: self.height,
            color: &mut self.color,
            depth: self.depth.as_deref_mut(),
        }
    }

    /// Colour of pixel `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        self.color[(y * self.width + x) as usize]
    }

    /// Writes the colour as an RGB8 PNG (alpha dropped).
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let rgb: Vec<u8> = self.color.iter().flat_map(|p| [p[0], p[1], p[2]]).collect();
        image::save_buffer(path, &rgb, self.width, self.height, image::ColorType::Rgb8).map_err(
            |e| Error::Image {
                path: path.to_path_buf(),
                message: e.to_string(),
            },
        )
    }

    /// Writes the depth as `width * height` little-endian f32, row 0 = top.
    pub fn save_depth(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let Some(d) = &self.depth else {
            return Err(invalid!("framebuffer has no depth buffer"));
        };
        let bytes: Vec<u8> = d.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(path, bytes).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            source: e,
        })
    }
}

impl Framebuffer {
    /// Reads a render back: colour from a PNG, depth (optional) from raw little-endian f32.
    pub fn load(png: impl AsRef<Path>, depth: Option<&Path>) -> Result<Framebuffer> {
        let png = png.as_ref();
        let bytes = crate::obj::read_regular_file(png, crate::limits::MAX_IMAGE_FILE_BYTES)
            .map_err(|e| Error::Io {
                path: png.to_path_buf(),
                source: e,
            })?;
        let img = image::load_from_memory(&bytes)
            .map_err(|e| Error::Image {
                path: png.to_path_buf(),
                message: e.to_string(),
            })?
            .to_rgba8();
        let (width, height) = img.dimensions();
        validate_size(width, height)?;
        let color: Vec<[u8; 4]> = img.pixels().map(|p| p.0).collect();
        let depth = match depth {
            None => None,
            Some(p) => {
                let n = width as usize * height as usize;
                let b =
                    crate::obj::read_regular_file(p, (n * 4) as u64).map_err(|e| Error::Io {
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

/// Writes a pixel mask as an 8-bit gray PNG (255 = set).
pub fn save_mask(path: impl AsRef<Path>, width: u32, height: u32, mask: &[bool]) -> Result<()> {
    let path = path.as_ref();
    let g: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
    image::save_buffer(path, &g, width, height, image::ColorType::L8).map_err(|e| Error::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Reads a mask written by [`save_mask`] (any pixel above 127 is set).
pub fn load_mask(path: impl AsRef<Path>) -> Result<(u32, u32, Vec<bool>)> {
    let path = path.as_ref();
    let bytes =
        crate::obj::read_regular_file(path, crate::limits::MAX_IMAGE_FILE_BYTES).map_err(|e| {
            Error::Io {
                path: path.to_path_buf(),
                source: e,
            }
        })?;
    let img = image::load_from_memory(&bytes)
        .map_err(|e| Error::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?
        .to_luma8();
    let (w, h) = img.dimensions();
    Ok((w, h, img.pixels().map(|p| p.0[0] > 127).collect()))
}

/// One tile's rows of the target.
pub struct TileTarget<'r, 'a> {
    /// Tile index (row-major).
    pub index: usize,
    /// Colour rows of the tile's on-target pixels.
    pub color: &'r mut [&'a mut [[u8; 4]]],
    /// Depth rows, if the target has depth.
    pub depth: Option<&'r mut [&'a mut [f32]]>,
}

/// Every tile's rows of a target, tile-major (`tile` slots per tile, the ones below the
/// target's bottom empty): two flat lists for the whole frame instead of a list per tile.
pub struct TileRows<'a> {
    grid: TileGrid,
    color: Vec<&'a mut [[u8; 4]]>,
    depth: Option<Vec<&'a mut [f32]>>,
}

impl<'a> TileRows<'a> {
    /// The tiles' targets, in tile order.
    pub fn tiles(&mut self) -> Vec<TileTarget<'_, 'a>> {
        let (ts, grid) = (self.grid.tile as usize, self.grid);
        let rows_of = |index: usize| {
            let ty = index / grid.tiles_x as usize;
            (grid.height as usize - ty * ts).min(ts)
        };
        let mut depth = self.depth.as_mut().map(|d| d.chunks_mut(ts));
        self.color
            .chunks_mut(ts)
            .enumerate()
            .map(|(index, color)| {
                let rows = rows_of(index);
                TileTarget {
                    index,
                    color: &mut color[..rows],
                    depth: depth
                        .as_mut()
                        .and_then(|d| d.next())
                        .map(|d| &mut d[..rows]),
                }
            })
            .collect()
    }
}

fn split_rows<'a, T>(buf: &'a mut [T], grid: &TileGrid) -> Vec<&'a mut [T]> {
    let (w, ts) = (grid.width as usize, grid.tile as usize);
    let mut out: Vec<&'a mut [T]> = Vec::with_capacity(grid.count() * ts);
    out.resize_with(grid.count() * ts, || &mut []);
    for (y, row) in buf.chunks_mut(w).enumerate() {
        let (ty, ry) = (y / ts, y % ts);
        let mut rest = row;
        for tx in 0..grid.tiles_x as usize {
            let take = ts.min(rest.len());
            let (head, tail) = rest.split_at_mut(take);
            out[(ty * grid.tiles_x as usize + tx) * ts + ry] = head;
            rest = tail;
        }
    }
    out
}

/// Splits a target into disjoint per-tile row slices.
pub fn split_target<'a>(t: &'a mut Target<'_>, grid: &TileGrid) -> TileRows<'a> {
    TileRows {
        grid: *grid,
        color: split_rows(t.color, grid),
        depth: t.depth.as_deref_mut().map(|d| split_rows(d, grid)),
    }
}
