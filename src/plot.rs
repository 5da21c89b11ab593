//! Charts for the project's convergence, work-precision and time-series plots.
//!
//! One small API: fill a [`Chart`] with [`Series`] and call [`Chart::write`], which writes
//! `<stem>.svg` and `<stem>.png` (1000×700 px) side by side.
//!
//! ```no_run
//! use rkdms::plot::{Chart, Scale, Series};
//! # fn main() -> rkdms::Result<()> {
//! let h = [0.2, 0.1, 0.05, 0.025];
//! let mut chart = Chart::new("Plate, L2 error", "h", "relative L2 error", Scale::Log10, Scale::Log10);
//! chart.series.push(Series::new("DMS", h.iter().map(|&h| (h, 3.0 * h * h)).collect()));
//! chart.series.push(Series::new("RKDMS", h.iter().map(|&h| (h, 0.5 * h * h * h)).collect()));
//! chart.reference_slopes.push((2.0, "O(h^2)".into()));
//! chart.write(std::path::Path::new("target/plate_l2"))?;
//! # Ok(()) }
//! ```
//!
//! Behaviour:
//! * Axis ranges come from the drawable data with a small margin. A log axis spanning at
//!   least a decade is widened to the next 1-2-5 value at each end, and its ticks sit on
//!   decades (every k-th decade when there are many), with minor grid lines at 2..9 × 10^k;
//!   a log axis narrower than that gets 1-2-5 (or 1..9) × 10^k ticks instead.
//! * Points with a non-finite coordinate, or a non-positive one on a log axis, are skipped;
//!   a series' line is broken where points were skipped. A chart without any drawable
//!   point is an [`Error::Input`] naming the chart title.
//! * Series get distinct colours from a fixed 10-colour palette (then it repeats) and, when
//!   `marker` is set, a marker shape cycling circle, square, triangle, diamond. The legend
//!   box goes into the corner of the plot that covers the fewest data.
//! * A reference slope `(p, label)` draws the guide `v = p·u + c` in the chart's axis
//!   coordinates (`u`, `v` are `log10` of the values on a log axis), i.e. `y ∝ x^p` on a
//!   log-log chart. It runs along the series whose least-squares slope is closest to `p`,
//!   just below that series' points.
//! * SVG output needs no font (text metrics are estimated when no font is loaded; the SVG
//!   viewer renders the `sans-serif` text). PNG output rasterises text with a TrueType font
//!   loaded at run time from `$RKDMS_FONT` or the usual DejaVu Sans paths (Debian package
//!   `fonts-dejavu-core`); without one, [`Chart::write_png`] returns an [`Error::Io`].

use std::ffi::OsString;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{
    KeyPointHint, KeyPointWeight, NoDefaultFormatting, Ranged, ValueFormatter,
};
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters_backend::{BackendColor, BackendCoord, DrawingErrorKind};

use crate::{Error, Result};

/// Size in pixels of both outputs (the SVG uses the same coordinates).
pub const WIDTH: u32 = 1000;
/// See [`WIDTH`].
pub const HEIGHT: u32 = 700;

/// Font family name used for all text (registered under this name for PNG output).
const FONT_FAMILY: &str = "sans-serif";
/// Paths searched for a TrueType font for PNG text, after `$RKDMS_FONT`.
const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];
/// Number of labelled ticks requested per axis.
const N_LABELS: usize = 8;
/// Tableau-10 palette.
const PALETTE: [RGBColor; 10] = [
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
];
const GUIDE_COLOR: RGBColor = RGBColor(90, 90, 90);

/// Axis scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scale {
    /// Linear axis.
    #[default]
    Linear,
    /// Base-10 logarithmic axis (non-positive values are not drawable).
    Log10,
}

impl Scale {
    /// The axis coordinate of a value, `None` if the value cannot be drawn on this scale.
    fn forward(self, v: f64) -> Option<f64> {
        match self {
            Scale::Linear => v.is_finite().then_some(v),
            Scale::Log10 => (v.is_finite() && v > 0.0).then(|| v.log10()),
        }
    }

    /// The value of an axis coordinate.
    fn inverse(self, t: f64) -> f64 {
        match self {
            Scale::Linear => t,
            Scale::Log10 => 10f64.powf(t),
        }
    }
}

/// One data series: a polyline through `points` (in the given order), optionally with markers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Legend entry (an empty name leaves the series out of the legend).
    pub name: String,
    /// `(x, y)` data points, connected in this order.
    pub points: Vec<(f64, f64)>,
    /// Draw a marker at every point.
    pub marker: bool,
    /// Dashed instead of solid line.
    pub dashed: bool,
}

impl Series {
    /// A solid series with markers.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            marker: true,
            dashed: false,
        }
    }
}

/// A 2-D line chart; see the [module documentation](self) for how it is drawn.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Chart {
    /// Caption above the plot (also names the chart in errors).
    pub title: String,
    /// Horizontal axis description.
    pub x_label: String,
    /// Vertical axis description.
    pub y_label: String,
    /// Horizontal axis scale.
    pub x_scale: Scale,
    /// Vertical axis scale.
    pub y_scale: Scale,
    /// The data, drawn in this order (later series on top).
    pub series: Vec<Series>,
    /// Optional guide lines `(slope, label)`, e.g. `(2.0, "O(h^2)")` on a log-log
    /// convergence chart. The slope is taken in axis coordinates (decades per decade on
    /// log axes); non-finite slopes are ignored.
    pub reference_slopes: Vec<(f64, String)>,
}

