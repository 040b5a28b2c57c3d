//! `report.html`: one self-contained page per run (and per comparison) that opens offline — the
//! job, the fitness plot, the champion's network, its filmstrip and an interactive 3-D replay
//! (three.js, embedded with its licence).

use crate::output::{Best, OutputError};
use crate::render::{self, Stage};
use crate::replay::ReplayError;
use base64::Engine as _;
use protocol::Job;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// three.js r159 (`build/three.min.js` of the npm package `three@0.159.0`), MIT; see
/// `coordinator/assets/README.md`.
const THREE: &str = include_str!("../assets/three.min.js");
const THREE_LICENSE: &str = include_str!("../assets/three.LICENSE");
const VIEWER: &str = include_str!("../assets/viewer.js");
const STYLE: &str = include_str!("../assets/report.css");
/// Frames a second of simulated time in the 3-D replay.
const REPLAY_FPS: f64 = 25.0;

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Replay(#[from] ReplayError),
    #[error(transparent)]
    Render(#[from] render::RenderError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("drawing the trials: {0}")]
    Plot(String),
}

/// Text made safe inside HTML.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// An SVG document as inline markup (without an XML prolog).
fn inline_svg(svg: &str) -> &str {
    svg.find("<svg").map_or(svg, |i| &svg[i..])
}

/// `<head>` and the opening of `<body>`: the error catcher first, so every console error and
/// exception of the page is counted (`window.reportErrors`).
pub fn page_start(title: &str) -> String {
    format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>{t}</title>\n\
         <script>window.reportErrors=[];addEventListener('error',e=>reportErrors.push(String(e.message)));\
         (()=>{{const f=console.error;console.error=(...a)=>{{reportErrors.push(a.join(' '));f(...a)}}}})();</script>\n\
         <style>{STYLE}</style></head><body>\n<h1>{t}</h1>\n",
        t = escape(title)
    )
}

/// The end of the page: three.js's licence.
pub fn page_end() -> String {
    format!(
        "<footer><p>3-D view: three.js r159, embedded.</p><details><summary>three.js licence</summary><pre>{}</pre></details>\
         </footer>\n</body></html>\n",
        escape(THREE_LICENSE)
    )
}

/// The champion's replay as the viewer's JSON: parts, ground, and per frame the time, the
/// focus and every part's position and rotation quaternion (x, y, z, w).
fn replay_json(stage: &Stage) -> String {
    let mut s = String::from("{\"parts\":[");
    for (i, p) in stage.parts.iter().enumerate() {
        let (kind, dims) = match p.solid {
            render::mesh::Solid::Cuboid(h) => ("box", h.to_vec()),
            render::mesh::Solid::Ball(r) => ("ball", vec![r]),
            render::mesh::Solid::Capsule {
                radius,
                half_length,
            } => ("capsule", vec![radius, half_length]),
            render::mesh::Solid::Cylinder {
                radius,
                half_length,
            } => ("cylinder", vec![radius, half_length]),
        };
        let [r, g, b] = p.color;
        let _ = write!(
            s,
            "{}{{\"name\":{:?},\"kind\":\"{kind}\",\"dims\":{dims:?},\"color\":{},\"alpha\":{:.2}}}",
            if i > 0 { "," } else { "" },
            p.name,
            (u32::from(r) << 16) | (u32::from(g) << 8) | u32::from(b),
            f64::from(p.alpha) / 255.0
        );
    }
    let ground = stage.ground.map_or("null".to_string(), |h| format!("{h}"));
    let _ = write!(s, "],\"ground\":{ground},\"frames\":[");
    let end = stage.frames.last().map_or(0.0, |f| f.time);
    let count = (end * REPLAY_FPS).floor() as usize + 1;
    let mut last = usize::MAX;
    for k in 0..count {
        let i = stage
            .frames
            .partition_point(|f| f.time <= k as f64 / REPLAY_FPS + 1e-9)
            .saturating_sub(1);
        if i == last {
            continue;
        }
        last = i;
        let f = &stage.frames[i];
        let r = |v: f64| (v * 1000.0).round() / 1000.0;
        let _ = write!(
            s,
            "{}{{\"t\":{},\"focus\":{:?},\"poses\":[",
            if k > 0 { "," } else { "" },
            r(f.time),
            f.focus.map(r)
        );
        for (j, p) in f.poses.iter().enumerate() {
            let q = quaternion(&p.rotation).map(|v| (v * 10000.0).round() / 10000.0);
            let _ = write!(
                s,
                "{}{:?}",
                if j > 0 { "," } else { "" },
                [p.position.map(r).to_vec(), q.to_vec()].concat()
            );
        }
        s.push_str("]}");
    }
    s.push_str("]}");
    s
}

