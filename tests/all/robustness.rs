//! Bad input through the library API: a clear error or a documented fallback, never a panic.

use tegula::glam::Vec3;
use tegula::{Camera, Error, Framebuffer, RenderOptions, Renderer, Scene, Target};

fn cam() -> Camera {
    Camera {
        eye: Vec3::new(0.0, 0.0, 3.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 50.0,
        near: 0.1,
        far: 10.0,
    }
}

fn tri() -> Scene {
    Scene::from_triangles(
        vec![Vec3::new(-1.0, -1.0, 0.0), Vec3::X, Vec3::Y],
        vec![[0, 1, 2]],
    )
    .unwrap()
}

#[test]
fn target_sizes_are_checked_before_allocating() {
    for (w, h) in [
        (0, 10),
        (10, 0),
        (0, 0),
        (100_000, 100_000),
        (u32::MAX, 1),
        (8193, 8),
    ] {
        assert!(
            matches!(
                Framebuffer::new(w, h, true),
                Err(Error::InvalidParameter(_))
            ),
            "{w}x{h}"
        );
    }
    let mut color = vec![[0u8; 4]; 99];
    assert!(
        Target::new(10, 10, &mut color, None).is_err(),
        "too small a colour buffer"
    );
    let mut color = vec![[0u8; 4]; 100];
    let mut depth = vec![0f32; 3];
    assert!(
        Target::new(10, 10, &mut color, Some(&mut depth)).is_err(),
        "too small a depth buffer"
    );
    // Largest supported size renders.
    assert!(Framebuffer::new(8192, 2, false).is_ok());
}

#[test]
fn hand_built_targets_with_short_buffers_are_errors() {
    // `Target`'s fields are public, so a caller can skip `Target::new`'s checks; the tile
    // windows index the buffers by the stated size, so rendering must refuse them.
    let mut r = Renderer::new(RenderOptions::default()).unwrap();
    let (scene, camera) = (tri(), cam());
    for raytrace in [false, true] {
        let bvh = tegula::Bvh::build(&scene);
        let mut render = |t: Target<'_>| {
            if raytrace {
                r.raytrace_into(&scene, &bvh, &camera, t)
            } else {
                r.render_into(&scene, &camera, t)
            }
        };
        let mut color = vec![[7u8; 4]; 100 * 60 - 1];
        let short_color = Target {
            width: 100,
            height: 60,
            color: &mut color,
            depth: None,
        };
        assert!(matches!(
            render(short_color),
            Err(Error::InvalidParameter(_))
        ));
        assert!(color.iter().all(|&p| p == [7; 4]), "nothing written");
        let mut color = vec![[7u8; 4]; 100 * 60];
        let mut depth = vec![2.0f32; 100 * 59];
        let short_depth = Target {
            width: 100,
            height: 60,
            color: &mut color,
            depth: Some(&mut depth),
        };
        assert!(matches!(
            render(short_depth),
            Err(Error::InvalidParameter(_))
        ));
        assert!(depth.iter().all(|&d| d == 2.0), "nothing written");
        // A longer buffer than needed is drawn into its first `width * height` pixels only.
        let mut color = vec![[7u8; 4]; 100 * 60 + 5];
        let long = Target {
            width: 100,
            height: 60,
            color: &mut color,
            depth: None,
        };
        render(long).unwrap();
        assert!(color[..6000].iter().any(|&p| p != [7; 4]), "drawn");
        assert!(color[6000..].iter().all(|&p| p == [7; 4]), "tail untouched");
    }
}

#[test]
fn tile_sizes_and_threads_are_checked() {
    for tile in [0, 4, 12, 136, 256, u32::MAX] {
        let r = Renderer::new(RenderOptions {
            tile_size: Some(tile),
            ..RenderOptions::default()
        });
        assert!(matches!(r, Err(Error::InvalidParameter(_))), "tile {tile}");
    }
    assert!(Renderer::new(RenderOptions {
        threads: 100_000,
        ..RenderOptions::default()
    })
    .is_err());
    for tile in [8, 16, 24, 64, 120, 128] {
        assert!(Renderer::new(RenderOptions {
            tile_size: Some(tile),
            ..RenderOptions::default()
        })
        .is_ok());
    }
}

