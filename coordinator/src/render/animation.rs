//! The animated GIF of a replay: a camera that follows in steps, one palette for every frame
//! (quantised once from the first, middle and last frames), and each frame after the first
//! only the rectangle that changed, its unchanged pixels transparent, so a 20-s walk stays
//! small.

use super::{draw, gif_frames, write_err, RenderError, Stage, GIF_FPS, GIF_SIZE};
use color_quant::NeuQuant;
use std::collections::HashMap;
use std::path::Path;

/// The palette index of an unchanged pixel; the quantiser fills the 127 below it (a 7-bit
/// palette: smaller codes than 8 bits, and enough for flat-shaded boxes).
const UNCHANGED: u8 = 127;

/// Writes the episode as an animated GIF at `speed` times real time (1: real time), looping;
/// returns the number of frames.
pub fn write_gif(stage: &Stage, speed: f64, path: &Path) -> Result<usize, RenderError> {
    let frames = gif_frames(stage, speed)?;
    let (w, h) = GIF_SIZE;
    let pace = if speed == 1.0 {
        "real time".to_string()
    } else {
        format!("{speed}x")
    };
    let draw = |i: usize| {
        let f = &stage.frames[i];
        let cam = draw::Camera::steady(stage, f, w, h);
        let caption = format!("t = {:.2} s  {pace}", f.time);
        draw::seen_by(&cam, stage, f, (w, h), &caption).take()
    };
    let ends = [0, frames.len() / 2, frames.len() - 1];
    let sample: Vec<u8> = ends.iter().flat_map(|&k| draw(frames[k])).collect();
    let quant = NeuQuant::new(10, UNCHANGED as usize, &sample);
    let mut palette = quant.color_map_rgb();
    palette.extend([0, 0, 0]);
    let err = write_err(path);
    let file = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
    let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), w as u16, h as u16, &palette)
        .map_err(|e| err(e.to_string()))?;
    enc.set_repeat(gif::Repeat::Infinite)
        .map_err(|e| err(e.to_string()))?;
    let mut index_of: HashMap<[u8; 3], u8> = HashMap::new();
    let mut previous: Option<Vec<u8>> = None;
    for &i in &frames {
        let indices: Vec<u8> = draw(i)
            .chunks_exact(4)
            .map(|p| {
                *index_of
                    .entry([p[0], p[1], p[2]])
                    .or_insert_with(|| quant.index_of(p) as u8)
            })
            .collect();
        let mut frame = match &previous {
            None => full_frame(&indices, w, h),
            Some(before) => changed_frame(before, &indices, w, h),
        };
        frame.delay = (100.0 / GIF_FPS).round() as u16;
        enc.write_frame(&frame).map_err(|e| err(e.to_string()))?;
        previous = Some(indices);
    }
    Ok(frames.len())
}

fn full_frame(indices: &[u8], w: u32, h: u32) -> gif::Frame<'static> {
    gif::Frame {
        width: w as u16,
        height: h as u16,
        buffer: indices.to_vec().into(),
        dispose: gif::DisposalMethod::Keep,
        ..gif::Frame::default()
    }
}

/// The rectangle of `after` that differs from `before`, unchanged pixels in it transparent
/// (one transparent pixel when nothing changed), drawn over the frames before it.
fn changed_frame(before: &[u8], after: &[u8], w: u32, h: u32) -> gif::Frame<'static> {
    let (w, h) = (w as usize, h as usize);
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
    for (k, (a, b)) in before.iter().zip(after).enumerate() {
        if a != b {
            let (x, y) = (k % w, k / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
        }
    }
    if x0 >= x1 {
        (x0, y0, x1, y1) = (0, 0, 1, 1);
    }
    let mut buffer = Vec::with_capacity((x1 - x0) * (y1 - y0));
    for y in y0..y1 {
        for x in x0..x1 {
            let k = y * w + x;
            let same = before[k] == after[k];
            buffer.push(if same { UNCHANGED } else { after[k] });
        }
    }
    gif::Frame {
        left: x0 as u16,
        top: y0 as u16,
        width: (x1 - x0) as u16,
        height: (y1 - y0) as u16,
        buffer: buffer.into(),
        transparent: Some(UNCHANGED),
        dispose: gif::DisposalMethod::Keep,
        ..gif::Frame::default()
    }
}
