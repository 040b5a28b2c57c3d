//! The fitness progression of a run (best, mean and min per generation), and the spread of the
//! champion's trials, drawn as SVG with plotters.

use crate::ga::GenerationStats;
use plotters::prelude::*;

/// One generation's statistics as plotted: (generation, best, mean, min).
pub type Point = (u32, f64, f64, f64);

/// The points of a run's generations.
pub fn points_of(rows: &[GenerationStats]) -> Vec<Point> {
    rows.iter()
        .map(|s| (s.generation, s.best, s.mean, s.min))
        .collect()
}

/// An SVG chart of best, mean and min fitness over the generations, like the thesis's figures.
pub fn fitness_svg(title: &str, points: &[Point]) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (800, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let last = points.last().map_or(1, |p| p.0.max(1));
        let (lo, hi) = points
            .iter()
            .flat_map(|p| [p.1, p.2, p.3])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (lo.min(0.0) - 1.0, hi.max(0.0) + 1.0)
        };
        let pad = (hi - lo) * 0.05;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0u32..last, (lo - pad)..(hi + pad))
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("generation")
            .y_desc("fitness")
            .draw()
            .map_err(|e| e.to_string())?;
        let series = [
            ("best", RED),
            ("mean", BLUE),
            ("min", RGBColor(120, 120, 120)),
        ];
        for (k, (name, colour)) in series.into_iter().enumerate() {
            let value = |p: &Point| [p.1, p.2, p.3][k];
            chart
                .draw_series(LineSeries::new(
                    points.iter().map(|p| (p.0, value(p))),
                    colour.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// An SVG strip of the champion's trial fitnesses (one dot each, trial number up the side) and
/// a line at their reduction, the champion's fitness.
pub fn trials_svg(trials: &[f64], fitness: f64) -> Result<String, String> {
    let mut svg = String::new();
    {
        let height = (120 + 12 * trials.len()).min(500) as u32;
        let root = SVGBackend::with_string(&mut svg, (800, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (lo, hi) = trials
            .iter()
            .chain([&fitness])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(*v), hi.max(*v))
            });
        let pad = ((hi - lo) * 0.05).max(1e-9);
        let n = trials.len() as f64;
        let mut chart = ChartBuilder::on(&root)
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d((lo - pad)..(hi + pad), -0.5..(n - 0.5))
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("fitness of the trial")
            .y_desc("trial")
            .disable_y_mesh()
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(
                (trials.iter().enumerate())
                    .map(|(i, &f)| Circle::new((f, i as f64), 4, BLUE.filled())),
            )
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(
                [(fitness, -0.5), (fitness, n - 0.5)],
                RED.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_the_three_series_of_a_run() {
        let row = |generation: u32, best: f64, mean: f64, min: f64| GenerationStats {
            generation,
            evaluations: 10 * u64::from(generation + 1),
            best,
            mean,
            min,
            std: 1.0,
        };
        let points = points_of(&[
            row(0, 5.0, 2.0, 1.0),
            row(1, 9.0, 4.0, 2.0),
            row(2, 12.0, 8.0, 3.0),
        ]);
        assert_eq!(
            points,
            vec![(0, 5.0, 2.0, 1.0), (1, 9.0, 4.0, 2.0), (2, 12.0, 8.0, 3.0)]
        );
        let svg = fitness_svg("test", &points).unwrap();
        assert!(
            svg.starts_with("<svg")
                && svg.contains("best")
                && svg.contains("mean")
                && svg.contains("polyline")
        );
        // A flat or empty run still draws.
        assert!(fitness_svg("flat", &points_of(&[row(0, 3.0, 3.0, 3.0)])).is_ok());
        assert!(fitness_svg("empty", &[]).is_ok());
    }

    #[test]
    fn draws_a_dot_per_trial_and_the_reduction() {
        let svg = trials_svg(&[3.0, 1.0, 4.0], 8.0 / 3.0).unwrap();
        assert_eq!(svg.matches("<circle").count(), 3, "{svg}");
        assert!(svg.contains("polyline") && svg.contains("fitness of the trial"));
        assert!(trials_svg(&[2.0, 2.0], 2.0).is_ok(), "all equal");
    }
}
