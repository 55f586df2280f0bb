//! Normals in lanes: the shading normal of eight pixels at a time, interpolated from each
//! triangle's normal planes, for the g-buffer and for the fused one-light pass
//! ([`NormalSink`]), with the lean per-tile cache of triangle normal set-ups.

use glam::Vec3;

use crate::bins::grid::TileRect;
use crate::front::setup::lanes::{attr_planes8, Corners8};
use crate::front::setup::{Plane, TriAttr};
use crate::scene::{Normals, Scene};
use crate::simd::{F8, I8};
use crate::tile::fetch::FrameTris;
use crate::tile::gbuffer::attrs::{
    corner_normals, normal_planes_of, NormalPlanes, TriData, BATCH_PIXELS, NORMAL_SLOTS,
    QUEUE_TARGET, SET_UP8_MIN,
};
use crate::tile::gbuffer::lanes::{columns8, eval, normalize_or_zero8, row_plane};
use crate::tile::gbuffer::layout::GBufferLayout;
use crate::tile::raster::{TileRaster, NO_TRIANGLE};

/// Where [`normals_to`] hands a tile's unit normals: a shader that needs nothing per pixel but
/// the normal (one directional light, one material, no texture), which shades them as they
/// come, so they never pass through the g-buffer's planes.
pub(crate) trait NormalSink<F: F8> {
    /// Group `gx` of row `y`: no triangle.
    fn background(&mut self, y: usize, gx: usize);
    /// Groups `gx .. gx + run` of row `y`, every pixel of triangle `id`, whose normal is the
    /// same everywhere: `face` normalized ([`normalize_or_zero8`]; `face` in every lane).
    /// Left to the sink to normalize, so that one which keeps a colour per triangle does it
    /// once per triangle, not once per run.
    fn uniform(&mut self, y: usize, gx: usize, run: usize, id: u32, face: [F; 3]);
    /// Group `gx` of row `y`: normals `n` in the lanes of the mask `covered`, no triangle in
    /// the others.
    fn group(&mut self, y: usize, gx: usize, n: [F; 3], covered: F::I);
}

/// The normals [`GBuffer::fill`] would store for the tile's covered pixels, handed to `sink`
/// instead, where `layout` has no channel but the normal (no weights, albedo or material
/// ids). Each value is the one `fill` stores, by the same operations; a triangle whose normal
/// does not vary goes to [`NormalSink::uniform`] for its runs of whole groups, so a shader can
/// shade it once, not per pixel.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn normals_to<F: F8>(
    layout: GBufferLayout,
    rect: &TileRect,
    raster: &TileRaster,
    tris: &FrameTris<'_>,
    scene: &Scene,
    cache: &mut NormalCache,
    sink: &mut impl NormalSink<F>,
) {
    debug_assert!(!layout.albedo && !layout.material);
    let s = raster.size();
    let gpr = s / crate::simd::LANES;
    // Every triangle's set-up, flat ones too (a flat triangle's `NormalTri` is not smooth):
    // the flat samples are `fill`'s shortcut for flat scenes, which the flat colours cover here.
    cache.reset();
    let groups = (rect.w as usize).div_ceil(crate::simd::LANES);
    let none = F::I::splat(NO_TRIANGLE as i32);
    let h = rect.h as usize;
    let mut y0 = 0;
    while y0 < h {
        // Rows up to a few batches' worth of triangles the cache lacks, set up together before
        // they are shaded (a big mesh's tile shows a new triangle every few pixels).
        let mut y1 = if cache.batch { y0 } else { h };
        while y1 < h && cache.queued.len() < QUEUE_TARGET {
            for g in &raster.vis[y1 * gpr..y1 * gpr + groups] {
                cache.note_group::<F>(F::I::from_wide(*g));
            }
            y1 += 1;
        }
        cache.set_up_queued::<F>(tris, scene);
        for y in y0..y1 {
            normals_row(y, rect, raster, tris, scene, cache, sink, none);
        }
        y0 = y1;
    }
}

