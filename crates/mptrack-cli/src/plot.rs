//! Figures for the CLI: data-driven panels written as SVG and PNG with `plotters`.
//!
//! A [`Figure`] is a stack of [`Panel`]s (top to bottom); a panel holds line or point
//! [`Series`], filled or outlined [`Polygon`]s (vehicle footprints on a top view) and
//! horizontal lines (lane markings). Axis ranges are automatic with a small margin unless
//! given; non-finite values are skipped (a NaN breaks a line into separate pieces);
//! `equal_aspect` gives both axes the same scale in metres per pixel. Values are drawn in
//! whatever unit the caller uses; say it in the axis labels (`"s [m]"`).
//!
//! # Font
//! PNG text is rasterized by `ab_glyph` from a font registered in process, because the
//! machine may have no system fonts at all. The font is DejaVu Sans from the `dejavu`
//! crate (2.37): it ships the real TrueType files as `&'static [u8]` (`include_bytes!`),
//! which `ab_glyph` parses directly; the crate is MIT/Apache-2.0 and the fonts are under the
//! permissive Bitstream Vera licence (DejaVu changes public domain). DejaVu Sans is also
//! the classic plotting face and covers Greek and math symbols (ψ, δ, σ, ≤) for labels.
//! It is registered once, as the `sans-serif` family that plotters asks for by default.
//! SVG files name `sans-serif` and let the viewer pick its own font.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, anyhow, bail};
use plotters::coord::Shift;
use plotters::element::{DashedPathElement, DottedPathElement};
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

/// How a [`Series`] or a horizontal line is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LineStyle {
    /// A continuous line.
    #[default]
    Solid,
    /// Dashes of [`DASH_PX`] separated by gaps of [`GAP_PX`].
    Dashed,
    /// Dashes of [`DASH_PX`] with a dot in the middle of each [`DASHDOT_GAP_PX`] gap.
    DashDot,
    /// A marker at each point, no line.
    Points,
}

/// One curve of a panel.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend text; empty for no legend entry.
    pub label: String,
    /// Abscissae, in the unit of the panel's x axis.
    pub x: Vec<f64>,
    /// Ordinates, same length as `x`, in the unit of the panel's y axis.
    pub y: Vec<f64>,
    /// Line or marker style.
    pub style: LineStyle,
    /// Index into the colour palette (taken modulo its length); `None` uses the series'
    /// position in the panel.
    pub color: Option<usize>,
}

impl Series {
    /// A solid line with the automatic colour.
    pub fn new(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            style: LineStyle::Solid,
            color: None,
        }
    }

    /// The same series with another style.
    pub fn with_style(mut self, style: LineStyle) -> Self {
        self.style = style;
        self
    }

    /// The same series with palette colour `index`.
    pub fn with_color(mut self, index: usize) -> Self {
        self.color = Some(index);
        self
    }
}

/// A closed polygon in data coordinates, for example a vehicle footprint.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Polygon {
    /// Corners `(x, y)` in order; the polygon is closed automatically.
    pub points: Vec<(f64, f64)>,
    /// Palette index (modulo its length); `None` is dark grey.
    pub color: Option<usize>,
    /// Filled (translucent, with an outline) or outline only.
    pub filled: bool,
    /// Legend text; `None` for no legend entry.
    pub label: Option<String>,
}

impl Polygon {
    /// The rectangle of `length` along heading `heading` (rad, from the +x axis towards
    /// +y) and `width` across it, centred at `(cx, cy)`. With `equal_aspect` it is drawn
    /// undistorted. Lengths in the unit of the axes (m on a top view). (The report draws
    /// its top views itself; this stays for the tests of the polygon drawing.)
    #[cfg(test)]
    pub fn oriented_rect(center: (f64, f64), length: f64, width: f64, heading: f64) -> Self {
        let (s, c) = heading.sin_cos();
        let (hl, hw) = (0.5 * length, 0.5 * width);
        let corner = |a: f64, b: f64| (center.0 + a * c - b * s, center.1 + a * s + b * c);
        Self {
            points: vec![
                corner(hl, hw),
                corner(-hl, hw),
                corner(-hl, -hw),
                corner(hl, -hw),
            ],
            color: None,
            filled: true,
            label: None,
        }
    }
}

