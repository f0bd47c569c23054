//! Re-derive a finished run's outputs from its own `episodes.csv` (what `tests/results.rs`
//! checks): `cargo run --release --example rederive -- results/RUN...`. The outputs are a
//! pure function of the rows, so a change of output format (a new summary column, how
//! infinity is written) is applied to the reference runs without driving them again.

use std::path::Path;

use bench_core::eval::{Protocol, carla_json, parse_episodes_csv, rundir};

fn main() -> Result<(), String> {
    for dir in std::env::args().skip(1) {
        let dir = Path::new(&dir);
        let (id, _) = rundir::read_run_toml(dir).map_err(|e| e.to_string())?;
        let file = Path::new("scenarios/protocols").join(
            Path::new(&id.protocol_file)
                .file_name()
                .ok_or("no protocol file")?,
        );
        let text =
            std::fs::read_to_string(&file).map_err(|e| format!("{}: {e}", file.display()))?;
        let protocol =
            Protocol::from_toml(&file.display().to_string(), &text).map_err(|e| e.to_string())?;
        let csv = std::fs::read_to_string(dir.join("episodes.csv")).map_err(|e| e.to_string())?;
        let records = parse_episodes_csv(&csv, "episodes.csv").map_err(|e| e.to_string())?;
        rundir::write_outputs(dir, &protocol, &records).map_err(|e| e.to_string())?;
        if dir.join("carla.json").is_file() {
            std::fs::write(dir.join("carla.json"), carla_json(&records))
                .map_err(|e| e.to_string())?;
        }
        println!("{}: {} episodes re-derived", dir.display(), records.len());
    }
    Ok(())
}