/// [`normals_to`]'s row `y`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn normals_row<F: F8>(
    y: usize,
    rect: &TileRect,
    raster: &TileRaster,
    tris: &FrameTris<'_>,
    scene: &Scene,
    cache: &mut NormalCache,
    sink: &mut impl NormalSink<F>,
    none: F::I,
) {
    let gpr = raster.size() / crate::simd::LANES;
    let groups = (rect.w as usize).div_ceil(crate::simd::LANES);
    let whole = rect.w as usize / crate::simd::LANES;
    let py = rect.y0 + y as i32;
    let mut gx = 0;
    while gx < groups {
        let group = F::I::from_wide(raster.vis[y * gpr + gx]);
        let ids = group.to_array();
        let first = ids[0];
        let same = group.cmp_eq(F::I::splat(first)).all();
        if same && first == NO_TRIANGLE as i32 {
            sink.background(y, gx);
            gx += 1;
            continue;
        }
        let px0 = rect.x0 + (gx * 8) as i32;
        if same && gx < whole {
            let run = run_length::<F>(&raster.vis, y * gpr, gx, whole, first);
            if let Some(t) = cache.get(first as u32, tris, scene) {
                if t.smooth {
                    let lanes = NormalLanes::<F>::of(t, py);
                    // The columns stepped by 8, as `GBuffer::write_run` steps them.
                    let mut px = columns8::<F>(px0);
                    for g in 0..run {
                        let n = normalize_or_zero8(lanes.eval(px - lanes.x_ref));
                        sink.group(y, gx + g, n, F::I::splat(-1));
                        px = px + F::splat(8.0);
                    }
                } else {
                    let n = t.face;
                    let face = [F::splat(n.x), F::splat(n.y), F::splat(n.z)];
                    sink.uniform(y, gx, run, first as u32, face);
                }
            } else {
                // An id that names no triangle (never in a visibility buffer).
                for g in 0..run {
                    sink.background(y, gx + g);
                }
            }
            gx += run;
            continue;
        }
        // Several triangles (or some background, or the image's right edge): each
        // triangle's lanes computed 8 wide and merged before the normalization, which
        // works lane by lane, so one normalization serves all of the group's triangles.
        let covered = !group.cmp_eq(none);
        let on_image = (rect.w as usize - gx * 8).min(8);
        let mut todo = covered.move_mask() & ((1u32 << on_image) - 1);
        let zero = F::splat(0.0);
        let mut n = [zero; 3];
        while todo != 0 {
            let id = ids[todo.trailing_zeros() as usize];
            let lanes_of = group.cmp_eq(F::I::splat(id));
            todo &= !lanes_of.move_mask();
            let v = match cache.get(id as u32, tris, scene) {
                Some(t) => {
                    let lanes = NormalLanes::<F>::of(t, py);
                    lanes.unnormalized(lanes.fx(px0))
                }
                None => [zero; 3],
            };
            let m = lanes_of.to_bits();
            n = [
                m.blend(v[0], n[0]),
                m.blend(v[1], n[1]),
                m.blend(v[2], n[2]),
            ];
        }
        sink.group(y, gx, normalize_or_zero8(n), covered);
        gx += 1;
    }
}

/// How many groups of the row starting at `vis[row]`, from its group `gx` (which holds `id` in
/// every lane) up to before its group `whole`, hold `id` in every lane: a row's run of one
/// triangle.
#[inline(always)]
pub(crate) fn run_length<F: F8>(
    vis: &[wide::i32x8],
    row: usize,
    gx: usize,
    whole: usize,
    id: i32,
) -> usize {
    let mut run = 1;
    while gx + run < whole
        && F::I::from_wide(vis[row + gx + run])
            .cmp_eq(F::I::splat(id))
            .all()
    {
        run += 1;
    }
    run
}

/// What a layout of normals alone needs of one triangle ([`normals_to`]): the reference
/// point, the normal planes, the face normal and whether it is smooth: 60 bytes against an
/// [`AttrCache`] slot's 200, which also keeps the weight planes, material and texture data
/// that the fused pass never reads, and gathers them on every miss (and a big mesh misses
/// often: nearly each pixel shows a triangle of its own).
#[derive(Clone, Copy, Debug)]
pub(crate) struct NormalTri {
    /// The normal planes ([`TriData::normal_planes`]); unset (zero) where not `smooth`.
    pub(crate) planes: NormalPlanes,
    /// Corner 0's normal: the face normal where not `smooth`.
    pub(crate) face: Vec3,
    pub(crate) x_ref: f32,
    pub(crate) y_ref: f32,
    pub(crate) smooth: bool,
}

impl NormalTri {
    /// Triangle `id`'s set-up; `None` for an id that names no triangle. Out of line: scalar
    /// code, the same in every SIMD tier, that the tile loop calls once per triangle, so its
    /// registers do not crowd the loop's.
    #[inline(never)]
    pub(crate) fn set_up(id: u32, tris: &FrameTris<'_>, scene: &Scene) -> Option<NormalTri> {
        tris.attr(id).map(|a| {
            let (n, smooth) = corner_normals(scene, a.src as usize);
            let planes = if smooth {
                normal_planes_of(n, &a)
            } else {
                NormalPlanes::default()
            };
            NormalTri::new(&a, n[0], smooth, planes)
        })
    }

