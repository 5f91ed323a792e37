//! Writes a seeded synthetic point-pair set with our Arun R, t for tests/python/arun_reference.py:
//! `cargo run --example calibration_write_arun_json -- OUT.json [seed] [n]`.
use graspdb::calibration::{generate_scenario, solve_arun, ScenarioParams, TriangulationMethod};
use nalgebra::Vector3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = args.first().ok_or("usage: write_arun_json OUT.json [seed] [n]")?;
    let seed: u64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(7);
    let n: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(15);
    let sc = generate_scenario(seed, n, &ScenarioParams::default())?;
    // The camera points are the noisy triangulated ones, as the procedure would use them.
    let camera: Vec<Vector3<f64>> = sc
        .left
        .iter()
        .zip(&sc.right)
        .map(|(l, r)| sc.rig.triangulate(l, r, TriangulationMethod::Refined).map(|t| t.point))
        .collect::<Result<_, _>>()?;
    let sol = solve_arun(&sc.tracker, &camera)?;
    let arr = |v: &Vector3<f64>| [v.x, v.y, v.z];
    let json = serde_json::json!({
        "seed": seed,
        "tracker_points": sc.tracker.iter().map(arr).collect::<Vec<_>>(),
        "camera_points": camera.iter().map(arr).collect::<Vec<_>>(),
        "rotation": sol.transform.rotation.row_iter().map(|r| [r[0], r[1], r[2]]).collect::<Vec<_>>(),
        "translation": arr(&sol.transform.translation),
        "tolerance": 1e-9,
    });
    std::fs::write(out, serde_json::to_string_pretty(&json)?)?;
    eprintln!("wrote {out}: {n} pairs, seed {seed}, rms residual {:.6} m", sol.rms_m);
    Ok(())
}
