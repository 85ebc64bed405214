//! Top-down figures: a canvas in world metres (x east/right, y north/up) that renders to PNG.
//!
//! Used for `lidarnav scenario show --png`, `lidarnav plan --png` and the experiments'
//! `figure.png`. Anti-aliased shapes come from `tiny-skia`; text uses a small embedded bitmap
//! font (ASCII, rasterised from DejaVu Sans Mono), so no font files are needed at run time.
//! The crate does no file I/O: [`Canvas::encode_png`] returns the bytes.

mod font;

/// Size of one character of the embedded font, pixels.
pub const CHAR_SIZE_PX: (u32, u32) = (font::GLYPH_W, font::GLYPH_H);

use tiny_skia::{FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// An sRGB colour with alpha.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Color(pub u8, pub u8, pub u8, pub u8);

impl Color {
    pub const WHITE: Color = Color(255, 255, 255, 255);
    pub const BLACK: Color = Color(0, 0, 0, 255);
    pub const GREY: Color = Color(150, 150, 150, 255);
    pub const LIGHT_GREY: Color = Color(225, 225, 225, 255);
    pub const RED: Color = Color(215, 40, 40, 255);
    pub const GREEN: Color = Color(40, 160, 60, 255);
    pub const BLUE: Color = Color(40, 90, 215, 255);
    pub const ORANGE: Color = Color(240, 140, 20, 255);
    pub const PURPLE: Color = Color(140, 60, 180, 255);
    pub const BROWN: Color = Color(140, 95, 50, 255);

    pub fn rgb(r: u8, g: u8, b: u8) -> Color {
        Color(r, g, b, 255)
    }
    pub fn with_alpha(self, a: u8) -> Color {
        Color(self.0, self.1, self.2, a)
    }
    /// A colour from a blue → green → yellow → red ramp, `t` in [0, 1] (clamped).
    pub fn ramp(t: f64) -> Color {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let stops = [
            (0.0, [40.0, 60.0, 200.0]),
            (0.35, [40.0, 170.0, 90.0]),
            (0.7, [235.0, 200.0, 40.0]),
            (1.0, [210.0, 40.0, 40.0]),
        ];
        for w in stops.windows(2) {
            let (t0, c0) = w[0];
            let (t1, c1) = w[1];
            if t <= t1 {
                let u = (t - t0) / (t1 - t0);
                let c = |i: usize| (c0[i] + (c1[i] - c0[i]) * u).round() as u8;
                return Color::rgb(c(0), c(1), c(2));
            }
        }
        Color::rgb(210, 40, 40)
    }
    fn paint(self) -> Paint<'static> {
        let mut p = Paint::default();
        p.set_color_rgba8(self.0, self.1, self.2, self.3);
        p.anti_alias = true;
        p
    }
}

/// Errors of figure rendering.
#[derive(Debug, thiserror::Error)]
pub enum TopviewError {
    #[error("figure extent is empty or not finite: min {min:?}, max {max:?}")]
    BadExtent { min: [f64; 2], max: [f64; 2] },
    #[error("cannot encode PNG: {0}")]
    Png(String),
}

/// Largest side of a figure in pixels; the scale is reduced to fit.
pub const MAX_SIDE_PX: u32 = 4000;

/// A top-down canvas over a rectangle of the world.
pub struct Canvas {
    pixmap: Pixmap,
    min: [f64; 2],
    max: [f64; 2],
    scale: f64,
    margin: f64,
    /// Height of the title band above the plot, pixels.
    top: f64,
}

impl Canvas {
    /// A canvas showing the world rectangle `min`..`max` (metres) at `px_per_m`, with a white
    /// background, a margin for axes labels and a title band.
    pub fn new(min: [f64; 2], max: [f64; 2], px_per_m: f64) -> Result<Canvas, TopviewError> {
        let ok = min.iter().chain(max.iter()).all(|v| v.is_finite())
            && max[0] > min[0]
            && max[1] > min[1]
            && px_per_m.is_finite()
            && px_per_m > 0.0;
        if !ok {
            return Err(TopviewError::BadExtent { min, max });
        }
        let margin = 40.0;
        let top = 24.0;
        let span = (max[0] - min[0]).max(max[1] - min[1]);
        let scale = px_per_m.min((MAX_SIDE_PX as f64 - 2.0 * margin) / span);
        let w = ((max[0] - min[0]) * scale + 2.0 * margin).ceil() as u32;
        let h = ((max[1] - min[1]) * scale + 2.0 * margin + top).ceil() as u32;
        let mut pixmap =
            Pixmap::new(w.max(1), h.max(1)).ok_or(TopviewError::BadExtent { min, max })?;
        pixmap.fill(tiny_skia::Color::WHITE);
        Ok(Canvas {
            pixmap,
            min,
            max,
            scale,
            margin,
            top,
        })
    }