    /// [`NormalTri::set_up`] of the triangles `ids` (at most eight), handed to `put(lane,
    /// set-up)`: the same values, to the bit, set up together in lanes ([`attr_planes8`]) where
    /// the triangles have per-vertex normals and fit the lanes, one by one where not (stored
    /// triangles, large ones, flat normals). A lane costs less than a scalar set-up, though
    /// far more than an eighth of one: gathering into the lanes and storing out of them stays
    /// per triangle.
    #[inline(always)]
    pub(crate) fn set_up8<F: F8>(
        ids: &[u32],
        tris: &FrameTris<'_>,
        scene: &Scene,
        mut put: impl FnMut(usize, Option<NormalTri>),
    ) {
        let screen = &tris.verts.screen;
        // As long as the screen vertices, so that their bounds checks are the normals' too.
        let nv = match &scene.normals {
            Normals::PerVertex(nv) => nv.get(..screen.len()),
            Normals::PerTriangle(_) => None,
        };
        let Some(nv) = nv else {
            for (l, &id) in ids.iter().enumerate() {
                put(l, NormalTri::set_up(id, tris, scene));
            }
            return;
        };
        let mut corners = Corners8::default();
        let mut n = [[0f32; 8]; 9];
        let mut set = 0u32;
        for (l, &id) in ids.iter().enumerate().take(8) {
            // A stored triangle's id (`STORED` is the top bit, past any index) or a bad index
            // leaves its lane unset, for the scalar set-up.
            let Some(t) = scene.triangles.get(id as usize) else {
                continue;
            };
            let [i0, i1, i2] = t.map(|i| i as usize);
            if let (Some(a), Some(b), Some(c)) = (screen.get(i0), screen.get(i1), screen.get(i2)) {
                let (na, nb, nc) = (nv[i0], nv[i1], nv[i2]);
                corners.set(0, l, a);
                corners.set(1, l, b);
                corners.set(2, l, c);
                for (k, v) in [na, nb, nc].iter().enumerate() {
                    n[3 * k][l] = v.x;
                    n[3 * k + 1][l] = v.y;
                    n[3 * k + 2][l] = v.z;
                }
                set |= 1 << l;
            }
        }
        let p = attr_planes8::<F>(&corners, set, &tris.vp);
        // Loops, not `array::from_fn` or `fold`: their closures stay calls, compiled without
        // the caller's target features, and so are the lane operations inside them.
        let mut flat = F::I::splat(-1);
        let mut planes = [[[0f32; 8]; 3]; 3];
        for k in 0..3 {
            let (n0, n1, n2) = (F::new(n[k]), F::new(n[3 + k]), F::new(n[6 + k]));
            // `corner_normals`' test: a corner normal that differs from another in any bit.
            flat = flat & n0.to_bits().cmp_eq(n1.to_bits()) & n1.to_bits().cmp_eq(n2.to_bits());
            // `normal_planes_of` in lanes: the same operations in the same order.
            let (d1, d2) = (n1 - n0, n2 - n0);
            for (j, out) in planes[k].iter_mut().enumerate() {
                *out = ((n0 * p.w[j] + d1 * p.b1[j]) + d2 * p.b2[j]).to_array();
            }
        }
        let smooth = !flat.move_mask();
        let (x_ref, y_ref) = (p.x_ref.to_array(), p.y_ref.to_array());
        for (l, &id) in ids.iter().enumerate().take(8) {
            if p.live >> l & 1 == 0 {
                put(l, NormalTri::set_up(id, tris, scene));
                continue;
            }
            let smooth = smooth >> l & 1 != 0;
            // Indexed in place: `planes.map` copies the whole array for each lane.
            let p = &planes;
            let plane = |k: usize| Plane {
                c: p[k][0][l],
                dx: p[k][1][l],
                dy: p[k][2][l],
            };
            let planes = if smooth {
                NormalPlanes([plane(0), plane(1), plane(2)])
            } else {
                NormalPlanes::default()
            };
            let (x_ref, y_ref) = tris.shift_ref(x_ref[l], y_ref[l]);
            put(
                l,
                Some(NormalTri {
                    planes,
                    face: Vec3::new(n[0][l], n[1][l], n[2][l]),
                    x_ref,
                    y_ref,
                    smooth,
                }),
            );
        }
    }