/// Where a panel's legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[allow(dead_code)] // the full set of corners; the CLI's figures use two of them so far
pub enum LegendPosition {
    /// Inside the plot, top right.
    #[default]
    UpperRight,
    /// Inside the plot, top left.
    UpperLeft,
    /// Inside the plot, bottom right.
    LowerRight,
    /// Inside the plot, bottom left.
    LowerLeft,
}

/// One chart of a figure.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// Title above the chart.
    pub title: String,
    /// x-axis description, with its unit (`"t [s]"`).
    pub x_label: String,
    /// y-axis description, with its unit.
    pub y_label: String,
    /// Curves, drawn in order.
    pub series: Vec<Series>,
    /// Polygons, drawn below the curves.
    pub polygons: Vec<Polygon>,
    /// Horizontal lines `y = value` across the whole x range (lane markings), drawn first.
    pub hlines: Vec<(f64, LineStyle)>,
    /// Same scale on both axes (units per pixel): one range is widened to match.
    pub equal_aspect: bool,
    /// Fixed x range `(min, max)`; `None` fits the data with a margin.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range `(min, max)`; `None` fits the data with a margin.
    pub y_range: Option<(f64, f64)>,
    /// Legend placement (drawn only when something has a label).
    pub legend: LegendPosition,
    /// Widen the automatic y range on the legend's side (top for the upper corners) by the
    /// legend's height, so that the legend sits above (or below) every curve instead of on
    /// them (inputs.png: the legend covered the acceleration traces).
    pub legend_room: bool,
}

impl Panel {
    /// An empty panel with a title and axis labels.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Self::default()
        }
    }
}

/// Panels stacked vertically, sharing the figure's pixel size evenly.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Panels, top to bottom.
    pub panels: Vec<Panel>,
    /// Width of the whole figure, px.
    pub width: u32,
    /// Height of the whole figure, px.
    pub height: u32,
}

impl Figure {
    /// A figure [`DEFAULT_WIDTH_PX`] wide and [`DEFAULT_PANEL_HEIGHT_PX`] per panel.
    pub fn new(panels: Vec<Panel>) -> Self {
        let rows = u32::try_from(panels.len().max(1)).unwrap_or(u32::MAX);
        Self {
            panels,
            width: DEFAULT_WIDTH_PX,
            height: DEFAULT_PANEL_HEIGHT_PX.saturating_mul(rows),
        }
    }
}

/// Default figure width, px.
pub const DEFAULT_WIDTH_PX: u32 = 1000;
/// Default height of one panel, px.
pub const DEFAULT_PANEL_HEIGHT_PX: u32 = 360;
/// Dash length of [`LineStyle::Dashed`] and [`LineStyle::DashDot`], px.
pub const DASH_PX: u32 = 12;
/// Gap between dashes of [`LineStyle::Dashed`], px.
pub const GAP_PX: u32 = 8;
/// Gap between dashes of [`LineStyle::DashDot`] (room for the dot), px.
pub const DASHDOT_GAP_PX: u32 = 14;
/// Fraction of the data span added on each side of an automatic range.
pub const RANGE_MARGIN: f64 = 0.05;

const FONT_FAMILY: &str = "sans-serif";
const TITLE_PX: u32 = 22;
const AXIS_DESC_PX: u32 = 18;
const TICK_PX: u32 = 15;
const LEGEND_PX: u32 = 15;
const LINE_WIDTH_PX: u32 = 2;
const MARKER_RADIUS_PX: u32 = 3;
const MARGIN_PX: u32 = 12;
const X_LABEL_AREA_PX: u32 = 48;
const Y_LABEL_AREA_PX: u32 = 76;

/// A qualitative palette that stays distinguishable on white (the "tab10" colours).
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
const DARK_GREY: RGBColor = RGBColor(70, 70, 70);
const GRID_GREY: RGBColor = RGBColor(225, 225, 225);

fn palette(index: usize) -> RGBColor {
    PALETTE[index % PALETTE.len()]
}

