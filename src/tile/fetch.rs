//! A tile's triangles as the tile phase reads them: [`FrameTris`] resolves a bin entry to its
//! set-up (stored, or made from the vertices of a triangle binned by reference), and asks the
//! tile's depth bound first, so a hidden triangle costs no set-up.

use crate::bins::chunk::{stored_id, stored_parts, ChunkBins, TriRef, STORED};
use crate::front::setup::lanes::{setup8, Corners8, Setup8};
use crate::front::setup::{
    attr_from_corners, classify_binned, raster_setup, source_corners, TriAttr, TriSetup,
};
use crate::front::vertex::Vertices;
use crate::front::viewport::Viewport;
use crate::scene::texture::sample_bilinear;
use crate::scene::Scene;
use crate::simd::F8;
use crate::tile::depth_bound::{NothingHidden, Occlusion};
use crate::tile::walk::AlphaTest;

/// Alpha test against the materials' `map_d` cut-outs (alpha-tested triangles are always
/// stored in their chunk, so their attributes are at hand).
impl AlphaTest for FrameTris<'_> {
    fn keep(&self, id: u32, px: i32, py: i32) -> bool {
        let Some(attr) = self.attr(id) else {
            return true;
        };
        let scene = self.scene;
        let src = attr.src as usize;
        let m = &scene.materials[scene.material_of(src) as usize];
        let (Some(t), Some(tc)) = (m.alpha_map, scene.texcoords.as_ref()) else {
            return true;
        };
        let (b, _) = attr.weights(px, py);
        let [i0, i1, i2] = scene.triangles[src].map(|v| v as usize);
        let uv = tc[i0] * b.x + tc[i1] * b.y + tc[i2] * b.z;
        sample_bilinear(&scene.textures[t as usize], uv).w >= 0.5
    }
}

/// Everything needed to turn a bin entry or a visibility id back into a set-up triangle.
#[derive(Clone, Copy)]
pub struct FrameTris<'a> {
    /// The frame's chunks.
    pub chunks: &'a [ChunkBins],
    /// The scene.
    pub scene: &'a Scene,
    /// The vertex phase's output.
    pub verts: &'a Vertices,
    /// The viewport.
    pub vp: Viewport,
    /// Sample position relative to pixel centres, in sub-pixel units (`[0, 0]` without
    /// multisampling): every set-up this hands out is [shifted](TriSetup::shifted) by it.
    pub shift: [i32; 2],
}