    #[inline(always)]
    pub(crate) fn new(a: &TriAttr, face: Vec3, smooth: bool, planes: NormalPlanes) -> NormalTri {
        NormalTri {
            x_ref: a.x_ref,
            y_ref: a.y_ref,
            planes,
            face,
            smooth,
        }
    }
}

/// [`AttrCache`] for [`normals_to`]: the [`NormalTri`] of the triangles met last, direct
/// mapped on the visibility id. A tile worker keeps one, so a tile resets only its ids.
#[derive(Debug)]
pub(crate) struct NormalCache {
    /// The visibility id each slot holds ([`NO_TRIANGLE`]: none yet).
    ids: Box<[u32; NORMAL_SLOTS]>,
    tris: Box<[Option<NormalTri>; NORMAL_SLOTS]>,
    /// Ids whose slots [`NormalCache::note`] claimed, to be set up together.
    queued: Vec<u32>,
    /// Whether [`normals_to`] sets the tile's triangles up in batches ahead of shading
    /// ([`NormalCache::batch_for`]) rather than one by one as it meets them.
    batch: bool,
}

impl Default for NormalCache {
    fn default() -> Self {
        NormalCache {
            ids: Box::new([NO_TRIANGLE; NORMAL_SLOTS]),
            tris: Box::new([None; NORMAL_SLOTS]),
            queued: Vec::new(),
            batch: false,
        }
    }
}

impl NormalCache {
    /// Forgets every slot (the ids name triangles of one frame and sample position).
    #[inline(always)]
    fn reset(&mut self) {
        self.ids.fill(NO_TRIANGLE);
    }

    /// Chooses how the next tile's triangles are set up, from how many the tile drew in the
    /// pixels of `rect`: in batches where it drew one triangle per [`BATCH_PIXELS`] pixels or
    /// more, one by one otherwise. The scan that notes the ids costs a few instructions per
    /// group of eight pixels, which tiles of larger triangles do not win back.
    #[inline(always)]
    pub(crate) fn batch_for(&mut self, drawn: usize, rect: &TileRect) {
        let pixels = rect.w.max(0) as usize * rect.h.max(0) as usize;
        self.batch = drawn.saturating_mul(BATCH_PIXELS) >= pixels;
    }

    /// Claims `id`'s slot where it holds another triangle, queueing `id` for
    /// [`NormalCache::set_up_queued`]. Two ids queued for one slot leave it to the later one,
    /// whose set-up is also stored later: each slot's set-up is always that of its id, and
    /// [`NormalCache::get`] sets up again what such a collision evicted.
    #[inline(always)]
    fn note(&mut self, id: u32) {
        let k = id as usize & (NORMAL_SLOTS - 1);
        if id != NO_TRIANGLE && self.ids[k] != id {
            self.ids[k] = id;
            self.queued.push(id);
        }
    }

    /// [`NormalCache::note`] of each triangle the group of ids `group` shows.
    #[inline(always)]
    fn note_group<F: F8>(&mut self, group: F::I) {
        let ids = group.to_array();
        let first = ids[0];
        if group.cmp_eq(F::I::splat(first)).all() {
            self.note(first as u32);
            return;
        }
        let mut todo = 0xffu32;
        while todo != 0 {
            let id = ids[todo.trailing_zeros() as usize];
            todo &= !group.cmp_eq(F::I::splat(id)).move_mask();
            self.note(id as u32);
        }
    }

    /// Sets up the queued ids into their slots, eight at a time ([`NormalTri::set_up8`]).
    #[inline(always)]
    fn set_up_queued<F: F8>(&mut self, tris: &FrameTris<'_>, scene: &Scene) {
        let slots = &mut self.tris;
        for batch in self.queued.chunks(8) {
            let mut put = |l: usize, t: Option<NormalTri>| {
                slots[batch[l] as usize & (NORMAL_SLOTS - 1)] = t;
            };
            if batch.len() >= SET_UP8_MIN {
                NormalTri::set_up8::<F>(batch, tris, scene, put);
            } else {
                for (l, &id) in batch.iter().enumerate() {
                    put(l, NormalTri::set_up(id, tris, scene));
                }
            }
        }
        self.queued.clear();
    }

    /// Triangle `id`'s [`NormalTri`], set up on a miss; `None` for an id that names no
    /// triangle. The values are [`AttrCache::get`]'s (the same planes by the same operations).
    #[inline(always)]
    fn get(&mut self, id: u32, tris: &FrameTris<'_>, scene: &Scene) -> Option<&NormalTri> {
        let k = id as usize & (NORMAL_SLOTS - 1);
        if self.ids[k] != id {
            self.ids[k] = id;
            self.tris[k] = NormalTri::set_up(id, tris, scene);
        }
        self.tris[k].as_ref()
    }
}

