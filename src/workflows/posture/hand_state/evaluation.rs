//! `graspdb eval hand-state`: a model scored on a session against its hand truth, with the
//! skin-only baseline and the glove in the same run, and the overlays.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Serialize;

use super::scoring::{glove_at, FramePoint, GloveAgreement, Scores};
use super::session::{for_each_segmented, prepare, Segmented};
use super::timeline::timeline_svg;
use super::{HandStateError, HandStateOptions, Result, CLASSES};
use crate::catalog::Catalog;
use crate::paths::DataDir;
use crate::public_data::images;
use crate::recognition::posture::draw::{draw_polygon, draw_text, tint_mask};
use crate::recognition::posture::scene::SkinRule;
use crate::recognition::posture::skin::{region_from_mask, skin_mask};
use crate::recognition::posture::{Mask, PostureModel, RgbPixels};
use crate::workflows::posture::load_posture;

/// Result of [`evaluate`].
#[derive(Debug, Clone, Serialize)]
pub struct HandStateEval {
    pub session: String,
    pub model: i64,
    pub guide: String,
    pub every: usize,
    pub frames_in_view: usize,
    pub frames_out_of_view: usize,
    /// Background model + guided region (this module).
    pub scene: Scores,
    /// Skin rule only, largest region of the frame, same model.
    pub baseline: Scores,
    pub glove: GloveAgreement,
    /// Per camera: frames in the background and pixels never clear of the hand.
    pub backgrounds: BTreeMap<String, [usize; 2]>,
    pub plot: Option<String>,
    pub overlays: usize,
    #[serde(skip)]
    pub timeline: Vec<FramePoint>,
}

/// Options of [`evaluate`] beyond the shared ones.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub glove_threshold: f64,
    pub plot: Option<PathBuf>,
    pub overlay_dir: Option<PathBuf>,
}

fn class_of(p: &PostureModel, mask: &Mask) -> Option<usize> {
    let pred = p.predict_mask(mask).ok()?;
    CLASSES.iter().position(|c| *c == pred.class_name)
}