impl Chart {
    /// An empty chart (no series, no reference slopes).
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
        x_scale: Scale,
        y_scale: Scale,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_scale,
            y_scale,
            series: Vec::new(),
            reference_slopes: Vec::new(),
        }
    }

    /// Writes the chart as an SVG file (`WIDTH`×`HEIGHT` user units). Needs no font.
    ///
    /// Errors: [`Error::Input`] if the chart has no drawable point, [`Error::Io`] (with
    /// `path`) if the file cannot be written.
    pub fn write_svg(&self, path: &Path) -> Result<()> {
        let plan = self.plan()?;
        // Real text metrics when a font is available; estimated ones otherwise.
        let _ = ensure_font();
        let root = SvgBackend(SVGBackend::new(path, (WIDTH, HEIGHT))).into_drawing_area();
        self.render(&plan, root).map_err(|e| io_error(path, e))
    }

    /// Writes the chart as a `WIDTH`×`HEIGHT` PNG file; `path` must end in `.png`.
    ///
    /// Errors: [`Error::Input`] if the chart has no drawable point, [`Error::Io`] (with
    /// `path`) if no TrueType font is found (see the [module documentation](self)) or the
    /// file cannot be written.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let plan = self.plan()?;
        let is_png = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"));
        if !is_png {
            return Err(io_error(path, "a PNG output path must end in .png"));
        }
        ensure_font().map_err(|msg| io_error(path, msg))?;
        let root = BitMapBackend::new(path, (WIDTH, HEIGHT)).into_drawing_area();
        self.render(&plan, root).map_err(|e| io_error(path, e))
    }

    /// Writes `<stem>.svg` and `<stem>.png` (the suffixes are appended to `stem`, so
    /// `out/conv.p2` gives `out/conv.p2.svg`). The SVG is written first and is kept if the
    /// PNG fails.
    pub fn write(&self, stem: &Path) -> Result<()> {
        self.write_svg(&with_suffix(stem, ".svg"))?;
        self.write_png(&with_suffix(stem, ".png"))
    }

    /// Validates the data and computes axes, line runs and guide segments.
    fn plan(&self) -> Result<Plan> {
        let mut ux = Extent::default();
        let mut uy = Extent::default();
        // Axis coordinates of the drawable points, per series.
        let mut drawable: Vec<Vec<(f64, f64)>> = Vec::with_capacity(self.series.len());
        let mut series = Vec::with_capacity(self.series.len());
        for s in &self.series {
            let mut coords = Vec::new();
            let mut runs = Vec::new();
            let mut run = Vec::new();
            for &(x, y) in &s.points {
                match (self.x_scale.forward(x), self.y_scale.forward(y)) {
                    (Some(u), Some(v)) => {
                        run.push((x, y));
                        ux.add(u);
                        uy.add(v);
                        coords.push((u, v));
                    }
                    _ if !run.is_empty() => runs.push(std::mem::take(&mut run)),
                    _ => {}
                }
            }
            if !run.is_empty() {
                runs.push(run);
            }
            series.push(runs);
            drawable.push(coords);
        }
        if drawable.iter().all(Vec::is_empty) {
            return Err(Error::Input(format!(
                "chart \"{}\" has no drawable points (all are non-finite{})",
                self.title,
                if self.x_scale == Scale::Log10 || self.y_scale == Scale::Log10 {
                    " or non-positive on a log axis"
                } else {
                    ""
                }
            )));
        }

        // Guides v = p u + c, along the series whose fitted slope is closest to p (all data
        // if no series has two distinct abscissae), just below that series' points.
        let y_extent = if uy.span() > 0.0 {
            uy.span()
        } else {
            match self.y_scale {
                Scale::Log10 => 1.0,
                Scale::Linear => uy.max.abs().max(1.0),
            }
        };
        let offset = 0.06 * y_extent;
        let all: Vec<(f64, f64)> = drawable.iter().flatten().copied().collect();
        let mut lines = Vec::new();
        for (p, label) in &self.reference_slopes {
            if !p.is_finite() {
                continue;
            }
            let along = drawable
                .iter()
                .filter_map(|c| fitted_slope(c).map(|q| ((q - p).abs(), c)))
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map_or(&all, |(_, c)| c);
            let mut span = Extent::default();
            let (c, u_anchor) = along.iter().fold((f64::INFINITY, 0.0), |best, &(u, v)| {
                span.add(u);
                if v - p * u < best.0 {
                    (v - p * u, u)
                } else {
                    best
                }
            });
            let c = c - offset;
            if !c.is_finite() {
                continue;
            }
            uy.add(p * u_anchor + c);
            lines.push((*p, c, span, label.clone()));
        }

        let x = Axis::fit(self.x_scale, &ux);
        let y = Axis::fit(self.y_scale, &uy);
        let guides = lines
            .into_iter()
            .filter_map(|(p, c, span, label)| {
                let a = (span.min, p * span.min + c);
                let b = (span.max, p * span.max + c);
                let (a, b) = clip_segment(a, b, (x.lo, x.hi), (y.lo, y.hi))?;
                // Skip guides of which (almost) nothing is visible.
                (b.0 - a.0 >= 0.05 * (x.hi - x.lo)).then(|| Guide {
                    from: (x.scale.inverse(a.0), y.scale.inverse(a.1)),
                    to: (x.scale.inverse(b.0), y.scale.inverse(b.1)),
                    label,
                })
            })
            .collect();
        Ok(Plan {
            x,
            y,
            series,
            guides,
        })
    }

    /// Draws the planned chart onto `root` and presents (writes) it.
    fn render<DB: DrawingBackend>(
        &self,
        plan: &Plan,
        root: DrawingArea<DB, Shift>,
    ) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let tick_style = text_style(15.0, BLACK);
        let desc_style = text_style(18.0, BLACK);
        let desc_h = root.estimate_text_size("Xg", &desc_style)?.1;
        let mut tick_w = 0;
        let mut tick_h = 0;
        for v in plan.y.key_points(N_LABELS) {
            tick_w = tick_w.max(root.estimate_text_size(&plan.y.label(v), &tick_style)?.0);
        }
        for v in plan.x.key_points(N_LABELS) {
            tick_h = tick_h.max(root.estimate_text_size(&plan.x.label(v), &tick_style)?.1);
        }

        let mut builder = ChartBuilder::on(&root);
        builder
            .margin(20)
            .margin_right(35)
            .x_label_area_size(tick_h + desc_h + 30)
            .y_label_area_size(tick_w + desc_h + 30);
        if !self.title.is_empty() {
            builder.caption(&self.title, text_style(24.0, BLACK));
        }
        let mut chart = builder.build_cartesian_2d(plan.x, plan.y)?;
        chart
            .configure_mesh()
            .x_labels(N_LABELS)
            .y_labels(N_LABELS)
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style(tick_style.clone())
            .axis_desc_style(desc_style)
            .bold_line_style(RGBColor(205, 205, 205))
            .light_line_style(RGBColor(236, 236, 236))
            .draw()?;

        // Everything below is drawn in pixel coordinates on `root`.
        let mut occupied: Vec<BackendCoord> = Vec::new();
        for g in &plan.guides {
            let a = chart.backend_coord(&g.from);
            let b = chart.backend_coord(&g.to);
            root.draw(&DashedPathElement::new(
                vec![a, b],
                5,
                4,
                GUIDE_COLOR.stroke_width(1),
            ))?;
            let mid = ((a.0 + b.0) / 2 + 6, (a.1 + b.1) / 2 + 8);
            let style = text_style(15.0, GUIDE_COLOR).pos(Pos::new(HPos::Left, VPos::Top));
            root.draw(&Text::new(g.label.clone(), mid, style))?;
            sample_polyline(&[a, b], &mut occupied);
            occupied.push(mid);
        }

        for (i, (s, runs)) in self.series.iter().zip(&plan.series).enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            for run in runs {
                let pixels: Vec<BackendCoord> =
                    run.iter().map(|p| chart.backend_coord(p)).collect();
                if pixels.len() >= 2 {
                    draw_line(&root, &pixels, color, s.dashed)?;
                }
                if s.marker || pixels.len() == 1 {
                    for &p in &pixels {
                        draw_marker(&root, i, p, color)?;
                    }
                }
                sample_polyline(&pixels, &mut occupied);
            }
        }

        let entries: Vec<(usize, &Series)> = self
            .series
            .iter()
            .enumerate()
            .filter(|(i, s)| !s.name.is_empty() && !plan.series[*i].is_empty())
            .collect();
        if !entries.is_empty() {
            let (px, py) = chart.plotting_area().get_pixel_range();
            self.draw_legend(&root, &entries, (px, py), &occupied)?;
        }
        root.present()
    }

    /// Draws the legend box into the corner of the plotting area `(px, py)` that covers the
    /// fewest `occupied` pixels.
    fn draw_legend<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        entries: &[(usize, &Series)],
        (px, py): (Range<i32>, Range<i32>),
        occupied: &[BackendCoord],
    ) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        const ROW: i32 = 24;
        const SAMPLE: i32 = 36;
        const PAD: i32 = 10;
        const INSET: i32 = 10;
        let style = text_style(15.0, BLACK).pos(Pos::new(HPos::Left, VPos::Center));
        let mut text_w = 0;
        for (_, s) in entries {
            text_w = text_w.max(root.estimate_text_size(&s.name, &style)?.0 as i32);
        }
        let w = PAD + SAMPLE + 8 + text_w + PAD;
        let h = PAD + ROW * entries.len() as i32;
        let corners = [
            (px.end - INSET - w, py.start + INSET),   // top right
            (px.start + INSET, py.start + INSET),     // top left
            (px.start + INSET, py.end - INSET - h),   // bottom left
            (px.end - INSET - w, py.end - INSET - h), // bottom right
        ];
        let covered = |&(x0, y0): &(i32, i32)| {
            occupied
                .iter()
                .filter(|&&(x, y)| x >= x0 - 4 && x <= x0 + w + 4 && y >= y0 - 4 && y <= y0 + h + 4)
                .count()
        };
        let (x0, y0) = corners
            .iter()
            .copied()
            .min_by_key(covered)
            .unwrap_or(corners[0]);

        root.draw(&Rectangle::new(
            [(x0, y0), (x0 + w, y0 + h)],
            WHITE.mix(0.9).filled(),
        ))?;
        root.draw(&Rectangle::new(
            [(x0, y0), (x0 + w, y0 + h)],
            RGBColor(120, 120, 120).stroke_width(1),
        ))?;
        for (row, &(i, s)) in entries.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let y = y0 + PAD / 2 + ROW * row as i32 + ROW / 2;
            let (a, b) = ((x0 + PAD, y), (x0 + PAD + SAMPLE, y));
            draw_line(root, &[a, b], color, s.dashed)?;
            if s.marker {
                draw_marker(root, i, ((a.0 + b.0) / 2, y), color)?;
            }
            root.draw(&Text::new(s.name.clone(), (b.0 + 8, y), style.clone()))?;
        }
        Ok(())
    }
}

