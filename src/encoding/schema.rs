//! `ros2msg` schema text for every message type graspdb writes.
//!
//! An MCAP `ros2msg` schema is the root type's definition followed by each dependency,
//! separated by a line of 80 `=` and a `MSG: package/Type` line. The list of types here is
//! the one place a new message is named: it makes its [`MessageType`] and [`Payload`] variant.

use super::cdr::CdrWriter;
use super::definitions::Dependencies;
use super::msgs::{
    AcquisitionTruth, CameraInfo, ClockModel, CompressedImage, Event, ForceSample, Gaze, GloveSample,
    GraspPosterior, HandTruth, JointState, Log, LslSample, Message, PostureResult, RawBytes, TfMessage,
};

/// The MCAP schema encoding of every graspdb channel.
pub const SCHEMA_ENCODING: &str = "ros2msg";

const SEPARATOR: &str = "================================================================================";

/// [`MessageType`] and [`Payload`] from one list of `PayloadVariant(MessageStruct)`: the
/// type's variant is the struct's name, its name and schema come from its [`Message`] impl.
macro_rules! message_types {
    ($($payload:ident($ty:ident)),+ $(,)?) => {
        /// A message type as written to MCAP: its name and full schema text.
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum MessageType {
            $($ty),+
        }

        impl MessageType {
            pub const ALL: [MessageType; [$(stringify!($ty)),+].len()] = [$(Self::$ty),+];

            pub fn name(self) -> &'static str {
                match self {
                    $(Self::$ty => <$ty as Message>::NAME),+
                }
            }

            /// The root definition and its dependencies.
            fn parts(self) -> (&'static str, Dependencies) {
                match self {
                    $(Self::$ty => (<$ty as Message>::DEFINITION, <$ty as Message>::DEPENDENCIES)),+
                }
            }
        }

        /// One message of any type graspdb writes, as a device thread hands it to the writer.
        #[derive(Debug)]
        pub enum Payload {
            $($payload($ty)),+
        }

        impl Payload {
            /// Appends the message's CDR body to `w`.
            pub fn encode(&self, w: &mut CdrWriter) {
                match self {
                    $(Self::$payload(m) => m.encode(w)),+
                }
            }

            pub fn message_type(&self) -> MessageType {
                match self {
                    $(Self::$payload(_) => MessageType::$ty),+
                }
            }
        }
    };
}

message_types! {
    Tf(TfMessage),
    Raw(RawBytes),
    Clock(ClockModel),
    Event(Event),
    Joints(JointState),
    Image(CompressedImage),
    CameraInfo(CameraInfo),
    Glove(GloveSample),
    Force(ForceSample),
    Gaze(Gaze),
    GraspPosterior(GraspPosterior),
    Posture(PostureResult),
    Truth(AcquisitionTruth),
    Log(Log),
    Lsl(LslSample),
    HandTruth(HandTruth),
}

impl MessageType {
    /// The full `ros2msg` schema text for the MCAP schema record.
    pub fn schema_text(self) -> String {
        let (root, deps) = self.parts();
        let mut text = String::from(root);
        for (name, body) in deps {
            if !text.ends_with('\n') {
                text.push('\n');
            }
            text.push_str(SEPARATOR);
            text.push_str("\nMSG: ");
            text.push_str(name);
            text.push('\n');
            text.push_str(body);
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_dependency_is_defined_once() {
        for ty in MessageType::ALL {
            let text = ty.schema_text();
            let defined: Vec<&str> = text.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
            let mut unique = defined.clone();
            unique.sort_unstable();
            unique.dedup();
            assert_eq!(unique.len(), defined.len(), "{}", ty.name());
            // Every non-primitive field type referenced must be defined.
            for line in text.lines() {
                let line = line.split('#').next().unwrap_or("").trim();
                let Some(field_type) = line.split_whitespace().next() else { continue };
                let field_type = field_type.trim_end_matches("[]");
                if field_type.contains('/') && !line.starts_with("MSG:") {
                    assert!(defined.contains(&field_type), "{field_type} in {}", ty.name());
                }
            }
        }
    }

    /// `schema/graspdb_msgs` builds in a ROS 2 workspace: a format 3 package of the
    /// interface group whose CMakeLists generates every `.msg`, each using only types such a
    /// build knows and field names rosidl accepts.
    #[test]
    fn graspdb_msgs_is_a_buildable_interface_package() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("schema/graspdb_msgs");
        let cmake = std::fs::read_to_string(root.join("CMakeLists.txt")).unwrap();
        let package = std::fs::read_to_string(root.join("package.xml")).unwrap();
        for needle in [
            "<package format=\"3\">",
            "<name>graspdb_msgs</name>",
            "<buildtool_depend>rosidl_default_generators</buildtool_depend>",
            "<exec_depend>rosidl_default_runtime</exec_depend>",
            "<member_of_group>rosidl_interface_packages</member_of_group>",
            "<depend>std_msgs</depend>",
            "<build_type>ament_cmake</build_type>",
        ] {
            assert!(package.contains(needle), "package.xml lacks {needle}");
        }
        assert!(cmake.contains("project(graspdb_msgs)") && cmake.contains("rosidl_generate_interfaces("));
        assert!(cmake.contains("DEPENDENCIES std_msgs"));
        let mut names: Vec<String> = std::fs::read_dir(root.join("msg"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        let mut own: Vec<String> = MessageType::ALL
            .iter()
            .filter_map(|t| t.name().strip_prefix("graspdb_msgs/msg/"))
            .map(|n| format!("{n}.msg"))
            .collect();
        own.sort();
        assert_eq!(names, own, "every own type has a .msg and every .msg a type");
        let primitives = [
            "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
            "uint32", "int64", "uint64", "string", "wstring",
        ];
        let field_name_ok = |n: &str| {
            n.starts_with(|c: char| c.is_ascii_lowercase())
                && n.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
                && !n.contains("__")
                && !n.ends_with('_')
        };
        for name in &names {
            assert!(cmake.contains(&format!("\"msg/{name}\"")), "CMakeLists.txt does not generate {name}");
            let text = std::fs::read_to_string(root.join("msg").join(name)).unwrap();
            for line in text.lines() {
                let line = line.split('#').next().unwrap_or("").trim();
                let mut parts = line.split_whitespace();
                let (Some(ty), Some(field)) = (parts.next(), parts.next()) else { continue };
                let base = ty.split('[').next().unwrap_or(ty);
                let known = primitives.contains(&base)
                    || base == "std_msgs/Header"
                    || base == "builtin_interfaces/Time"
                    || names.iter().any(|n| n.strip_suffix(".msg") == Some(base));
                assert!(known, "{name}: type {ty} is not one a ROS 2 build of graspdb_msgs knows");
                assert!(field_name_ok(field), "{name}: field name {field} breaks rosidl's rules");
            }
        }
    }
}