/// The unit quaternion (x, y, z, w) of a rotation given by its columns.
fn quaternion(m: &[[f64; 3]; 3]) -> [f64; 4] {
    let rows = [0, 1, 2].map(|r| [0, 1, 2].map(|c| m[c][r]));
    let [w, x, y, z] = protocol::pose::Pose {
        r: rows,
        t: [0.0; 3],
    }
    .quat();
    [x, y, z, w]
}

/// The filmstrip as an `<img>` of an embedded PNG.
fn filmstrip_img(stage: &Stage) -> Result<String, ReportError> {
    let png = render::filmstrip(stage, 6)
        .encode_png()
        .map_err(|e| render::RenderError::Write {
            path: "the filmstrip".into(),
            reason: e.to_string(),
        })?;
    Ok(format!(
        "<img id=\"filmstrip-img\" alt=\"filmstrip\" src=\"data:image/png;base64,{}\">",
        base64::engine::general_purpose::STANDARD.encode(png)
    ))
}

/// The 3-D replay section: canvas, controls, three.js and the viewer with its data.
pub fn replay_section(stage: &Stage) -> String {
    format!(
        "<section id=\"replay\"><h2>3-D replay</h2><p class=\"hint\">Drag to orbit, wheel to zoom.</p>\
         <canvas id=\"view\" width=\"800\" height=\"450\"></canvas>\
         <div class=\"controls\"><button id=\"play\">Pause</button>\
         <input id=\"scrub\" type=\"range\" min=\"0\" max=\"0\" value=\"0\"><span id=\"clock\"></span></div>\
         <pre id=\"status\" hidden></pre></section>\n\
         <script>{THREE}</script>\n<script id=\"replay-data\" type=\"application/json\">{}</script>\n<script>{VIEWER}</script>\n",
        replay_json(stage)
    )
}

/// With `[trials]`, the spread of the champion's trials: their fitness drawn, and in words.
fn trials_section(job: &Job, best: &Best) -> Result<String, ReportError> {
    let Some(spec) = job.trials().filter(|_| !best.trials.is_empty()) else {
        return Ok(String::new());
    };
    let t = &best.trials;
    let q = |x: f64| protocol::trials::Reduce::Quantile(x).apply(t);
    let svg = crate::plot::trials_svg(t, best.fitness).map_err(ReportError::Plot)?;
    Ok(format!(
        "<section id=\"trials\"><h2>Trials</h2><p>The champion's {} trials: fitness min {:.4}, median {:.4}, max {:.4}; \
         its fitness, their {:?}, {:.4} (the red line).</p>{}</section>\n",
        t.len(),
        q(0.0),
        q(0.5),
        q(1.0),
        spec.reduce,
        best.fitness,
        inline_svg(&svg)
    ))
}

/// The champion's replay: the run directory's `replay.csv` when it is there and draws (the run
/// wrote it at its end), else a new replay for `[simulation] replay_seconds`.
fn champion_stage(job: &Job, dir: &Path, best: &Best) -> Result<(Stage, f64), ReportError> {
    if let Some((columns, rows)) = read_replay_csv(&dir.join("replay.csv")) {
        if let Ok(stage) = Stage::of_rows(job, &columns, &rows) {
            return Ok((stage, rows.last().map_or(0.0, |r| r[0])));
        }
    }
    let steps = job.replay_steps(best.phase as usize);
    let episode = crate::replay::episode_of(job, best, "the champion", Some(steps))?;
    let stage = Stage::of(job, &episode).map_err(render::RenderError::from)?;
    Ok((stage, episode.rows.last().map_or(0.0, |r| r[0])))
}