/// Validated chart geometry.
struct Plan {
    x: Axis,
    y: Axis,
    /// Per series, runs of consecutive drawable points (data values).
    series: Vec<Vec<Vec<(f64, f64)>>>,
    guides: Vec<Guide>,
}

/// A visible guide segment (data values of its ends) with its label.
struct Guide {
    from: (f64, f64),
    to: (f64, f64),
    label: String,
}

/// Min/max of axis coordinates.
#[derive(Debug, Clone, Copy)]
struct Extent {
    min: f64,
    max: f64,
}

impl Default for Extent {
    fn default() -> Self {
        Self {
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }
}

impl Extent {
    fn add(&mut self, t: f64) {
        self.min = self.min.min(t);
        self.max = self.max.max(t);
    }

    fn span(&self) -> f64 {
        self.max - self.min
    }
}

/// How the labelled ticks of an axis were chosen (decides their formatting).
#[derive(Debug, Clone, Copy, PartialEq)]
enum TickKind {
    /// Multiples of `step` (linear axis, or a log axis narrower than a few ticks).
    Linear { step: f64 },
    /// Powers of ten, every `every`-th decade.
    Decades { every: i32 },
    /// `m × 10^k` with integer `m` (log axis spanning about a decade or less).
    Mantissa,
}

/// A plot axis: `lo..hi` in axis coordinates (`log10` of the value on a log axis).
#[derive(Debug, Clone, Copy)]
struct Axis {
    scale: Scale,
    lo: f64,
    hi: f64,
}

impl Axis {
    /// The axis range for data spanning `ext` (axis coordinates, non-empty).
    fn fit(scale: Scale, ext: &Extent) -> Self {
        let (mut lo, mut hi) = (ext.min, ext.max);
        let span = hi - lo;
        match scale {
            Scale::Linear => {
                if span <= 1e-12 * lo.abs().max(hi.abs()) {
                    let pad = if lo != 0.0 { 0.1 * lo.abs() } else { 1.0 };
                    lo -= pad;
                    hi += pad;
                } else {
                    lo -= 0.05 * span;
                    hi += 0.05 * span;
                }
            }
            Scale::Log10 => {
                if span < 1e-9 {
                    lo -= 0.5;
                    hi += 0.5;
                } else {
                    let m = (0.05 * span).max(0.02);
                    lo -= m;
                    hi += m;
                    if span >= 1.0 {
                        lo = snap_125(lo, false);
                        hi = snap_125(hi, true);
                    }
                }
            }
        }
        Self { scale, lo, hi }
    }

