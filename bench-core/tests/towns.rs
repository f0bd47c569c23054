//! Every built-in town regenerates byte-identically from its spec and passes the
//! generator's rules: zero importer warnings, every junction lane linked both ways,
//! one strongly connected component, every fork's labels matching the intended turns.

use std::path::PathBuf;

use bench_core::world::map::{RoadMap, SpawnRules};
use bench_core::world::report::{MapReport, random_routes};
use bench_core::world::towns::{self, Role};

fn towns_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/towns")
}

#[test]
fn built_in_towns_meet_the_generator_rules() {
    let towns = towns::builtin_towns(&towns_dir()).unwrap();
    assert!(
        towns
            .iter()
            .filter(|t| t.spec.town.role == Role::Train)
            .count()
            >= 2
    );
    assert!(
        towns
            .iter()
            .filter(|t| t.spec.town.role == Role::Unseen)
            .count()
            >= 2
    );
    for town in towns {
        let name = town.name().to_owned();
        let generated = towns::generate(&town.spec, &town.spec_path.display().to_string()).unwrap();
        let committed = std::fs::read_to_string(&town.xodr_path).unwrap();
        assert!(
            committed == generated.xodr,
            "{name}: committed .xodr differs from its regeneration (run `roadtest towns generate`)"
        );
        let map = RoadMap::from_file(&town.xodr_path).unwrap();
        assert!(map.warnings.is_empty(), "{name}: {:?}", map.warnings);
        let report = MapReport::of(&map);
        assert_eq!(report.junction_lanes_unlinked, 0, "{name}");
        assert!(
            (report.largest_scc_share - 1.0).abs() < 1e-12,
            "{name}: SCC {}",
            report.largest_scc_share
        );
        assert!(
            report.problems().is_empty(),
            "{name}: {:?}",
            report.problems()
        );
        let mut forks = 0;
        for sp in map.spawn_points(&SpawnRules::default()) {
            let Some(fork) = map.fork_ahead(sp.at) else {
                continue;
            };
            forks += 1;
            for b in &fork.branches {
                let road = &map.lane(b.first.lane).road_od_id;
                assert_eq!(
                    Some(&b.maneuver),
                    generated.intended.get(road),
                    "{name}: spawn {} branch onto road {road} labelled {} ({:.1} deg)",
                    sp.index,
                    b.maneuver,
                    b.delta_heading_rad.to_degrees()
                );
            }
        }
        assert!(forks > 10, "{name}: only {forks} forks");
        let (ok, total) = random_routes(&map, 200, 7);
        assert_eq!(ok, total, "{name}: random routes");
    }
}

#[test]
fn spec_errors_name_the_field() {
    let good = std::fs::read_to_string(towns_dir().join("town-a.toml")).unwrap();
    let unknown = good.replace("[road]", "[road]\nlane_count = 3");
    let err = towns::TownSpec::from_toml("bad.toml", &unknown)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.toml") && err.contains("lane_count"),
        "{err}"
    );
    let tight = good.replace("junction_radius_m = 12.0", "junction_radius_m = 3.0");
    let err = towns::TownSpec::from_toml("tight.toml", &tight)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("road.junction_radius_m") || err.contains("block"),
        "{err}"
    );
    let dead_end = good.replace("removed_edges = [[5, 6]]", "removed_edges = [[0, 1]]");
    let spec = towns::TownSpec::from_toml("d.toml", &dead_end).unwrap();
    let err = towns::generate(&spec, "d.toml").err().unwrap().to_string();
    assert!(
        err.contains("grid.removed_edges") && err.contains("dead end"),
        "{err}"
    );
}