    /// Width and height in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.pixmap.width(), self.pixmap.height())
    }

    /// Pixels per metre actually used.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// World metres → pixel coordinates (y grows downwards in pixels).
    pub fn to_px(&self, p: [f64; 2]) -> (f32, f32) {
        let x = self.margin + (p[0] - self.min[0]) * self.scale;
        let y = self.top + self.margin + (self.max[1] - p[1]) * self.scale;
        (x as f32, y as f32)
    }

    fn fill_path(&mut self, pb: PathBuilder, c: Color) {
        if let Some(path) = pb.finish() {
            self.pixmap.fill_path(
                &path,
                &c.paint(),
                FillRule::Winding,
                Transform::identity(),
                None,
            );
        }
    }

    fn stroke_path(&mut self, pb: PathBuilder, c: Color, width_px: f32) {
        if let Some(path) = pb.finish() {
            let stroke = Stroke {
                width: width_px,
                line_cap: LineCap::Round,
                line_join: LineJoin::Round,
                ..Stroke::default()
            };
            self.pixmap
                .stroke_path(&path, &c.paint(), &stroke, Transform::identity(), None);
        }
    }

    /// A metre grid every `step` m with labelled axes.
    pub fn grid(&mut self, step: f64) {
        if !(step.is_finite() && step > 0.0) {
            return;
        }
        let x0 = (self.min[0] / step).ceil() as i64;
        let x1 = (self.max[0] / step).floor() as i64;
        let y0 = (self.min[1] / step).ceil() as i64;
        let y1 = (self.max[1] / step).floor() as i64;
        if x1 - x0 > 400 || y1 - y0 > 400 {
            return;
        }
        for i in x0..=x1 {
            let x = i as f64 * step;
            self.line([x, self.min[1]], [x, self.max[1]], Color::LIGHT_GREY, 1.0);
            let (px, py) = self.to_px([x, self.min[1]]);
            self.text_px(px - 6.0, py + 4.0, &format_num(x), Color::GREY);
        }
        for j in y0..=y1 {
            let y = j as f64 * step;
            self.line([self.min[0], y], [self.max[0], y], Color::LIGHT_GREY, 1.0);
            let (px, py) = self.to_px([self.min[0], y]);
            let s = format_num(y);
            self.text_px(px - 4.0 - 7.0 * s.len() as f32, py - 6.0, &s, Color::GREY);
        }
        let (x0p, y0p) = self.to_px(self.min);
        let (x1p, y1p) = self.to_px(self.max);
        let mut pb = PathBuilder::new();
        pb.move_to(x0p, y0p);
        pb.line_to(x1p, y0p);
        pb.line_to(x1p, y1p);
        pb.line_to(x0p, y1p);
        pb.close();
        self.stroke_path(pb, Color::GREY, 1.0);
    }

    /// A straight line.
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], c: Color, width_px: f32) {
        self.polyline(&[a, b], c, width_px);
    }

    /// A polyline through world points.
    pub fn polyline(&mut self, pts: &[[f64; 2]], c: Color, width_px: f32) {
        let mut pb = PathBuilder::new();
        for (i, p) in pts.iter().enumerate() {
            let (x, y) = self.to_px(*p);
            if i == 0 {
                pb.move_to(x, y);
            } else {
                pb.line_to(x, y);
            }
        }
        self.stroke_path(pb, c, width_px);
    }

    /// A filled axis-aligned rectangle in world metres.
    pub fn rect(&mut self, min: [f64; 2], max: [f64; 2], c: Color) {
        let (x0, y1) = self.to_px(min);
        let (x1, y0) = self.to_px(max);
        if let Some(r) = tiny_skia::Rect::from_ltrb(x0, y0, x1.max(x0 + 0.5), y1.max(y0 + 0.5)) {
            self.pixmap
                .fill_rect(r, &c.paint(), Transform::identity(), None);
        }
    }

    /// A filled box of `size` = (length along its x, width) centred at `center`, turned by
    /// `yaw` radians; `outline` draws its edge.
    pub fn oriented_box(
        &mut self,
        center: [f64; 2],
        size: [f64; 2],
        yaw: f64,
        fill: Color,
        outline: Option<Color>,
    ) {
        let (s, co) = yaw.sin_cos();
        let (hx, hy) = (size[0] / 2.0, size[1] / 2.0);
        let corners = [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)].map(|(dx, dy)| {
            self.to_px([center[0] + co * dx - s * dy, center[1] + s * dx + co * dy])
        });
        let build = || {
            let mut pb = PathBuilder::new();
            pb.move_to(corners[0].0, corners[0].1);
            for c in &corners[1..] {
                pb.line_to(c.0, c.1);
            }
            pb.close();
            pb
        };
        self.fill_path(build(), fill);
        if let Some(o) = outline {
            self.stroke_path(build(), o, 1.5);
        }
    }

    /// A filled circle of radius `r` metres.
    pub fn circle(&mut self, center: [f64; 2], r: f64, fill: Color) {
        let (x, y) = self.to_px(center);
        let rp = ((r * self.scale) as f32).max(0.75);
        if let Some(path) = PathBuilder::from_circle(x, y, rp) {
            self.pixmap.fill_path(
                &path,
                &fill.paint(),
                FillRule::Winding,
                Transform::identity(),
                None,
            );
        }
    }

    /// A circle outline of radius `r` metres.
    pub fn ring(&mut self, center: [f64; 2], r: f64, c: Color, width_px: f32) {
        let (x, y) = self.to_px(center);
        let rp = ((r * self.scale) as f32).max(0.75);
        if let Some(path) = PathBuilder::from_circle(x, y, rp) {
            let stroke = Stroke {
                width: width_px,
                ..Stroke::default()
            };
            self.pixmap
                .stroke_path(&path, &c.paint(), &stroke, Transform::identity(), None);
        }
    }

    /// Dots of `radius_px` pixels at world points (for clouds: cheap, no paths).
    pub fn dots(&mut self, pts: impl IntoIterator<Item = [f64; 2]>, c: Color, radius_px: f32) {
        let paint = c.paint();
        for p in pts {
            let (x, y) = self.to_px(p);
            let r = radius_px.max(0.5);
            if let Some(rect) = tiny_skia::Rect::from_xywh(x - r, y - r, 2.0 * r, 2.0 * r) {
                self.pixmap
                    .fill_rect(rect, &paint, Transform::identity(), None);
            }
        }
    }

    /// A vehicle-like arrow (triangle) at a pose, `len` metres long.
    pub fn arrow(&mut self, at: [f64; 2], yaw: f64, len: f64, c: Color) {
        let (s, co) = yaw.sin_cos();
        let tip = [at[0] + co * len, at[1] + s * len];
        let l = [at[0] - s * len * 0.35, at[1] + co * len * 0.35];
        let r = [at[0] + s * len * 0.35, at[1] - co * len * 0.35];
        let mut pb = PathBuilder::new();
        for (i, p) in [tip, l, r].iter().enumerate() {
            let (x, y) = self.to_px(*p);
            if i == 0 {
                pb.move_to(x, y);
            } else {
                pb.line_to(x, y);
            }
        }
        pb.close();
        self.fill_path(pb, c);
    }

    /// A numbered waypoint marker.
    pub fn waypoint(&mut self, at: [f64; 2], label: &str, c: Color) {
        let (x, y) = self.to_px(at);
        if let Some(path) = PathBuilder::from_circle(x, y, 6.0) {
            let stroke = Stroke {
                width: 2.0,
                ..Stroke::default()
            };
            self.pixmap
                .stroke_path(&path, &c.paint(), &stroke, Transform::identity(), None);
        }
        self.text_px(x + 8.0, y - 14.0, label, c);
    }

    /// Text at a world position (top-left corner of the text).
    pub fn text(&mut self, at: [f64; 2], s: &str, c: Color) {
        let (x, y) = self.to_px(at);
        self.text_px(x, y, s, c);
    }

    /// The figure's title, in the band above the plot.
    pub fn title(&mut self, s: &str) {
        self.text_px(self.margin as f32, 6.0, s, Color::BLACK);
    }

    /// A legend box in the top-right corner of the plot.
    pub fn legend(&mut self, entries: &[(&str, Color)]) {
        if entries.is_empty() {
            return;
        }
        let w = entries.iter().map(|(s, _)| s.len()).max().unwrap_or(0) as f32 * 7.0 + 28.0;
        let h = entries.len() as f32 * 15.0 + 8.0;
        let x0 = self.pixmap.width() as f32 - self.margin as f32 - w - 4.0;
        let y0 = (self.top + self.margin) as f32 + 4.0;
        if let Some(r) = tiny_skia::Rect::from_xywh(x0, y0, w, h) {
            self.pixmap.fill_rect(
                r,
                &Color(255, 255, 255, 225).paint(),
                Transform::identity(),
                None,
            );
        }
        for (i, (s, c)) in entries.iter().enumerate() {
            let y = y0 + 5.0 + i as f32 * 15.0;
            if let Some(r) = tiny_skia::Rect::from_xywh(x0 + 5.0, y + 2.0, 12.0, 8.0) {
                self.pixmap
                    .fill_rect(r, &c.paint(), Transform::identity(), None);
            }
            self.text_px(x0 + 22.0, y, s, Color::BLACK);
        }
    }

    /// Text at pixel coordinates (top-left), with the embedded 7×12 font.
    pub fn text_px(&mut self, x: f32, y: f32, s: &str, c: Color) {
        let paint = c.paint();
        let mut cx = x;
        for ch in s.chars() {
            let code = ch as u32;
            let g = if (32..127).contains(&code) {
                (code - 32) as usize
            } else {
                ('?' as u32 - 32) as usize
            };
            let glyph = &font::GLYPHS[g];
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..font::GLYPH_W {
                    if bits & (1 << col) != 0 {
                        if let Some(r) =
                            tiny_skia::Rect::from_xywh(cx + col as f32, y + row as f32, 1.0, 1.0)
                        {
                            self.pixmap
                                .fill_rect(r, &paint, Transform::identity(), None);
                        }
                    }
                }
            }
            cx += font::GLYPH_W as f32;
        }
    }

    /// The figure as PNG bytes.
    pub fn encode_png(&self) -> Result<Vec<u8>, TopviewError> {
        self.pixmap
            .encode_png()
            .map_err(|e| TopviewError::Png(e.to_string()))
    }

    /// The RGBA pixel at pixel coordinates (for tests).
    pub fn pixel(&self, x: u32, y: u32) -> Option<Color> {
        self.pixmap.pixel(x, y).map(|p| {
            let c = p.demultiply();
            Color(c.red(), c.green(), c.blue(), c.alpha())
        })
    }
}

