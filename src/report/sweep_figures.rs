//! Figures of an experiment, drawn from its merged tables: the paper's Fig. 4 (diversity
//! against feedback round, one line per tau schedule, mean with a +-1 sd band), rounds to the
//! target per schedule and rho, the distribution of junction S_seg, best D to the target.
//! Each is a plain data struct implementing [`Figure`]; [`super::experiment`] fills them.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::figures::{BoxErr, Figure};

/// Colours of the series (Tableau 10, then darker and lighter tones), by position.
pub const COLOURS: [RGBColor; 16] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 0),
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
    RGBColor(197, 176, 213),
    RGBColor(196, 156, 148),
];

/// One point of a line: x, mean, sd, sample count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    pub x: f64,
    pub mean: f64,
    pub sd: f64,
    pub n: usize,
}

/// One line with its band.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    pub label: String,
    pub points: Vec<Point>,
}

/// One panel of lines over a numeric x.
#[derive(Clone, Debug, PartialEq)]
pub struct LinePanel {
    pub title: String,
    pub x_desc: String,
    pub y_desc: String,
    pub lines: Vec<Line>,
}

/// Panels of lines with bands, side by side (at most 3 per row).
#[derive(Clone, Debug, PartialEq)]
pub struct LinePanels {
    pub title: String,
    pub panels: Vec<LinePanel>,
}

fn grid_shape(n: usize) -> (usize, usize) {
    let cols = n.clamp(1, 3);
    (n.div_ceil(cols).max(1), cols)
}

fn finite_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.06 * (hi - lo);
    (lo - pad, hi + pad)
}

/// The corner of the plot with the fewest data points near it, for the legend.
fn emptiest_corner(points: &[(f64, f64)], x: (f64, f64), y: (f64, f64)) -> SeriesLabelPosition {
    let near = |fx: f64, fy: f64| {
        points
            .iter()
            .filter(|(px, py)| {
                let u = (px - x.0) / (x.1 - x.0).max(1e-12);
                let v = (py - y.0) / (y.1 - y.0).max(1e-12);
                (u - fx).abs() < 0.45 && (v - fy).abs() < 0.4
            })
            .count()
    };
    let corners = [
        (SeriesLabelPosition::UpperRight, 1.0, 1.0),
        (SeriesLabelPosition::LowerRight, 1.0, 0.0),
        (SeriesLabelPosition::UpperLeft, 0.0, 1.0),
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
    ];
    let mut best = 0;
    let mut fewest = usize::MAX;
    for (i, (_, fx, fy)) in corners.iter().enumerate() {
        let n = near(*fx, *fy);
        if n < fewest {
            fewest = n;
            best = i;
        }
    }
    corners[best].0.clone()
}

/// Whole numbers as such, other ticks left blank (for round numbers on an f64 axis).
fn whole(x: &f64) -> String {
    if (x - x.round()).abs() < 1e-9 { format!("{x:.0}") } else { String::new() }
}

fn legend_line(c: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
}

impl Figure for LinePanels {
    fn size(&self) -> (u32, u32) {
        let (rows, cols) = grid_shape(self.panels.len());
        ((560 * cols as u32 + 40).max(1000), 440 * rows as u32 + 60)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), BoxErr>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let root = root.titled(&self.title, ("sans-serif", 24))?;
        let (rows, cols) = grid_shape(self.panels.len());
        let areas = root.split_evenly((rows, cols));
        for (panel, area) in self.panels.iter().zip(areas.iter()) {
            draw_line_panel(panel, area)?;
        }
        Ok(())
    }
}

fn draw_line_panel<DB: DrawingBackend>(p: &LinePanel, area: &DrawingArea<DB, Shift>) -> Result<(), BoxErr>
where
    DB::ErrorType: 'static,
{
    let pts = || p.lines.iter().flat_map(|l| l.points.iter());
    let (x0, x1) = finite_range(pts().map(|q| q.x));
    let ys = pts().flat_map(|q| {
        let sd = if q.sd.is_finite() { q.sd } else { 0.0 };
        [q.mean - sd, q.mean + sd]
    });
    let (y0, y1) = finite_range(ys);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(p.x_desc.as_str())
        .y_desc(p.y_desc.as_str())
        .x_label_formatter(&whole)
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    for (i, line) in p.lines.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let good: Vec<&Point> = line.points.iter().filter(|q| q.mean.is_finite()).collect();
        if good.len() >= 2 {
            let mut band: Vec<(f64, f64)> =
                good.iter().map(|q| (q.x, q.mean + if q.sd.is_finite() { q.sd } else { 0.0 })).collect();
            band.extend(good.iter().rev().map(|q| (q.x, q.mean - if q.sd.is_finite() { q.sd } else { 0.0 })));
            chart.draw_series(std::iter::once(Polygon::new(band, c.mix(0.18).filled())))?;
        }
        chart
            .draw_series(LineSeries::new(good.iter().map(|q| (q.x, q.mean)), c.stroke_width(3)))?
            .label(line.label.as_str())
            .legend(legend_line(c));
        chart.draw_series(good.iter().map(|q| Circle::new((q.x, q.mean), 4, c.filled())))?;
    }
    if !p.lines.is_empty() {
        let pts: Vec<(f64, f64)> = pts().filter(|q| q.mean.is_finite()).map(|q| (q.x, q.mean)).collect();
        chart
            .configure_series_labels()
            .position(emptiest_corner(&pts, (x0, x1), (y0, y1)))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()?;
    }
    Ok(())
}