/// Registers DejaVu Sans (normal and bold) as `sans-serif`, once per process.
fn ensure_font() -> anyhow::Result<()> {
    // OnceLock rather than Once so that a failed registration is reported as an error
    // to every caller instead of panicking inside the initializer.
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            register_font(FONT_FAMILY, FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "DejaVu Sans regular is not a valid font".to_string())?;
            register_font(FONT_FAMILY, FontStyle::Bold, dejavu::sans::bold())
                .map_err(|_| "DejaVu Sans bold is not a valid font".to_string())
        })
        .clone()
        .map_err(|e| anyhow!(e))
}

/// Writes `fig` as `<path_without_ext>.svg` and `<path_without_ext>.png`.
///
/// The extension is appended, so `out/run.v2` gives `out/run.v2.svg`. The parent
/// directory must exist.
pub fn write_figure(fig: &Figure, path_without_ext: &Path) -> anyhow::Result<()> {
    let with_ext = |ext: &str| {
        let mut s = path_without_ext.as_os_str().to_owned();
        s.push(".");
        s.push(ext);
        PathBuf::from(s)
    };
    let svg_path = with_ext("svg");
    let svg = figure_svg_string(fig)?;
    std::fs::write(&svg_path, svg).with_context(|| format!("writing {}", svg_path.display()))?;

    let png_path = with_ext("png");
    let root = BitMapBackend::new(&png_path, (fig.width, fig.height)).into_drawing_area();
    draw_figure(fig, &root)?;
    root.present()
        .with_context(|| format!("writing {}", png_path.display()))?;
    Ok(())
}

/// The figure as an SVG document, for embedding into an HTML report.
pub fn figure_svg_string(fig: &Figure) -> anyhow::Result<String> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (fig.width, fig.height)).into_drawing_area();
        draw_figure(fig, &root)?;
        root.present().context("rendering SVG")?;
    }
    Ok(buf)
}

/// Checks the figure's data (misuse is an error, not a silent truncation).
fn validate(fig: &Figure) -> anyhow::Result<()> {
    if fig.width == 0 || fig.height == 0 {
        bail!("figure size {}x{} px is empty", fig.width, fig.height);
    }
    for (p, panel) in fig.panels.iter().enumerate() {
        for (k, s) in panel.series.iter().enumerate() {
            if s.x.len() != s.y.len() {
                bail!(
                    "panel {p} ({:?}), series {k} ({:?}): x has {} values, y has {}",
                    panel.title,
                    s.label,
                    s.x.len(),
                    s.y.len()
                );
            }
        }
        for (name, r) in [("x_range", panel.x_range), ("y_range", panel.y_range)] {
            if let Some((lo, hi)) = r
                && !(lo.is_finite() && hi.is_finite() && lo < hi)
            {
                bail!(
                    "panel {p} ({:?}): {name} ({lo}, {hi}) is not an increasing finite range",
                    panel.title
                );
            }
        }
    }
    Ok(())
}

fn draw_figure<DB: DrawingBackend>(
    fig: &Figure,
    root: &DrawingArea<DB, Shift>,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    validate(fig)?;
    ensure_font()?;
    root.fill(&WHITE)?;
    if fig.panels.is_empty() {
        return Ok(());
    }
    for (panel, area) in fig
        .panels
        .iter()
        .zip(root.split_evenly((fig.panels.len(), 1)))
    {
        draw_panel(panel, &area)?;
    }
    Ok(())
}

/// Min and max of the finite values, if any.
fn finite_extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// The data extent widened by [`RANGE_MARGIN`]; a single value gets a unit-scale span.
fn padded(extent: Option<(f64, f64)>) -> (f64, f64) {
    match extent {
        None => (0.0, 1.0),
        Some((lo, hi)) => {
            let span = hi - lo;
            if span > 0.0 {
                (lo - RANGE_MARGIN * span, hi + RANGE_MARGIN * span)
            } else {
                let half = 0.5 * lo.abs().max(1.0);
                (lo - half, hi + half)
            }
        }
    }
}

