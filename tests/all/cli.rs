//! The `tegula` binary: the README's demo command, bench output, and clean failures.

use crate::support;
use std::process::Command;

fn tegula() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tegula"))
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("tegula-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn renders_the_demo_scene() {
    let out = tmp("demo.png");
    let st = tegula()
        .args([
            "render",
            "-o",
            out.to_str().unwrap(),
            "--width",
            "320",
            "--height",
            "180",
        ])
        .status()
        .unwrap();
    assert!(st.success());
    let (w, h, px) = support::read_png(&out);
    assert_eq!((w, h), (320, 180));
    // Several materials and coloured lights: many distinct colours, background at the top.
    let mut colours: Vec<[u8; 4]> = px.clone();
    colours.sort_unstable();
    colours.dedup();
    assert!(colours.len() > 500, "only {} colours", colours.len());
    assert_eq!(px[0], [0, 0, 0, 255]);
}

#[test]
fn bench_writes_the_spec_outputs() {
    let model = support::find_model("cube/cube.obj").unwrap();
    let prefix = tmp("cube");
    let out = tegula()
        .args([
            "bench",
            model.to_str().unwrap(),
            "--width",
            "64",
            "--height",
            "48",
            "--frames",
            "3",
        ])
        .args(["--threads", "2", "--out", prefix.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let json = stdout.lines().last().unwrap();
    for key in [
        "\"renderer\":\"tegula\"",
        "\"tris\":12",
        "\"width\":64",
        "\"height\":48",
        "\"frames\":3",
        "\"median_ms\":",
        "\"min_ms\":",
        "\"mtris_per_s\":",
        "\"threads\":2",
    ] {
        assert!(json.contains(key), "{key} missing from {json}");
    }
    let (w, h, _) = support::read_png(&prefix.with_extension("png"));
    assert_eq!((w, h), (64, 48));
    let depth = std::fs::read(prefix.with_extension("depth.f32")).unwrap();
    assert_eq!(depth.len(), 64 * 48 * 4);
    let d: Vec<f32> = depth
        .chunks(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(d[0], 1.0, "background depth");
    assert!(d.iter().any(|&v| v > 0.0 && v < 1.0));
}

#[test]
fn bad_input_fails_cleanly() {
    let bad = tmp("bad.obj");
    std::fs::write(&bad, "v 1 2 3\nv 1 zwei 3\nf 1 2 3\n").unwrap();
    let empty = tmp("empty.obj");
    std::fs::write(&empty, "# nothing\n").unwrap();
    let model = support::find_model("cube/cube.obj").unwrap();
    let m = model.to_str().unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec!["render", bad.to_str().unwrap(), "-o", "/dev/null"],
        vec!["render", empty.to_str().unwrap(), "-o", "/dev/null"],
        vec!["render", "/nonexistent.obj"],
        vec!["render", m, "--width", "0"],
        vec!["render", m, "--width", "100000", "--height", "100000"],
        vec!["render", m, "--tile", "0"],
        vec!["render", m, "--tile", "20"],
        vec!["render", m, "--fov", "180"],
        vec!["render", m, "--eye", "1,1,1", "--target", "1,1,1"],
        vec!["bench", m, "--frames", "0"],
    ];
    for args in cases {
        let out = tegula().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        let last = err.lines().last().unwrap_or("");
        assert!(last.starts_with("tegula: error: "), "{args:?}: {err}");
    }
}
