//! Drawing one frame of a stage with tiny-skia: a camera that follows the focus, the ground with
//! its grid and the bodies' shadows, every face shaded and painted far to near, the caption.

use super::stage::{Frame, Stage};
use tiny_skia::{
    Color, FillRule, Paint, PathBuilder, Pixmap, PixmapPaint, Rect, Stroke, Transform,
};

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn unit(a: V3) -> V3 {
    let n = dot(a, a).sqrt();
    a.map(|v| v / n)
}

/// Where the light comes from (a unit vector towards it): above, in front, to the left.
const LIGHT: V3 = [-0.36, -0.48, 0.8];
/// From the focus towards the camera: in front (−y), a little to the left, above.
const VIEW: V3 = [-0.35, -1.0, 0.45];
/// Vertical field of view (rad).
const FOV: f64 = 0.7;
/// Nothing nearer the camera than this (m) is drawn.
const NEAR: f64 = 0.05;

/// A pinhole camera looking at a point from the [`VIEW`] direction.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    eye: V3,
    right: V3,
    up: V3,
    forward: V3,
    focal: f64,
    centre: (f64, f64),
}

impl Camera {
    /// A camera `distance` m from `target`, for a picture `width` × `height` pixels.
    pub fn looking_at(target: V3, distance: f64, width: u32, height: u32) -> Self {
        let back = unit(VIEW);
        let eye = [0, 1, 2].map(|i| target[i] + back[i] * distance);
        let forward = back.map(|v| -v);
        let right = unit(cross(forward, [0.0, 0.0, 1.0]));
        Camera {
            eye,
            right,
            up: cross(right, forward),
            forward,
            focal: f64::from(height) / 2.0 / (FOV / 2.0).tan(),
            centre: (f64::from(width) / 2.0, f64::from(height) / 2.0),
        }
    }

    /// The camera for `frame` of `stage`: following the focus across the ground, at the
    /// height the focus had at the start, far enough to hold the scene.
    pub fn for_frame(stage: &Stage, frame: &Frame, width: u32, height: u32) -> Self {
        let z0 = stage.frames[0].focus[2];
        let target = [frame.focus[0], frame.focus[1], z0];
        let distance = 1.15 * stage.extent() / (FOV / 2.0).tan() + NEAR;
        Camera::looking_at(target, distance, width, height)
    }

    /// As [`Camera::for_frame`], but following the focus in steps of a quarter of the scene's
    /// extent, so that between steps only what moves changes (an animation compresses well).
    pub fn steady(stage: &Stage, frame: &Frame, width: u32, height: u32) -> Self {
        let step = stage.extent() / 4.0;
        let focus = frame.focus.map(|v| (v / step).round() * step);
        let steadied = Frame {
            focus: [focus[0], focus[1], frame.focus[2]],
            ..frame.clone()
        };
        Camera::for_frame(stage, &steadied, width, height)
    }

    /// Depth along the view direction (m).
    fn depth(&self, p: V3) -> f64 {
        dot(sub(p, self.eye), self.forward)
    }

    /// The pixel `p` falls on (x right, y down), if it is in front of the camera.
    pub fn project(&self, p: V3) -> Option<(f64, f64)> {
        let d = sub(p, self.eye);
        let z = dot(d, self.forward);
        (z > NEAR * 0.5).then(|| {
            (
                self.centre.0 + self.focal * dot(d, self.right) / z,
                self.centre.1 - self.focal * dot(d, self.up) / z,
            )
        })
    }