impl<'a> FrameTris<'a> {
    /// The same triangles sampled at `shift` from pixel centres.
    pub fn with_shift(&self, shift: [i32; 2]) -> FrameTris<'a> {
        FrameTris { shift, ..*self }
    }

    #[inline]
    fn shift_setup(&self, t: TriSetup) -> TriSetup {
        match self.shift {
            [0, 0] => t,
            [dx, dy] => t.shifted(dx, dy),
        }
    }

    #[inline]
    fn shift_attr(&self, a: TriAttr) -> TriAttr {
        match self.shift {
            [0, 0] => a,
            [dx, dy] => a.shifted(dx, dy, self.vp.one),
        }
    }

    /// A reference point of [`FrameTris::attr`]'s planes, `(x_ref, y_ref)`, moved to this
    /// frame's sample position as `attr` moves it.
    #[inline(always)]
    pub(crate) fn shift_ref(&self, x_ref: f32, y_ref: f32) -> (f32, f32) {
        let a = self.shift_attr(TriAttr {
            x_ref,
            y_ref,
            ..TriAttr::default()
        });
        (a.x_ref, a.y_ref)
    }

    /// Stored triangle `local` of chunk `chunk` (a transparent one, say): set-up and attributes.
    #[inline]
    pub fn stored(&self, chunk: usize, local: u32) -> Option<(TriSetup, TriAttr)> {
        let c = self.chunks.get(chunk)?;
        let (t, a) = (*c.tris.get(local as usize)?, *c.attrs.get(local as usize)?);
        Some((self.shift_setup(t), self.shift_attr(a)))
    }

    /// The raster set-up and visibility id of bin entry `r` of chunk `chunk`.
    #[inline(always)]
    pub fn setup(&self, chunk: usize, r: TriRef) -> Option<(TriSetup, u32)> {
        self.setup_before(chunk, r, &NothingHidden)
    }

    /// [`FrameTris::setup`], or `None` without setting it up when `bound` shows that the
    /// triangle lies wholly behind what the tile holds where it could draw.
    #[inline(always)]
    pub(crate) fn setup_before(
        &self,
        chunk: usize,
        r: TriRef,
        bound: &impl Occlusion,
    ) -> Option<(TriSetup, u32)> {
        if r & STORED != 0 {
            let local = r & !STORED;
            let t = *self.chunks.get(chunk)?.tris.get(local as usize)?;
            if bound.hides(t.zmin) || bound.hides_box(t.zmin, t.bbox) {
                return None;
            }
            Some((self.shift_setup(t), stored_id(chunk, local)))
        } else {
            let t = self.scene.triangles.get(r as usize)?;
            let sv = source_corners(&self.verts.screen, t)?;
            let zmin = sv[0].s.z.min(sv[1].s.z).min(sv[2].s.z);
            if bound.hides(zmin) {
                return None;
            }
            let c = classify_binned(sv, &self.vp);
            if bound.hides_box(zmin, c.bbox) {
                return None;
            }
            Some((self.shift_setup(raster_setup(&c, &self.vp, 0)), r))
        }
    }

    /// Sets up the entries of `refs` (at most eight, the rest are ignored) that are binned by
    /// reference, together ([`setup8`]), for [`FrameTris::setup_in`] to hand out one by one.
    /// Those that `bound` hides are left out before the rest of the set-up: the tile's bound
    /// does not change while a batch is drawn, so each entry gets the answer
    /// [`FrameTris::setup_before`] would give it.
    #[inline(always)]
    pub(crate) fn setup8<F: F8>(&self, refs: &[TriRef], bound: &impl Occlusion) -> Setup8 {
        let mut corners = Corners8::default();
        let mut set = 0u32;
        let screen = &self.verts.screen;
        for (l, &r) in refs.iter().enumerate().take(8) {
            // A stored entry (`STORED` is the top bit, past any index) or a bad index leaves its
            // lane unset, for `setup_in` to pass on to `setup_before`.
            let Some(t) = self.scene.triangles.get(r as usize) else {
                continue;
            };
            if let (Some(a), Some(b), Some(c)) = (
                screen.get(t[0] as usize),
                screen.get(t[1] as usize),
                screen.get(t[2] as usize),
            ) {
                corners.set(0, l, a);
                corners.set(1, l, b);
                corners.set(2, l, c);
                set |= 1 << l;
            }
        }
        setup8::<F>(&corners, set, &self.vp, bound.near(), |_, zmin, bbox| {
            bound.hides(zmin) || bound.hides_box(zmin, bbox)
        })
    }

    /// What [`FrameTris::setup_before`] answers for entry `r`, lane `l` of the entries that
    /// `batch` was made from (with the same bound): taken from the batch where it decided the
    /// lane.
    #[inline(always)]
    pub(crate) fn setup_in(
        &self,
        chunk: usize,
        batch: &Setup8,
        l: usize,
        r: TriRef,
        bound: &impl Occlusion,
    ) -> Option<(TriSetup, u32)> {
        if !batch.handled(l) {
            return self.setup_before(chunk, r, bound);
        }
        batch.lane(l).map(|t| (self.shift_setup(t), r))
    }

    /// Starts loading what [`FrameTris::setup`] of entry `r` will read.
    #[inline(always)]
    pub fn prefetch(&self, chunk: usize, r: TriRef) {
        if r & STORED != 0 {
            if let Some(t) = self
                .chunks
                .get(chunk)
                .and_then(|c| c.tris.get((r & !STORED) as usize))
            {
                crate::simd::prefetch(t);
            }
        } else if let Some(t) = self.scene.triangles.get(r as usize) {
            crate::simd::prefetch(t);
            for &i in t {
                if let Some(v) = self.verts.screen.get(i as usize) {
                    crate::simd::prefetch(v);
                }
            }
        }
    }

    /// The attribute set-up of the triangle with visibility id `id`.
    #[inline(always)]
    pub fn attr(&self, id: u32) -> Option<TriAttr> {
        if id & STORED != 0 {
            let (chunk, local) = stored_parts(id);
            let a = self.chunks.get(chunk)?.attrs.get(local).copied()?;
            Some(self.shift_attr(a))
        } else {
            let t = self.scene.triangles.get(id as usize)?;
            let sv = source_corners(&self.verts.screen, t)?;
            attr_from_corners(sv, &self.vp, id).map(|a| self.shift_attr(a))
        }
    }

    /// The source triangle of visibility id `id`, without the attribute set-up
    /// ([`FrameTris::attr`]'s `src`, for flat shading, which needs no weights).
    #[inline(always)]
    pub fn source(&self, id: u32) -> Option<u32> {
        if id & STORED != 0 {
            let (chunk, local) = stored_parts(id);
            Some(self.chunks.get(chunk)?.attrs.get(local)?.src)
        } else {
            ((id as usize) < self.scene.triangles.len()).then_some(id)
        }
    }
}
