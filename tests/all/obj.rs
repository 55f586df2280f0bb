//! The OBJ/MTL loader: spec semantics, fallbacks for bad input, and agreement with tobj on
//! well-formed files.

use std::path::Path;

use crate::support::*;
use tegula::glam::Vec3;
use tegula::{parse_obj, Error, LoadOptions, Normals};

fn parse(text: &[u8]) -> tegula::Result<tegula::Loaded> {
    parse_obj(
        text,
        Path::new("test.obj"),
        Path::new("."),
        &LoadOptions::default(),
    )
}

#[test]
fn fan_triangulation_negative_indices_and_smooth_or_flat_faces() {
    let obj = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 1.5 0\nvn 0 1 0\nvn 0 0 3\n\
                f 1 2 3 4 5\n\
                f -5//-1 -4//-1 -3//-2\n";
    let l = parse(obj).unwrap();
    let s = &l.scene;
    // A pentagon becomes 3 triangles, plus one smooth triangle.
    assert_eq!(s.triangle_count(), 4);
    // Mixed smooth and flat faces: per-vertex normals, the flat ones got their own vertices.
    let Normals::PerVertex(n) = &s.normals else {
        panic!("expected per-vertex normals")
    };
    let t = s.triangles[0];
    assert_eq!(
        n[t[0] as usize],
        Vec3::Z,
        "flat face normal of the pentagon"
    );
    let t = s.triangles[3];
    assert_eq!(
        n[t[0] as usize],
        Vec3::new(0.0, 0.0, 3.0),
        "vn kept as given"
    );
    assert_eq!(n[t[2] as usize], Vec3::Y);
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
}

#[test]
fn faces_whose_vertex_normals_agree_make_a_flat_scene() {
    // Every face's corners share one normal (a flat-shaded export with its normals), and the
    // flat faces without any get their own: one normal per triangle, as given (not
    // normalized: shading normalizes).
    let obj = b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 2\nvn 1 0 0\n\
                f 1//1 2//1 3//1\n\
                f 1//2 3//2 4//2\n\
                f 2 3 4\n";
    let s = parse(obj).unwrap().scene;
    let Normals::PerTriangle(n) = &s.normals else {
        panic!("expected one normal per triangle, got {:?}", s.normals)
    };
    assert_eq!(n, &[Vec3::new(0.0, 0.0, 2.0), Vec3::X, Vec3::Z]);
    // Equal as values but for one component's sign bit: still equal corner normals.
    let signed = parse(b"v 0 0 0\nv 1 0 0\nv 1 1 0\nvn 0 0 1\nvn -0 0 1\nf 1//1 2//2 3//1\n")
        .unwrap()
        .scene;
    assert!(matches!(signed.normals, Normals::PerTriangle(_)));
    // One corner differs by one ulp: interpolated per pixel.
    let off = parse(b"v 0 0 0\nv 1 0 0\nv 1 1 0\nvn 0 0 1\nvn 0 0 1.0000001\nf 1//1 2//2 3//1\n")
        .unwrap()
        .scene;
    assert!(matches!(off.normals, Normals::PerVertex(_)));
    // A NaN normal equals nothing, itself included: not flat, and not silently replaced.
    let nan = parse(b"v 0 0 0\nv 1 0 0\nv 1 1 0\nvn nan 0 1\nf 1//1 2//1 3//1\n")
        .unwrap()
        .scene;
    assert!(matches!(nan.normals, Normals::PerVertex(_)));
}

#[test]
fn bad_faces_are_skipped_with_a_warning() {
    let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\n\
                f 1 2 0\nf 1 2 9\nf 1 2\nf 1 2 x\nf 1/0/1 2 3\nf 1 2 3\nl 1 2\np 1\n";
    let l = parse(obj).unwrap();
    assert_eq!(l.scene.triangle_count(), 1);
    let w = l.warnings.join("\n");
    assert!(w.contains("0, out of range"), "{w}");
    assert!(w.contains("fewer than 3"), "{w}");
    assert!(w.contains("point/line"), "{w}");
}

#[test]
fn malformed_vertices_are_errors_with_the_line() {
    for (text, line) in [
        (&b"v 1 2 3\nv 1 two 3\n"[..], 2),
        (b"v 1 2\n", 1),
        (b"v 0 0 0\nvn 1 0\n", 2),
        (b"vt\n", 1),
        (b"v 1 2 3\x00\x00\n", 1),
    ] {
        match parse(text) {
            Err(Error::Parse { line: l, .. }) => {
                assert_eq!(l, line, "{:?}", String::from_utf8_lossy(text))
            }
            other => panic!(
                "{:?}: expected a parse error, got {other:?}",
                String::from_utf8_lossy(text)
            ),
        }
    }
}

#[test]
fn odd_text_still_loads() {
    // CRLF, no final newline, comments, tabs, a UTF-8 BOM, a very long line, non-UTF-8 bytes in a
    // name, a face with 20000 corners.
    let mut obj = b"\xEF\xBB\xBF# comment\r\nv 0 0 0\r\nv\t1 0 0 # trailing\r\nv 0 1 0\r\no \xFF\xFE name\r\nf 1 2 3".to_vec();
    let s = parse(&obj).unwrap().scene;
    assert_eq!(s.triangle_count(), 1);
    obj.extend_from_slice(b"\n# ");
    obj.extend(std::iter::repeat_n(b'x', 1 << 20));
    obj.extend_from_slice(b"\n");
    let n = 20000;
    for i in 0..n {
        let a = i as f32 / n as f32 * std::f32::consts::TAU;
        obj.extend_from_slice(format!("v {} {} 0\n", a.cos(), a.sin()).as_bytes());
    }
    obj.extend_from_slice(b"f");
    for i in 0..n {
        obj.extend_from_slice(format!(" {}", 4 + i).as_bytes());
    }
    let s = parse(&obj).unwrap().scene;
    assert_eq!(s.triangle_count(), 1 + n - 2);
}