    /// Values at the ends of the axis.
    fn values(&self) -> (f64, f64) {
        (self.scale.inverse(self.lo), self.scale.inverse(self.hi))
    }

    /// The labelled ticks (at most `max`, at least 2 when the range allows) and their kind.
    fn major(&self, max: usize) -> (Vec<f64>, TickKind) {
        let max = max.max(2);
        if self.scale == Scale::Linear {
            let (ticks, step) = linear_ticks(self.lo, self.hi, max);
            return (ticks, TickKind::Linear { step });
        }
        let k0 = (self.lo - 1e-9).ceil() as i32;
        let k1 = (self.hi + 1e-9).floor() as i32;
        let decades = k1 - k0 + 1;
        if decades >= 3 {
            let every = (decades as usize).div_ceil(max).max(1) as i32;
            let ticks = (k0..=k1)
                .filter(|k| k.rem_euclid(every) == 0)
                .map(|k| 10f64.powi(k))
                .collect();
            return (ticks, TickKind::Decades { every });
        }
        // 1-2-5 if that gives three ticks, else 1..9, else 1-2-5 with two ticks.
        for (mantissas, fewest) in [
            (&[1, 2, 5][..], 3),
            (&[1, 2, 3, 4, 5, 6, 7, 8, 9][..], 2),
            (&[1, 2, 5][..], 2),
        ] {
            let ticks = self.mantissa_ticks(mantissas);
            if ticks.len() >= fewest && ticks.len() <= max {
                return (ticks, TickKind::Mantissa);
            }
        }
        if decades == 2 {
            return (
                vec![10f64.powi(k0), 10f64.powi(k1)],
                TickKind::Decades { every: 1 },
            );
        }
        let (a, b) = self.values();
        let (ticks, step) = linear_ticks(a, b, max);
        (ticks, TickKind::Linear { step })
    }

