//! Frames checked pixel by pixel: each body is drawn where the replay puts it.

use super::draw::{self, Camera};
use super::stage::Stage;
use protocol::message::Evaluation;
use protocol::Job;
use std::path::Path;
use tiny_skia::Pixmap;
use worker::Episode;

const W: u32 = 400;
const H: u32 = 300;

fn scenario(name: &str) -> Job {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    Job::load(&path).unwrap()
}

/// A cart-pole episode made by hand: the cart at x = 0 with the pole upright, then a second
/// later at x = 1 m with the pole leaning 0.4 rad towards +x.
fn cart_pole_episode() -> Episode {
    let columns = ["time", "x", "x_dot", "theta", "theta_dot", "force"];
    Episode {
        columns: columns.iter().map(|c| c.to_string()).collect(),
        rows: vec![
            vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            vec![1.0, 1.0, 0.0, 0.4, 0.0, 0.0],
        ],
        evaluation: Evaluation {
            fitness: 0.0,
            measurements: vec![],
            exploded: false,
            not_finite: false,
            steps: 1,
        },
    }
}

fn pixel(px: &Pixmap, (x, y): (f64, f64)) -> [u8; 3] {
    let p = px
        .pixel(x.round() as u32, y.round() as u32)
        .expect("in the picture");
    [p.red(), p.green(), p.blue()]
}

/// Whether `rgb` is `base` shaded: the same hue, darker or as bright.
fn shade_of(rgb: [u8; 3], base: [u8; 3]) -> bool {
    let k =
        f64::from(rgb[2].max(rgb[0]).max(rgb[1])) / f64::from(base[2].max(base[0]).max(base[1]));
    (0..3).all(|i| (f64::from(rgb[i]) - k * f64::from(base[i])).abs() < 12.0) && k > 0.2
}

#[test]
fn the_cart_and_the_pole_are_where_the_replay_says() {
    let job = scenario("pendulum-pid.toml");
    let stage = Stage::of(&job, &cart_pole_episode()).unwrap();
    let names: Vec<&str> = stage.parts.iter().map(|p| p.name.as_str()).collect();
    let (cart, pole, left) = (3, 4, 1);
    assert_eq!(
        [names[cart], names[pole], names[left]],
        ["cart", "pole", "left end"]
    );
    let mut left_at = Vec::new();
    for frame in &stage.frames {
        let px = draw::frame(&stage, frame, W, H, "t");
        let cam = Camera::for_frame(&stage, frame, W, H);
        let at = |i: usize| cam.project(frame.poses[i].position).unwrap();
        for i in [cart, pole, left] {
            let rgb = pixel(&px, at(i));
            assert!(
                shade_of(rgb, stage.parts[i].color),
                "t = {}: {} at {:?} is drawn {rgb:?}, not a shade of {:?}",
                frame.time,
                names[i],
                at(i),
                stage.parts[i].color
            );
        }
        // Well above the pole's top: the sky.
        let (x, y) = at(pole);
        assert_eq!(
            pixel(&px, (x, y - 100.0)),
            [222, 232, 242],
            "t = {}",
            frame.time
        );
        left_at.push(at(left));
    }
    // The camera follows the cart: the rail's far end moves 1 m's worth of pixels to the left.
    assert!(left_at[0].0 - left_at[1].0 > 40.0, "{left_at:?}");
    // The leaning pole's centre is right of the upright one's (both seen from the cart's camera).
    let tip = |f: usize| {
        let cam = Camera::for_frame(&stage, &stage.frames[f], W, H);
        cam.project(stage.frames[f].poses[pole].position).unwrap().0
            - cam.project(stage.frames[f].poses[cart].position).unwrap().0
    };
    assert!(tip(1) - tip(0) > 10.0, "{} vs {}", tip(1), tip(0));
}