/// Widens one range so that both axes have the same units per pixel.
fn equalize(x: (f64, f64), y: (f64, f64), px: (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (f64::from(px.0.max(1)), f64::from(px.1.max(1)));
    let ux = (x.1 - x.0) / w;
    let uy = (y.1 - y.0) / h;
    let u = ux.max(uy);
    let widen = |r: (f64, f64), pixels: f64| {
        let c = 0.5 * (r.0 + r.1);
        (c - 0.5 * u * pixels, c + 0.5 * u * pixels)
    };
    (widen(x, w), widen(y, h))
}

/// A tick label for `v` on an axis spanning `span`: enough decimals for ticks a thousandth
/// of the span apart, trailing zeros trimmed, and no `-0`.
fn tick_label(v: f64, span: f64) -> String {
    let magnitude = if span > 0.0 {
        span.log10().floor()
    } else {
        0.0
    };
    // `magnitude` is a small integer for any finite span; the clamp keeps the cast exact.
    let decimals = (3.0 - magnitude).clamp(0.0, 12.0) as usize;
    let mut text = format!("{v:.decimals$}");
    if text.contains('.') {
        let trimmed = text.trim_end_matches('0').trim_end_matches('.').len();
        text.truncate(trimmed);
    }
    if text == "-0" {
        text = "0".to_string();
    }
    text
}

/// Maximal runs of consecutive points with finite coordinates.
fn finite_runs(x: &[f64], y: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for (&a, &b) in x.iter().zip(y) {
        if a.is_finite() && b.is_finite() {
            cur.push((a, b));
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

fn draw_panel<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, Shift>,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let area = if panel.title.is_empty() {
        area.clone()
    } else {
        area.titled(&panel.title, (FONT_FAMILY, TITLE_PX, FontStyle::Bold))?
    };

    let xs = panel.series.iter().flat_map(|s| s.x.iter().copied()).chain(
        panel
            .polygons
            .iter()
            .flat_map(|p| p.points.iter().map(|q| q.0)),
    );
    let ys = panel
        .series
        .iter()
        .flat_map(|s| s.y.iter().copied())
        .chain(
            panel
                .polygons
                .iter()
                .flat_map(|p| p.points.iter().map(|q| q.1)),
        )
        .chain(panel.hlines.iter().map(|h| h.0));
    let mut x_range = panel.x_range.unwrap_or_else(|| padded(finite_extent(xs)));
    let mut y_range = panel.y_range.unwrap_or_else(|| padded(finite_extent(ys)));

    let builder = || {
        let mut b = ChartBuilder::on(&area);
        b.margin(MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX);
        b
    };
    let labels = panel.series.iter().filter(|s| !s.label.is_empty()).count();
    if panel.legend_room && panel.y_range.is_none() && !panel.equal_aspect && labels > 0 {
        let probe = builder().build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)?;
        let h = f64::from(probe.plotting_area().dim_in_pixel().1.max(1));
        // The legend: one row of LEGEND_PX type per label with its spacing, and its frame.
        let legend_px = labels as f64 * f64::from(LEGEND_PX) * 1.6 + 16.0;
        // The data keeps the rest of the height (at least a third of it).
        let keep = (1.0 - legend_px / h).max(1.0 / 3.0);
        let span = y_range.1 - y_range.0;
        let extra = span / keep - span;
        y_range = match panel.legend {
            LegendPosition::UpperRight | LegendPosition::UpperLeft => {
                (y_range.0, y_range.1 + extra)
            }
            LegendPosition::LowerRight | LegendPosition::LowerLeft => {
                (y_range.0 - extra, y_range.1)
            }
        };
    }
    if panel.equal_aspect {
        // Build once to learn the plotting area's size in pixels (building draws nothing).
        let probe = builder().build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)?;
        (x_range, y_range) = equalize(x_range, y_range, probe.plotting_area().dim_in_pixel());
    }
    let mut chart = builder().build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)?;
    let x_fmt = |v: &f64| tick_label(*v, x_range.1 - x_range.0);
    let y_fmt = |v: &f64| tick_label(*v, y_range.1 - y_range.0);
    chart
        .configure_mesh()
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style((FONT_FAMILY, TICK_PX))
        .axis_desc_style((FONT_FAMILY, AXIS_DESC_PX))
        .bold_line_style(GRID_GREY)
        .light_line_style(WHITE)
        .draw()?;

    let mut labelled = false;
    for &(y, style) in &panel.hlines {
        if y.is_finite() {
            let line = vec![(x_range.0, y), (x_range.1, y)];
            draw_line(&mut chart, line, style, DARK_GREY, 1, None)?;
        }
    }

    for poly in &panel.polygons {
        let pts: Vec<(f64, f64)> = poly
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        if pts.len() < 2 {
            continue;
        }
        let color = poly.color.map_or(DARK_GREY, palette);
        let mut closed = pts.clone();
        closed.push(pts[0]);
        if poly.filled {
            chart.draw_series(std::iter::once(plotters::element::Polygon::new(
                pts,
                color.mix(0.35).filled(),
            )))?;
        }
        let outline = color.stroke_width(LINE_WIDTH_PX);
        let anno = chart.draw_series(std::iter::once(PathElement::new(closed, outline)))?;
        if let Some(label) = poly.label.as_deref().filter(|l| !l.is_empty()) {
            labelled = true;
            let fill = if poly.filled {
                color.mix(0.35).filled()
            } else {
                WHITE.filled()
            };
            anno.label(label).legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + Rectangle::new([(0, -6), (20, 6)], fill)
                    + Rectangle::new([(0, -6), (20, 6)], outline)
            });
        }
    }

    for (k, s) in panel.series.iter().enumerate() {
        let color = palette(s.color.unwrap_or(k));
        let label = (!s.label.is_empty()).then_some(s.label.as_str());
        labelled |= label.is_some();
        let runs = finite_runs(&s.x, &s.y);
        if runs.is_empty() {
            // Still show it in the legend, so a missing curve is visible as such.
            if let Some(label) = label {
                draw_line(
                    &mut chart,
                    Vec::new(),
                    s.style,
                    color,
                    LINE_WIDTH_PX,
                    Some(label),
                )?;
            }
            continue;
        }
        for (r, run) in runs.into_iter().enumerate() {
            let label = if r == 0 { label } else { None };
            draw_line(&mut chart, run, s.style, color, LINE_WIDTH_PX, label)?;
        }
    }

    if labelled {
        let pos = match panel.legend {
            LegendPosition::UpperRight => SeriesLabelPosition::UpperRight,
            LegendPosition::UpperLeft => SeriesLabelPosition::UpperLeft,
            LegendPosition::LowerRight => SeriesLabelPosition::LowerRight,
            LegendPosition::LowerLeft => SeriesLabelPosition::LowerLeft,
        };
        chart
            .configure_series_labels()
            .position(pos)
            .background_style(WHITE.mix(0.85))
            .border_style(DARK_GREY)
            .label_font((FONT_FAMILY, LEGEND_PX))
            .draw()?;
    }
    Ok(())
}

