//! Prints the synthetic evaluation: `cargo run --release --example calibration_evaluate -- [seed] [draws] [n] [--json]`.
use graspdb::calibration::evaluate_synthetic;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let json = args.iter().any(|a| a == "--json");
    let nums: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let seed = nums.first().map(|s| s.parse()).transpose()?.unwrap_or(2024u64);
    let draws = nums.get(1).map(|s| s.parse()).transpose()?.unwrap_or(100usize);
    let n = nums.get(2).map(|s| s.parse()).transpose()?.unwrap_or(15usize);
    let report = evaluate_synthetic(seed, draws, n)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    Ok(())
}