/// Scores model `model_id` on `session` against its hand truth, with the skin-only baseline
/// and the glove in the same run.
pub fn evaluate(
    data: &DataDir,
    catalog: &Catalog,
    session: &str,
    model_id: i64,
    opts: &HandStateOptions,
    eval: &EvalOptions,
) -> Result<HandStateEval> {
    let stored = load_posture(catalog, model_id)?;
    let model = stored.model;
    if model.class_names.len() != 2 || CLASSES.iter().any(|c| !model.class_names.iter().any(|n| n == c)) {
        return Err(HandStateError::NotHandState { id: model_id, classes: model.class_names.clone() });
    }
    if let Some(dir) = &eval.overlay_dir {
        std::fs::create_dir_all(dir).map_err(|source| HandStateError::Write { source, path: dir.clone() })?;
    }
    // the settings the model was trained with; a keep-out margin given here wins
    let stored_opts = stored.input.scene.as_ref().map(|s| {
        let mut o = s.apply(opts);
        o.keep_out_margin = opts.keep_out_margin.or(s.keep_out_margin);
        o
    });
    let opts = stored_opts.as_ref().unwrap_or(opts);
    let p = prepare(data, catalog, session, opts)?;
    if let Some(dir) = &eval.overlay_dir {
        for (device, bg) in &p.backgrounds {
            let png = dir.join(format!("background_{}.png", device.trim_matches('/').replace('/', "_")));
            images::save_png(&bg.image, &png)?;
        }
    }
    let rule = SkinRule::default();
    let (mut scene_scores, mut base_scores) = (Scores::default(), Scores::default());
    let (mut in_view, mut out_of_view, mut overlays) = (0, 0, 0);
    let mut timeline = Vec::new();
    let mut glove = GloveAgreement { threshold: eval.glove_threshold, ..GloveAgreement::default() };
    let (mut agree_pred, mut agree_truth) = (0usize, 0usize);
    for_each_segmented(&p, opts, |s| {
        if !s.truth.in_view {
            out_of_view += 1;
            return Ok(());
        }
        in_view += 1;
        let truth = usize::from(!s.truth.open);
        let predicted = s.region.as_ref().ok().and_then(|r| class_of(&model, &r.mask));
        let baseline = skin_mask(&s.frame, &rule)
            .and_then(|m| region_from_mask(m, &opts.segment.segment))
            .ok()
            .and_then(|r| class_of(&model, &r.mask));
        scene_scores.add(s.device, &s.truth.approach, truth, predicted);
        base_scores.add(s.device, &s.truth.approach, truth, baseline);
        let glove_class = glove_at(&p.scan.glove, s.stamp_ns).map(|f| usize::from(f > eval.glove_threshold));
        if let Some(g) = glove_class {
            glove.frames += 1;
            agree_pred += usize::from(predicted == Some(g));
            agree_truth += usize::from(truth == g);
        }
        let name = |c: Option<usize>| c.map(|c| CLASSES[c].to_string());
        if let Some(dir) = &eval.overlay_dir {
            let png =
                dir.join(format!("{}_{:08}.png", s.device.trim_matches('/').replace('/', "_"), s.sequence));
            images::save_png(&overlay(&s, truth, predicted), &png)?;
            overlays += 1;
        }
        timeline.push(FramePoint {
            camera: s.device.to_string(),
            sequence: s.sequence,
            stamp_ns: s.stamp_ns,
            approach: s.truth.approach.clone(),
            truth: CLASSES[truth].to_string(),
            predicted: name(predicted),
            baseline: name(baseline),
            glove: name(glove_class),
        });
        Ok(())
    })?;
    scene_scores.finish();
    base_scores.finish();
    if glove.frames > 0 {
        glove.predicted = agree_pred as f64 / glove.frames as f64;
        glove.truth = agree_truth as f64 / glove.frames as f64;
    }
    let plot = match &eval.plot {
        Some(path) => {
            std::fs::write(path, timeline_svg(&timeline))
                .map_err(|source| HandStateError::Write { source, path: path.clone() })?;
            Some(path.display().to_string())
        }
        None => None,
    };
    Ok(HandStateEval {
        session: session.to_string(),
        model: model_id,
        guide: p.guide.describe(),
        every: opts.every.max(1),
        frames_in_view: in_view,
        frames_out_of_view: out_of_view,
        scene: scene_scores,
        baseline: base_scores,
        glove,
        backgrounds: p.backgrounds.iter().map(|(d, b)| (d.clone(), [b.frames, b.uncovered])).collect(),
        plot,
        overlays,
        timeline,
    })
}

/// A frame with its hand region tinted, the guide box and the classes written on it.
fn overlay(s: &Segmented<'_>, truth: usize, predicted: Option<usize>) -> RgbPixels {
    let mut img = s.frame.clone();
    if let Ok(r) = &s.region {
        let mut full = Mask::new(img.width, img.height);
        for y in 0..r.mask.height {
            for x in 0..r.mask.width {
                if r.mask.get(x, y) {
                    full.set(x + r.bbox.0, y + r.bbox.1, true);
                }
            }
        }
        tint_mask(&mut img, &full, [0, 255, 0], 0.45);
    }
    if let Some([x0, y0, x1, y1]) = s.guide {
        let (a, b) = ([x0 as f64, y0 as f64], [x1 as f64, y1 as f64]);
        draw_polygon(&mut img, &[a, [b[0], a[1]], b, [a[0], b[1]]], [255, 255, 0]);
    }
    let label = format!(
        "TRUTH {}  PREDICTED {}  {}",
        CLASSES[truth].to_uppercase(),
        predicted.map_or("NONE".to_string(), |c| CLASSES[c].to_uppercase()),
        s.truth.approach.to_uppercase()
    );
    let colour = if predicted == Some(truth) { [80, 255, 80] } else { [255, 80, 80] };
    draw_text(&mut img, 6, 6, &label, colour, 2);
    img
}