#[test]
fn inconsistent_scenes_are_errors_not_panics() {
    let mut r = Renderer::new(RenderOptions::default()).unwrap();
    let mut fb = Framebuffer::new(16, 16, false).unwrap();
    let mut s = tri();
    s.normals = tegula::Normals::PerVertex(vec![Vec3::Z; 2]);
    assert!(r.render(&s, &cam(), &mut fb).is_err(), "normals length");
    let mut s = tri();
    s.triangle_materials = vec![5];
    assert!(r.render(&s, &cam(), &mut fb).is_err(), "material id");
    let mut s = tri();
    s.materials.clear();
    assert!(r.render(&s, &cam(), &mut fb).is_err(), "no material");
    let mut s = tri();
    s.texcoords = Some(vec![]);
    assert!(r.render(&s, &cam(), &mut fb).is_err(), "texcoords length");
    let mut s = tri();
    s.materials[0].diffuse_map = Some(3);
    assert!(r.render(&s, &cam(), &mut fb).is_err(), "missing texture");
    let mut s = tri();
    // `Texture::new` would refuse it; the public fields can still be edited afterwards.
    let mut bad = tegula::Texture::new(4, 4, vec![[0; 4]; 16], "bad").unwrap();
    bad.texels.truncate(3);
    s.textures.push(bad);
    assert!(r.render(&s, &cam(), &mut fb).is_err(), "texel count");
    // Out-of-range vertex indices are dropped per triangle (counted), not an error.
    let mut s = tri();
    s.triangles.push([0, 7, 1]);
    if let tegula::Normals::PerTriangle(n) = &mut s.normals {
        n.push(Vec3::Z);
    }
    let st = r.render(&s, &cam(), &mut fb).unwrap();
    assert_eq!(st.front.invalid, 1);
    // Building such a scene is an error (its face normals once indexed past the positions).
    assert!(
        tegula::Scene::from_triangles(vec![Vec3::ZERO; 3], vec![[0, 1, 7]]).is_err(),
        "index past the vertices"
    );
}

#[test]
fn hostile_lights_and_materials_render_without_nan_output() {
    let mut s = tri();
    s.materials[0].diffuse = Vec3::new(f32::NAN, f32::INFINITY, -1.0);
    s.materials[0].specular = Vec3::splat(f32::INFINITY);
    s.materials[0].shininess = f32::NAN;
    s.lights.directional[0].direction = Vec3::new(f32::NAN, 0.0, 0.0);
    for (p, r, i) in [
        (Vec3::NAN, 1.0, 1.0),
        (Vec3::ZERO, f32::INFINITY, 1.0),
        (Vec3::ZERO, 1.0, f32::NAN),
        (Vec3::new(0.0, 0.0, 0.0), 1e30, 1e30),
        (Vec3::Z * 3.0, 0.0, 1.0),
    ] {
        s.lights.points.push(tegula::PointLight {
            position: p,
            color: Vec3::ONE,
            intensity: i,
            radius: r,
        });
    }
    let mut r = Renderer::new(RenderOptions::default()).unwrap();
    let mut fb = Framebuffer::new(32, 32, true).unwrap();
    r.render(&s, &cam(), &mut fb).unwrap();
    // Alpha is always 255; depth always in [0, 1].
    assert!(fb.color.iter().all(|p| p[3] == 255));
    assert!(fb.depth.unwrap().iter().all(|d| (0.0..=1.0).contains(d)));
}

#[test]
fn empty_scene_renders_the_background() {
    let s = Scene::new();
    let mut r = Renderer::new(RenderOptions::default()).unwrap();
    let mut fb = Framebuffer::new(20, 10, true).unwrap();
    let st = r.render(&s, &cam(), &mut fb).unwrap();
    assert_eq!(st.front.input, 0);
    assert!(fb.color.iter().all(|p| *p == [0, 0, 0, 255]));
    assert!(fb.depth.unwrap().iter().all(|&d| d == 1.0));
}

#[test]
fn points_and_lines_only_file_loads_empty() {
    let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\np 1\nl 1 2 3\n";
    let l = tegula::parse_obj(
        obj,
        std::path::Path::new("pl.obj"),
        std::path::Path::new("."),
        &Default::default(),
    )
    .unwrap();
    assert_eq!(l.scene.triangle_count(), 0);
    assert!(l.warnings.iter().any(|w| w.contains("point/line")));
    assert!(l.warnings.iter().any(|w| w.contains("no triangles")));
}

#[test]
fn special_files_are_not_read() {
    // A hostile mtllib may name a device or a directory; it must not hang or be read.
    let obj = b"mtllib /dev/zero\nmtllib /\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    let l = tegula::parse_obj(
        obj,
        std::path::Path::new("x.obj"),
        std::path::Path::new("."),
        &Default::default(),
    )
    .unwrap();
    assert_eq!(l.scene.triangle_count(), 1);
    assert!(
        l.warnings
            .iter()
            .filter(|w| w.contains("unreadable"))
            .count()
            >= 1,
        "{:?}",
        l.warnings
    );
    assert!(tegula::load_obj("/dev/zero", &Default::default()).is_err());
    assert!(tegula::load_texture(std::path::Path::new("/dev/zero")).is_err());
}
