//! The front end of one chunk of source triangles: outcode tests, classification (eight at a
//! time where it can be), clipping, set-up and binning, with the counters of what was dropped
//! and why.

use crate::bins::chunk::ChunkBins;
use crate::bins::grid::TileGrid;
use crate::front::clip::{clip_triangle, Polygon};
use crate::front::setup::lanes::{classify8, Corners8, Verdicts8};
use crate::front::setup::{
    classify, classify_binned, covers_a_centre, raster_setup, setup_stored, source_corners,
    Rejected, SetupVertex, TriSetup, FLAG_TRANSPARENT,
};
use crate::front::vertex::{clip_of, transform64, Vertices};
use crate::front::viewport::{Viewport, OUT_NONFINITE};
use crate::scene::Scene;
use crate::simd::{Level, F8};
use crate::stats::FrontStats;
use crate::tile::shade::flat::FlatColors;

/// Front-end chunks per thread, for a scene large enough ([`MIN_CHUNK_INPUT`]). Each member
/// works off its own chunks first, then takes the others' last ones; the chunks' costs differ
/// (where the mesh is on screen), so the team ends its front end a chunk's time apart at worst.
/// Eight per thread keep that gap well below what four leave, sixteen close it no further, and
/// the extra chunks' sorts cost next to nothing (numbers in `docs/architecture.md`).
pub(crate) const CHUNKS_PER_THREAD: usize = 8;

/// Input triangles per front-end chunk at the least, once the scene has that many per thread:
/// each chunk costs a counting sort over every tile, and each tile a look at every chunk's bin.
pub(crate) const MIN_CHUNK_INPUT: usize = 4096;

/// What the front end needs besides the scene and the vertices.
pub(crate) struct FrontParams<'a> {
    pub(crate) vp: Viewport,
    pub(crate) grid: TileGrid,
    pub(crate) cull_back: bool,
    pub(crate) mat_flags: &'a [u32],
    /// Some material has flags (cut-out or transparent).
    pub(crate) any_flags: bool,
    /// Some vertex lies outside a clip plane, or is not finite (an outcode other than 0).
    pub(crate) any_outside: bool,
    pub(crate) eye: glam::Vec3,
    pub(crate) eye_rel_clip: glam::Mat4,
    /// Drop opaque triangles of at most 2 × 2 pixels that cover no pixel centre
    /// ([`covers_a_centre`]); only where every sample lies on a pixel centre.
    pub(crate) drop_uncovered: bool,
    /// Classify eight triangles at a time ([`classify8`]); off only to test that it changes
    /// nothing.
    pub(crate) batch: bool,
    /// The build of the front end to run (what the CPU has and the options allow).
    pub(crate) level: Level,
    /// Flat frames ([`flat_frame`]): the colours of the triangles binned by reference are
    /// computed here, eight per shader call, rather than in every tile that draws them.
    pub(crate) colors: Option<FlatColors<'a>>,
}

crate::simd::dispatch! {
    /// The front end of one chunk: source triangles `range` validated, classified, set up and
    /// binned into `chunk`, in the build `fp.level` names (see [`front_end_impl`]).
    pub(crate) fn front_end(
        chunk: &mut ChunkBins,
        scene: &Scene,
        range: std::ops::Range<usize>,
        v: &Vertices,
        fp: &FrontParams<'_>,
    ) = front_end_impl, level: fp.level;
}

