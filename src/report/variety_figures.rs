//! The variety figure: per panel, each setting of the variety controls as a point at (mean
//! junction S_seg, a variety measure), with its 95 % intervals on both axes and its name, and
//! the database's own value as a dashed line where there is one. The variety experiment fills
//! it (`experiment::variety::VarietyResult::figure`).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::figures::{BoxErr, Figure};
use super::sweep_figures::COLOURS;
use crate::util::stats::Interval;

#[derive(Clone, Debug, PartialEq)]
pub struct ParetoPoint {
    pub label: String,
    pub x: Interval,
    pub y: Interval,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ParetoPanel {
    pub x_desc: String,
    pub y_desc: String,
    pub points: Vec<ParetoPoint>,
    /// A horizontal reference line (its label and value).
    pub reference: Option<(String, f64)>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ParetoFigure {
    pub title: String,
    pub panels: Vec<ParetoPanel>,
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = if hi > lo { 0.08 * (hi - lo) } else { 0.5 };
    (lo - pad, hi + pad)
}

impl Figure for ParetoFigure {
    fn size(&self) -> (u32, u32) {
        (640 * self.panels.len().max(1) as u32, 600)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), BoxErr>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let root = root.titled(&self.title, ("sans-serif", 22))?;
        let areas = root.split_evenly((1, self.panels.len().max(1)));
        for (p, area) in self.panels.iter().zip(areas.iter()) {
            let (x0, x1) = range(p.points.iter().flat_map(|q| [q.x.lo, q.x.hi]));
            let (y0, y1) =
                range(p.points.iter().flat_map(|q| [q.y.lo, q.y.hi]).chain(p.reference.as_ref().map(|r| r.1)));
            let mut chart = ChartBuilder::on(area)
                .margin(16)
                .x_label_area_size(44)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, y0..y1)?;
            chart
                .configure_mesh()
                .x_desc(p.x_desc.as_str())
                .y_desc(p.y_desc.as_str())
                .light_line_style(WHITE.mix(0.0))
                .draw()?;
            if let Some((label, v)) = &p.reference {
                chart.draw_series(DashedLineSeries::new(vec![(x0, *v), (x1, *v)], 8, 5, BLACK.stroke_width(1)))?;
                chart.draw_series(std::iter::once(Text::new(
                    label.clone(),
                    (x0 + 0.02 * (x1 - x0), *v),
                    ("sans-serif", 14).into_font(),
                )))?;
            }
            for (i, q) in p.points.iter().enumerate() {
                let c = COLOURS[i % COLOURS.len()];
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(q.x.lo, q.y.mean), (q.x.hi, q.y.mean)],
                    c.stroke_width(2),
                )))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(q.x.mean, q.y.lo), (q.x.mean, q.y.hi)],
                    c.stroke_width(2),
                )))?;
                // The name beside its dot, clear of it.
                chart.draw_series(std::iter::once(
                    EmptyElement::at((q.x.mean, q.y.mean))
                        + Circle::new((0, 0), 5, c.filled())
                        + Text::new(q.label.clone(), (8, -16), ("sans-serif", 14).into_font().color(&c)),
                ))?;
            }
        }
        Ok(())
    }
}