    /// Ticks for the light grid lines (at most `max`), given `bold` labelled ticks.
    fn minor(&self, bold: usize, max: usize) -> Vec<f64> {
        let (major, kind) = self.major(bold);
        let finer = match kind {
            TickKind::Linear { step } => {
                let mantissa = step / 10f64.powf(step.log10().floor());
                let sub = if (mantissa - 2.0).abs() < 1e-6 {
                    4.0
                } else {
                    5.0
                };
                let (a, b) = match self.scale {
                    Scale::Linear => (self.lo, self.hi),
                    Scale::Log10 => self.values(),
                };
                multiples(a, b, step / sub)
            }
            TickKind::Decades { every: 1 } | TickKind::Mantissa => {
                self.mantissa_ticks(&[1, 2, 3, 4, 5, 6, 7, 8, 9])
            }
            TickKind::Decades { .. } => {
                let k0 = (self.lo - 1e-9).ceil() as i32;
                let k1 = (self.hi + 1e-9).floor() as i32;
                (k0..=k1).map(|k| 10f64.powi(k)).collect()
            }
        };
        if finer.len() <= max { finer } else { major }
    }

    /// All `m × 10^k` inside the axis range, `m` from `mantissas`.
    fn mantissa_ticks(&self, mantissas: &[i32]) -> Vec<f64> {
        let mut ticks = Vec::new();
        for k in (self.lo.floor() as i32)..=(self.hi.ceil() as i32) {
            for &m in mantissas {
                let t = f64::from(m).log10() + f64::from(k);
                if t >= self.lo - 1e-9 && t <= self.hi + 1e-9 {
                    ticks.push(f64::from(m) * 10f64.powi(k));
                }
            }
        }
        ticks
    }

    /// The tick label of `v` (one of the labelled ticks).
    fn label(&self, v: f64) -> String {
        let (ticks, kind) = self.major(N_LABELS);
        let largest = ticks.iter().fold(0.0f64, |a, t| a.max(t.abs()));
        match kind {
            TickKind::Linear { step } => format_linear(v, step, largest),
            TickKind::Decades { .. } | TickKind::Mantissa => {
                let smallest = ticks.iter().fold(f64::INFINITY, |a, t| a.min(t.abs()));
                let scientific = smallest < 0.01 * (1.0 - 1e-9) || largest > 1e4 * (1.0 + 1e-9);
                format_power(v, scientific)
            }
        }
    }
}

impl Ranged for Axis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let t = match self.scale {
            Scale::Linear => *value,
            Scale::Log10 => value.log10(),
        };
        let f = (t - self.lo) / (self.hi - self.lo);
        let f = if f.is_nan() {
            0.0
        } else {
            f.clamp(-10.0, 11.0)
        };
        limit.0 + (f * f64::from(limit.1 - limit.0)).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        match hint.weight() {
            KeyPointWeight::Bold => self.major(hint.max_num_points()).0,
            KeyPointWeight::Any => self.minor(hint.bold_points(), hint.max_num_points()),
        }
    }

    fn range(&self) -> Range<f64> {
        let (a, b) = self.values();
        a..b
    }
}

impl ValueFormatter<f64> for Axis {
    fn format_ext(&self, value: &f64) -> String {
        self.label(*value)
    }
}

/// Least-squares slope of `v` over `u`; `None` without two distinct `u`.
fn fitted_slope(points: &[(f64, f64)]) -> Option<f64> {
    let n = points.len() as f64;
    let (su, sv) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), &(u, v)| (a + u, b + v));
    let (mu, mv) = (su / n, sv / n);
    let (suu, suv) = points.iter().fold((0.0, 0.0), |(a, b), &(u, v)| {
        (a + (u - mu) * (u - mu), b + (u - mu) * (v - mv))
    });
    (suu > 1e-12 * (1.0 + mu * mu))
        .then(|| suv / suu)
        .filter(|q| q.is_finite())
}

/// Multiples of a 1-2-5 step inside `[a, b]`, at most `max` of them, and the step.
fn linear_ticks(a: f64, b: f64, max: usize) -> (Vec<f64>, f64) {
    let span = b - a;
    if !(span > 0.0 && span.is_finite()) {
        return (vec![a], 1.0);
    }
    let base = 10f64.powf((span / max as f64).log10().floor());
    let mut step = base;
    for m in [1.0, 2.0, 5.0, 10.0, 20.0, 50.0] {
        step = m * base;
        if ((b / step).floor() - (a / step).ceil() + 1.0) as usize <= max {
            break;
        }
    }
    (multiples(a, b, step), step)
}

/// `k · step` for all integers `k` with the product inside `[a, b]` (up to rounding).
fn multiples(a: f64, b: f64, step: f64) -> Vec<f64> {
    let tol = 1e-9 * step;
    let k0 = ((a - tol) / step).ceil() as i64;
    let k1 = ((b + tol) / step).floor() as i64;
    (k0..=k1).map(|k| k as f64 * step).collect()
}

/// Snaps a log10 coordinate outwards to the next `{1, 2, 5} × 10^k`.
fn snap_125(t: f64, up: bool) -> f64 {
    let k = t.floor();
    let candidates = [0.0, 2f64.log10(), 5f64.log10(), 1.0].map(|c| k + c);
    if up {
        candidates
            .into_iter()
            .find(|&c| c >= t - 1e-12)
            .unwrap_or(k + 1.0)
    } else {
        candidates
            .into_iter()
            .rev()
            .find(|&c| c <= t + 1e-12)
            .unwrap_or(k)
    }
}