/// Every robot scene's bodies, replayed for a few steps of a mid-range genome, are drawn where
/// their sensors put them: each body's centre is in the picture and covered by a body (its own,
/// or one in front of it), not by the sky or the ground.
#[test]
fn every_robot_scene_draws_its_bodies_in_view() {
    for name in [
        "arm-reach.toml",
        "sphere-plate.toml",
        "quadruped-guided.toml",
        "tunnel-arm.toml",
        "biped.toml",
    ] {
        let job = scenario(name);
        let genome: Vec<f64> = job
            .layout()
            .genes()
            .iter()
            .map(|g| (g.init.lo + g.init.hi) / 2.0)
            .collect();
        let network = job.network(&genome, 0).unwrap();
        let episode = worker::record(&job, &network, 1, 0, 20).unwrap();
        let stage = Stage::of(&job, &episode).unwrap();
        let frame = stage.frames.last().unwrap();
        let px = draw::frame(&stage, frame, W, H, "t");
        let cam = Camera::for_frame(&stage, frame, W, H);
        if let Ok(dir) = std::env::var("GGE_RENDER_DIR") {
            px.save_png(Path::new(&dir).join(name.replace(".toml", ".png")))
                .unwrap();
        }
        let bodies = match job.scene() {
            protocol::scene::Scene::Robot(r) => r.robot.bodies.len(),
            _ => unreachable!(),
        };
        for i in 0..bodies {
            let (x, y) = cam.project(frame.poses[i].position).unwrap();
            assert!(
                x > 0.0 && x < f64::from(W) && y > 0.0 && y < f64::from(H),
                "{name}: {} out of the picture at ({x}, {y})",
                stage.parts[i].name
            );
            // The centre pixel, or one next to it for a thin body seen edge on.
            let near: Vec<[u8; 3]> = (-1..=1)
                .flat_map(|dx| (-1..=1).map(move |dy| (x + f64::from(dx), y + f64::from(dy))))
                .map(|p| pixel(&px, p))
                .collect();
            let covered = near
                .iter()
                .any(|rgb| stage.parts.iter().any(|p| shade_of(*rgb, p.color)));
            let rgb = near[4];
            assert!(
                covered,
                "{name}: {} at ({x:.0}, {y:.0}) is {rgb:?}",
                stage.parts[i].name
            );
        }
    }
}

/// The GIF's frames laid over each other as a viewer shows them (RGBA, transparent pixels
/// leave what is below), and each frame's rectangle in pixels.
fn composited(path: &Path) -> (Vec<Vec<u8>>, Vec<usize>) {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options
        .read_info(std::fs::File::open(path).unwrap())
        .unwrap();
    let (w, h) = (decoder.width() as usize, decoder.height() as usize);
    let mut canvas = vec![0u8; w * h * 4];
    let (mut shown, mut areas) = (Vec::new(), Vec::new());
    while let Some(f) = decoder.read_next_frame().unwrap() {
        let (left, top, fw) = (f.left as usize, f.top as usize, f.width as usize);
        for (k, p) in f.buffer.chunks_exact(4).enumerate() {
            if p[3] != 0 {
                let at = ((top + k / fw) * w + left + k % fw) * 4;
                canvas[at..at + 4].copy_from_slice(p);
            }
        }
        areas.push(fw * f.height as usize);
        shown.push(canvas.clone());
    }
    (shown, areas)
}

#[test]
fn the_gif_shows_each_frame_as_drawn_while_storing_only_what_changed() {
    let job = scenario("pendulum-pid.toml");
    // 1 s, one row a frame: the pole leans a little more each frame, the cart creeps.
    let rows = (0..21).map(|k| {
        let k = f64::from(k);
        vec![k * 0.05, 0.002 * k, 0.0, 0.01 * k, 0.0, 0.0]
    });
    let episode = Episode {
        rows: rows.collect(),
        ..cart_pole_episode()
    };
    let stage = Stage::of(&job, &episode).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cart.gif");
    assert_eq!(super::write_gif(&stage, 1.0, &path).unwrap(), 21);
    let (shown, areas) = composited(&path);
    let (w, h) = super::GIF_SIZE;
    assert_eq!((shown.len(), areas[0]), (21, (w * h) as usize));
    // Between camera steps only the pole, the cart and the caption change.
    assert!(
        areas[1..].iter().all(|&a| a < (w * h) as usize / 2),
        "{areas:?}"
    );
    for (k, shown) in shown.iter().enumerate() {
        let f = &stage.frames[k];
        let cam = Camera::steady(&stage, f, w, h);
        let caption = format!("t = {:.2} s  real time", f.time);
        let drawn = draw::seen_by(&cam, &stage, f, (w, h), &caption).take();
        let far = shown
            .chunks_exact(4)
            .zip(drawn.chunks_exact(4))
            .filter(|(a, b)| (0..3).any(|i| a[i].abs_diff(b[i]) > 40))
            .count();
        assert!(far < 50, "frame {k}: {far} pixels far from the drawing");
    }
}