#[test]
fn utf16_with_bom_is_decoded() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    let mut le = vec![0xFF, 0xFE];
    le.extend(text.encode_utf16().flat_map(|u| u.to_le_bytes()));
    let mut be = vec![0xFE, 0xFF];
    be.extend(text.encode_utf16().flat_map(|u| u.to_be_bytes()));
    for bytes in [le, be] {
        assert_eq!(parse(&bytes).unwrap().scene.triangle_count(), 1);
    }
}

#[test]
fn nonfinite_positions_load_but_warn() {
    let l = parse(b"v nan 0 0\nv 1 0 0\nv 0 1 0\nv inf 0 0\nf 1 2 3\nf 2 3 4\n").unwrap();
    assert_eq!(l.scene.triangle_count(), 2);
    assert!(l.warnings.iter().any(|w| w.contains("NaN or infinite")));
    // Framing ignores them.
    let b = l.scene.bounds.unwrap();
    assert_eq!((b.min, b.max), (Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0)));
}

#[test]
fn missing_mtl_texture_and_material_fall_back() {
    let dir = std::env::temp_dir().join(format!("tegula-obj-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("m.mtl"),
        "newmtl red\nKd 1 0 0\nKs 1 2\nmap_Kd -s 1 1 1 .\\missing.png\nnewmtl glass\nd 0.25\nTr 0.5\nnewmtl bad\nmap_Kd corrupt.png\n",
    )
    .unwrap();
    std::fs::write(dir.join("corrupt.png"), b"\x89PNG not really").unwrap();
    std::fs::write(
        dir.join("m.obj"),
        "mtllib m.mtl nothere.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n\
         usemtl red\nf 1/1 2/1 3/1\nusemtl glass\nf 1 2 3\nusemtl bad\nf 1/1 2/1 3/1\nusemtl nosuch\nf 1 2 3\n",
    )
    .unwrap();
    let l = tegula::load_obj(dir.join("m.obj"), &LoadOptions::default()).unwrap();
    let w = l.warnings.join("\n");
    assert!(w.contains("nothere.mtl"), "{w}");
    assert!(w.contains("missing.png"), "{w}");
    assert!(w.contains("corrupt.png"), "{w}");
    assert!(w.contains("unknown material `nosuch`"), "{w}");
    assert!(w.contains("malformed `Ks`"), "{w}");
    let s = &l.scene;
    assert_eq!(s.triangle_count(), 4);
    let mat = |t: usize| &s.materials[s.material_of(t) as usize];
    assert_eq!(mat(0).diffuse, Vec3::X);
    assert_eq!(mat(0).diffuse_map, None, "missing texture dropped");
    assert_eq!(
        mat(0).specular,
        Vec3::ZERO,
        "malformed Ks keeps the default"
    );
    assert_eq!(mat(1).opacity, 0.25, "d wins over Tr");
    assert_eq!(mat(3).name, "default");
    // It still renders.
    let cam = spec_camera(s);
    let fb = render(s, &cam, 32, 32, 1, 16);
    assert!(fb.color.iter().any(|p| p[0] > 0));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn windows_texture_paths_resolve() {
    let p = find_model("spider/spider.obj").unwrap();
    let l = tegula::load_obj(&p, &LoadOptions::default()).unwrap();
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
    assert_eq!(
        l.scene.textures.len(),
        4,
        "4 materials used, each with its own map_Kd"
    );
}

#[test]
fn empty_and_unreadable_inputs() {
    let l = parse(b"").unwrap();
    assert_eq!(l.scene.triangle_count(), 0);
    assert!(l.scene.bounds.is_none());
    assert!(l.warnings.iter().any(|w| w.contains("no triangles")));
    assert!(matches!(
        tegula::load_obj("/nonexistent/x.obj", &LoadOptions::default()),
        Err(Error::Io { .. })
    ));
}

/// Positions and triangle counts agree with tobj on every well-formed model we have.
#[test]
fn agrees_with_tobj_on_shared_models() {
    let mut checked = 0;
    for rel in [
        "cube/cube.obj",
        "cornell_box/CornellBox-Original.obj",
        "teapot/teapot.obj",
        "spot/cow.obj",
        "spider/spider.obj",
        "transparency_d_tr/tr-and-d-issue-43.obj",
        "stanford_bunny/stanford-bunny.obj",
        "living_room/living_room.obj",
    ] {
        let Some(p) = find_model(rel) else { continue };
        let ours = load_spec(&p);
        let (models, _) = tobj::load_obj(
            &p,
            &tobj::LoadOptions {
                triangulate: true,
                single_index: true,
                ..Default::default()
            },
        )
        .unwrap();
        let tris: usize = models.iter().map(|m| m.mesh.indices.len() / 3).sum();
        assert_eq!(ours.triangle_count(), tris, "{rel}");
        // Same corner positions, triangle by triangle, in file order.
        let mut k = 0;
        for m in &models {
            let pos = &m.mesh.positions;
            for t in m.mesh.indices.chunks(3) {
                for (c, &i) in t.iter().enumerate() {
                    let want = Vec3::new(
                        pos[3 * i as usize],
                        pos[3 * i as usize + 1],
                        pos[3 * i as usize + 2],
                    );
                    let got = ours.positions[ours.triangles[k][c] as usize];
                    assert_eq!(got, want, "{rel} triangle {k} corner {c}");
                }
                k += 1;
            }
        }
        checked += 1;
    }
    assert!(checked >= 5);
}
