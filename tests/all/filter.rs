//! Texture filtering (`RenderOptions::filter`): mip-mapping removes the aliasing of minified
//! textures, leaves magnified ones bit-identical to bilinear, and keeps forward == deferred and
//! thread-count determinism.

use crate::support::{checker_ground, differing_pixels, render_with, unlit};
use tegula::glam::{Vec2, Vec3};
use tegula::oracle::srgb_to_linear_table;
use tegula::{
    Camera, Encoding, Filter, Framebuffer, Material, RenderOptions, Scene, SceneBuilder, Shading,
};

const LIGHT: [u8; 3] = [230, 230, 230];
const DARK: [u8; 3] = [20, 20, 20];

fn opts(filter: Filter) -> RenderOptions {
    RenderOptions {
        threads: 2,
        encoding: Encoding::Linear,
        filter,
        ..RenderOptions::default()
    }
}

/// A 2×2 square at z = 0 facing +z, `repeat` checker periods across it; `None`: untextured,
/// with the checker's linear average as its diffuse colour (the ideal minified result).
fn facing_quad(repeat: f32, textured: bool) -> Scene {
    let mut b = SceneBuilder::new();
    let lut = srgb_to_linear_table();
    let m = if textured {
        let tex = b.texture(tegula::demo::checker(64, 8, LIGHT, DARK));
        b.material(Material {
            diffuse: Vec3::ONE,
            diffuse_map: Some(tex),
            ..Material::default()
        })
    } else {
        b.material(Material {
            diffuse: Vec3::splat((lut[LIGHT[0] as usize] + lut[DARK[0] as usize]) / 2.0),
            ..Material::default()
        })
    };
    let v = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(x, y): (f32, f32)| {
        let uv = Vec2::new((x + 1.0) / 2.0, (y + 1.0) / 2.0) * repeat;
        b.vertex(Vec3::new(x, y, 0.0), Some(Vec3::Z), Some(uv))
    });
    b.triangle([v[0], v[1], v[2]], m);
    b.triangle([v[0], v[2], v[3]], m);
    b.build(unlit()).unwrap()
}

/// Looks straight at the quad, which fills the view.
fn facing_camera() -> Camera {
    Camera {
        eye: Vec3::new(0.0, 0.0, 1.5),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 60.0,
        near: 0.1,
        far: 10.0,
    }
}