/// One schedule's line in [`RoundsToTarget`]: its name, per rho value the (mean, sd) of rounds to
/// target and the share found (None where the schedule has no run at that rho).
pub type ScheduleTargets = (String, Vec<Option<(f64, f64)>>, Vec<Option<f64>>);

/// Rounds to the target and the share of targets found, per schedule (one line each) over
/// the rho values (categories on x).
#[derive(Clone, Debug, PartialEq)]
pub struct RoundsToTarget {
    pub title: String,
    pub rho_labels: Vec<String>,
    pub schedules: Vec<ScheduleTargets>,
    /// Rounds per session (the censoring value is rounds + 1).
    pub rounds: usize,
}

impl RoundsToTarget {
    /// x of each rho value: the value itself when every label is a number, else its position
    /// (then labelled by name); and the x range.
    fn x_positions(&self) -> (Vec<f64>, bool, f64, f64) {
        let numeric: Option<Vec<f64>> = self.rho_labels.iter().map(|l| l.parse::<f64>().ok()).collect();
        let (xs, categorical) = match numeric {
            Some(v) if !v.is_empty() => (v, false),
            _ => ((0..self.rho_labels.len()).map(|i| i as f64).collect(), true),
        };
        let (lo, hi) = xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        let span = if hi > lo { hi - lo } else { 1.0 };
        let pad = if categorical { 0.5 } else { 0.15 * span };
        (xs, categorical, lo - pad, hi + pad)
    }

    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        caption: &str,
        y_desc: &str,
        y_max: f64,
        values: &dyn Fn(usize) -> Vec<Option<(f64, f64)>>,
    ) -> Result<(), BoxErr>
    where
        DB::ErrorType: 'static,
    {
        let (xs, categorical, x0, x1) = self.x_positions();
        let labels = self.rho_labels.clone();
        let xs_fmt = xs.clone();
        let fmt = move |x: &f64| {
            if categorical {
                xs_fmt
                    .iter()
                    .position(|p| (p - x).abs() < 1e-6)
                    .and_then(|i| labels.get(i).cloned())
                    .unwrap_or_default()
            } else {
                format!("{x:.2}")
            }
        };
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(x0..x1, 0.0..y_max)?;
        chart
            .configure_mesh()
            .x_desc("rho")
            .y_desc(y_desc)
            .x_label_formatter(&fmt)
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        let k = self.schedules.len().max(1) as f64;
        let step = 0.02 * (x1 - x0);
        let mut all_pts: Vec<(f64, f64)> = Vec::new();
        for (i, (name, _, _)) in self.schedules.iter().enumerate() {
            let c = COLOURS[i % COLOURS.len()];
            // Schedules side by side around each x, so that their error bars do not overlap.
            let dx = (i as f64 - (k - 1.0) / 2.0) * step;
            let pts: Vec<(f64, f64, f64)> =
                values(i).iter().zip(&xs).filter_map(|(v, &x)| v.map(|(m, sd)| (x + dx, m, sd))).collect();
            chart
                .draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), c.stroke_width(3)))?
                .label(name.as_str())
                .legend(legend_line(c));
            // Error bars by hand (plotters' ErrorBar needs a feature this crate does not enable).
            chart.draw_series(
                pts.iter()
                    .filter(|p| p.2 > 0.0)
                    .map(|p| PathElement::new(vec![(p.0, p.1 - p.2), (p.0, p.1 + p.2)], c.stroke_width(2))),
            )?;
            chart.draw_series(pts.iter().map(|p| Circle::new((p.0, p.1), 5, c.filled())))?;
            all_pts.extend(pts.iter().flat_map(|p| [(p.0, p.1), (p.0, p.1 + p.2), (p.0, p.1 - p.2)]));
        }
        chart
            .configure_series_labels()
            .position(emptiest_corner(&all_pts, (x0, x1), (0.0, y_max)))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()?;
        Ok(())
    }
}