    /// A polygon cut to what lies beyond the near plane, projected.
    fn polygon(&self, corners: &[V3]) -> Option<tiny_skia::Path> {
        let mut kept: Vec<V3> = Vec::with_capacity(corners.len() + 2);
        for (i, &a) in corners.iter().enumerate() {
            let b = corners[(i + 1) % corners.len()];
            let (da, db) = (self.depth(a) - NEAR, self.depth(b) - NEAR);
            if da >= 0.0 {
                kept.push(a);
            }
            if (da >= 0.0) != (db >= 0.0) {
                let t = da / (da - db);
                kept.push([0, 1, 2].map(|k| a[k] + t * (b[k] - a[k])));
            }
        }
        let mut pb = PathBuilder::new();
        for (i, p) in kept.iter().enumerate() {
            let (x, y) = self.project(*p)?;
            if i == 0 {
                pb.move_to(x as f32, y as f32);
            } else {
                pb.line_to(x as f32, y as f32);
            }
        }
        pb.close();
        pb.finish()
    }
}

fn paint(rgb: [u8; 3], alpha: u8) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], alpha);
    p.anti_alias = true;
    p
}

/// Draws `frame` of `stage` on a new `width` × `height` picture, captioned `caption`.
pub fn frame(stage: &Stage, frame: &Frame, width: u32, height: u32, caption: &str) -> Pixmap {
    let cam = Camera::for_frame(stage, frame, width, height);
    seen_by(&cam, stage, frame, (width, height), caption)
}

/// `frame` of `stage` as `cam` sees it, `size` pixels, captioned.
pub fn seen_by(
    cam: &Camera,
    stage: &Stage,
    frame: &Frame,
    size: (u32, u32),
    caption: &str,
) -> Pixmap {
    let (width, height) = size;
    let mut px = Pixmap::new(width, height).expect("a non-empty picture");
    px.fill(Color::from_rgba8(222, 232, 242, 255));
    let cam = *cam;
    if let Some(h) = stage.ground {
        ground(&mut px, &cam, stage, frame, h);
        shadows(&mut px, &cam, stage, frame, h);
    }
    bodies(&mut px, &cam, stage, frame);
    label(&mut px, caption, 6, 6);
    px
}

/// The ground around the focus with a grid of lines every `spacing` m.
fn ground(px: &mut Pixmap, cam: &Camera, stage: &Stage, frame: &Frame, h: f64) {
    let extent = stage.extent();
    let spacing = grid_spacing(extent);
    let half = (extent * 8.0 / spacing).ceil() * spacing;
    let (fx, fy) = (
        (frame.focus[0] / spacing).round() * spacing,
        (frame.focus[1] / spacing).round() * spacing,
    );
    let quad = [
        [fx - half, fy - half, h],
        [fx + half, fy - half, h],
        [fx + half, fy + half, h],
        [fx - half, fy + half, h],
    ];
    if let Some(path) = cam.polygon(&quad) {
        px.fill_path(
            &path,
            &paint([200, 205, 190], 255),
            FillRule::Winding,
            Transform::identity(),
            None,
        );
    }
    let lines = (2.0 * half / spacing).round() as i64;
    let stroke = Stroke {
        width: 1.0,
        ..Stroke::default()
    };
    let grid = paint([150, 155, 140], 255);
    for k in 0..=lines {
        let o = -half + k as f64 * spacing;
        for (a, b) in [
            ([fx + o, fy - half, h], [fx + o, fy + half, h]),
            ([fx - half, fy + o, h], [fx + half, fy + o, h]),
        ] {
            if let Some(path) = cam.polygon(&[a, b]) {
                px.stroke_path(&path, &grid, &stroke, Transform::identity(), None);
            }
        }
    }
}

/// A round grid spacing (m), about a quarter of the scene's extent.
pub fn grid_spacing(extent: f64) -> f64 {
    let rough = extent / 4.0;
    let decade = 10f64.powf(rough.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * decade)
        .find(|s| *s >= rough)
        .unwrap_or(10.0 * decade)
}