/// The front end over `range`, in the lanes `F`: eight triangles at a time, classified together
/// by [`classify8`], except that a triangle it cannot decide (one to clip, one with a bad index
/// or a stored set-up, or a large one) takes [`front_one`]. Either way each triangle's verdict,
/// counters and bin entries are those of [`front_one`], in submission order. It pays even on a
/// mesh whose triangles are kept, empty or uncovered in no pattern: a batch's verdicts are
/// decided together, and only its kept and undecided lanes are visited one by one.
#[inline(always)]
pub(crate) fn front_end_impl<F: F8>(
    chunk: &mut ChunkBins,
    scene: &Scene,
    range: std::ops::Range<usize>,
    v: &Vertices,
    fp: &FrontParams<'_>,
) {
    chunk.clear();
    chunk.prepare_colors(range.clone(), fp.colors.is_some());
    let mut f = FrontState {
        // Samples off pixel centres may cover pixels of a tile whose centres the edges miss.
        slack: (fp.vp.sample_margin > 0) as i32,
        poly: Polygon::default(),
        st: FrontStats::default(),
    };
    let nv = v.screen.len();
    let mut src = range.start;
    while src < range.end {
        if range.end - src < 8 || !fp.batch {
            front_one::<F>(&mut f, chunk, scene, src, v, fp);
            src += 1;
            continue;
        }
        // The batch's lanes that classify8 can decide: valid indices, every corner inside
        // every plane, opaque without cut-outs (binned by reference). The last two tests only
        // where the frame has a corner outside, or a material with flags.
        let mut corners = Corners8::default();
        let mut plain = 0u32;
        for l in 0..8 {
            let t = scene.triangles[src + l];
            let [i0, i1, i2] = [t[0] as usize, t[1] as usize, t[2] as usize];
            if i0 >= nv || i1 >= nv || i2 >= nv {
                continue;
            }
            if fp.any_outside && v.outcode[i0] | v.outcode[i1] | v.outcode[i2] != 0
                || fp.any_flags && fp.mat_flags[scene.material_of(src + l) as usize] != 0
            {
                continue;
            }
            corners.set(0, l, &v.screen[i0]);
            corners.set(1, l, &v.screen[i1]);
            corners.set(2, l, &v.screen[i2]);
            plain |= 1 << l;
        }
        let (verdicts, bbox) = classify8::<F>(&corners, &fp.vp, fp.cull_back, fp.drop_uncovered);
        // The lanes classify8 decided are counted by their masks; the others take
        // `front_one`, in submission order among the kept ones.
        let fallback = (!plain | verdicts.large) & 0xff;
        f.st.count8(&verdicts, plain);
        let mut todo = (verdicts.keep & plain) | fallback;
        while todo != 0 {
            let l = todo.trailing_zeros() as usize;
            todo &= todo - 1;
            if fallback >> l & 1 != 0 {
                front_one::<F>(&mut f, chunk, scene, src + l, v, fp);
                continue;
            }
            let b = [bbox[0][l], bbox[1][l], bbox[2][l], bbox[3][l]];
            // The corners again, re-ordered by `classify_binned` (classify8 keeps no
            // re-ordered copy), only for a box spanning several tiles.
            let setup = || {
                let sv = source_corners(&v.screen, &scene.triangles[src + l])
                    .expect("a plain lane's indices were checked");
                raster_setup(&classify_binned(sv, &fp.vp), &fp.vp, 0)
            };
            bin_by_ref(chunk, fp, f.slack, src + l, b, setup);
        }
        src += 8;
    }
    if let Some(colors) = &fp.colors {
        // The colours of the triangles binned by reference, eight per shader call.
        let pending = std::mem::take(&mut chunk.pending);
        for b in pending.chunks(8) {
            let src = std::array::from_fn(|l| b[l.min(b.len() - 1)] as usize);
            let c = colors.of_sources8::<F>(src);
            for (&s, &c) in b.iter().zip(&c) {
                chunk.set_color(s as usize, c);
            }
        }
        chunk.pending = pending;
    }
    chunk.finish(&fp.grid);
    let bins = chunk.stats.bin_entries;
    chunk.stats = f.st;
    chunk.stats.bin_entries = bins;
}

/// What the front end carries from triangle to triangle.
pub(crate) struct FrontState {
    /// `slack` of [`ChunkBins::push`].
    slack: i32,
    /// The clipper's output, reused.
    poly: Polygon,
    /// The counters so far.
    st: FrontStats,
}

impl FrontStats {
    /// Counts a rejection.
    #[inline(always)]
    fn count(&mut self, e: Rejected) {
        match e {
            Rejected::Degenerate => self.degenerate += 1,
            Rejected::BackFace => self.backface += 1,
            Rejected::NoSamples => self.no_samples += 1,
            Rejected::NonFinite => self.nonfinite += 1,
        }
    }

