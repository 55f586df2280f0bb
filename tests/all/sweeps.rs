//! The stability sweeps (see `tests/all/support/sweeps.rs`): tegula's error stays at its floor
//! across each range, where the naive float rasterizer's grows. `benches/sweeps.rs` charts the
//! same functions for the README.

use crate::support::sweeps::*;
use crate::support::*;
use tegula::DepthFormat;

#[test]
fn distance_from_the_origin_changes_nothing_up_to_1e7() {
    let s = load_spec(&find_model("spot/cow.obj").unwrap());
    let c = spec_camera(&s);
    let mut naive_worst = 0.0f64;
    for d in [1.0, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7] {
        let (t, n) = distance_error(&s, &c, d);
        assert_eq!(t, 0.0, "tegula at distance {d}: {t}");
        naive_worst = naive_worst.max(n);
    }
    // The baseline really fails there (otherwise the sweep would test nothing).
    assert!(naive_worst > 0.05, "naive worst {naive_worst}");
}

#[test]
fn slivers_up_to_aspect_1e6_leave_no_hole_and_no_double_hit() {
    let mut naive_errors = 0;
    for aspect in [1e1, 1e2, 1e3, 1e4, 1e5, 1e6] {
        let (centres, t, n) = sliver_errors(aspect);
        assert!(centres > 500, "{centres}");
        assert_eq!(t, 0, "tegula at aspect {aspect}: {t} of {centres}");
        naive_errors += n;
    }
    assert!(naive_errors > 0);
}

#[test]
fn reversed_z_never_z_fights_from_near_far_1e2_to_1e7() {
    for ratio in [1e2, 1e3, 1e4, 1e5, 1e6, 1e7] {
        assert_eq!(
            zfight_pixels(ratio, Some(DepthFormat::D32fRev)),
            0,
            "ratio {ratio}"
        );
    }
    // The fixed formats fail where their precision runs out.
    let all = (W * H) as usize;
    assert!(zfight_pixels(1e4, Some(DepthFormat::D16)) > all / 10);
    assert!(zfight_pixels(1e6, Some(DepthFormat::D32f)) > all / 10);
    assert!(zfight_pixels(1e6, None) > all / 10);
    assert_eq!(zfight_pixels(1e2, Some(DepthFormat::D24)), 0);
}

#[test]
fn walking_through_a_mesh_across_the_near_plane_stays_exact() {
    let s = load_spec(&find_model("spot/cow.obj").unwrap());
    let b = s.bounds.unwrap();
    let bvh = tegula::Bvh::build(&s);
    let mut naive_bad = 0;
    // From outside, through the body, out the other side: the near plane cuts the mesh on
    // most of the steps.
    for k in 0..=12 {
        let cam = walk_camera(&b, k as f32 / 12.0);
        let (unexplained, nonfinite, naive) = near_plane_step(&s, &bvh, &cam);
        assert_eq!(unexplained, 0, "step {k}");
        assert_eq!(nonfinite, 0, "step {k}");
        naive_bad += naive;
    }
    assert!(naive_bad > 100, "naive {naive_bad}");
}
