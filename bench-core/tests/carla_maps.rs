//! The real CARLA maps in ../shared/carla-maps/: after the repair pre-pass each has at
//! least 99.5 % of its driving length in one strongly connected component and 400
//! random routes succeed at least 99 % of the time. Skips (with a message) when the
//! folder is absent, so the suite still runs on a machine without it.

use std::path::PathBuf;

use bench_core::world::map::RoadMap;
use bench_core::world::report::{CHECK_ROUTES, MapReport};

fn maps_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("ROADTEST_CARLA_MAPS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/carla-maps")
        });
    let found = dir.join("Town01.xodr").exists();
    if !found {
        eprintln!(
            "SKIPPED: no CARLA maps at {} (set ROADTEST_CARLA_MAPS)",
            dir.display()
        );
    }
    found.then_some(dir)
}

#[test]
fn carla_maps_are_connected_and_routable_after_repair() {
    let Some(dir) = maps_dir() else { return };
    for town in ["Town01", "Town02", "Town03", "Town04", "Town05", "Town06"] {
        let map = RoadMap::from_file(dir.join(format!("{town}.xodr"))).unwrap();
        let report = MapReport::of(&map);
        assert!(
            report.largest_scc_share >= 0.995,
            "{town}: SCC {:.4}",
            report.largest_scc_share
        );
        assert!(
            report.problems().is_empty(),
            "{town}: {:?}",
            report.problems()
        );
        let (ok, total) = (report.routes_found, CHECK_ROUTES);
        assert!(
            ok as f64 >= 0.99 * total as f64,
            "{town}: {ok}/{total} routes"
        );
        // Links across roads no longer jump tens of metres (the sub-mm section fault).
        for w in map.warnings.iter().filter(|w| w.kind == "LinkGap") {
            assert!(
                !w.message.contains(" m away") || gap_m(&w.message) < 30.0,
                "{town}: {}",
                w.message
            );
        }
        if town != "Town01" {
            assert!(!map.repairs.is_empty(), "{town}: expected repairs");
        }
    }
}

#[test]
fn the_repair_is_what_reconnects_town06() {
    let Some(dir) = maps_dir() else { return };
    let raw = RoadMap::from_file_with(dir.join("Town06.xodr"), false).unwrap();
    assert!(
        raw.largest_component_share() < 0.5,
        "{}",
        raw.largest_component_share()
    );
    let fixed = RoadMap::from_file(dir.join("Town06.xodr")).unwrap();
    assert!(fixed.largest_component_share() > 0.995);
}

fn gap_m(message: &str) -> f64 {
    message
        .rsplit(", ")
        .next()
        .and_then(|t| t.trim_end_matches(" m away").parse().ok())
        .unwrap_or(f64::INFINITY)
}
