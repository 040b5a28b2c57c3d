//! Rendered replays: an episode drawn as an animated GIF or as a PNG filmstrip of evenly spaced
//! frames, in pure Rust (tiny-skia rasterises, `gif` and tiny-skia's PNG encoder encode;
//! `animation.rs` owns the GIF).

pub mod animation;
pub mod draw;
pub mod mesh;
pub mod stage;

pub use animation::write_gif;
pub use stage::{Stage, StageError};
use std::path::Path;
use tiny_skia::{Pixmap, PixmapPaint, Transform};

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Stage(#[from] StageError),
    #[error("{path}: {reason}")]
    Write { path: String, reason: String },
    #[error("{what} must be positive, not {value}")]
    Bad { what: &'static str, value: f64 },
}

fn write_err(path: &Path) -> impl Fn(String) -> RenderError + '_ {
    move |reason| RenderError::Write {
        path: path.display().to_string(),
        reason,
    }
}

/// A filmstrip tile (pixels).
pub const TILE: (u32, u32) = (320, 240);
/// A GIF frame (pixels).
pub const GIF_SIZE: (u32, u32) = (640, 480);
/// GIF frames per second of the animation.
pub const GIF_FPS: f64 = 20.0;

/// The index of the last recorded frame at or before simulated time `t`.
fn frame_at(stage: &Stage, t: f64) -> usize {
    stage
        .frames
        .partition_point(|f| f.time <= t + 1e-9)
        .saturating_sub(1)
}

/// `count` frames evenly spaced from the first to the last, side by side, each captioned
/// with its simulated time.
pub fn filmstrip(stage: &Stage, count: usize) -> Pixmap {
    let count = count.max(1);
    let (w, h) = TILE;
    let gap = 4;
    let width = count as u32 * w + (count as u32 - 1) * gap;
    let mut strip = Pixmap::new(width, h).expect("a non-empty strip");
    strip.fill(tiny_skia::Color::WHITE);
    let end = stage.frames.last().expect("a stage has frames").time;
    for k in 0..count {
        let t = if count == 1 {
            0.0
        } else {
            end * k as f64 / (count - 1) as f64
        };
        let f = &stage.frames[frame_at(stage, t)];
        let tile = draw::frame(stage, f, w, h, &format!("t = {:.2} s", f.time));
        let x = k as i32 * (w + gap) as i32;
        strip.draw_pixmap(
            x,
            0,
            tile.as_ref(),
            &PixmapPaint::default(),
            Transform::identity(),
            None,
        );
    }
    strip
}

/// Writes [`filmstrip`] as a PNG.
pub fn write_filmstrip(stage: &Stage, count: usize, path: &Path) -> Result<(), RenderError> {
    let png = filmstrip(stage, count)
        .encode_png()
        .map_err(|e| write_err(path)(e.to_string()))?;
    std::fs::write(path, png).map_err(|e| write_err(path)(e.to_string()))
}

/// The frames of a GIF at `speed` times real time: one every `speed / GIF_FPS` s of simulated
/// time, each captioned with that time and the speed-up.
pub fn gif_frames(stage: &Stage, speed: f64) -> Result<Vec<usize>, RenderError> {
    if !(speed > 0.0 && speed.is_finite()) {
        return Err(RenderError::Bad {
            what: "speed",
            value: speed,
        });
    }
    let end = stage.frames.last().expect("a stage has frames").time;
    let step = speed / GIF_FPS;
    let n = (end / step).floor() as usize + 1;
    Ok((0..n).map(|k| frame_at(stage, k as f64 * step)).collect())
}

/// The pictures `coordinator replay` can draw of the episode it replays.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct PictureArgs {
    /// Also write the episode as an animated GIF (640 × 480, 20 frames a second).
    #[arg(long)]
    pub gif: Option<std::path::PathBuf>,
    /// Also write a PNG strip of `--frames` evenly spaced frames.
    #[arg(long)]
    pub filmstrip: Option<std::path::PathBuf>,
    /// The GIF's speed-up over real time.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Frames in the filmstrip, from the first step to the last.
    #[arg(long, default_value_t = 6)]
    pub frames: usize,
}

/// Draws what `args` asks for of `episode` (a replay of `job`); one line per file written.
pub fn write_pictures(
    job: &protocol::Job,
    episode: &worker::Episode,
    args: &PictureArgs,
) -> Result<Vec<String>, RenderError> {
    let mut lines = Vec::new();
    if args.gif.is_none() && args.filmstrip.is_none() {
        return Ok(lines);
    }
    let stage = Stage::of(job, episode)?;
    if let Some(path) = &args.filmstrip {
        let started = std::time::Instant::now();
        write_filmstrip(&stage, args.frames, path)?;
        lines.push(format!(
            "filmstrip of {} frames in {:.2} s: {}",
            args.frames.max(1),
            started.elapsed().as_secs_f64(),
            path.display()
        ));
    }
    if let Some(path) = &args.gif {
        let started = std::time::Instant::now();
        let n = write_gif(&stage, args.speed, path)?;
        lines.push(format!(
            "GIF of {n} frames ({}x real time) in {:.2} s: {}",
            args.speed,
            started.elapsed().as_secs_f64(),
            path.display()
        ));
    }
    Ok(lines)
}

#[cfg(test)]
mod tests;
