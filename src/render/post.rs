//! What happens to a frame after readback, on the CPU: FXAA edge smoothing, and the conversion
//! to the video's yuv420p.
//!
//! Both run on the encoding thread while the adapter draws later frames. On a CPU rasterizer
//! (lavapipe) a full-screen pass costs as much as the scene itself, while this loop copies each
//! pixel once and pays for filtered taps only on the dancers' edges (about 1 pixel in 60 at
//! 360p); on a GPU the readback is there anyway. One implementation on every adapter keeps the post-processing the
//! same wherever the frame was drawn.

/// The post-processing of a read-back frame: FXAA when asked for, and opaque either way. Owns
/// the buffers it reuses from frame to frame.
pub struct Post {
    fxaa: bool,
    width: usize,
    height: usize,
    out: Vec<u8>,
    scratch: FxaaScratch,
}

impl Post {
    pub fn new(width: usize, height: usize, fxaa: bool) -> Post {
        Post { fxaa, width, height, out: Vec::new(), scratch: FxaaScratch::default() }
    }

    /// Replaces a read-back frame (alpha = geometry mask) by the finished, opaque one.
    pub fn apply(&mut self, img: &mut Vec<u8>) {
        if self.fxaa {
            fxaa(img, self.width, self.height, &mut self.out, &mut self.scratch);
            std::mem::swap(img, &mut self.out);
        } else {
            opaque(img);
        }
    }
}

/// Luma of a gamma-encoded RGB pixel, 0..1 (the weights FXAA uses for its edge test).
#[inline]
fn luma(p: &[u8]) -> f32 {
    (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) * (1.0 / 255.0)
}

/// Alpha at or above this marks geometry (the dancers) in a read-back frame; the sky, the
/// floor and its shadows are drawn with alpha 0.
const GEOMETRY_ALPHA: u8 = 0x80;

/// Makes every pixel opaque (alpha 255): the form every output wants.
fn opaque(img: &mut [u8]) {
    for p in img.chunks_exact_mut(4) {
        p[3] = 255;
    }
}

/// Copies an RGBA frame into `dst`, opaque, and returns per row the span of columns holding
/// geometry (first, last + 1; empty when none). One pass over the frame.
fn copy_opaque_with_spans(src: &[u8], w: usize, dst: &mut Vec<u8>, spans: &mut Vec<(usize, usize)>) {
    // Every byte is written below: a reused buffer is not cleared first.
    dst.resize(src.len(), 0);
    spans.clear();
    for (s_row, d_row) in src.chunks_exact(w * 4).zip(dst.chunks_exact_mut(w * 4)) {
        // Branch-free, so that it vectorizes: copy with alpha set, and OR the alphas (the
        // threshold is the top bit, so the OR has it iff some pixel is geometry).
        let mut any = 0u32;
        for (s, d) in s_row.chunks_exact(4).zip(d_row.chunks_exact_mut(4)) {
            let v = u32::from_le_bytes([s[0], s[1], s[2], s[3]]);
            any |= v;
            d.copy_from_slice(&(v | 0xff00_0000).to_le_bytes());
        }
        let any = (any >> 24) as u8;
        let geo = |p: &[u8]| p[3] >= GEOMETRY_ALPHA;
        spans.push(match (any >= GEOMETRY_ALPHA).then(|| s_row.chunks_exact(4).position(geo)).flatten() {
            Some(first) => (first, w - s_row.chunks_exact(4).rev().position(geo).unwrap_or(0)),
            None => (0, 0),
        });
    }
}

/// Buffers [`fxaa`] reuses from frame to frame.
#[derive(Default)]
pub struct FxaaScratch {
    lumas: Vec<f32>,
    /// Per row, the columns holding geometry (first, last + 1); empty when none.
    spans: Vec<(usize, usize)>,
}

