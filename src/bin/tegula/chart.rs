//! Small charts for the benchmark commands: axes (linear or log), line and point series, a
//! legend and labelled markers, as SVG text and as a PNG painted here (lines and discs
//! antialiased by distance, text from a built-in bitmap font), so a chart needs neither a
//! plotting crate nor a system font.

use std::fmt::Write;

// Generated data (docs/make_chart_font.py), kept one glyph per line.
#[rustfmt::skip]
#[path = "chart_font.rs"]
mod font;

/// How a series is drawn.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Points joined by a line.
    Line,
    /// Points only (scatter plots: the knob charts).
    Points,
}

/// One data series.
pub struct Series {
    /// Legend text.
    pub name: String,
    /// CSS colour.
    pub color: &'static str,
    /// Drawing style.
    pub style: Style,
    /// `(x, y, label)`; labels are drawn next to their point when non-empty.
    pub points: Vec<(f64, f64, String)>,
}

/// A chart under construction.
pub struct Chart {
    /// Title on top.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// The data.
    pub series: Vec<Series>,
    /// Vertical marker lines `(x, label)`.
    pub vlines: Vec<(f64, String)>,
}

const W: f64 = 760.0;
const H: f64 = 460.0;
const L: f64 = 80.0;
const R: f64 = 190.0;
const T: f64 = 44.0;
const B: f64 = 60.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
}

impl Axis {
    fn new(vals: impl Iterator<Item = f64>, log: bool) -> Axis {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in vals.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = (1.0, 10.0);
        }
        if log {
            lo = 10f64.powf(lo.log10().floor());
            hi = 10f64.powf(hi.log10().ceil());
            if hi <= lo {
                hi = lo * 10.0;
            }
        } else {
            let span = (hi - lo).max(hi.abs() * 1e-3).max(1e-9);
            lo = if lo >= 0.0 && lo - 0.05 * span <= 0.0 {
                0.0
            } else {
                lo - 0.05 * span
            };
            hi += 0.08 * span;
        }
        Axis { lo, hi, log }
    }
    fn frac(&self, v: f64) -> f64 {
        if self.log {
            (v.max(1e-300).log10() - self.lo.log10()) / (self.hi.log10() - self.lo.log10())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        }
    }
    fn ticks(&self) -> Vec<f64> {
        if self.log {
            let mut t = vec![];
            let mut v = self.lo;
            while v <= self.hi * 1.0001 {
                t.push(v);
                v *= 10.0;
            }
            t
        } else {
            let raw = (self.hi - self.lo) / 6.0;
            let mag = 10f64.powf(raw.log10().floor());
            let step = [1.0, 2.0, 5.0, 10.0]
                .iter()
                .map(|m| m * mag)
                .find(|s| *s >= raw)
                .unwrap_or(mag * 10.0);
            let mut v = (self.lo / step).ceil() * step;
            let mut t = vec![];
            while v <= self.hi + step * 1e-6 {
                t.push(v);
                v += step;
            }
            t
        }
    }
}

fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e5 || v.abs() < 1e-2 {
        format!("{v:.0e}")
    } else if v.fract() == 0.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}").trim_end_matches('0').to_string()
    }
}

/// Where a text's anchor point lies along it.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Anchor {
    Start,
    Middle,
    End,
}

/// One drawing operation in chart coordinates (pixels, y down): what the SVG writer and the
/// PNG painter both draw, so the layout is decided once.
enum Mark {
    Rect {
        x: f64,
        y: f64,
        w: f64,
        h: f64,
        fill: Option<&'static str>,
        stroke: Option<&'static str>,
    },
    Line {
        a: (f64, f64),
        b: (f64, f64),
        color: &'static str,
        width: f64,
        dashed: bool,
    },
    Polyline {
        pts: Vec<(f64, f64)>,
        color: &'static str,
        width: f64,
    },
    Circle {
        c: (f64, f64),
        r: f64,
        color: &'static str,
    },
    /// `at` is the anchor point on the baseline; `vertical` reads bottom to top.
    Text {
        at: (f64, f64),
        text: String,
        size: f64,
        anchor: Anchor,
        color: &'static str,
        vertical: bool,
    },
}