impl Figure for RoundsToTarget {
    fn size(&self) -> (u32, u32) {
        (1200, 520)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), BoxErr>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let root = root.titled(&self.title, ("sans-serif", 22))?;
        let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
        let rounds = |i: usize| self.schedules[i].1.clone();
        let found = |i: usize| self.schedules[i].2.iter().map(|v| v.map(|f| (f, 0.0))).collect();
        self.panel(
            &left,
            &format!("rounds to target (never found = {})", self.rounds + 1),
            "rounds (mean +- sd over runs)",
            self.rounds as f64 + 1.5,
            &rounds,
        )?;
        self.panel(&right, "share of parts whose target was found", "found (mean over runs)", 1.08, &found)?;
        Ok(())
    }
}

/// Histograms (as shares of their own count) of several samples over one range, with each
/// sample's mean as a dashed vertical line.
#[derive(Clone, Debug, PartialEq)]
pub struct Histograms {
    pub title: String,
    pub x_desc: String,
    pub samples: Vec<(String, Vec<f64>)>,
    /// Samples shown only by their mean (dashed line) and +-1 sd (shaded band), for example
    /// per-run means that would dwarf the histograms.
    pub markers: Vec<(String, Vec<f64>)>,
    pub bins: usize,
}

impl Figure for Histograms {
    fn size(&self) -> (u32, u32) {
        (1100, 560)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), BoxErr>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let (lo, hi) = finite_range(self.samples.iter().chain(&self.markers).flat_map(|(_, v)| v.iter().copied()));
        let bins = self.bins.max(1);
        let w = (hi - lo) / bins as f64;
        let counts: Vec<Vec<f64>> = self
            .samples
            .iter()
            .map(|(_, v)| {
                let mut c = vec![0.0; bins];
                let n = v.iter().filter(|x| x.is_finite()).count().max(1) as f64;
                for &x in v.iter().filter(|x| x.is_finite()) {
                    let b = (((x - lo) / w).floor() as usize).min(bins - 1);
                    c[b] += 1.0 / n;
                }
                c
            })
            .collect();
        let ymax = counts.iter().flatten().fold(0.0f64, |a, &b| a.max(b)).max(1e-3) * 1.12;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_desc(self.x_desc.as_str())
            .y_desc("share of the sample")
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        for (i, ((label, v), c_bins)) in self.samples.iter().zip(&counts).enumerate() {
            let c = COLOURS[i % COLOURS.len()];
            let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            let mean = crate::util::mean(&finite).unwrap_or(f64::NAN);
            chart
                .draw_series(c_bins.iter().enumerate().filter(|(_, h)| **h > 0.0).map(|(b, &h)| {
                    let x0 = lo + b as f64 * w;
                    Rectangle::new([(x0, 0.0), (x0 + w, h)], c.mix(0.45).filled())
                }))?
                .label(format!("{label} (n {}, mean {mean:.3})", finite.len()))
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], c.mix(0.6).filled()));
            if mean.is_finite() {
                let dashes: Vec<PathElement<(f64, f64)>> = (0..24)
                    .filter(|k| k % 2 == 0)
                    .map(|k| {
                        PathElement::new(
                            vec![(mean, ymax * k as f64 / 24.0), (mean, ymax * (k + 1) as f64 / 24.0)],
                            c.stroke_width(2),
                        )
                    })
                    .collect();
                chart.draw_series(dashes)?;
            }
        }
        for (j, (label, v)) in self.markers.iter().enumerate() {
            let c = COLOURS[(self.samples.len() + j) % COLOURS.len()];
            let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            let Some(mean) = crate::util::mean(&finite) else { continue };
            let sd = if finite.len() > 1 {
                (finite.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (finite.len() - 1) as f64).sqrt()
            } else {
                0.0
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(mean - sd, 0.0), (mean + sd, ymax)],
                    c.mix(0.2).filled(),
                )))?
                .label(format!("{label} (n {}, mean {mean:.3} +- {sd:.3})", finite.len()))
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], c.mix(0.6).filled()));
            let dashes: Vec<PathElement<(f64, f64)>> = (0..24)
                .filter(|k| k % 2 == 0)
                .map(|k| {
                    PathElement::new(
                        vec![(mean, ymax * k as f64 / 24.0), (mean, ymax * (k + 1) as f64 / 24.0)],
                        c.stroke_width(2),
                    )
                })
                .collect();
            chart.draw_series(dashes)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()?;
        Ok(())
    }
}