/// FXAA (the "console" variant of FXAA 3.11) where geometry is: a pixel is filtered if its
/// 3x3 diagonal neighbourhood touches the dancers (alpha >= 128 in `src`) and has enough luma
/// contrast; its colour is then blended along the edge from four bilinear taps, falling back to
/// the two inner taps where the wide blend overshoots the local luma range. The floor's grid
/// lines and the shadows are filtered analytically by their shaders, so FXAA would only blur
/// them (and they are most of the frame's edges). `src` and `dst` are RGBA rows, top to bottom;
/// `dst` is opaque.
pub fn fxaa(src: &[u8], width: usize, height: usize, dst: &mut Vec<u8>, scratch: &mut FxaaScratch) {
    let (w, h) = (width, height);
    assert_eq!(src.len(), w * h * 4, "fxaa: the frame is not {w}x{h} RGBA");
    if w < 2 || h < 2 {
        dst.clear();
        dst.extend_from_slice(src);
        opaque(dst);
        return;
    }
    let FxaaScratch { lumas, spans } = scratch;
    copy_opaque_with_spans(src, w, dst, spans);
    // The columns of row `y` within `reach` rows and columns of geometry, if any.
    let near = |y: usize, reach: usize| {
        let rows = y.saturating_sub(reach)..(y + reach + 1).min(h);
        let (lo, hi) =
            spans[rows].iter().filter(|s| s.1 > s.0).fold((usize::MAX, 0), |(lo, hi), s| (lo.min(s.0), hi.max(s.1)));
        (lo < hi).then(|| (lo.saturating_sub(reach), (hi + reach).min(w)))
    };
    // Pixels within one of geometry are tested, and read lumas one further: those are the only
    // lumas computed (the rest of the buffer is stale and never read).
    lumas.resize(w * h, 0.0);
    for y in 0..h {
        if let Some((lo, hi)) = near(y, 2) {
            for (l, p) in
                lumas[y * w + lo..y * w + hi].iter_mut().zip(src[(y * w + lo) * 4..(y * w + hi) * 4].chunks_exact(4))
            {
                *l = luma(p);
            }
        }
    }
    let is_geo = |x: usize, y: usize| src[(y * w + x) * 4 + 3] >= GEOMETRY_ALPHA;
    // Bilinear, clamped to the edge, at texel-space coordinates (centres at integers), 0..255.
    let texel = |x: usize, y: usize| -> [f32; 3] {
        let p = &src[(y * w + x) * 4..(y * w + x) * 4 + 3];
        [p[0] as f32, p[1] as f32, p[2] as f32]
    };
    let tap = |x: f32, y: f32| -> [f32; 3] {
        let x = x.clamp(0.0, (w - 1) as f32);
        let y = y.clamp(0.0, (h - 1) as f32);
        let (x0, y0) = (x as usize, y as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let (a, b, c, d) = (texel(x0, y0), texel(x1, y0), texel(x0, y1), texel(x1, y1));
        std::array::from_fn(|k| {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (d[k] - c[k]) * fx;
            top + (bottom - top) * fy
        })
    };
    for y in 0..h {
        let Some((lo, hi)) = near(y, 1) else { continue };
        let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let (up, row, down) = (&lumas[yu * w..][..w], &lumas[y * w..][..w], &lumas[yd * w..][..w]);
        for x in lo..hi {
            let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let (l_nw, l_ne, l_sw, l_se, l_m) = (up[xl], up[xr], down[xl], down[xr], row[x]);
            let l_min = l_m.min(l_nw.min(l_ne).min(l_sw.min(l_se)));
            let l_max = l_m.max(l_nw.max(l_ne).max(l_sw.max(l_se)));
            // Flat regions keep their colour; so does anything the dancers do not touch.
            if l_max - l_min < (l_max * 0.125).max(0.0312) {
                continue;
            }
            if !(is_geo(x, y) || is_geo(xl, yu) || is_geo(xr, yu) || is_geo(xl, yd) || is_geo(xr, yd)) {
                continue;
            }
            let dir = [-((l_nw + l_ne) - (l_sw + l_se)), (l_nw + l_sw) - (l_ne + l_se)];
            let reduce = ((l_nw + l_ne + l_sw + l_se) * (0.25 / 8.0)).max(1.0 / 128.0);
            let rcp = 1.0 / (dir[0].abs().min(dir[1].abs()) + reduce);
            let d = [(dir[0] * rcp).clamp(-8.0, 8.0), (dir[1] * rcp).clamp(-8.0, 8.0)];
            let (cx, cy) = (x as f32, y as f32);
            let at = |s: f32| tap(cx + d[0] * s, cy + d[1] * s);
            let (t1, t2, t0, t3) = (at(1.0 / 3.0 - 0.5), at(2.0 / 3.0 - 0.5), at(-0.5), at(0.5));
            let a: [f32; 3] = std::array::from_fn(|k| 0.5 * (t1[k] + t2[k]));
            let b: [f32; 3] = std::array::from_fn(|k| a[k] * 0.5 + 0.25 * (t0[k] + t3[k]));
            let l_b = (0.299 * b[0] + 0.587 * b[1] + 0.114 * b[2]) * (1.0 / 255.0);
            let c = if l_b < l_min || l_b > l_max { a } else { b };
            let o = &mut dst[(y * w + x) * 4..(y * w + x) * 4 + 3];
            for k in 0..3 {
                o[k] = (c[k] + 0.5).clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// Fixed-point (16-bit fraction) BT.709 limited-range coefficients: Y, Cb, Cr rows of R, G, B.
struct Bt709 {
    y: [i32; 3],
    cb: [i32; 3],
    cr: [i32; 3],
}

const BT709: Bt709 = {
    const KR: f64 = 0.2126;
    const KB: f64 = 0.0722;
    const KG: f64 = 1.0 - KR - KB;
    const ONE: f64 = 65536.0;
    const fn fix(v: f64) -> i32 {
        let s = v * ONE;
        (if s >= 0.0 { s + 0.5 } else { s - 0.5 }) as i32
    }
    let ys = 219.0 / 255.0;
    let cs = 224.0 / 255.0;
    let cb = cs / (2.0 * (1.0 - KB));
    let cr = cs / (2.0 * (1.0 - KR));
    Bt709 {
        y: [fix(ys * KR), fix(ys * KG), fix(ys * KB)],
        cb: [fix(-cb * KR), fix(-cb * KG), fix(cb * (1.0 - KB))],
        cr: [fix(cr * (1.0 - KR)), fix(-cr * KG), fix(-cr * KB)],
    }
};

/// Converts RGBA rows (top to bottom, even width and height) to planar yuv420p, BT.709, limited
/// range (Y 16..235, chroma 16..240): what H.264 players assume once the stream says so.
/// Chroma is sited as H.264 expects by default (left): horizontally a [1 2 1] filter centred on
/// the even column, vertically the mean of the two rows.
pub fn rgba_to_yuv420p(src: &[u8], width: usize, height: usize, out: &mut Vec<u8>) {
    let (w, h) = (width, height);
    assert!(
        w % 2 == 0 && h % 2 == 0 && src.len() == w * h * 4,
        "yuv420p needs an even-sized RGBA frame, got {w}x{h} with {} bytes",
        src.len()
    );
    let (cw, ch) = (w / 2, h / 2);
    out.clear();
    out.resize(w * h + 2 * cw * ch, 0);
    if w == 0 || h == 0 {
        return;
    }
    let (y_plane, chroma) = out.split_at_mut(w * h);
    let (u_plane, v_plane) = chroma.split_at_mut(cw * ch);
    let c = &BT709;
    let rgb = |s: &[u8]| -> [i32; 3] { [s[0] as i32, s[1] as i32, s[2] as i32] };
    // Per column, the sum of the row pair's R, G, B (the vertical half of the chroma filter).
    let mut sums = vec![[0i32; 3]; w];
    for j in 0..ch {
        let rows = [&src[2 * j * w * 4..][..w * 4], &src[(2 * j + 1) * w * 4..][..w * 4]];
        for (r, row) in rows.iter().enumerate() {
            let y_row = &mut y_plane[(2 * j + r) * w..][..w];
            for (p, y) in row.chunks_exact(4).zip(y_row.iter_mut()) {
                let [r, g, b] = rgb(p);
                *y = ((c.y[0] * r + c.y[1] * g + c.y[2] * b + (16 << 16) + 32768) >> 16) as u8;
            }
        }
        for ((s, p0), p1) in sums.iter_mut().zip(rows[0].chunks_exact(4)).zip(rows[1].chunks_exact(4)) {
            let (a, b) = (rgb(p0), rgb(p1));
            *s = [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
        }
        let (u_row, v_row) = (&mut u_plane[j * cw..][..cw], &mut v_plane[j * cw..][..cw]);
        for i in 0..cw {
            let x = 2 * i;
            let (l, m, r) = (sums[x.saturating_sub(1)], sums[x], sums[x + 1]);
            // 8 times the sited mean; the shift folds the 1/8 in.
            let s: [i32; 3] = std::array::from_fn(|k| l[k] + 2 * m[k] + r[k]);
            let cb = c.cb[0] * s[0] + c.cb[1] * s[1] + c.cb[2] * s[2];
            let cr = c.cr[0] * s[0] + c.cr[1] * s[1] + c.cr[2] * s[2];
            u_row[i] = (128 + ((cb + (1 << 18)) >> 19)).clamp(16, 240) as u8;
            v_row[i] = (128 + ((cr + (1 << 18)) >> 19)).clamp(16, 240) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An RGBA frame; `f` gives the colour and whether the pixel is geometry.
    fn frame_with(w: usize, h: usize, f: impl Fn(usize, usize) -> ([u8; 3], bool)) -> Vec<u8> {
        (0..h)
            .flat_map(|y| {
                (0..w).flat_map({
                    let f = &f;
                    move |x| {
                        let ([r, g, b], geo) = f(x, y);
                        [r, g, b, if geo { 255 } else { 0 }]
                    }
                })
            })
            .collect()
    }

    fn frame(w: usize, h: usize, f: impl Fn(usize, usize) -> [u8; 3]) -> Vec<u8> {
        frame_with(w, h, |x, y| (f(x, y), true))
    }

    #[test]
    fn fxaa_leaves_flat_and_smooth_images_alone() {
        let img = frame(32, 16, |x, _| [(x * 4) as u8, 100, 50]);
        let (mut out, mut l) = (Vec::new(), FxaaScratch::default());
        fxaa(&img, 32, 16, &mut out, &mut l);
        assert_eq!(out, img);
    }

    #[test]
    fn fxaa_leaves_edges_away_from_geometry_alone_and_makes_the_frame_opaque() {
        // The same staircase as below, but drawn by the floor (alpha 0): already filtered.
        let (w, h) = (24, 24);
        let img = frame_with(w, h, |x, y| (if x * 2 > y * 3 { [255, 255, 255] } else { [0, 0, 0] }, false));
        let (mut out, mut l) = (Vec::new(), FxaaScratch::default());
        fxaa(&img, w, h, &mut out, &mut l);
        let mut want = img.clone();
        opaque(&mut want);
        assert_eq!(out, want);
    }

    /// The buffers a Post keeps from frame to frame (the output, the lumas and the geometry
    /// spans, which FXAA leaves stale outside the geometry) must not leak one frame into the
    /// next: a reused Post gives, frame for frame, what a fresh one gives.
    #[test]
    fn a_reused_post_gives_what_a_fresh_one_gives() {
        let (w, h) = (64, 48);
        // Two jagged discs in different places and colours over different backgrounds.
        let disc = |cx: f64, cy: f64, r: f64, fg: [u8; 3], bg: [u8; 3]| {
            frame_with(w, h, move |x, y| {
                let inside = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt() < r;
                if inside { (fg, true) } else { (bg, false) }
            })
        };
        let a = disc(16.0, 14.0, 10.0, [250, 40, 30], [20, 20, 20]);
        let b = disc(44.0, 30.0, 13.0, [30, 60, 240], [230, 230, 210]);
        let fresh = |img: &[u8]| {
            let mut x = img.to_vec();
            Post::new(w, h, true).apply(&mut x);
            x
        };
        let (want_a, want_b) = (fresh(&a), fresh(&b));
        assert_ne!(want_b, b, "FXAA changed nothing: the test would not see a leak");
        let mut post = Post::new(w, h, true);
        for (round, (img, want)) in [(&a, &want_a), (&b, &want_b), (&a, &want_a), (&b, &want_b)].into_iter().enumerate()
        {
            let mut x = img.clone();
            post.apply(&mut x);
            assert!(x == *want, "frame {round}: the reused Post differs from a fresh one");
        }
    }

    #[test]
    fn fxaa_softens_a_jagged_diagonal_and_keeps_its_colours_in_range() {
        // A hard staircase edge between black and white, one pixel per row.
        let (w, h) = (24, 24);
        let img = frame(w, h, |x, y| if x * 2 > y * 3 { [255, 255, 255] } else { [0, 0, 0] });
        let (mut out, mut l) = (Vec::new(), FxaaScratch::default());
        fxaa(&img, w, h, &mut out, &mut l);
        let changed = img.chunks(4).zip(out.chunks(4)).filter(|(a, b)| a != b).count();
        let grey = out.chunks(4).filter(|p| p[0] > 20 && p[0] < 235).count();
        assert!(changed > 10 && grey > 10, "changed {changed}, grey {grey}");
        // Far from the edge nothing moves: the top-right and bottom-left corners.
        let px = |v: &[u8], x: usize, y: usize| v[(y * w + x) * 4..(y * w + x) * 4 + 4].to_vec();
        assert_eq!(px(&out, w - 1, 0), px(&img, w - 1, 0));
        assert_eq!(px(&out, 0, h - 1), px(&img, 0, h - 1));
        assert!(out.chunks(4).all(|p| p[0] == p[1] && p[1] == p[2] && p[3] == 255));
    }

    #[test]
    fn yuv_of_the_primaries_matches_bt709_limited_range() {
        for (rgb, yuv) in [
            ([0u8, 0, 0], [16u8, 128, 128]),
            ([255, 255, 255], [235, 128, 128]),
            ([255, 0, 0], [63, 102, 240]),
            ([0, 255, 0], [173, 42, 26]),
            ([0, 0, 255], [32, 240, 118]),
        ] {
            let img = frame(4, 2, |_, _| rgb);
            let mut out = Vec::new();
            rgba_to_yuv420p(&img, 4, 2, &mut out);
            assert_eq!(out.len(), 8 + 2 + 2);
            assert!(out[..8].iter().all(|&y| y == yuv[0]), "{rgb:?}: Y {:?}", &out[..8]);
            assert_eq!([out[8], out[10]], [yuv[1], yuv[2]], "{rgb:?}");
        }
    }

    #[test]
    fn chroma_is_sited_on_the_even_column() {
        // Red only in column 2: chroma sample 1 (centred on column 2) sees half of it, sample 0
        // (centred on column 0, reaching column 1) none, sample 2 (column 4, reaching 3) none.
        let img = frame(6, 2, |x, _| if x == 2 { [255, 0, 0] } else { [0, 0, 0] });
        let mut out = Vec::new();
        rgba_to_yuv420p(&img, 6, 2, &mut out);
        let v = &out[12 + 3..12 + 6];
        assert_eq!(v[0], 128);
        assert_eq!(v[2], 128);
        assert_eq!(v[1], 128 + ((240 - 128) as f64 * 0.5).round() as u8);
    }
}
