//! What one emulated 640×480 frame costs to render, per hand style, in one run:
//!
//!     cargo run --release -p firmware-host --example render_time [-- FRAMES]
//!
//! Renders FRAMES frames (default 600, 20 s of motion at 30 fps, both approaches) with no
//! hand, the rounded blob and the articulated hand, as raw RGB (the drawing alone: background,
//! noise, hand, marker) and as JPEG (what the recorder gets), and prints the median and
//! 95th percentile per frame. The styles take turns frame by frame, so a change in the
//! machine's load hits all of them alike.

use firmware_host::camera::emulator::{EmulatedCameraConfig, HandStyle, SceneRenderer};
use firmware_host::camera::PixelFormat;
use firmware_host::motion::MotionConfig;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: u32 = match std::env::args().nth(1) {
        Some(a) => a.parse().map_err(|e| format!("frames {a:?}: {e}"))?,
        None => 600,
    };
    let styles: [(&str, bool, HandStyle); 3] = [
        ("no hand", false, HandStyle::Blob),
        ("blob", true, HandStyle::Blob),
        ("articulated", true, HandStyle::Articulated),
    ];
    for format in [PixelFormat::Rgb8, PixelFormat::Mjpeg] {
        let mut renderers = Vec::new();
        for (_, draw_hand, hand_style) in styles {
            let cfg = EmulatedCameraConfig {
                format,
                draw_hand,
                hand_style,
                motion: MotionConfig { alternate_approach: true, ..MotionConfig::default() },
                ..EmulatedCameraConfig::default()
            };
            renderers.push(SceneRenderer::new(&cfg)?);
        }
        let mut times: Vec<Vec<f64>> = vec![Vec::with_capacity(frames as usize); styles.len()];
        for k in 0..frames {
            let t = f64::from(k) / 30.0;
            for (r, out) in renderers.iter_mut().zip(times.iter_mut()) {
                let began = Instant::now();
                let (frame, _) = r.render(k, 0, t)?;
                out.push(began.elapsed().as_secs_f64() * 1e3);
                std::hint::black_box(frame);
            }
        }
        println!("{format} 640x480, {frames} frames:");
        for ((name, _, _), mut t) in styles.iter().zip(times) {
            t.sort_by(f64::total_cmp);
            let q = |p: f64| t[((t.len() as f64 - 1.0) * p).round() as usize];
            println!("  {name:<12} median {:6.3} ms  p95 {:6.3} ms", q(0.5), q(0.95));
        }
    }
    Ok(())
}
