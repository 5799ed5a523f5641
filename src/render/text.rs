//! Text and counters drawn onto finished frames on the CPU (the bundled DejaVu Sans through
//! ab_glyph): the bar/beat counter, titles, candidate labels.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};

static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

pub struct TextPainter {
    font: FontRef<'static>,
}

impl TextPainter {
    pub fn new() -> Option<TextPainter> {
        FontRef::try_from_slice(FONT_BYTES).ok().map(|font| TextPainter { font })
    }

    /// Width in pixels of `text` at `size`.
    pub fn width(&self, text: &str, size: f32) -> f32 {
        let f = self.font.as_scaled(PxScale::from(size));
        text.chars().map(|c| f.h_advance(self.font.glyph_id(c))).sum()
    }

    /// Draws `text` with its baseline-left at (x, y) into an RGBA image.
    pub fn draw(&self, img: &mut [u8], width: u32, height: u32, x: f32, y: f32, size: f32, text: &str, rgb: [u8; 3]) {
        let scale = PxScale::from(size);
        let f = self.font.as_scaled(scale);
        let mut pen = x;
        for ch in text.chars() {
            let id = self.font.glyph_id(ch);
            let glyph = id.with_scale_and_position(scale, ab_glyph::point(pen, y));
            pen += f.h_advance(id);
            if let Some(outline) = self.font.outline_glyph(glyph) {
                let b = outline.px_bounds();
                outline.draw(|gx, gy, cov| {
                    let px = b.min.x as i32 + gx as i32;
                    let py = b.min.y as i32 + gy as i32;
                    if px >= 0 && py >= 0 && (px as u32) < width && (py as u32) < height {
                        let i = ((py as u32 * width + px as u32) * 4) as usize;
                        for k in 0..3 {
                            let d = img[i + k] as f32;
                            img[i + k] = (d + (rgb[k] as f32 - d) * cov).round() as u8;
                        }
                    }
                });
            }
        }
    }
}

/// Darkens a rectangle (a backdrop for text).
pub fn shade_rect(img: &mut [u8], width: u32, height: u32, x0: i32, y0: i32, x1: i32, y1: i32, alpha: f32) {
    for y in y0.max(0)..y1.min(height as i32) {
        for x in x0.max(0)..x1.min(width as i32) {
            let i = ((y as u32 * width + x as u32) * 4) as usize;
            for k in 0..3 {
                img[i + k] = (img[i + k] as f32 * (1.0 - alpha)) as u8;
            }
        }
    }
}

/// Fills a disc.
pub fn fill_disc(img: &mut [u8], width: u32, height: u32, cx: f32, cy: f32, r: f32, rgb: [u8; 3]) {
    let (x0, x1) = ((cx - r - 1.0).floor() as i32, (cx + r + 1.0).ceil() as i32);
    let (y0, y1) = ((cy - r - 1.0).floor() as i32, (cy + r + 1.0).ceil() as i32);
    for y in y0.max(0)..y1.min(height as i32) {
        for x in x0.max(0)..x1.min(width as i32) {
            let d = ((x as f32 + 0.5 - cx).powi(2) + (y as f32 + 0.5 - cy).powi(2)).sqrt();
            let cov = (r + 0.5 - d).clamp(0.0, 1.0);
            if cov > 0.0 {
                let i = ((y as u32 * width + x as u32) * 4) as usize;
                for k in 0..3 {
                    let v = img[i + k] as f32;
                    img[i + k] = (v + (rgb[k] as f32 - v) * cov).round() as u8;
                }
            }
        }
    }
}

/// The bar/beat counter: "bar 12" and four dots, the current beat lit, at the top left of a
/// region.
pub fn draw_counter(
    p: &TextPainter,
    img: &mut [u8],
    width: u32,
    height: u32,
    region: [u32; 4],
    bar: usize,
    beat_in_bar: usize,
    beats_per_bar: usize,
    pulse: f32,
) {
    let s = (region[3] as f32 / 22.0).clamp(11.0, 30.0);
    let x = region[0] as f32 + s * 0.8;
    let y = region[1] as f32 + s * 1.6;
    let label = format!("bar {}", bar + 1);
    let w = p.width(&label, s) + s * (1.2 + 1.1 * beats_per_bar as f32);
    shade_rect(
        img,
        width,
        height,
        (x - s * 0.4) as i32,
        (y - s * 1.15) as i32,
        (x + w) as i32,
        (y + s * 0.45) as i32,
        0.35,
    );
    p.draw(img, width, height, x, y, s, &label, [255, 255, 255]);
    let mut cx = x + p.width(&label, s) + s * 0.9;
    for k in 0..beats_per_bar {
        let lit = k == beat_in_bar;
        let r = if lit { s * (0.30 + 0.12 * pulse) } else { s * 0.22 };
        let c = if lit { if k == 0 { [255, 200, 60] } else { [255, 255, 255] } } else { [150, 150, 150] };
        fill_disc(img, width, height, cx, y - s * 0.35, r, c);
        cx += s * 1.1;
    }
}