/// Every body's shadow on the ground, cast along [`LIGHT`], as one soft layer.
fn shadows(px: &mut Pixmap, cam: &Camera, stage: &Stage, frame: &Frame, h: f64) {
    let mut layer = Pixmap::new(px.width(), px.height()).expect("same size");
    let dark = paint([30, 30, 40], 255);
    for (part, pose) in stage.parts.iter().zip(&frame.poses) {
        for face in part.solid.faces() {
            let on_ground: Vec<V3> = face
                .corners
                .iter()
                .map(|c| {
                    let p = pose.apply(*c);
                    let t = (p[2] - h).max(0.0) / LIGHT[2];
                    [p[0] - LIGHT[0] * t, p[1] - LIGHT[1] * t, h]
                })
                .collect();
            if let Some(path) = cam.polygon(&on_ground) {
                layer.fill_path(&path, &dark, FillRule::Winding, Transform::identity(), None);
            }
        }
    }
    let faint = PixmapPaint {
        opacity: 0.3,
        ..PixmapPaint::default()
    };
    px.draw_pixmap(0, 0, layer.as_ref(), &faint, Transform::identity(), None);
}

/// The faces that look at the camera, painted from the farthest to the nearest, each lit by
/// [`LIGHT`] (a quarter of the light is ambient).
fn bodies(px: &mut Pixmap, cam: &Camera, stage: &Stage, frame: &Frame) {
    let mut faces: Vec<(f64, Vec<V3>, [u8; 3], u8)> = Vec::new();
    for (part, pose) in stage.parts.iter().zip(&frame.poses) {
        for face in part.solid.faces() {
            let corners: Vec<V3> = face.corners.iter().map(|c| pose.apply(*c)).collect();
            let normal = pose.turn(face.normal);
            let n = corners.len() as f64;
            let centre = [0, 1, 2].map(|i| corners.iter().map(|p| p[i]).sum::<f64>() / n);
            if dot(normal, sub(centre, cam.eye)) >= 0.0 {
                continue;
            }
            let light = 0.3 + 0.7 * dot(normal, LIGHT).max(0.0);
            let rgb = part
                .color
                .map(|c| (f64::from(c) * light).round().min(255.0) as u8);
            faces.push((cam.depth(centre), corners, rgb, part.alpha));
        }
    }
    faces.sort_by(|a, b| b.0.total_cmp(&a.0));
    let seam = Stroke {
        width: 0.6,
        ..Stroke::default()
    };
    for (_, corners, rgb, alpha) in faces {
        let Some(path) = cam.polygon(&corners) else {
            continue;
        };
        let p = paint(rgb, alpha);
        px.fill_path(&path, &p, FillRule::Winding, Transform::identity(), None);
        if alpha == 255 {
            px.stroke_path(&path, &p, &seam, Transform::identity(), None);
        }
    }
}

/// Pixels per font pixel of the caption.
const SCALE: u32 = 2;

/// `text` in the 8×8 bitmap font on a white box, its top left corner at (`x`, `y`).
pub fn label(px: &mut Pixmap, text: &str, x: u32, y: u32) {
    let glyph = 8 * SCALE;
    let w = (text.chars().count() as u32 * glyph + 8) as f32;
    if let Some(r) = Rect::from_xywh(x as f32, y as f32, w, (glyph + 6) as f32) {
        px.fill_rect(r, &paint([255, 255, 255], 210), Transform::identity(), None);
    }
    let ink = paint([20, 20, 30], 255);
    for (i, c) in text.chars().enumerate() {
        let rows = font8x8::legacy::BASIC_LEGACY
            .get(c as usize)
            .copied()
            .unwrap_or([0; 8]);
        for (row, bits) in rows.iter().enumerate() {
            for col in 0..8 {
                if bits >> col & 1 == 1 {
                    let (gx, gy) = (
                        x + 4 + i as u32 * glyph + col * SCALE,
                        y + 3 + row as u32 * SCALE,
                    );
                    if let Some(r) =
                        Rect::from_xywh(gx as f32, gy as f32, SCALE as f32, SCALE as f32)
                    {
                        px.fill_rect(r, &ink, Transform::identity(), None);
                    }
                }
            }
        }
    }
}