fn format_num(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round() as i64)
    } else {
        format!("{v:.1}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_to_pixel_orientation() {
        let c = Canvas::new([0.0, 0.0], [10.0, 5.0], 20.0).unwrap();
        let (x0, y0) = c.to_px([0.0, 0.0]);
        let (x1, y1) = c.to_px([10.0, 5.0]);
        assert!(x1 > x0, "east is right");
        assert!(y1 < y0, "north is up");
        assert!(((x1 - x0) as f64 - 200.0).abs() < 1e-3);
    }

    #[test]
    fn shapes_land_where_they_should() {
        let mut c = Canvas::new([0.0, 0.0], [10.0, 10.0], 10.0).unwrap();
        c.rect([2.0, 2.0], [4.0, 4.0], Color::RED);
        c.circle([7.0, 7.0], 0.5, Color::BLUE);
        let (x, y) = c.to_px([3.0, 3.0]);
        assert_eq!(c.pixel(x as u32, y as u32), Some(Color::RED));
        let (x, y) = c.to_px([7.0, 7.0]);
        assert_eq!(c.pixel(x as u32, y as u32), Some(Color::BLUE));
        let (x, y) = c.to_px([5.5, 5.5]);
        assert_eq!(c.pixel(x as u32, y as u32), Some(Color::WHITE));
        let png = c.encode_png().unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }

    #[test]
    fn oriented_box_is_rotated() {
        let mut c = Canvas::new([-5.0, -5.0], [5.0, 5.0], 20.0).unwrap();
        // a 6 m x 0.5 m box turned 90°: covers (0, 2.5) but not (2.5, 0)
        c.oriented_box(
            [0.0, 0.0],
            [6.0, 0.5],
            std::f64::consts::FRAC_PI_2,
            Color::GREEN,
            None,
        );
        let (x, y) = c.to_px([0.0, 2.5]);
        assert_eq!(c.pixel(x as u32, y as u32), Some(Color::GREEN));
        let (x, y) = c.to_px([2.5, 0.0]);
        assert_eq!(c.pixel(x as u32, y as u32), Some(Color::WHITE));
    }

    #[test]
    fn bad_extent_is_an_error() {
        assert!(Canvas::new([0.0, 0.0], [0.0, 1.0], 10.0).is_err());
        assert!(Canvas::new([0.0, 0.0], [f64::NAN, 1.0], 10.0).is_err());
    }

    #[test]
    fn huge_extent_is_scaled_down() {
        let c = Canvas::new([0.0, 0.0], [10_000.0, 10.0], 100.0).unwrap();
        assert!(c.size().0 <= MAX_SIDE_PX + 1);
    }

    #[test]
    fn text_draws_pixels() {
        let mut c = Canvas::new([0.0, 0.0], [5.0, 5.0], 20.0).unwrap();
        c.text_px(50.0, 50.0, "A", Color::BLACK);
        let mut n = 0;
        for y in 50..62 {
            for x in 50..57 {
                if c.pixel(x, y) == Some(Color::BLACK) {
                    n += 1;
                }
            }
        }
        assert!(n > 8, "{n}");
    }

    #[test]
    fn ramp_ends() {
        assert_eq!(Color::ramp(0.0), Color::rgb(40, 60, 200));
        assert_eq!(Color::ramp(1.0), Color::rgb(210, 40, 40));
        assert_eq!(Color::ramp(f64::NAN), Color::ramp(0.0));
    }
}
