//! The scaling figure: per axis (database size, song length) a log-log panel with one line per
//! stage, its measured slope in the legend, and dashed guides of slope 1 and 2. The scaling
//! experiment fills it (`experiment::scaling::ScalingResult::figure`).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::figures::{BoxErr, Figure};
use super::sweep_figures::COLOURS;

/// One stage's points.
#[derive(Clone, Debug, PartialEq)]
pub struct StageLine {
    pub stage: String,
    pub points: Vec<(f64, f64)>,
    pub slope: Option<f64>,
}

/// One log-log panel.
#[derive(Clone, Debug, PartialEq)]
pub struct LogLogPanel {
    pub title: String,
    pub x_desc: String,
    pub y_desc: String,
    pub lines: Vec<StageLine>,
}

/// Time (or peak memory) of every stage against both axes.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalingFigure {
    pub title: String,
    pub panels: Vec<LogLogPanel>,
}

fn log_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.1, 10.0);
    }
    (lo / 1.6, hi * 1.6)
}

impl Figure for ScalingFigure {
    fn size(&self) -> (u32, u32) {
        (1300, 560)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), BoxErr>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let root = root.titled(&self.title, ("sans-serif", 24))?;
        let areas = root.split_evenly((1, self.panels.len().max(1)));
        for (p, area) in self.panels.iter().zip(areas.iter()) {
            let (x0, x1) = log_range(p.lines.iter().flat_map(|l| l.points.iter().map(|q| q.0)));
            let (y0, y1) = log_range(p.lines.iter().flat_map(|l| l.points.iter().map(|q| q.1)));
            let mut chart = ChartBuilder::on(area)
                .caption(&p.title, ("sans-serif", 18))
                .margin(14)
                .x_label_area_size(42)
                .y_label_area_size(64)
                .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
            chart
                .configure_mesh()
                .x_desc(p.x_desc.as_str())
                .y_desc(p.y_desc.as_str())
                .x_labels(8)
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_label_formatter(&|y| if *y >= 1.0 { format!("{y:.0}") } else { format!("{y}") })
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            // Guides of slope 1 and 2 through the lowest-left point.
            let anchor =
                p.lines.iter().flat_map(|l| l.points.first().copied()).fold(None, |acc: Option<(f64, f64)>, q| {
                    Some(acc.map_or(q, |a| if q.0 < a.0 || (q.0 == a.0 && q.1 < a.1) { q } else { a }))
                });
            if let Some((ax, ay)) = anchor {
                for (slope, name) in [(1.0, "slope 1"), (2.0, "slope 2")] {
                    let pts: Vec<(f64, f64)> = (0..=20)
                        .map(|i| ax * (x1 / ax).powf(i as f64 / 20.0))
                        .map(|x| (x, ay * (x / ax).powf(slope)))
                        .filter(|&(_, y)| y <= y1 && y >= y0)
                        .collect();
                    chart
                        .draw_series(DashedLineSeries::new(pts, 6, 4, BLACK.mix(0.35).stroke_width(1)))?
                        .label(name)
                        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.35)));
                }
            }
            for (i, l) in p.lines.iter().enumerate() {
                let c = COLOURS[i % COLOURS.len()];
                let label = match l.slope {
                    Some(s) => format!("{} (slope {s:.2})", l.stage),
                    None => l.stage.clone(),
                };
                chart
                    .draw_series(LineSeries::new(l.points.iter().copied(), c.stroke_width(3)))?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
                chart.draw_series(l.points.iter().map(|&q| Circle::new(q, 4, c.filled())))?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()?;
        }
        Ok(())
    }
}