/// RMS difference of the red channel, and the red channel's variance, over all pixels.
fn rms_and_variance(a: &Framebuffer, reference: &Framebuffer) -> (f64, f64) {
    let n = a.color.len() as f64;
    let mean = a.color.iter().map(|p| p[0] as f64).sum::<f64>() / n;
    let var = a
        .color
        .iter()
        .map(|p| (p[0] as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    let se = a
        .color
        .iter()
        .zip(&reference.color)
        .map(|(p, q)| (p[0] as f64 - q[0] as f64).powi(2))
        .sum::<f64>();
    ((se / n).sqrt(), var)
}

#[test]
fn mip_removes_the_aliasing_of_a_minified_checkerboard() {
    // 64 periods of a 64-texel checker over ~128 px: ~28 texels per pixel (LOD ≈ 4.8), cells
    // of 8 texels are a third of a pixel wide.
    let (w, h) = (128, 128);
    let cam = facing_camera();
    let flat = render_with(
        &facing_quad(64.0, false),
        &cam,
        w,
        h,
        opts(Filter::Bilinear),
    );
    assert!(
        flat.color.iter().all(|p| p == &flat.color[0]),
        "quad fills the view"
    );
    let s = facing_quad(64.0, true);
    let mip = render_with(&s, &cam, w, h, opts(Filter::Mip));
    let bil = render_with(&s, &cam, w, h, opts(Filter::Bilinear));
    let near = render_with(&s, &cam, w, h, opts(Filter::Nearest));
    let (e_mip, v_mip) = rms_and_variance(&mip, &flat);
    let (e_bil, v_bil) = rms_and_variance(&bil, &flat);
    let (e_near, _) = rms_and_variance(&near, &flat);
    eprintln!("rms vs flat: mip {e_mip:.2}, bilinear {e_bil:.2}, nearest {e_near:.2}; variance mip {v_mip:.2}, bilinear {v_bil:.2}");
    assert!(e_mip < 3.0, "mip rms {e_mip}");
    assert!(e_bil > 20.0, "bilinear should alias, rms {e_bil}");
    assert!(e_mip * 10.0 < e_bil);
    assert!(v_mip * 100.0 < v_bil);
    assert!(e_near > 20.0);
}

#[test]
fn mip_lowers_the_error_of_the_receding_plane_far_away() {
    let (s, cam) = checker_ground();
    let (w, h) = (320, 240);
    let mip = render_with(&s, &cam, w, h, opts(Filter::Mip));
    let bil = render_with(&s, &cam, w, h, opts(Filter::Bilinear));
    let lut = srgb_to_linear_table();
    let avg = Encoding::Linear.encode((lut[LIGHT[0] as usize] + lut[DARK[0] as usize]) / 2.0);
    let covered = |fb: &Framebuffer, i: usize| fb.depth.as_ref().unwrap()[i] < 1.0;
    // The ten rows below the plane's far edge: 15 to 40 units away, a pixel spans 6 to 50
    // texels vertically there (the isotropic LOD follows the longer axis).
    let top = (0..(w * h) as usize).find(|&i| covered(&mip, i)).unwrap() / w as usize;
    let err = |fb: &Framebuffer| {
        let (mut se, mut n) = (0.0f64, 0usize);
        for i in top * w as usize..(top + 10) * w as usize {
            if covered(fb, i) {
                se += (fb.color[i][0] as f64 - avg as f64).powi(2);
                n += 1;
            }
        }
        assert!(n > 1000, "{n} far pixels");
        (se / n as f64).sqrt()
    };
    let (e_mip, e_bil) = (err(&mip), err(&bil));
    eprintln!("far plane rms vs average: mip {e_mip:.2}, bilinear {e_bil:.2}");
    assert!(
        e_mip < 20.0 && e_mip * 4.0 < e_bil,
        "mip {e_mip}, bilinear {e_bil}"
    );
}

#[test]
fn magnified_textures_are_bilinear_exactly_under_mip() {
    // One period over ~128 px: 64 texels → about half a texel per pixel (LOD < 0).
    let (w, h) = (128, 128);
    let s = facing_quad(1.0, true);
    let cam = facing_camera();
    let mip = render_with(&s, &cam, w, h, opts(Filter::Mip));
    let bil = render_with(&s, &cam, w, h, opts(Filter::Bilinear));
    assert!(
        mip.color == bil.color,
        "magnified: mip differs from bilinear"
    );
    // Nearest gives only the two texel colours; bilinear blends at cell edges.
    let near = render_with(&s, &cam, w, h, opts(Filter::Nearest));
    let distinct = |fb: &Framebuffer| {
        let mut c: Vec<[u8; 4]> = fb.color.clone();
        c.sort();
        c.dedup();
        c.len()
    };
    assert_eq!(distinct(&near), 2);
    assert!(distinct(&bil) > 2);

    // The receding plane: its magnified lower part is bilinear, its minified far part is not.
    let (s, cam) = checker_ground();
    let (w, h) = (320, 240);
    let mip = render_with(&s, &cam, w, h, opts(Filter::Mip));
    let bil = render_with(&s, &cam, w, h, opts(Filter::Bilinear));
    let row = |fb: &Framebuffer, y: usize| fb.color[y * w as usize..(y + 1) * w as usize].to_vec();
    // A pixel spans one texel vertically about 5.7 units away, ~147 rows down (isotropic LOD:
    // the longer, vertical derivative decides); below that, LOD < 0 and mip is bilinear.
    let last = (0..h as usize)
        .rev()
        .find(|&y| row(&mip, y) != row(&bil, y));
    assert!(
        last.is_some_and(|y| (135..160).contains(&y)),
        "lowest row where mip differs from bilinear: {last:?}"
    );
}

#[test]
fn forward_and_deferred_agree_to_the_byte_with_every_filter() {
    let (ground, gcam) = checker_ground();
    let (demo, dcam) = tegula::demo::demo_scene();
    for (name, s, cam) in [("ground", &ground, &gcam), ("demo", &demo, &dcam)] {
        for filter in Filter::ALL {
            let o = |shading| RenderOptions {
                shading,
                encoding: Encoding::Srgb,
                ..opts(filter)
            };
            let d = render_with(s, cam, 256, 192, o(Shading::Deferred));
            let f = render_with(s, cam, 256, 192, o(Shading::Forward));
            let differ = differing_pixels(&d, &f);
            assert_eq!(differ, 0, "{name} {}: {differ} px differ", filter.name());
        }
    }
}

#[test]
fn mip_rendering_is_deterministic_across_threads_and_tiles() {
    let (ground, gcam) = checker_ground();
    let (demo, dcam) = tegula::demo::demo_scene();
    for (name, s, cam) in [("ground", &ground, &gcam), ("demo", &demo, &dcam)] {
        let one = render_with(
            s,
            cam,
            256,
            192,
            RenderOptions {
                threads: 1,
                ..opts(Filter::Mip)
            },
        );
        for (threads, tile) in [(2, 64), (2, 16), (1, 32)] {
            let o = RenderOptions {
                threads,
                tile_size: Some(tile),
                ..opts(Filter::Mip)
            };
            let other = render_with(s, cam, 256, 192, o);
            assert!(
                one.color == other.color,
                "{name}: {threads} threads, tile {tile}"
            );
            assert!(one.depth == other.depth);
        }
    }
}