/// Formats a multiple of `step`; scientific notation for very large or small magnitudes.
fn format_linear(v: f64, step: f64, largest: f64) -> String {
    if v.abs() < 1e-9 * step {
        return "0".into();
    }
    let step_exp = (step.log10() + 1e-9).floor() as i32;
    if step >= 1e-3 && largest < 1e6 {
        let decimals = (-step_exp).max(0) as usize;
        return format!("{v:.decimals$}");
    }
    let exp = (v.abs().log10() + 1e-9).floor() as i32;
    let decimals = (exp - step_exp).max(0) as usize;
    format_scientific(v, exp, decimals)
}

/// Formats a tick on a log axis: `m×10ᵏ` (or `10ᵏ`) when `scientific`, else a decimal.
fn format_power(v: f64, scientific: bool) -> String {
    let mut k = (v.log10() + 1e-9).floor() as i32;
    let mut m = v / 10f64.powi(k);
    if (m - m.round()).abs() > 1e-6 * m {
        // Not an integer mantissa (fallback ticks): three significant digits.
        return if scientific {
            format_scientific(v, k, 2)
        } else {
            let decimals = (2 - k).max(0) as usize;
            format!("{v:.decimals$}")
        };
    }
    m = m.round();
    if m >= 10.0 {
        m = 1.0;
        k += 1;
    }
    if !scientific {
        let decimals = (-k).max(0) as usize;
        format!("{:.decimals$}", m * 10f64.powi(k))
    } else if m == 1.0 {
        format!("10{}", superscript(k))
    } else {
        format!("{m}×10{}", superscript(k))
    }
}

/// `m×10ᵏ` with `decimals` digits in the mantissa, for `v` of decimal exponent `exp`.
fn format_scientific(v: f64, exp: i32, decimals: usize) -> String {
    let mut exp = exp;
    let mut m = format!("{:.decimals$}", v / 10f64.powi(exp));
    if m.trim_start_matches('-').starts_with("10") {
        exp += 1;
        m = format!("{:.decimals$}", v / 10f64.powi(exp));
    }
    format!("{m}×10{}", superscript(exp))
}

/// An integer in Unicode superscript digits.
fn superscript(k: i32) -> String {
    k.to_string()
        .chars()
        .map(|c| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            '4' => '⁴',
            '5' => '⁵',
            '6' => '⁶',
            '7' => '⁷',
            '8' => '⁸',
            _ => '⁹',
        })
        .collect()
}

/// Clips the segment `a`–`b` to the box `xr × yr` (Liang–Barsky).
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    xr: (f64, f64),
    yr: (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - xr.0),
        (dx, xr.1 - a.0),
        (-dy, a.1 - yr.0),
        (dy, yr.1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

/// Appends points every few pixels along a pixel polyline (for legend placement).
fn sample_polyline(pixels: &[BackendCoord], out: &mut Vec<BackendCoord>) {
    out.extend(pixels.first());
    for w in pixels.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = f64::from((b.0 - a.0).abs().max((b.1 - a.1).abs()));
        let n = (len / 4.0).ceil().clamp(1.0, 1000.0) as i32;
        for j in 1..=n {
            let s = f64::from(j) / f64::from(n);
            out.push((
                a.0 + (s * f64::from(b.0 - a.0)).round() as i32,
                a.1 + (s * f64::from(b.1 - a.1)).round() as i32,
            ));
        }
    }
}

/// A 2-px polyline in pixel coordinates, solid or dashed.
fn draw_line<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    pixels: &[BackendCoord],
    color: RGBColor,
    dashed: bool,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = color.stroke_width(2);
    if dashed {
        root.draw(&DashedPathElement::new(pixels.to_vec(), 9, 6, style))
    } else {
        root.draw(&PathElement::new(pixels.to_vec(), style))
    }
}

/// The marker of series `index` (shape cycles circle, square, triangle, diamond).
fn draw_marker<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    index: usize,
    (x, y): BackendCoord,
    color: RGBColor,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = color.filled();
    match index % 4 {
        0 => root.draw(&Circle::new((x, y), 4, style)),
        1 => root.draw(&Rectangle::new([(x - 4, y - 4), (x + 4, y + 4)], style)),
        2 => root.draw(&Polygon::new(
            vec![(x, y - 6), (x - 5, y + 4), (x + 5, y + 4)],
            style,
        )),
        _ => root.draw(&Polygon::new(
            vec![(x, y - 6), (x + 5, y), (x, y + 6), (x - 5, y)],
            style,
        )),
    }
}

fn text_style(size: f64, color: RGBColor) -> TextStyle<'static> {
    let mut style = TextStyle::from((FONT_FAMILY, size).into_font());
    style.color = color.to_backend_color();
    style
}

fn io_error(path: &Path, msg: impl ToString) -> Error {
    Error::Io {
        path: path.display().to_string(),
        msg: msg.to_string(),
    }
}

fn with_suffix(stem: &Path, suffix: &str) -> PathBuf {
    let mut s = OsString::from(stem.as_os_str());
    s.push(suffix);
    PathBuf::from(s)
}