    /// Counts the verdicts of `classify8` in the lanes `lanes` (the undecided ones, `large`,
    /// are counted where `front_one` takes them).
    #[inline(always)]
    fn count8(&mut self, v: &Verdicts8, lanes: u32) {
        let n = |m: u32| u64::from((m & lanes).count_ones());
        self.input += n(!v.large);
        self.setup += n(v.keep);
        self.uncovered += n(v.uncovered);
        self.degenerate += n(v.degenerate);
        self.backface += n(v.backface);
        self.no_samples += n(v.no_samples);
        self.nonfinite += n(v.nonfinite);
    }
}

/// Bins source triangle `src`, classified with pixel box `bbox`, by reference. Its raster
/// set-up (`setup`) is made only for a box spanning several tiles, to skip those its edges
/// miss. In a flat frame it also joins the chunk's triangles whose colours are pending.
#[inline(always)]
pub(crate) fn bin_by_ref(
    chunk: &mut ChunkBins,
    fp: &FrontParams<'_>,
    slack: i32,
    src: usize,
    bbox: [i32; 4],
    setup: impl FnOnce() -> TriSetup,
) {
    chunk.push_source(src as u32, bbox, &fp.grid, slack, setup);
    if fp.colors.is_some() {
        chunk.pending.push(src as u32);
    }
}

