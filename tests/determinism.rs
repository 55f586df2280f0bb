//! The output never depends on the thread count or the tile size: same input, same bytes.

mod support;
use support::*;

fn check(scene: &tegula::Scene, cam: &tegula::Camera, w: u32, h: u32) {
    let base = render(scene, cam, w, h, 1, 64);
    for (threads, tile) in [(2, 64), (1, 16), (2, 32), (2, 128), (3, 24)] {
        let fb = render(scene, cam, w, h, threads, tile);
        assert!(
            fb.color == base.color,
            "colour differs at threads={threads} tile={tile}"
        );
        assert!(
            fb.depth == base.depth,
            "depth differs at threads={threads} tile={tile}"
        );
    }
}

#[test]
fn shared_models_are_byte_identical_across_threads_and_tiles() {
    for rel in ["spot/cow.obj", "teapot/teapot.obj", "spider/spider.obj"] {
        let p = find_model(rel).expect("committed model");
        let s = load_spec(&p);
        check(&s, &spec_camera(&s), 331, 197);
    }
}

#[test]
fn textured_scene_with_point_lights_is_byte_identical() {
    let (scene, cam) = tegula::demo::demo_scene();
    check(&scene, &cam, 400, 225);
    let p = find_model("spider/spider.obj").unwrap();
    let s = tegula::load_obj(&p, &tegula::LoadOptions::default())
        .unwrap()
        .scene;
    check(&s, &spec_camera(&s), 256, 256);
}