/// A replay CSV's header and rows, if it reads as numbers throughout.
fn read_replay_csv(path: &Path) -> Option<(Vec<String>, Vec<Vec<f64>>)> {
    let mut reader = csv::Reader::from_path(path).ok()?;
    let columns: Vec<String> = reader.headers().ok()?.iter().map(String::from).collect();
    let rows = reader
        .records()
        .map(|r| {
            r.ok()?
                .iter()
                .map(|v| v.parse().ok())
                .collect::<Option<Vec<f64>>>()
        })
        .collect::<Option<Vec<_>>>()?;
    rows.iter()
        .all(|r| r.len() == columns.len())
        .then_some((columns, rows))
}

/// `summary.toml` as a two-column table (`[dispatch]` keys as `dispatch.<key>`).
fn summary_table(text: &str) -> String {
    let Ok(table) = text.parse::<toml::Table>() else {
        return format!("<pre>{}</pre>", escape(text));
    };
    let mut html = String::from("<table class=\"summary\">");
    let mut row = |key: &str, value: &toml::Value| {
        let shown = match value {
            toml::Value::String(s) => s.clone(),
            other => other.to_string(),
        };
        let _ = write!(
            html,
            "<tr><th>{}</th><td>{}</td></tr>",
            escape(key),
            escape(&shown)
        );
    };
    for (key, value) in &table {
        match value {
            toml::Value::Table(inner) => {
                for (k, v) in inner {
                    row(&format!("{key}.{k}"), v);
                }
            }
            v => row(key, v),
        }
    }
    html.push_str("</table>");
    html
}

/// Writes `report.html` in `dir`, a run directory with `best.toml`, `fitness.svg` and
/// `summary.toml`, drawing the champion's replay (`replay.csv`, or replayed anew).
pub fn write_run_report(job: &Job, dir: &Path) -> Result<PathBuf, ReportError> {
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path).map_err(|source| ReportError::Io { path, source })
    };
    let best = Best::load(&dir.join("best.toml"))?;
    let (stage, seconds) = champion_stage(job, dir, &best)?;
    let mut html = page_start(&format!("{}: run report", job.name()));
    // summary.toml is written at the end: before that, the run is going on.
    let summary = match read("summary.toml") {
        Ok(text) => summary_table(&text),
        Err(_) => {
            let rows = read("generations.csv").map_or(0, |t| t.lines().count().saturating_sub(1));
            format!("<p id=\"in-progress\">In progress: {rows} generations so far. This page is written again every few minutes (<code>--report-every</code>) and at the end.</p>")
        }
    };
    let _ = writeln!(
        html,
        "<section id=\"summary\"><h2>Run</h2>{}<p>Champion: generation {}, fitness {}, replayed {:.2} s.</p></section>",
        summary,
        best.generation,
        best.fitness,
        seconds
    );
    let _ = writeln!(
        html,
        "<section id=\"plot\"><h2>Fitness</h2>{}</section>",
        inline_svg(&read("fitness.svg")?)
    );
    html.push_str(&trials_section(job, &best)?);
    let _ = writeln!(
        html,
        "<section id=\"network\"><h2>The champion's network</h2>{}</section>",
        inline_svg(&crate::network_svg::network_svg(&best.network))
    );
    let _ = writeln!(
        html,
        "<section id=\"filmstrip\"><h2>Filmstrip</h2>{}</section>",
        filmstrip_img(&stage)?
    );
    html.push_str(&replay_section(&stage));
    let _ = writeln!(
        html,
        "<section id=\"job\"><h2>Job</h2><details><summary>{}</summary><pre>{}</pre></details></section>",
        escape(job.name()),
        escape(job.source())
    );
    html.push_str(&page_end());
    // Written aside and renamed, so that a browser watching a run never reads half a page.
    let (path, aside) = (dir.join("report.html"), dir.join("report.html.part"));
    std::fs::write(&aside, html)
        .and_then(|()| std::fs::rename(&aside, &path))
        .map_err(|source| ReportError::Io {
            path: path.clone(),
            source,
        })?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternions_of_turns_about_z() {
        let a: f64 = 1.2;
        let m = crate::render::stage::rpy([0.0, 0.0, a]);
        let q = quaternion(&m);
        let expect = [0.0, 0.0, (a / 2.0).sin(), (a / 2.0).cos()];
        for i in 0..4 {
            assert!((q[i] - expect[i]).abs() < 1e-12, "{q:?}");
        }
    }
}

