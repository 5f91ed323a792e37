//! The `ros2msg` definitions of the standard ROS 2 types graspdb's messages use
//! (`builtin_interfaces`, `std_msgs`, `geometry_msgs`, `sensor_msgs`, `rcl_interfaces`), and
//! the dependency lists of the messages built on them.

pub(crate) const TIME: &str = "int32 sec\nuint32 nanosec\n";
pub(crate) const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
pub(crate) const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
pub(crate) const QUATERNION: &str = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
pub(crate) const TRANSFORM: &str = "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n";
pub(crate) const TRANSFORM_STAMPED: &str =
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n";
pub(crate) const TF_MESSAGE: &str = "geometry_msgs/TransformStamped[] transforms\n";
pub(crate) const JOINT_STATE: &str =
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n";
pub(crate) const COMPRESSED_IMAGE: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
pub(crate) const CAMERA_INFO: &str =
    "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n\
float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\n\
sensor_msgs/RegionOfInterest roi\n";
// `rcl_interfaces/msg/Log` as ROS 2 defines it (what Foxglove's Log panel reads on `/rosout`).
pub(crate) const LOG: &str = "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n\
builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\nuint32 line\n";
pub(crate) const REGION_OF_INTEREST: &str =
    "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n";

/// A message's dependencies: (name, definition) of each type it uses, each once.
pub type Dependencies = &'static [(&'static str, &'static str)];

/// A header's dependencies (every stamped message's).
pub(crate) const HEADER_DEPENDENCIES: Dependencies =
    &[("std_msgs/Header", HEADER), ("builtin_interfaces/Time", TIME)];
/// A message stamped by a bare time (`rcl_interfaces/msg/Log`).
pub(crate) const TIME_DEPENDENCIES: Dependencies = &[("builtin_interfaces/Time", TIME)];
pub(crate) const TF_DEPENDENCIES: Dependencies = &[
    ("geometry_msgs/TransformStamped", TRANSFORM_STAMPED),
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
    ("geometry_msgs/Transform", TRANSFORM),
    ("geometry_msgs/Vector3", VECTOR3),
    ("geometry_msgs/Quaternion", QUATERNION),
];
pub(crate) const CAMERA_INFO_DEPENDENCIES: Dependencies = &[
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
    ("sensor_msgs/RegionOfInterest", REGION_OF_INTEREST),
];