/// The front end of source triangle `src` alone: validation, the trivial reject against the
/// outcodes, then classification and binning by reference, or set-up and storing (clipped
/// pieces, cut-out and transparent triangles).
#[inline(always)]
pub(crate) fn front_one<F: F8>(
    f: &mut FrontState,
    chunk: &mut ChunkBins,
    scene: &Scene,
    src: usize,
    v: &Vertices,
    fp: &FrontParams<'_>,
) {
    let (vp, grid, cull_back) = (&fp.vp, &fp.grid, fp.cull_back);
    let slack = f.slack;
    let st = &mut f.st;
    st.input += 1;
    let t = scene.triangles[src];
    let Some(sv) = source_corners(&v.screen, &t) else {
        st.invalid += 1;
        return;
    };
    let [i0, i1, i2] = [t[0] as usize, t[1] as usize, t[2] as usize];
    let (o0, o1, o2) = (v.outcode[i0], v.outcode[i1], v.outcode[i2]);
    if (o0 | o1 | o2) & OUT_NONFINITE != 0 {
        st.nonfinite += 1;
        return;
    }
    if o0 & o1 & o2 != 0 {
        st.culled_outside += 1;
        return;
    }
    let flags = fp.mat_flags[scene.material_of(src) as usize];
    let emit = |sv: [SetupVertex; 3], st: &mut FrontStats, chunk: &mut ChunkBins| match setup_stored(
        sv, vp, cull_back, src as u32, flags,
    ) {
        Ok((ts, ta, key)) => {
            st.setup += 1;
            chunk.push(ts, ta, key, grid, slack, flags & FLAG_TRANSPARENT != 0)
        }
        Err(e) => st.count(e),
    };
    if o0 | o1 | o2 == 0 {
        if flags != 0 {
            // Cut-out and transparent triangles are stored set-up.
            emit(sv, st, chunk);
            return;
        }
        match classify(sv, vp, cull_back) {
            Ok(c) if fp.drop_uncovered && !covers_a_centre(&c, vp) => st.uncovered += 1,
            Ok(c) => {
                st.setup += 1;
                bin_by_ref(chunk, fp, slack, src, c.bbox, || raster_setup(&c, vp, 0));
            }
            Err(e) => st.count(e),
        }
    } else {
        st.clipped += 1;
        let clip64 = |i: usize| {
            let c = clip_of(scene.positions[i], fp.eye, &fp.eye_rel_clip);
            if c.is_finite() {
                c.as_dvec4()
            } else {
                transform64(scene.positions[i], fp.eye, &fp.eye_rel_clip)
            }
        };
        // Corners outside a plane have garbage screen vertices, but the clipper never marks
        // them as originals.
        let originals = [v.screen[i0], v.screen[i1], v.screen[i2]];
        if clip_triangle([clip64(i0), clip64(i1), clip64(i2)], vp, &mut f.poly) {
            for fan in f.poly.fan() {
                let sv = fan.map(|c| SetupVertex::clipped(&c, &originals, vp));
                emit(sv, st, chunk);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::bins::chunk::TriRef;
    use crate::scene::demo::Lcg;
    use crate::scene::Material;
    use crate::simd::Simd;
    use crate::{auto_tile_size, Camera, RenderOptions, Renderer};

    #[test]
    fn automatic_tile_size_switches_at_one_and_a_half_and_four_triangles_per_32_pixel_tile() {
        // 1920 x 1080: 60 x 34 = 2,040 tiles of 32 pixels.
        assert_eq!(auto_tile_size(0, 1920, 1080), 32);
        assert_eq!(auto_tile_size(3_059, 1920, 1080), 32);
        assert_eq!(auto_tile_size(3_060, 1920, 1080), 48);
        assert_eq!(auto_tile_size(8_159, 1920, 1080), 48);
        assert_eq!(auto_tile_size(8_160, 1920, 1080), 64);
        assert_eq!(auto_tile_size(1_000_000, 1920, 1080), 64);
        // Partial tiles count as tiles; one 8 x 8 target is one tile.
        assert_eq!(auto_tile_size(1, 8, 8), 32);
        assert_eq!(auto_tile_size(2, 8, 8), 48);
        assert_eq!(auto_tile_size(3, 8, 8), 48);
        assert_eq!(auto_tile_size(4, 8, 8), 64);
        assert_eq!(auto_tile_size(usize::MAX, 8192, 8192), 64);
        let fixed = RenderOptions {
            tile_size: Some(16),
            ..RenderOptions::default()
        };
        assert_eq!(fixed.tile_for(0, 1920, 1080), 16);
        assert_eq!(RenderOptions::default().tile_for(8_160, 1920, 1080), 64);
    }

    /// Triangles of every kind the front end tells apart, shuffled, so that batches of eight
    /// mix them: sub-pixel, small, large (beyond `classify8`'s bounds), degenerate, crossing
    /// the near plane, outside, with a NaN corner or a bad index, transparent.
    fn mixed_scene(seed: u64) -> Scene {
        let mut rng = Lcg::new(seed);
        let mut r = || rng.next_f32();
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for i in 0..3000 {
            let c = Vec3::new(r() * 4.0 - 2.0, r() * 3.0 - 1.5, r() * 4.0 - 3.0);
            let size = match i % 5 {
                0 => 0.0005,
                1 => 0.003,
                2 => 0.05,
                3 => 3.0,
                _ => 0.0,
            };
            let base = positions.len() as u32;
            for _ in 0..3 {
                let d = Vec3::new(r() - 0.5, r() - 0.5, r() - 0.5) * size;
                positions.push(if i % 97 == 0 { Vec3::NAN } else { c + d });
            }
            triangles.push([base, base + 1, base + 2]);
        }
        let mut s = Scene::from_triangles(positions, triangles).unwrap();
        // Indices past the vertices, which `Scene::validate` would refuse but a caller's
        // scene may hold: the front end drops them.
        for t in s.triangles.iter_mut().step_by(89) {
            t[2] = 1 << 30;
        }
        s.materials.push(Material {
            opacity: 0.5,
            ..Material::diffuse("glass", Vec3::ONE)
        });
        s.triangle_materials = (0..s.triangles.len() as u32)
            .map(|i| (i % 13 == 0) as u32)
            .collect();
        s
    }

    /// Every bin of every chunk, opaque and transparent, and the stored set-ups.
    type Binned = (
        Vec<Vec<TriRef>>,
        Vec<Vec<TriRef>>,
        Vec<TriSetup>,
        FrontStats,
    );

    fn binned(r: &mut Renderer, scene: &Scene, cam: &Camera, drop_uncovered: bool) -> Binned {
        let (grid, _, n, stats) = r.front(scene, cam, 320, 200, drop_uncovered, None).unwrap();
        let chunks = &r.chunks[..n];
        let bins = |f: &dyn Fn(&ChunkBins, usize) -> Vec<TriRef>| {
            (0..grid.count())
                .flat_map(|t| chunks.iter().map(move |c| f(c, t)))
                .collect()
        };
        (
            bins(&|c, t| c.bin(t).to_vec()),
            bins(&|c, t| c.transparent_bin(t).to_vec()),
            chunks.iter().flat_map(|c| c.tris.iter().copied()).collect(),
            stats.front,
        )
    }

    #[test]
    fn eight_at_a_time_bins_exactly_what_one_at_a_time_does() {
        let cam = Camera {
            eye: Vec3::new(0.0, 0.0, 1.0),
            target: Vec3::new(0.0, 0.0, -1.0),
            up: Vec3::Y,
            fov_y_deg: 60.0,
            near: 0.05,
            far: 10.0,
        };
        for seed in [1, 2] {
            let scene = mixed_scene(seed);
            for (simd, cull, samples, bits) in [
                (Simd::Auto, false, 1, 8),
                (Simd::Baseline, true, 1, 4),
                (Simd::Auto, false, 4, 8),
            ] {
                let mut r = Renderer::new(RenderOptions {
                    threads: 2,
                    simd,
                    cull_back_faces: cull,
                    samples,
                    subpixel_bits: bits,
                    ..RenderOptions::default()
                })
                .unwrap();
                for drop_uncovered in [true, false] {
                    r.batch_front = false;
                    let one = binned(&mut r, &scene, &cam, drop_uncovered);
                    r.batch_front = true;
                    let eight = binned(&mut r, &scene, &cam, drop_uncovered);
                    let st = &one.3;
                    let what = format!("seed {seed} {simd:?} cull {cull} samples {samples}");
                    assert_eq!(eight, one, "{what}");
                    // Every kind occurred, so every verdict was compared.
                    for (n, kind) in [
                        (st.setup, "set up"),
                        (st.no_samples, "empty"),
                        (st.clipped, "clipped"),
                        (st.invalid, "bad index"),
                        (st.nonfinite, "NaN"),
                        (st.degenerate, "degenerate"),
                        (st.culled_outside, "outside"),
                    ] {
                        assert!(n > 0, "no triangle {kind}: {st:?} ({what})");
                    }
                    if drop_uncovered && samples == 1 {
                        assert!(st.uncovered > 0, "{st:?} ({what})");
                    }
                    if cull {
                        assert!(st.backface > 0, "{st:?} ({what})");
                    }
                }
            }
        }
    }

    /// A frame with no corner outside a plane and no flagged material: the batch then skips
    /// the outcode and material tests, and still bins what one at a time does.
    #[test]
    fn eight_at_a_time_needs_no_outcode_or_material_test_where_the_frame_has_none() {
        let cam = Camera {
            eye: Vec3::ZERO,
            target: Vec3::new(0.0, 0.0, -1.0),
            up: Vec3::Y,
            fov_y_deg: 60.0,
            near: 0.05,
            far: 10.0,
        };
        let mut rng = Lcg::new(7);
        let mut r = || rng.next_f32();
        let (mut positions, mut triangles) = (Vec::new(), Vec::new());
        for i in 0..2000u32 {
            let c = Vec3::new(r() - 0.5, r() - 0.5, -2.0 - r());
            let size = [0.0005, 0.003, 0.05, 0.0][i as usize % 4];
            for _ in 0..3 {
                positions.push(c + Vec3::new(r() - 0.5, r() - 0.5, r() - 0.5) * size);
            }
            triangles.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        let scene = Scene::from_triangles(positions, triangles).unwrap();
        let mut r = Renderer::new(RenderOptions {
            threads: 2,
            ..RenderOptions::default()
        })
        .unwrap();
        r.batch_front = false;
        let one = binned(&mut r, &scene, &cam, true);
        assert!(
            r.verts.outcode.iter().all(|&o| o == 0),
            "a corner lies outside"
        );
        r.batch_front = true;
        let eight = binned(&mut r, &scene, &cam, true);
        assert_eq!(eight, one);
        let st = &one.3;
        for (n, kind) in [
            (st.setup, "set up"),
            (st.uncovered, "uncovered"),
            (st.degenerate, "degenerate"),
        ] {
            assert!(n > 0, "no triangle {kind}: {st:?}");
        }
    }
}
