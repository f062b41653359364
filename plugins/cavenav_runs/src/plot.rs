//! SVG plots of an evaluation: the success rate per suite with its Wilson interval, and the
//! histogram of steps of the successful episodes. Drawn with `plotters`' SVG backend only (no
//! system fonts); the output depends on the report alone, so it is byte-identical run to run.

use crate::report::{EvalReport, SuiteReport};
use plotters::coord::ranged1d::SegmentValue;
use plotters::prelude::*;

/// Bins of the steps histogram.
pub const STEP_BINS: u32 = 20;

/// A plot that could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {plot}: {message}")]
pub struct PlotError {
    /// Which plot.
    pub plot: &'static str,
    /// What the drawing backend said.
    pub message: String,
}

fn fail(plot: &'static str) -> impl Fn(&dyn std::fmt::Display) -> PlotError {
    move |e| PlotError { plot, message: e.to_string() }
}

/// The success rate of each suite as a bar, with its 95% Wilson interval as an error bar and
/// the numbers above it.
pub fn success_svg(report: &EvalReport) -> Result<String, PlotError> {
    let fail = fail("success.svg");
    let names: Vec<&str> = report.suites.iter().map(|s| s.summary.name.as_str()).collect();
    if names.is_empty() {
        return Err(fail(&"the report has no suites"));
    }
    // One segment per suite. plotters cannot map a one-value axis, so a lone suite sits in the
    // middle of three segments.
    let offset = usize::from(names.len() == 1);
    let slots = (names.len() + 2 * offset) as u32;
    let n = names.len() as u32;
    let mut svg = String::new();
    {
        let width = (160 + 130 * n).max(480);
        let root = SVGBackend::with_string(&mut svg, (width, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let caption =
            format!("success rate: {} (preset {}, seed {})", report.driver_label(), report.preset, report.seed);
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, ("sans-serif", 20))
            .margin(16)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d((0..slots - 1).into_segmented(), 0.0..112.0f64)
            .map_err(|e| fail(&e))?;
        let label = |v: &SegmentValue<u32>| match v {
            SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => {
                (*i as usize).checked_sub(offset).and_then(|i| names.get(i)).unwrap_or(&"").to_string()
            }
            SegmentValue::Last => String::new(),
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(slots as usize)
            .x_label_formatter(&label)
            .y_desc("success rate (%)")
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(|e| fail(&e))?;
        let bar = BLUE.mix(0.45).filled();
        chart
            .draw_series(report.suites.iter().enumerate().map(|(i, s)| {
                let top = 100.0 * s.summary.success_rate;
                let slot = (i + offset) as u32;
                let right = if slot + 1 < slots { SegmentValue::Exact(slot + 1) } else { SegmentValue::Last };
                let mut r = Rectangle::new([(SegmentValue::Exact(slot), 0.0), (right, top)], bar);
                r.set_margin(0, 0, 18, 18);
                r
            }))
            .map_err(|e| fail(&e))?;
        let whisker = BLACK.stroke_width(2);
        for (i, s) in report.suites.iter().enumerate() {
            let x = SegmentValue::CenterOf((i + offset) as u32);
            let [lo, hi] = s.summary.ci95.map(|v| 100.0 * v);
            chart
                .draw_series([PathElement::new(vec![(x.clone(), lo), (x.clone(), hi)], whisker)])
                .map_err(|e| fail(&e))?;
            let cap = |y: f64| EmptyElement::at((x.clone(), y)) + PathElement::new(vec![(-10, 0), (10, 0)], whisker);
            chart.draw_series([cap(lo), cap(hi)]).map_err(|e| fail(&e))?;
            let text = format!("{:.1}% [{:.1}, {:.1}]", 100.0 * s.summary.success_rate, lo, hi);
            let note = EmptyElement::at((x.clone(), hi))
                + Text::new(text, (-50, -18), ("sans-serif", 13).into_font().color(&BLACK));
            chart.draw_series([note]).map_err(|e| fail(&e))?;
        }
        root.present().map_err(|e| fail(&e))?;
    }
    Ok(svg)
}

/// One histogram per suite, stacked: the steps of its successful episodes in [`STEP_BINS`]
/// bins from 0 to the longest success.
pub fn steps_svg(report: &EvalReport) -> Result<String, PlotError> {
    let fail = fail("steps.svg");
    let panel_height = 240u32;
    let n = report.suites.len().max(1);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 40 + panel_height * n as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let title = format!("steps of successful episodes: {}", report.driver_label());
        let root = root.titled(&title, ("sans-serif", 20)).map_err(|e| fail(&e))?;
        for (panel, suite) in root.split_evenly((n, 1)).iter().zip(&report.suites) {
            histogram_panel(panel, suite).map_err(|e| fail(&e))?;
        }
        root.present().map_err(|e| fail(&e))?;
    }
    Ok(svg)
}

/// The bin width and counts of `steps` in [`STEP_BINS`] bins covering `0..=max(steps)`.
pub fn step_histogram(steps: &[u32]) -> (u32, Vec<u32>) {
    let longest = steps.iter().copied().max().unwrap_or(0);
    let width = (longest / STEP_BINS + 1).max(1);
    let mut counts = vec![0u32; STEP_BINS as usize];
    for &s in steps {
        counts[((s / width) as usize).min(STEP_BINS as usize - 1)] += 1;
    }
    (width, counts)
}

fn histogram_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    suite: &SuiteReport,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let steps = suite.success_steps();
    let (width, counts) = step_histogram(&steps);
    let caption = match (suite.summary.mean_steps_success, suite.summary.median_steps_success) {
        (Some(mean), Some(median)) => format!(
            "{}: {} of {} succeeded, mean {mean:.0}, median {median:.0} steps",
            suite.summary.name,
            steps.len(),
            suite.summary.episodes
        ),
        _ => format!("{}: no successful episodes of {}", suite.summary.name, suite.summary.episodes),
    };
    let top = counts.iter().copied().max().unwrap_or(0) + 1;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 15))
        .margin(10)
        .x_label_area_size(34)
        .y_label_area_size(50)
        .build_cartesian_2d(0..width * STEP_BINS, 0..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_desc("steps")
        .y_desc("episodes")
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .draw()?;
    let fill = GREEN.mix(0.5).filled();
    chart.draw_series(counts.iter().enumerate().filter(|&(_, &c)| c > 0).map(|(b, &c)| {
        let lo = b as u32 * width;
        let mut r = Rectangle::new([(lo, 0), (lo + width, c)], fill);
        r.set_margin(0, 0, 1, 1);
        r
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{SuiteReport, REPORT_SCHEMA};
    use cavenav_core::{EpisodeEnded, Outcome};

    fn report() -> EvalReport {
        let e = |episode, outcome, steps| EpisodeEnded {
            env: None,
            episode,
            seed: 0,
            outcome,
            steps,
            distance: 1.0,
            oscillating: false,
        };
        EvalReport {
            schema: REPORT_SCHEMA,
            driver: "oracle".into(),
            policy: None,
            preset: "paper".into(),
            seed: 3,
            episodes: 3,
            shard: None,
            suites: vec![
                SuiteReport::new(
                    "test1",
                    900,
                    vec![e(0, Outcome::Goal, 250), e(1, Outcome::Goal, 410), e(2, Outcome::Crash, 9)],
                ),
                SuiteReport::new("caves", 6000, vec![e(0, Outcome::Timeout, 6000); 3]),
            ],
        }
    }

    #[test]
    fn histogram_bins_cover_every_success() {
        let (width, counts) = step_histogram(&[0, 19, 20, 399, 400]);
        assert_eq!(width, 21);
        assert_eq!(counts.iter().sum::<u32>(), 5);
        assert_eq!((counts[0], counts[19]), (3, 2));
        let (width, counts) = step_histogram(&[]);
        assert!(width >= 1 && counts.iter().all(|&c| c == 0));
    }

    #[test]
    fn plots_name_every_suite_and_repeat_exactly() {
        let r = report();
        for svg in [success_svg(&r).unwrap(), steps_svg(&r).unwrap()] {
            assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{svg}");
            assert!(svg.contains("test1") && svg.contains("caves"), "{svg}");
        }
        assert!(steps_svg(&r).unwrap().contains("no successful episodes"));
        assert!(success_svg(&r).unwrap().contains("66.7%"));
        assert_eq!(success_svg(&r).unwrap(), success_svg(&r).unwrap());
        assert_eq!(steps_svg(&r).unwrap(), steps_svg(&r).unwrap());
    }

    #[test]
    fn a_lone_suite_is_drawn_and_no_suite_is_an_error() {
        let mut r = report();
        r.suites.truncate(1);
        let svg = success_svg(&r).unwrap();
        assert!(svg.contains("test1") && svg.contains("66.7%") && !svg.contains("caves"), "{svg}");
        r.suites.clear();
        assert!(success_svg(&r).unwrap_err().to_string().contains("no suites"));
    }
}