impl Chart {
    /// The chart as drawing operations.
    fn marks(&self) -> Vec<Mark> {
        let xs = Axis::new(
            self.series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.0))
                .chain(self.vlines.iter().map(|v| v.0)),
            self.log_x,
        );
        let ys = Axis::new(
            self.series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.1)),
            self.log_y,
        );
        let (pw, ph) = (W - L - R, H - T - B);
        let px = |x: f64| L + xs.frac(x) * pw;
        let py = |y: f64| T + (1.0 - ys.frac(y)) * ph;
        let text = |at, text: &str, size, anchor, color| Mark::Text {
            at,
            text: text.to_string(),
            size,
            anchor,
            color,
            vertical: false,
        };
        let grid = |a, b| Mark::Line {
            a,
            b,
            color: "#e4e4e4",
            width: 1.0,
            dashed: false,
        };
        let mut m = vec![
            Mark::Rect {
                x: 0.0,
                y: 0.0,
                w: W,
                h: H,
                fill: Some("white"),
                stroke: None,
            },
            text(
                (L + pw / 2.0, 24.0),
                &self.title,
                15.0,
                Anchor::Middle,
                "black",
            ),
        ];
        for t in xs.ticks() {
            let x = px(t);
            m.push(grid((x, T), (x, T + ph)));
            let at = (x, T + ph + 16.0);
            m.push(text(at, &fmt_tick(t), 12.0, Anchor::Middle, "black"));
        }
        for t in ys.ticks() {
            let y = py(t);
            m.push(grid((L, y), (L + pw, y)));
            m.push(text(
                (L - 6.0, y + 4.0),
                &fmt_tick(t),
                12.0,
                Anchor::End,
                "black",
            ));
        }
        m.push(Mark::Rect {
            x: L,
            y: T,
            w: pw,
            h: ph,
            fill: None,
            stroke: Some("black"),
        });
        let at = (L + pw / 2.0, H - 18.0);
        m.push(text(at, &self.x_label, 12.0, Anchor::Middle, "black"));
        m.push(Mark::Text {
            at: (20.0, T + ph / 2.0),
            text: self.y_label.clone(),
            size: 12.0,
            anchor: Anchor::Middle,
            color: "black",
            vertical: true,
        });
        for (x, label) in &self.vlines {
            let xx = px(*x);
            m.push(Mark::Line {
                a: (xx, T),
                b: (xx, T + ph),
                color: "#888",
                width: 1.0,
                dashed: true,
            });
            m.push(text(
                (xx + 4.0, T + 14.0),
                label,
                12.0,
                Anchor::Start,
                "#444",
            ));
        }
        for (k, se) in self.series.iter().enumerate() {
            let shown: Vec<(f64, f64, &str)> = se
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(|p| (px(p.0), py(p.1), p.2.as_str()))
                .collect();
            if se.style == Style::Line && shown.len() > 1 {
                m.push(Mark::Polyline {
                    pts: shown.iter().map(|p| (p.0, p.1)).collect(),
                    color: se.color,
                    width: 2.0,
                });
            }
            for &(x, y, label) in &shown {
                m.push(Mark::Circle {
                    c: (x, y),
                    r: 3.5,
                    color: se.color,
                });
                if !label.is_empty() {
                    m.push(text(
                        (x + 5.0, y - 5.0),
                        label,
                        10.0,
                        Anchor::Start,
                        se.color,
                    ));
                }
            }
            let (lx, ly) = (L + pw + 14.0, T + 10.0 + 20.0 * k as f64);
            m.push(Mark::Line {
                a: (lx, ly),
                b: (lx + 22.0, ly),
                color: se.color,
                width: 3.0,
                dashed: false,
            });
            m.push(text(
                (lx + 28.0, ly + 4.0),
                &se.name,
                12.0,
                Anchor::Start,
                "black",
            ));
        }
        m
    }

    /// Renders the chart as an SVG document.
    pub fn to_svg(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"#
        );
        for mark in self.marks() {
            let _ = match mark {
                Mark::Rect {
                    x,
                    y,
                    w,
                    h,
                    fill,
                    stroke,
                } => writeln!(
                    s,
                    r#"<rect x="{x}" y="{y}" width="{w}" height="{h}" fill="{}"{}/>"#,
                    fill.unwrap_or("none"),
                    stroke.map_or(String::new(), |c| format!(r#" stroke="{c}""#))
                ),
                Mark::Line {
                    a,
                    b,
                    color,
                    width,
                    dashed,
                } => writeln!(
                    s,
                    r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{color}" stroke-width="{width}"{}/>"#,
                    a.0,
                    a.1,
                    b.0,
                    b.1,
                    if dashed {
                        r#" stroke-dasharray="5,4""#
                    } else {
                        ""
                    }
                ),
                Mark::Polyline { pts, color, width } => {
                    let d: Vec<String> =
                        pts.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                    writeln!(
                        s,
                        r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="{width}"/>"#,
                        d.join(" ")
                    )
                }
                Mark::Circle { c, r, color } => writeln!(
                    s,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="{r}" fill="{color}"/>"#,
                    c.0, c.1
                ),
                Mark::Text {
                    at,
                    text,
                    size,
                    anchor,
                    color,
                    vertical,
                } => {
                    let anchor = match anchor {
                        Anchor::Start => "start",
                        Anchor::Middle => "middle",
                        Anchor::End => "end",
                    };
                    let place = if vertical {
                        format!(
                            r#"transform="translate({:.1},{:.1}) rotate(-90)""#,
                            at.0, at.1
                        )
                    } else {
                        format!(r#"x="{:.1}" y="{:.1}""#, at.0, at.1)
                    };
                    writeln!(
                        s,
                        r#"<text {place} font-size="{size}" fill="{color}" text-anchor="{anchor}">{}</text>"#,
                        esc(&text)
                    )
                }
            };
        }
        s.push_str("</svg>\n");
        s
    }

    /// Renders the chart as RGB8 pixels (`W × H`, row-major), the same marks as the SVG: lines
    /// and discs antialiased by their distance to the pixel centre, text from a built-in 12 px
    /// bitmap font (one size for every text; characters it lacks become `?`).
    pub fn to_rgb(&self) -> (u32, u32, Vec<u8>) {
        let mut c = Canvas::new(W as usize, H as usize);
        for mark in self.marks() {
            match mark {
                Mark::Rect {
                    x,
                    y,
                    w,
                    h,
                    fill,
                    stroke,
                } => {
                    if let Some(f) = fill {
                        c.fill_rect(x, y, w, h, rgb(f));
                    }
                    if let Some(k) = stroke {
                        let k = rgb(k);
                        let (x1, y1) = (x + w, y + h);
                        for (a, b) in [
                            ((x, y), (x1, y)),
                            ((x1, y), (x1, y1)),
                            ((x1, y1), (x, y1)),
                            ((x, y1), (x, y)),
                        ] {
                            c.segment(a, b, 1.0, k);
                        }
                    }
                }
                Mark::Line {
                    a,
                    b,
                    color,
                    width,
                    dashed,
                } => {
                    if dashed {
                        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
                        let mut t = 0.0;
                        while t < len {
                            let e = (t + 5.0).min(len);
                            let at =
                                |u: f64| (a.0 + (b.0 - a.0) * u / len, a.1 + (b.1 - a.1) * u / len);
                            c.segment(at(t), at(e), width, rgb(color));
                            t += 9.0;
                        }
                    } else {
                        c.segment(a, b, width, rgb(color));
                    }
                }
                Mark::Polyline { pts, color, width } => {
                    for w in pts.windows(2) {
                        c.segment(w[0], w[1], width, rgb(color));
                    }
                }
                Mark::Circle { c: at, r, color } => c.disc(at, r, rgb(color)),
                Mark::Text {
                    at,
                    text,
                    anchor,
                    color,
                    vertical,
                    ..
                } => c.text(at, &text, anchor, rgb(color), vertical),
            }
        }
        (W as u32, H as u32, c.to_bytes())
    }

    /// Writes the chart as `path` (SVG) and, next to it, the same path with `.png`.
    pub fn write(&self, svg: &std::path::Path) -> std::io::Result<std::path::PathBuf> {
        std::fs::write(svg, self.to_svg())?;
        let png = svg.with_extension("png");
        let (width, height, px) = self.to_rgb();
        let color = px
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2], 255])
            .collect();
        let fb = tegula::Framebuffer {
            width,
            height,
            color,
            depth: None,
        };
        fb.save_png(&png).map_err(std::io::Error::other)?;
        Ok(png)
    }
}

