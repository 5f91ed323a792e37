//! CPU time per thread of this process, from `/proc/self/task/*/stat`, grouped into the
//! recorder's own threads, the live wing's (what watches the session: stages, LSL outlets, the
//! Foxglove server) and everything else (the emulators), so a benchmark can report each.

use std::collections::BTreeMap;

/// Linux reports utime/stime in USER_HZ ticks, 100 per second on every mainstream
/// architecture (it is not the kernel's HZ).
const TICKS_PER_SEC: f64 = 100.0;

/// CPU seconds per thread name.
pub fn thread_cpu_secs() -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else { return out };
    for task in tasks.flatten() {
        let Ok(stat) = std::fs::read_to_string(task.path().join("stat")) else { continue };
        // comm is in parentheses and may contain spaces: split after the last ')'.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else { continue };
        let name = stat[open + 1..close].to_string();
        let fields: Vec<&str> = stat[close + 1..].split_whitespace().collect();
        // After the comm: state is field 3 overall, utime 14 and stime 15 -> indexes 11, 12.
        let ticks = |i: usize| fields.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
        *out.entry(name).or_insert(0.0) += (ticks(11) + ticks(12)) / TICKS_PER_SEC;
    }
    out
}

/// True for the recorder's own threads (device threads, the writer, the main thread).
pub fn is_recorder_thread(name: &str) -> bool {
    name.starts_with("dev-") || name == "writer" || name == "graspdb" || name == "main"
}

/// True for the threads of what watches a session (`live/`): stages (`live-<name>`), the LSL
/// outlets (`lsl-outlets` and the outlet's `lsl-service`, `lsl-discovery`, `lsl-feed`), the
/// Foxglove server's per-session thread (not an LSL inlet device's `lsl-tc-*`).
pub fn is_live_thread(name: &str) -> bool {
    name.starts_with("live-")
        || ["lsl-outlets", "lsl-service", "lsl-discovery", "lsl-feed", "foxglove"].contains(&name)
}

/// Recorder, live-wing and emulator CPU seconds so far.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct CpuSplit {
    pub recorder_secs: f64,
    /// The live wing's threads (see [`is_live_thread`]).
    pub live_secs: f64,
    /// Everything else: the emulators on this machine (and the checkpointer).
    pub emulator_secs: f64,
    pub threads: BTreeMap<String, f64>,
}

pub fn split() -> CpuSplit {
    let threads = thread_cpu_secs();
    let (mut recorder_secs, mut live_secs, mut emulator_secs) = (0.0, 0.0, 0.0);
    for (name, secs) in &threads {
        if is_recorder_thread(name) {
            recorder_secs += secs;
        } else if is_live_thread(name) {
            live_secs += secs;
        } else {
            emulator_secs += secs;
        }
    }
    CpuSplit { recorder_secs, live_secs, emulator_secs, threads }
}