/// The part of [`TriLanes`] that a layout of normals alone needs: the normal planes (or the
/// face normal) of one row, splatted. Kept apart so that those paths splat none of the weight
/// planes (which LLVM hoists above a branch that skips them).
pub(crate) struct NormalLanes<F: F8> {
    pub(crate) x_ref: F,
    /// `(c, dx, dy · fy)` of the normal planes, x, y and z.
    planes: [(F, F, F); 3],
    /// The face normal (a flat triangle's, which is not interpolated).
    pub(crate) face: [F; 3],
    pub(crate) smooth: bool,
}

impl<F: F8> NormalLanes<F> {
    #[inline(always)]
    pub(crate) fn new(a: &TriAttr, d: &TriData<'_>, np: &NormalPlanes, py: i32) -> Self {
        Self::of(&NormalTri::new(a, d.normals[0], d.smooth, *np), py)
    }

    /// Row `py` of a triangle's normal: its [`NormalTri`].
    #[inline(always)]
    pub(crate) fn of(t: &NormalTri, py: i32) -> Self {
        let splat = F::splat;
        let fy = py as f32 - t.y_ref;
        let [nx, ny, nz] = &t.planes.0;
        let n0 = t.face;
        NormalLanes {
            x_ref: splat(t.x_ref),
            planes: [row_plane(nx, fy), row_plane(ny, fy), row_plane(nz, fy)],
            face: [splat(n0[0]), splat(n0[1]), splat(n0[2])],
            smooth: t.smooth,
        }
    }

    /// The offsets `px − x_ref` of pixels `px0 .. px0 + 8`.
    #[inline(always)]
    pub(crate) fn fx(&self, px0: i32) -> F {
        columns8::<F>(px0) - self.x_ref
    }

    /// The unit normals (zero where degenerate) at offsets `fx` on the row.
    #[inline(always)]
    pub(crate) fn normal(&self, fx: F) -> [F; 3] {
        normalize_or_zero8(self.unnormalized(fx))
    }

    /// [`NormalLanes::normal`] before its normalization.
    #[inline(always)]
    pub(crate) fn unnormalized(&self, fx: F) -> [F; 3] {
        if self.smooth {
            self.eval(fx)
        } else {
            self.face
        }
    }

    /// The normal planes at offsets `fx` on the row, before normalization.
    #[inline(always)]
    pub(crate) fn eval(&self, fx: F) -> [F; 3] {
        let [x, y, z] = self.planes;
        [eval(x, fx), eval(y, fx), eval(z, fx)]
    }
}

/// One triangle's interpolation constants on one row, splatted: [`TriLanes::at`] gives the
/// normals of [`TriData::normal_at`] and the weights and view depth of [`TriAttr::weights`] 8
/// pixels at a time, with their operations in their order, so every value equals the scalar
/// one (the forward path, which is scalar, must match the deferred one to the bit). Made once
/// for a run of groups of the same triangle, so the run's loop keeps them in registers.
pub(crate) struct TriLanes<F: F8> {
    /// The normal's constants.
    n: NormalLanes<F>,
    /// `(c, dx, dy · fy)` of the planes `w`, `b1`, `b2`.
    planes: [(F, F, F); 3],
}

impl<F: F8> TriLanes<F> {
    #[inline(always)]
    pub(crate) fn new(a: &TriAttr, d: &TriData<'_>, np: &NormalPlanes, py: i32) -> Self {
        let fy = py as f32 - a.y_ref;
        TriLanes {
            n: NormalLanes::new(a, d, np, py),
            planes: [
                row_plane(&a.w, fy),
                row_plane(&a.b1, fy),
                row_plane(&a.b2, fy),
            ],
        }
    }

    /// Unit normals (zero where degenerate), view depth `w` and the corner weights of pixels
    /// `px0 .. px0 + 8` of the row.
    #[inline(always)]
    pub(crate) fn at(&self, px0: i32) -> ([F; 3], F, [F; 3]) {
        let one = F::splat(1.0);
        let fx = self.n.fx(px0);
        let [pw, p1, p2] = self.planes;
        let w = one / eval(pw, fx);
        let b1 = eval(p1, fx) * w;
        let b2 = eval(p2, fx) * w;
        let b0 = (one - b1) - b2;
        (self.n.normal(fx), w, [b0, b1, b2])
    }
}
