//! The emulated devices the integration tests record from, as config TOML: one place for
//! the `[[devices]]` blocks (the Python checks build theirs with
//! `tests/python/emulator_config.py`).

/// A `[[devices]]` block for an emulated device `name` of `kind`, with the further
/// `fields` (TOML lines, tables such as `[devices.emulator]` included) after it.
pub fn emulated(name: &str, kind: &str, fields: &str) -> String {
    format!("[[devices]]\nname = \"{name}\"\nkind = \"{kind}\"\nemulated = true\n{fields}\n")
}

/// An emulated Liberty at 921600 baud whose `stations` are (number, role) pairs.
pub fn emulated_tracker(name: &str, stations: &[(u8, &str)], fields: &str) -> String {
    let list: Vec<String> =
        stations.iter().map(|(number, role)| format!("{{ number = {number}, role = \"{role}\" }}")).collect();
    emulated(name, "liberty", &format!("baud = 921600\nstations = [{}]\n{fields}", list.join(", ")))
}

/// The tracker most tests record: station 1 on the index finger, 2 on the object.
pub fn index_and_object_tracker(name: &str) -> String {
    emulated_tracker(name, &[(1, "index"), (2, "object")], "")
}

/// The five fingertips and the object, stations 1 to 6.
pub const HAND_AND_OBJECT: [(u8, &str); 6] =
    [(1, "thumb"), (2, "index"), (3, "middle"), (4, "ring"), (5, "little"), (6, "object")];

/// The emulated stereo rig at 30 fps: `camera_left` and `camera_right` with `sync`, each
/// with the further `fields`.
pub fn emulated_stereo_rig(sync: &str, fields: &str) -> String {
    ["left", "right"]
        .iter()
        .map(|side| {
            let rig = format!("rig = \"stereo\"\nside = \"{side}\"\nfps = 30.0\nsync = \"{sync}\"\n{fields}");
            emulated(&format!("camera_{side}"), "camera", &rig)
        })
        .collect()
}

/// The emulated glove (75 Hz), force board (100 Hz, one channel per name of `channels`)
/// and eye tracker (50 Hz, `gaze`), each with the further `fields`.
pub fn glove_force_and_gaze(channels: &[&str], fields: &str) -> String {
    let names: Vec<String> = channels.iter().map(|n| format!("{{ name = \"{n}\" }}")).collect();
    let force = format!("rate_hz = 100.0\nchannels = [{}]\n{fields}", names.join(", "));
    [
        emulated("glove", "glove5dt", &format!("rate_hz = 75.0\n{fields}")),
        emulated("force", "forceboard", &force),
        emulated("gaze", "tobii", &format!("rate_hz = 50.0\n{fields}")),
    ]
    .concat()
}