/// Loads and registers the PNG font once per process; the path it came from, or why none.
fn ensure_font() -> std::result::Result<&'static Path, &'static str> {
    static FONT: OnceLock<std::result::Result<PathBuf, String>> = OnceLock::new();
    match FONT.get_or_init(load_font) {
        Ok(path) => Ok(path),
        Err(msg) => Err(msg),
    }
}

/// `$RKDMS_FONT` (if set) and then [`FONT_PATHS`]: registers the first file that reads and
/// parses as a font under [`FONT_FAMILY`]. Its bytes are leaked (once per process), as
/// plotters keeps a `'static` reference.
fn load_font() -> std::result::Result<PathBuf, String> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(p) = std::env::var_os("RKDMS_FONT").filter(|p| !p.is_empty()) {
        candidates.push(p.into());
    }
    candidates.extend(FONT_PATHS.iter().map(PathBuf::from));
    let mut rejected = Vec::new();
    for path in candidates {
        if !path.exists() {
            continue;
        }
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) => {
                rejected.push(format!("{}: {e}", path.display()));
                continue;
            }
        };
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        match plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, bytes) {
            Ok(()) => return Ok(path),
            Err(_) => rejected.push(format!("{}: not a TrueType font", path.display())),
        }
    }
    let mut msg = String::from(
        "no TrueType font found; install the Debian package fonts-dejavu-core or set RKDMS_FONT",
    );
    if !rejected.is_empty() {
        msg.push_str(&format!(" (rejected: {})", rejected.join("; ")));
    }
    Err(msg)
}

/// The SVG backend with text metrics that work without a font: plotters asks the font for
/// the size of every label (to lay out axes and captions), which fails when no font is
/// registered. Then the size is estimated from the character count; the SVG itself only
/// names the font family, so the viewer renders the text.
struct SvgBackend<'a>(SVGBackend<'a>);

