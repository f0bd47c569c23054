//! The camera renders the picture it rendered before it was made faster: six 224 x 224
//! frames of real drives (the expert on built-in towns, seeded lighting, props in view)
//! against reference PNGs rendered by the per-pixel f64 renderer of 2026-12-16
//! (`bench-core/tests/data/camera/`). Tolerance: every channel within 3/255 on 99.5 % of
//! the pixels, and the mean |difference| under 0.25/255 (texel choices at mip and texel
//! boundaries may flip; nothing else may move).
//!
//! The environment draws only the pixels its resize to 96 px reads; the second test
//! checks that the observation is the full picture's to the bit.
//!
//! `ROADTEST_WRITE_CAMERA_REFERENCES=1 cargo test -p bench-core --test camera` rewrites the
//! references (only when the picture is meant to change).

use std::path::PathBuf;
use std::sync::Arc;

use bench_core::contract::Input;
use bench_core::episode::env::{Env, EnvConfig, EpisodeStart};
use bench_core::episode::expert::{Expert, ExpertConfig};
use bench_core::episode::policy::{Inputs, Policy};
use bench_core::world::map::{RoadMap, RoutePath};
use bench_core::world::routes::route_set;
use bench_core::world::scene::Scene;
use bench_core::world::sim::VehicleSpec;

const PX: usize = 224;

/// (town, route index, steps driven before each capture).
const VIEWS: [(&str, usize, [usize; 2]); 3] = [
    ("town-a", 0, [0, 60]),
    ("town-a", 2, [30, 90]),
    ("town-b", 1, [10, 70]),
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The frames, in `VIEWS` order, as RGB in [0, 1]: the 224 px picture and the 96 px
/// observation made from it; `full`: every pixel of the picture is drawn.
fn frames(full: bool) -> Vec<(String, Vec<f32>, Vec<f32>)> {
    let mut out = Vec::new();
    for (town, route, captures) in VIEWS {
        let path = root().join(format!("../scenarios/towns/{town}.xodr"));
        let scene = Arc::new(Scene::new(RoadMap::from_file(path).unwrap()));
        let case = route_set(&scene.map, 4, 400.0).swap_remove(route);
        let start = EpisodeStart {
            route: Arc::new(RoutePath::new(&scene.map, &case.route)),
            pose: case.spawn.pose,
            speed_mps: 6.0,
            seed: 7 + route as u64,
        };
        let config = EnvConfig {
            inputs: Inputs::ALL,
            vary_lighting: true,
            full_camera_image: full,
            ..EnvConfig::default()
        };
        let mut env = Env::new(scene, config, &start);
        let mut expert = Expert::new(ExpertConfig::default(), &VehicleSpec::default());
        let mut step = 0;
        for at in captures {
            while step < at {
                let a = expert.act(&[env.observation()]).unwrap()[0];
                env.step(&a);
                step += 1;
            }
            let rgb96 = env.observation().newest(Input::Rgb).to_vec();
            out.push((
                format!("{town}-r{route}-s{at}"),
                env.rgb_224().to_vec(),
                rgb96,
            ));
        }
    }
    out
}

fn to_png(rgb: &[f32]) -> Vec<u8> {
    let mut pix = tiny_skia::Pixmap::new(PX as u32, PX as u32).unwrap();
    for (i, p) in pix.data_mut().chunks_exact_mut(4).enumerate() {
        for c in 0..3 {
            p[c] = (rgb[3 * i + c].clamp(0.0, 1.0) * 255.0).round() as u8;
        }
        p[3] = 255;
    }
    pix.encode_png().unwrap()
}

fn from_png(path: &std::path::Path) -> Vec<u8> {
    let pix = tiny_skia::Pixmap::load_png(path)
        .unwrap_or_else(|e| panic!("{}: {e} (write the references first)", path.display()));
    pix.data()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect()
}

#[test]
fn the_camera_renders_the_reference_pictures_within_tolerance() {
    let dir = root().join("tests/data/camera");
    let write = std::env::var_os("ROADTEST_WRITE_CAMERA_REFERENCES").is_some();
    for (name, rgb, _) in frames(true) {
        let path = dir.join(format!("{name}.png"));
        if write {
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(&path, to_png(&rgb)).unwrap();
            continue;
        }
        let want = from_png(&path);
        let got: Vec<u8> = rgb
            .iter()
            .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect();
        assert_eq!(want.len(), got.len(), "{name}");
        let diffs: Vec<u8> = want.iter().zip(&got).map(|(a, b)| a.abs_diff(*b)).collect();
        let pixels_off = diffs
            .chunks_exact(3)
            .filter(|d| d.iter().any(|&x| x > 3))
            .count();
        let mean = diffs.iter().map(|&d| d as f64).sum::<f64>() / diffs.len() as f64;
        let max = diffs.iter().copied().max().unwrap_or(0);
        eprintln!(
            "{name}: {pixels_off} pixels off by more than 3/255, mean |diff| {mean:.4}/255, max {max}/255"
        );
        assert!(
            pixels_off as f64 <= 0.005 * (PX * PX) as f64 && mean <= 0.25,
            "{name}: {pixels_off} pixels off by more than 3/255, mean |diff| {mean:.3}/255"
        );
        // The frame is a real view: not one colour, and the props are in it.
        assert!(got.chunks_exact(3).any(|p| p != &got[..3]), "{name}");
    }
}

#[test]
fn drawing_only_the_pixels_the_resize_reads_gives_the_same_observation_to_the_bit() {
    for ((name, full224, full96), (_, part224, part96)) in
        frames(true).into_iter().zip(frames(false))
    {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&full96), bits(&part96), "{name}");
        // And it did draw less: rows the resize skips hold nothing of this frame.
        let differ = full224.iter().zip(&part224).filter(|(a, b)| a != b).count();
        assert!(differ > PX * PX, "{name}: only {differ} values differ");
    }
}