/// A Markdown text as HTML: its pipe tables as `<table>`, every other paragraph as `<p>`,
/// `## ` lines as headings (the subset `compare`'s table uses).
fn markdown_html(md: &str) -> String {
    let mut html = String::new();
    for block in md.split("\n\n") {
        let lines: Vec<&str> = block.lines().filter(|l| !l.trim().is_empty()).collect();
        if lines.is_empty() {
            continue;
        }
        if lines.iter().all(|l| l.trim_start().starts_with('|')) {
            html.push_str("<table>\n");
            for (i, line) in lines.iter().enumerate() {
                let cells: Vec<&str> = line.trim().trim_matches('|').split('|').collect();
                if cells
                    .iter()
                    .all(|c| c.trim().chars().all(|ch| "-: ".contains(ch)))
                {
                    continue;
                }
                let tag = if i == 0 { "th" } else { "td" };
                html.push_str("<tr>");
                for c in cells {
                    let _ = write!(
                        html,
                        "<{tag}>{}</{tag}>",
                        escape(c.trim().trim_matches('`'))
                    );
                }
                html.push_str("</tr>\n");
            }
            html.push_str("</table>\n");
        } else if let Some(h) = block.strip_prefix("## ") {
            let _ = writeln!(html, "<h2>{}</h2>", escape(h));
        } else {
            let _ = writeln!(html, "<p>{}</p>", escape(block));
        }
    }
    html
}

/// Writes `comparison.html` in `out`: the comparison's table and a link to every run's
/// `report.html` (the run directories `out/<job>/<seed>`).
pub fn write_comparison(out: &Path, name: &str, markdown: &str) -> Result<PathBuf, ReportError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ReportError::Io { path, source }
    };
    let mut runs = Vec::new();
    for job in std::fs::read_dir(out).map_err(io(out))?.flatten() {
        let Ok(seeds) = std::fs::read_dir(job.path()) else {
            continue;
        };
        for seed in seeds.flatten() {
            if seed.path().join("report.html").is_file() {
                let (j, s) = (job.file_name(), seed.file_name());
                runs.push(format!("{}/{}", j.to_string_lossy(), s.to_string_lossy()));
            }
        }
    }
    runs.sort();
    let mut html = page_start(&format!("{name}: comparison"));
    let _ = writeln!(
        html,
        "<section id=\"table\">{}</section>",
        markdown_html(markdown)
    );
    html.push_str("<section id=\"runs\"><h2>Runs</h2><ul>\n");
    for r in &runs {
        let r = escape(r);
        let _ = writeln!(html, "<li><a href=\"{r}/report.html\">{r}</a></li>");
    }
    html.push_str("</ul></section>\n</body></html>\n");
    let path = out.join("comparison.html");
    std::fs::write(&path, html).map_err(io(&path))?;
    Ok(path)
}

#[cfg(test)]
mod comparison_tests {
    use super::*;

    #[test]
    fn a_markdown_table_becomes_an_html_table() {
        let md = "## c\n\nSeeds 1, 2.\n\n| job | final |\n| --- | ---: |\n| `a` | 1.0 |\n";
        let html = markdown_html(md);
        assert!(html.contains("<h2>c</h2>"), "{html}");
        assert!(
            html.contains("<tr><th>job</th><th>final</th></tr>"),
            "{html}"
        );
        assert!(html.contains("<tr><td>a</td><td>1.0</td></tr>"), "{html}");
        assert!(!html.contains("---"), "{html}");
    }
}
