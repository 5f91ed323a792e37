//! ROS 2 message types written to MCAP channels: `ros2msg` schema text plus CDR.
//!
//! Every channel graspdb writes uses schema encoding `ros2msg` and message encoding `cdr`,
//! so Foxglove, `ros2 bag` and the Python `mcap-ros2-support` reader open sessions
//! without our code. Standard types are used where they exist; the project's own types
//! live in `schema/graspdb_msgs/msg/` and are embedded here at compile time.

pub mod cdr;
pub mod definitions;
pub mod msgs;
pub mod rosbag2;
pub mod schema;

pub use cdr::{CdrError, CdrReader, CdrWriter};
pub use definitions::Dependencies;
pub use msgs::*;
pub use schema::{MessageType, Payload, SCHEMA_ENCODING};

/// The MCAP message encoding of every graspdb channel.
pub const MESSAGE_ENCODING: &str = "cdr";

/// The MCAP writer settings of every file graspdb writes (sessions, imports, derived files):
/// the `ros2` profile, zstd chunks of 1 MiB (so message indexes and a summary are written).
pub fn mcap_write_options() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("graspdb ", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(1 << 20))
}

/// The schema id of `ty` in `writer`, adding the schema once per file (`ids` remembers).
pub fn schema_id<W: std::io::Write + std::io::Seek>(
    writer: &mut mcap::Writer<W>,
    ids: &mut std::collections::BTreeMap<&'static str, u16>,
    ty: MessageType,
) -> Result<u16, mcap::McapError> {
    if let Some(&id) = ids.get(ty.name()) {
        return Ok(id);
    }
    let id = writer.add_schema(ty.name(), SCHEMA_ENCODING, ty.schema_text().as_bytes())?;
    ids.insert(ty.name(), id);
    Ok(id)
}
