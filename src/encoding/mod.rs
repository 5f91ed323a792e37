//! ROS 2 message types written to MCAP channels: `ros2msg` schema text plus CDR.
//!
//! Every channel graspdb writes uses schema encoding `ros2msg` and message encoding `cdr`,
//! so Foxglove, `ros2 bag` and the Python `mcap-ros2-support` reader open sessions
//! without our code. Standard types are used where they exist; the project's own types
//! live in `schema/graspdb_msgs/msg/` and are embedded here at compile time.

pub mod cdr;
pub mod msgs;
pub mod schema;

pub use cdr::{CdrError, CdrReader, CdrWriter};
pub use msgs::*;
pub use schema::{MessageType, SCHEMA_ENCODING};

/// The MCAP message encoding of every graspdb channel.
pub const MESSAGE_ENCODING: &str = "cdr";
