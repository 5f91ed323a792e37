//! The cameras' messages: compressed images, their calibration (`camera_info`), and the
//! emulated cameras' hand truth.

use super::{f64_seq, read_f64_array, read_f64_seq, Header, Message};
use crate::encoding::cdr::{CdrError, CdrReader, CdrWriter};
use crate::encoding::definitions::{
    Dependencies, CAMERA_INFO, CAMERA_INFO_DEPENDENCIES, COMPRESSED_IMAGE, HEADER_DEPENDENCIES,
};

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CompressedImage {
    pub header: Header,
    /// "jpeg".
    pub format: String,
    pub data: Vec<u8>,
}

impl Message for CompressedImage {
    const NAME: &'static str = "sensor_msgs/msg/CompressedImage";
    const DEFINITION: &'static str = COMPRESSED_IMAGE;
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.format);
        w.bytes(&self.data);
    }
}

impl CompressedImage {
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self { header: Header::decode(&mut r)?, format: r.string()?, data: r.bytes()?.to_vec() })
    }
}

/// `sensor_msgs/msg/CameraInfo` (plumb-bob model; ROI unused): a header and the calibration
/// fields.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraInfo {
    pub header: Header,
    pub calibration: firmware_host::camera::CameraInfo,
}

impl Message for CameraInfo {
    const NAME: &'static str = "sensor_msgs/msg/CameraInfo";
    const DEFINITION: &'static str = CAMERA_INFO;
    const DEPENDENCIES: Dependencies = CAMERA_INFO_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        let c = &self.calibration;
        w.u32(c.height);
        w.u32(c.width);
        w.string(&c.distortion_model);
        f64_seq(w, &c.d);
        for v in c.k.iter().chain(&c.r).chain(&c.p) {
            w.f64(*v);
        }
        w.u32(0); // binning_x
        w.u32(0); // binning_y
        for _ in 0..4 {
            w.u32(0); // roi x_offset, y_offset, height, width
        }
        w.u8(0); // roi do_rectify
    }
}

impl CameraInfo {
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let header = Header::decode(&mut r)?;
        let (height, width) = (r.u32()?, r.u32()?);
        let calibration = firmware_host::camera::CameraInfo {
            width,
            height,
            distortion_model: r.string()?,
            d: read_f64_seq(&mut r)?,
            k: read_f64_array(&mut r)?,
            r: read_f64_array(&mut r)?,
            p: read_f64_array(&mut r)?,
        };
        let info = Self { header, calibration };
        // binning x/y and the ROI are written as zeros and not kept, but must be present.
        for _ in 0..6 {
            r.u32()?;
        }
        r.u8()?;
        Ok(info)
    }
}

/// `graspdb_msgs/msg/HandTruth`: what an emulated camera drew of the hand in one image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HandTruth {
    pub header: Header,
    pub in_view: bool,
    pub open: bool,
    pub flexion: [f32; 5],
    pub flexed: [bool; 5],
    pub approach: String,
    pub bbox_x: u32,
    pub bbox_y: u32,
    pub bbox_width: u32,
    pub bbox_height: u32,
}

impl Message for HandTruth {
    const NAME: &'static str = "graspdb_msgs/msg/HandTruth";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/HandTruth.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u8(u8::from(self.in_view));
        w.u8(u8::from(self.open));
        for &f in &self.flexion {
            w.f32(f);
        }
        for &f in &self.flexed {
            w.u8(u8::from(f));
        }
        w.string(&self.approach);
        w.u32(self.bbox_x);
        w.u32(self.bbox_y);
        w.u32(self.bbox_width);
        w.u32(self.bbox_height);
    }
}

impl HandTruth {
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let header = Header::decode(&mut r)?;
        let in_view = r.u8()? != 0;
        let open = r.u8()? != 0;
        let mut flexion = [0f32; 5];
        for f in &mut flexion {
            *f = r.f32()?;
        }
        let mut flexed = [false; 5];
        for f in &mut flexed {
            *f = r.u8()? != 0;
        }
        Ok(Self {
            header,
            in_view,
            open,
            flexion,
            flexed,
            approach: r.string()?,
            bbox_x: r.u32()?,
            bbox_y: r.u32()?,
            bbox_width: r.u32()?,
            bbox_height: r.u32()?,
        })
    }

    /// The bounds `[x0, y0, x1, y1]` (inclusive) when the hand is in view.
    pub fn bbox(&self) -> Option<[u32; 4]> {
        (self.in_view && self.bbox_width > 0 && self.bbox_height > 0).then(|| {
            [self.bbox_x, self.bbox_y, self.bbox_x + self.bbox_width - 1, self.bbox_y + self.bbox_height - 1]
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::assert_round_trip as round_trip;
    use super::*;

    #[test]
    fn camera_messages_round_trip_and_reject_truncation() {
        let h = Header::new(1_797_120_000_000_000_001, "dev");
        round_trip(
            &HandTruth {
                header: h.clone(),
                in_view: true,
                open: false,
                flexion: [0.8, 1.0, 0.9, 0.95, 0.7],
                flexed: [true, true, true, true, true],
                approach: "side".into(),
                bbox_x: 100,
                bbox_y: 120,
                bbox_width: 90,
                bbox_height: 60,
            },
            HandTruth::encode,
            HandTruth::decode,
        );
        round_trip(
            &CompressedImage { header: h.clone(), format: "jpeg".into(), data: vec![0xff, 0xd8, 1] },
            CompressedImage::encode,
            CompressedImage::decode,
        );
        round_trip(
            &CameraInfo {
                header: h.clone(),
                calibration: firmware_host::camera::CameraInfo {
                    height: 480,
                    width: 640,
                    distortion_model: "plumb_bob".into(),
                    d: vec![0.0; 5],
                    k: [700.0, 0.0, 320.0, 0.0, 700.0, 240.0, 0.0, 0.0, 1.0],
                    r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                    p: [700.0, 0.0, 320.0, -63.0, 0.0, 700.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                },
            },
            CameraInfo::encode,
            CameraInfo::decode,
        );
    }
}
