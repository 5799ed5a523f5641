//! Figures drawn with plotters (bundled DejaVu Sans through ab_glyph), each written as PNG and
//! SVG, atomically.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::music::MusicAnalysis;

pub type BoxErr = Box<dyn std::error::Error + Send + Sync>;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static FONT_INIT: Once = Once::new();

fn init_font() {
    FONT_INIT.call_once(|| {
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            tracing::error!("the bundled font could not be loaded: figures will have no text");
        }
    });
}

/// Something that can draw itself on any plotters backend.
pub trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), BoxErr>
    where
        DB::ErrorType: 'static;
}

/// Writes `fig` as PNG at `png` and as SVG beside it (same name, `.svg`).
pub fn save<F: Figure>(fig: &F, png: &Path) -> Result<(), BoxErr> {
    init_font();
    let (w, h) = fig.size();
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        fig.draw(&root)?;
        root.present()?;
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header()?;
        wr.write_image_data(&buf)?;
        wr.finish()?;
    }
    crate::util::write_atomic(png, &bytes)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        fig.draw(&root)?;
        root.present()?;
    }
    crate::util::write_atomic(&png.with_extension("svg"), svg.as_bytes())?;
    Ok(())
}

/// Waveform with RMS, onset envelope, beats and bar lines of one track.
pub struct MusicFigure<'a> {
    pub analysis: &'a MusicAnalysis,
}

impl Figure for MusicFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1600, 700)
    }
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), BoxErr>
    where
        DB::ErrorType: 'static,
    {
        let a = self.analysis;
        root.fill(&WHITE)?;
        let name = Path::new(&a.path).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let title = format!(
            "{name}: {:.1} BPM, {} beats, {} bars (downbeat phase {})",
            a.tempo_bpm,
            a.beats_s.len(),
            a.bars.len(),
            a.downbeat_phase
        );
        let root = root.titled(&title, ("sans-serif", 24))?;
        let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 / 2);
        let t_end = a.duration_s.max(1e-3);
        let fr = a.frame_rate_hz;
        // Top: waveform envelope and RMS, bar spans shaded by their mean RMS.
        let peak =
            a.waveform_max.iter().chain(a.waveform_min.iter()).fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6) as f64;
        let mut chart = ChartBuilder::on(&top)
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, -peak..peak)?;
        chart.configure_mesh().disable_x_mesh().y_desc("amplitude / RMS").x_desc("time (s)").draw()?;
        let max_bar = a.bars.iter().map(|b| b.rms_mean).fold(1e-9, f64::max);
        chart.draw_series(a.bars.iter().map(|b| {
            let shade = RGBColor(255, 170, 60).mix(0.12 + 0.35 * b.rms_mean / max_bar);
            Rectangle::new([(b.start_s, -peak), (b.end_s, peak)], shade.filled())
        }))?;
        chart.draw_series(a.waveform_max.iter().zip(&a.waveform_min).enumerate().map(|(i, (&hi, &lo))| {
            let t = i as f64 / fr;
            PathElement::new(vec![(t, lo as f64), (t, hi as f64)], RGBColor(120, 120, 140).mix(0.6))
        }))?;
        chart
            .draw_series(LineSeries::new(
                a.rms.iter().enumerate().map(|(i, &v)| (i as f64 / fr, v as f64)),
                RGBColor(200, 40, 40).stroke_width(2),
            ))?
            .label("frame RMS")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(200, 40, 40).stroke_width(2)));
        chart
            .draw_series(a.bars.iter().map(|b| {
                PathElement::new(
                    vec![(b.start_s, b.rms_mean), (b.end_s, b.rms_mean)],
                    RGBColor(20, 20, 20).stroke_width(3),
                )
            }))?
            .label("bar RMS mean")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(20, 20, 20).stroke_width(3)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        // Bottom: onset envelope, beats (thin) and bar lines (thick).
        let omax = a.onset.iter().cloned().fold(1e-6f32, f32::max) as f64 * 1.05;
        let mut chart = ChartBuilder::on(&bottom)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, 0.0..omax)?;
        chart.configure_mesh().disable_x_mesh().x_desc("time (s)").y_desc("onset strength").draw()?;
        chart.draw_series(
            a.beats_s.iter().map(|&t| PathElement::new(vec![(t, 0.0), (t, omax)], RGBColor(60, 120, 220).mix(0.5))),
        )?;
        chart.draw_series(a.bars.iter().map(|b| {
            PathElement::new(vec![(b.start_s, 0.0), (b.start_s, omax)], RGBColor(20, 60, 160).stroke_width(2))
        }))?;
        chart
            .draw_series(LineSeries::new(
                a.onset.iter().enumerate().map(|(i, &v)| (i as f64 / fr, v as f64)),
                RGBColor(30, 30, 30),
            ))?
            .label("onset envelope")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(30, 30, 30)));
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
            .label("beats (thin), bar starts (thick)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(20, 60, 160).stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        Ok(())
    }
}

/// Draws the music analysis figure to `png` (and SVG beside it).
pub fn music_plot(a: &MusicAnalysis, png: &Path) -> anyhow::Result<()> {
    save(&MusicFigure { analysis: a }, png).map_err(|e| anyhow::anyhow!("{e}"))
}