impl DrawingBackend for SvgBackend<'_> {
    type ErrorType = <SVGBackend<'static> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }

    fn ensure_prepared(&mut self) -> std::result::Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.ensure_prepared()
    }

    fn present(&mut self) -> std::result::Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> std::result::Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_pixel(point, color)
    }

    fn draw_line<S: plotters_backend::BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> std::result::Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_line(from, to, style)
    }

    fn draw_rect<S: plotters_backend::BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> std::result::Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> std::result::Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_path(path, style)
    }

    fn draw_circle<S: plotters_backend::BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> std::result::Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> std::result::Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.fill_polygon(vert, style)
    }

    fn draw_text<S: plotters_backend::BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> std::result::Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_text(text, style, pos)
    }

    fn estimate_text_size<S: plotters_backend::BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> std::result::Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        match style.layout_box(text) {
            Ok(((x0, y0), (x1, y1))) => Ok(((x1 - x0) as u32, (y1 - y0) as u32)),
            // About the metrics of DejaVu Sans (0.6 em per character, as plotters' height).
            Err(_) => Ok((
                (0.6 * style.size() * text.chars().count() as f64).ceil() as u32,
                (style.size() / 1.24).ceil() as u32,
            )),
        }
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> std::result::Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.blit_bitmap(pos, size, src)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn out(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("rkdms_plot_{}_{name}", std::process::id()))
    }

    fn log_log_chart() -> Chart {
        let h: Vec<f64> = (0..6).map(|k| 0.4 / 2f64.powi(k)).collect();
        let mut chart = Chart::new(
            "Convergence test",
            "mesh size h",
            "relative error",
            Scale::Log10,
            Scale::Log10,
        );
        chart.series.push(Series::new(
            "DMS, L2",
            h.iter().map(|&h| (h, 2.0 * h * h)).collect(),
        ));
        chart.series.push(Series {
            name: "RKDMS, L2".into(),
            points: h.iter().map(|&h| (h, 0.3 * h.powi(3))).collect(),
            marker: true,
            dashed: true,
        });
        let mut third = Series::new("Bézier, H1", h.iter().map(|&h| (h, 0.8 * h)).collect());
        third.marker = false;
        third.points.push((f64::NAN, 1.0)); // skipped
        third.points.push((0.01, -1.0)); // non-positive on a log axis: skipped
        chart.series.push(third);
        chart.reference_slopes.push((2.0, "O(h^2)".into()));
        chart.reference_slopes.push((3.0, "O(h^3)".into()));
        chart
    }

    #[test]
    fn writes_log_log_svg() {
        let path = out("loglog.svg");
        log_log_chart().write_svg(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert!(text.starts_with("<svg"), "{}", &text[..text.len().min(80)]);
        assert!(
            text.len() > 5_000,
            "SVG suspiciously small: {} bytes",
            text.len()
        );
        for needle in [
            "Convergence test",
            "RKDMS, L2",
            "O(h^2)",
            "10⁻³",
            "mesh size h",
        ] {
            assert!(text.contains(needle), "SVG lacks {needle:?}");
        }
    }

    #[test]
    fn writes_log_log_png() {
        let path = out("loglog.png");
        log_log_chart().write_png(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"));
        assert!(
            bytes.len() > 10_000,
            "PNG suspiciously small: {} bytes",
            bytes.len()
        );
    }

    #[test]
    fn write_gives_both_files() {
        let stem = out("both.p2");
        log_log_chart().write(&stem).unwrap();
        for suffix in [".svg", ".png"] {
            let p = with_suffix(&stem, suffix);
            assert!(std::fs::metadata(&p).unwrap().len() > 1000);
            std::fs::remove_file(&p).ok();
        }
    }

    #[test]
    fn linear_chart_works() {
        let mut chart = Chart::new(
            "Tip displacement",
            "t [s]",
            "w [m]",
            Scale::Linear,
            Scale::Linear,
        );
        let pts: Vec<(f64, f64)> = (0..200)
            .map(|i| {
                let t = f64::from(i) * 0.01;
                (t, -0.02 * (3.0 * t).sin())
            })
            .collect();
        chart.series.push(Series {
            name: "w(t)".into(),
            points: pts,
            marker: false,
            dashed: false,
        });
        let path = out("linear.svg");
        chart.write_svg(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert!(text.starts_with("<svg") && text.contains("w(t)"));
        let path = out("linear.png");
        chart.write_png(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert!(bytes.starts_with(b"\x89PNG"));
    }

    #[test]
    fn nan_only_chart_is_an_error_naming_the_title() {
        let mut chart = Chart::new("All NaN", "x", "y", Scale::Linear, Scale::Log10);
        chart.series.push(Series::new(
            "bad",
            vec![(f64::NAN, 1.0), (1.0, f64::NAN), (2.0, -1.0)],
        ));
        for path in [out("nan.svg"), out("nan.png")] {
            let err = if path.extension().unwrap() == "svg" {
                chart.write_svg(&path)
            } else {
                chart.write_png(&path)
            }
            .unwrap_err();
            assert!(err.to_string().contains("All NaN"), "{err}");
            assert!(!path.exists(), "no file for an undrawable chart");
        }
        assert!(Chart::default().write_svg(&out("empty.svg")).is_err());
    }

    #[test]
    fn unwritable_path_is_io_error() {
        let chart = log_log_chart();
        let path = Path::new("/nonexistent-dir-rkdms/x.svg");
        match chart.write_svg(path) {
            Err(Error::Io { path: p, .. }) => assert!(p.contains("nonexistent-dir-rkdms")),
            other => panic!("expected Io error, got {other:?}"),
        }
        match chart.write_png(Path::new("x.jpg")) {
            Err(Error::Io { msg, .. }) => assert!(msg.contains(".png")),
            other => panic!("expected Io error, got {other:?}"),
        }
    }

    #[test]
    fn svg_text_metrics_work_without_font() {
        let mut svg = String::new();
        let backend = SvgBackend(SVGBackend::with_string(&mut svg, (10, 10)));
        let style = TextStyle::from(("rkdms-unregistered-family", 15.0).into_font());
        let (w, h) = backend.estimate_text_size("abcd", &style).unwrap();
        assert!(w > 20 && h > 5, "{w}x{h}");
    }

    #[test]
    fn log_ticks_and_labels() {
        let axis = Axis::fit(
            Scale::Log10,
            &Extent {
                min: -4.3,
                max: -0.4,
            },
        );
        assert!(axis.lo <= -4.3 && axis.hi >= -0.4);
        let (ticks, kind) = axis.major(N_LABELS);
        assert_eq!(kind, TickKind::Decades { every: 1 });
        assert!(ticks.len() >= 4 && ticks.len() <= N_LABELS);
        assert_eq!(axis.label(1e-3), "10⁻³");
        // Many decades: every other decade.
        let wide = Axis::fit(
            Scale::Log10,
            &Extent {
                min: -15.0,
                max: 0.0,
            },
        );
        let (ticks, kind) = wide.major(N_LABELS);
        assert!(matches!(kind, TickKind::Decades { every } if every >= 2));
        assert!(ticks.len() <= N_LABELS);
        // Less than a decade: 1-2-5 ticks, plain decimals.
        let narrow = Axis::fit(Scale::Log10, &Extent { min: 0.1, max: 0.9 });
        let (ticks, kind) = narrow.major(N_LABELS);
        assert_eq!(kind, TickKind::Mantissa);
        assert!(ticks.len() >= 2);
        assert_eq!(narrow.label(2.0), "2");
        assert_eq!(format_power(2e-5, true), "2×10⁻⁵");
        assert_eq!(format_power(0.05, false), "0.05");
        // Linear labels.
        let lin = Axis::fit(Scale::Linear, &Extent { min: 0.0, max: 1.0 });
        let (ticks, kind) = lin.major(N_LABELS);
        assert!(matches!(kind, TickKind::Linear { .. }) && ticks.len() >= 4);
        assert_eq!(lin.label(0.30000000000000004), "0.3");
        assert_eq!(format_linear(3e-7, 1e-7, 1e-6), "3×10⁻⁷");
    }

    #[test]
    fn clipping() {
        let c = clip_segment((-1.0, -1.0), (2.0, 2.0), (0.0, 1.0), (0.0, 1.0)).unwrap();
        assert!((c.0.0).abs() < 1e-12 && (c.1.1 - 1.0).abs() < 1e-12);
        assert!(clip_segment((0.0, 2.0), (1.0, 3.0), (0.0, 1.0), (0.0, 1.0)).is_none());
    }
}