type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draws one polyline (or its markers) and, with a label, its legend entry.
fn draw_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    pts: Vec<(f64, f64)>,
    style: LineStyle,
    color: RGBColor,
    width: u32,
    label: Option<&str>,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let stroke = color.stroke_width(width);
    let dot_radius = width;
    // A dot in the middle of each gap: shifted by one dash and half a gap, one per period.
    let dot_shift = DASH_PX + DASHDOT_GAP_PX / 2;
    let period = DASH_PX + DASHDOT_GAP_PX;
    let anno = match style {
        LineStyle::Solid => chart.draw_series(std::iter::once(PathElement::new(pts, stroke)))?,
        LineStyle::Dashed => chart.draw_series(std::iter::once(DashedPathElement::new(
            pts, DASH_PX, GAP_PX, stroke,
        )))?,
        LineStyle::DashDot => {
            chart.draw_series(std::iter::once(DottedPathElement::new(
                pts.clone(),
                dot_shift,
                period,
                move |c| Circle::new(c, dot_radius, color.filled()),
            )))?;
            chart.draw_series(std::iter::once(DashedPathElement::new(
                pts,
                DASH_PX,
                DASHDOT_GAP_PX,
                stroke,
            )))?
        }
        LineStyle::Points => chart.draw_series(
            pts.into_iter()
                .map(|p| Circle::new(p, MARKER_RADIUS_PX, color.filled())),
        )?,
    };
    if let Some(label) = label {
        let anno = anno.label(label);
        match style {
            LineStyle::Solid => {
                anno.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], stroke));
            }
            LineStyle::Dashed => {
                anno.legend(move |(x, y)| {
                    DashedPathElement::new(vec![(x, y), (x + 24, y)], 7, 4, stroke)
                });
            }
            LineStyle::DashDot => {
                anno.legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (8, 0)], stroke)
                        + Circle::new((12, 0), dot_radius, color.filled())
                        + PathElement::new(vec![(16, 0), (24, 0)], stroke)
                });
            }
            LineStyle::Points => {
                anno.legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + Circle::new((12, 0), MARKER_RADIUS_PX, color.filled())
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The eight bytes every PNG file starts with (PNG specification, section 5.2).
    const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];

    /// Relative agreement of the two axes' units per pixel after `equalize`: the ranges
    /// are computed in f64 from the same pixel counts, so only rounding remains.
    const ASPECT_REL_TOL: f64 = 1e-12;

    /// Absolute tolerance for coordinates of order 1-10 computed with a few f64
    /// operations (sin/cos, one multiply-add): rounding only, about 1e3 ulps.
    const ROUNDING_TOL: f64 = 1e-12;

    fn sample_figure() -> Figure {
        let t: Vec<f64> = (0..=100).map(|i| f64::from(i) * 0.1).collect();
        let mut e: Vec<f64> = t.iter().map(|t| 0.3 * (-0.4 * t).exp() * t.cos()).collect();
        e[50] = f64::NAN; // a gap in the line
        let bound = vec![0.2; t.len()];
        let meas: Vec<f64> = t
            .iter()
            .step_by(10)
            .map(|t| 0.25 * (-0.4 * t).exp())
            .collect();
        let t_meas: Vec<f64> = t.iter().step_by(10).copied().collect();
        let mut errors = Panel::new("Lateral error", "t [s]", "e_y [m]");
        errors.series = vec![
            Series::new("lateral error", t.clone(), e),
            Series::new("bound", t.clone(), bound).with_style(LineStyle::Dashed),
            Series::new("reference", t.clone(), vec![0.0; t.len()]).with_style(LineStyle::DashDot),
            Series::new("measured", t_meas, meas).with_style(LineStyle::Points),
        ];

        let s: Vec<f64> = (0..=60).map(f64::from).collect();
        let y: Vec<f64> = s
            .iter()
            .map(|s| 1.5 * (s / 60.0 * std::f64::consts::PI).sin())
            .collect();
        let mut top = Panel::new("Top view", "s [m]", "y [m]");
        top.equal_aspect = true;
        top.hlines = vec![
            (-1.75, LineStyle::Solid),
            (1.75, LineStyle::Dashed),
            (5.25, LineStyle::Solid),
        ];
        top.series = vec![Series::new("path", s, y).with_color(3)];
        let mut ego = Polygon::oriented_rect((20.0, 1.3), 4.5, 1.8, 0.15);
        ego.label = Some("ego vehicle".into());
        ego.color = Some(0);
        let mut lead = Polygon::oriented_rect((45.0, 3.5), 4.5, 1.8, 0.0);
        lead.filled = false;
        lead.label = Some("lead vehicle".into());
        top.polygons = vec![ego, lead];
        top.legend = LegendPosition::LowerRight;
        Figure::new(vec![errors, top])
    }

    #[test]
    fn writes_svg_and_png() {
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("sample");
        write_figure(&sample_figure(), &base).unwrap();

        let png = std::fs::read(dir.path().join("sample.png")).unwrap();
        assert!(png.starts_with(&PNG_SIGNATURE), "not a PNG");
        let svg = std::fs::read_to_string(dir.path().join("sample.svg")).unwrap();
        assert!(
            svg.starts_with("<svg"),
            "not an SVG: {}",
            &svg[..svg.len().min(80)]
        );
        for text in [
            "Lateral error",
            "Top view",
            "t [s]",
            "e_y [m]",
            "lateral error",
            "measured",
            "ego vehicle",
            "lead vehicle",
        ] {
            assert!(svg.contains(text), "SVG lacks {text:?}");
        }
    }

    #[test]
    fn svg_string_matches_file_content() {
        let fig = sample_figure();
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("same");
        write_figure(&fig, &base).unwrap();
        let file = std::fs::read_to_string(dir.path().join("same.svg")).unwrap();
        assert_eq!(figure_svg_string(&fig).unwrap(), file);
    }

    #[test]
    fn extension_is_appended_not_replaced() {
        let dir = tempfile::tempdir().unwrap();
        write_figure(
            &Figure::new(vec![Panel::new("", "", "")]),
            &dir.path().join("run.v2"),
        )
        .unwrap();
        assert!(dir.path().join("run.v2.svg").exists());
        assert!(dir.path().join("run.v2.png").exists());
    }

    #[test]
    fn mismatched_series_is_an_error() {
        let mut p = Panel::new("bad", "x", "y");
        p.series
            .push(Series::new("short", vec![0.0, 1.0], vec![0.0]));
        let err = figure_svg_string(&Figure::new(vec![p])).unwrap_err();
        assert!(err.to_string().contains("short"), "{err}");
    }

    #[test]
    fn all_nan_and_empty_panels_render() {
        let mut p = Panel::new("nothing to see", "x", "y");
        p.series
            .push(Series::new("all nan", vec![f64::NAN; 3], vec![1.0; 3]));
        let svg = figure_svg_string(&Figure::new(vec![p, Panel::default()])).unwrap();
        assert!(svg.contains("all nan"));
    }

    #[test]
    fn ranges_pad_skip_nan_and_handle_constants() {
        let e = finite_extent([1.0, f64::NAN, 3.0, f64::INFINITY].into_iter());
        assert_eq!(e, Some((1.0, 3.0)));
        // Span 2, margin 5 % of it on each side: (1 - 0.1, 3 + 0.1).
        let (lo, hi) = padded(e);
        assert!((lo - 0.9).abs() <= ROUNDING_TOL && (hi - 3.1).abs() <= ROUNDING_TOL);
        assert_eq!(padded(Some((4.0, 4.0))), (2.0, 6.0));
        assert_eq!(padded(None), (0.0, 1.0));
    }

    #[test]
    fn equalize_gives_equal_units_per_pixel() {
        let (x, y) = equalize((0.0, 100.0), (-2.0, 2.0), (800, 200));
        let ux = (x.1 - x.0) / 800.0;
        let uy = (y.1 - y.0) / 200.0;
        assert!((ux - uy).abs() <= ASPECT_REL_TOL * ux, "{ux} vs {uy}");
        // The wider axis keeps its range, the other is widened about its centre.
        assert_eq!(x, (0.0, 100.0));
        assert!((y.0 + 12.5).abs() <= ASPECT_REL_TOL * 12.5);
    }

    #[test]
    fn runs_split_at_non_finite_points() {
        let x = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y = [0.0, f64::NAN, 2.0, 3.0, f64::NAN];
        assert_eq!(
            finite_runs(&x, &y),
            vec![vec![(0.0, 0.0)], vec![(2.0, 2.0), (3.0, 3.0)]]
        );
    }

    #[test]
    fn every_legend_position_renders() {
        for pos in [
            LegendPosition::UpperRight,
            LegendPosition::UpperLeft,
            LegendPosition::LowerRight,
            LegendPosition::LowerLeft,
        ] {
            let mut p = Panel::new("legend", "x [m]", "y [m]");
            p.legend = pos;
            p.series
                .push(Series::new("line", vec![0.0, 1.0], vec![0.0, 1.0]));
            let svg = figure_svg_string(&Figure::new(vec![p])).unwrap();
            assert!(svg.contains("line"), "{pos:?}");
        }
    }

    #[test]
    fn tick_labels_are_short_and_never_negative_zero() {
        assert_eq!(tick_label(-1e-17, 0.4), "0");
        assert_eq!(tick_label(0.05, 0.4), "0.05");
        assert_eq!(tick_label(0.1 + 0.2, 0.4), "0.3");
        assert_eq!(tick_label(10.0, 19.0), "10");
        assert_eq!(tick_label(-2.0, 19.0), "-2");
        assert_eq!(tick_label(1500.0, 3000.0), "1500");
    }

    #[test]
    fn oriented_rect_corners() {
        // Heading pi/2: the length runs along +y. Corners at (cx -+ w/2, cy +- l/2).
        let r = Polygon::oriented_rect((1.0, 2.0), 4.0, 2.0, std::f64::consts::FRAC_PI_2);
        let want = [(0.0, 4.0), (0.0, 0.0), (2.0, 0.0), (2.0, 4.0)];
        for (got, want) in r.points.iter().zip(want) {
            let err = (got.0 - want.0).abs().max((got.1 - want.1).abs());
            assert!(err <= ROUNDING_TOL, "{got:?} vs {want:?}");
        }
    }
}
