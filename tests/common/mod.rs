//! Helpers shared by the integration tests.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use graspdb::archive::RawMessage;
use graspdb::encoding::TfMessage;

/// The built `graspdb` binary.
pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_graspdb"))
}

/// Runs the binary with `--data-dir dir` and the arguments.
pub fn graspdb(dir: &Path, args: &[&str]) -> Output {
    Command::new(bin()).arg("--data-dir").arg(dir).args(args).output().expect("run graspdb")
}

/// Parses stdout of a successful `--json` run.
pub fn json_of(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "graspdb failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON document")
}

/// Decoded `/tf` messages of a file: (log_time, TFMessage).
pub fn tf_messages(messages: &[RawMessage]) -> Vec<(u64, TfMessage)> {
    messages
        .iter()
        .filter(|m| m.schema_name == "tf2_msgs/msg/TFMessage")
        .map(|m| (m.log_time_ns, TfMessage::decode(&m.data).expect("TFMessage decodes")))
        .collect()
}

/// Nanoseconds since the Unix epoch, wall clock.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64
}