/// `#rgb`, `#rrggbb` or one of the few names the charts use, as linear-ish RGB in 0..1 (the
/// painter blends in sRGB space, as SVG renderers do).
fn rgb(c: &str) -> [f32; 3] {
    let hex = |s: &str| u8::from_str_radix(s, 16).map_or(0.0, |v| v as f32 / 255.0);
    match c {
        "white" => [1.0; 3],
        "red" => [1.0, 0.0, 0.0],
        _ if c.len() == 7 && c.starts_with('#') => [hex(&c[1..3]), hex(&c[3..5]), hex(&c[5..7])],
        _ if c.len() == 4 && c.starts_with('#') => {
            let d = |i: usize| hex(&c[i..i + 1]) * 17.0;
            [d(1), d(2), d(3)]
        }
        _ => [0.0; 3],
    }
}

/// An RGB float image with coverage-blended drawing.
struct Canvas {
    w: usize,
    h: usize,
    px: Vec<[f32; 3]>,
}

impl Canvas {
    fn new(w: usize, h: usize) -> Canvas {
        Canvas {
            w,
            h,
            px: vec![[1.0; 3]; w * h],
        }
    }

    fn blend(&mut self, x: i64, y: i64, c: [f32; 3], a: f32) {
        if a <= 0.0 || x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
            return;
        }
        let p = &mut self.px[y as usize * self.w + x as usize];
        let a = a.min(1.0);
        for k in 0..3 {
            p[k] += (c[k] - p[k]) * a;
        }
    }

    /// Calls `f(x, y, centre)` for every pixel of the box `[x0, x1] × [y0, y1]`.
    fn each(
        &mut self,
        lo: (f64, f64),
        hi: (f64, f64),
        mut f: impl FnMut(&mut Self, i64, i64, (f64, f64)),
    ) {
        for y in lo.1.floor() as i64..=hi.1.ceil() as i64 {
            for x in lo.0.floor() as i64..=hi.0.ceil() as i64 {
                f(self, x, y, (x as f64 + 0.5, y as f64 + 0.5));
            }
        }
    }

    fn fill_rect(&mut self, x: f64, y: f64, w: f64, h: f64, c: [f32; 3]) {
        self.each((x, y), (x + w - 1.0, y + h - 1.0), |cv, px, py, _| {
            cv.blend(px, py, c, 1.0)
        });
    }

    /// A line of `width` pixels with round caps.
    fn segment(&mut self, a: (f64, f64), b: (f64, f64), width: f64, c: [f32; 3]) {
        let r = width / 2.0 + 1.0;
        let (d, len2) = (
            (b.0 - a.0, b.1 - a.1),
            (b.0 - a.0).powi(2) + (b.1 - a.1).powi(2),
        );
        let lo = (a.0.min(b.0) - r, a.1.min(b.1) - r);
        let hi = (a.0.max(b.0) + r, a.1.max(b.1) + r);
        self.each(lo, hi, |cv, x, y, p| {
            let t = if len2 > 0.0 {
                (((p.0 - a.0) * d.0 + (p.1 - a.1) * d.1) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let dist = ((p.0 - a.0 - t * d.0).powi(2) + (p.1 - a.1 - t * d.1).powi(2)).sqrt();
            cv.blend(x, y, c, (width / 2.0 + 0.5 - dist).clamp(0.0, 1.0) as f32);
        });
    }

    fn disc(&mut self, at: (f64, f64), r: f64, c: [f32; 3]) {
        self.each(
            (at.0 - r - 1.0, at.1 - r - 1.0),
            (at.0 + r + 1.0, at.1 + r + 1.0),
            |cv, x, y, p| {
                let dist = ((p.0 - at.0).powi(2) + (p.1 - at.1).powi(2)).sqrt();
                cv.blend(x, y, c, (r + 0.5 - dist).clamp(0.0, 1.0) as f32);
            },
        );
    }

    /// Text with its anchor point on the baseline at `at`; `vertical` turns it -90°.
    fn text(&mut self, at: (f64, f64), s: &str, anchor: Anchor, c: [f32; 3], vertical: bool) {
        let glyph = |ch: char| {
            let g = |ch| font::GLYPHS.binary_search_by_key(&ch, |g| g.ch).ok();
            g(ch).or_else(|| g('?')).map(|i| &font::GLYPHS[i])
        };
        let width: i32 = s.chars().filter_map(glyph).map(|g| g.advance).sum();
        let mut pen = match anchor {
            Anchor::Start => 0,
            Anchor::Middle => -width / 2,
            Anchor::End => -width,
        };
        let (ox, oy) = (at.0.round() as i64, at.1.round() as i64);
        for g in s.chars().filter_map(glyph) {
            for gy in 0..g.h {
                for gx in 0..g.w {
                    let a = g.bits[(gy * g.w + gx) as usize] as f32 / 255.0;
                    // Text space: u along the text from the anchor, v down from the baseline.
                    let (u, v) = ((pen + g.dx + gx) as i64, (g.dy + gy - font::ASCENT) as i64);
                    let (x, y) = if vertical {
                        (ox + v, oy - u)
                    } else {
                        (ox + u, oy + v)
                    };
                    self.blend(x, y, c, a);
                }
            }
            pen += g.advance;
        }
    }

    fn to_bytes(&self) -> Vec<u8> {
        self.px
            .iter()
            .flat_map(|p| p.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svg_has_the_series_and_scales() {
        let c = Chart {
            title: "t <1>".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            log_x: true,
            log_y: false,
            series: vec![Series {
                name: "a".into(),
                color: "red",
                style: Style::Line,
                points: vec![(1.0, 2.0, String::new()), (100.0, 5.0, "p".into())],
            }],
            vlines: vec![(10.0, "mid".into())],
        };
        let svg = c.to_svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("<polyline") && svg.contains("t &lt;1&gt;") && svg.contains(">mid<"));
        // Log axis ticks at decades.
        assert!(svg.contains(">1<") && svg.contains(">10<") && svg.contains(">100<"));
        // The PNG paints the same: white background, black frame, the red series, dark text.
        let (w, h, px) = c.to_rgb();
        assert_eq!(px.len(), (w * h * 3) as usize);
        let at = |x: u32, y: u32| &px[((y * w + x) * 3) as usize..][..3];
        assert_eq!(at(2, 2), [255, 255, 255]);
        // A 1 px line on a pixel boundary covers the two rows beside it half each.
        assert!(at(L as u32 + 20, T as u32)[0] <= 128);
        let red = px
            .chunks(3)
            .filter(|p| p[0] > 200 && p[1] < 60 && p[2] < 60)
            .count();
        assert!(red > 100, "{red} red pixels");
        // The title's glyphs leave dark pixels in its row band.
        let title = (12..28)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| at(x, y)[0] < 100)
            .count();
        assert!(title > 10, "{title} title pixels");
    }
}
