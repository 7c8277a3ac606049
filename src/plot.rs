//! PNG plots of offline results (the paper's Fig. 3/4 time series and the Fig. 5a
//! performance map), drawn with `plotters` on its bitmap backend.
//!
//! This is CLI-edge code: it allocates freely, reads a font file and writes files, so it
//! must never be used from the real-time loop. No system font library is needed: a TTF
//! file (DejaVu Sans) is read once and registered with `plotters` (`ab_glyph` feature).
//! When no font file is found the plots are still drawn, without any text (no title,
//! tick labels, axis names or legend text).

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Image size of both plots in pixels.
const SIZE: (u32, u32) = (1200, 700);
/// Font files tried in order; the first one that loads is used for all text.
const FONT_FILES: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];
/// The font family name under which the font is registered (plotters' default family).
const FONT: &str = "sans-serif";
/// Colour scale of the map: linear from 0 to this condition number, dark red above.
pub const MAP_COND_SATURATION: f64 = 400.0;
/// Cells above this condition number are drawn like joint-limit violations (magenta).
pub const MAP_COND_INVALID: f64 = 1e4;

const DARK_RED: RGBColor = RGBColor(128, 0, 0);
const INVALID: RGBColor = RGBColor(255, 0, 255);
/// Line colours for the runs of the time series (matplotlib's "tab10").
const RUN_COLOURS: [RGBColor; 10] = [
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
/// Overlay colours on the map (line colour, halo colour); none of them is magenta or dark red.
const OVERLAY_COLOURS: [(RGBColor, RGBColor); 6] = [
    (RGBColor(255, 255, 255), RGBColor(0, 0, 0)),
    (RGBColor(0, 0, 0), RGBColor(0, 0, 0)),
    (RGBColor(0, 230, 0), RGBColor(0, 0, 0)),
    (RGBColor(255, 150, 0), RGBColor(0, 0, 0)),
    (RGBColor(0, 255, 255), RGBColor(0, 0, 0)),
    (RGBColor(190, 190, 190), RGBColor(0, 0, 0)),
];

/// One run of the time-series plot; the three vectors have the same length.
pub struct RunSeries {
    /// Legend entry.
    pub name: String,
    /// Time in seconds.
    pub t_s: Vec<f64>,
    /// Redundant angle φz in degrees (plotted as given, not wrapped).
    pub phi_z_deg: Vec<f64>,
    /// Performance measure h = condition number (plotted on a log axis; values ≤ 0 or
    /// non-finite break the line).
    pub cond: Vec<f64>,
}

/// The performance map over path progress s and redundant angle φz.
pub struct PerfMap {
    /// Path progress of the grid columns, strictly increasing.
    pub s: Vec<f64>,
    /// φz of the grid rows in degrees, strictly increasing (normally −180..180).
    pub phi_deg: Vec<f64>,
    /// Condition number, row-major: `cond[i_s * phi_deg.len() + j_phi]`.
    pub cond: Vec<f64>,
    /// Joint-limit violation, same layout as `cond`.
    pub violation: Vec<bool>,
}

/// Registers the font once per process; `true` when text can be drawn.
fn font_available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        FONT_FILES.iter().any(|file| match std::fs::read(file) {
            Ok(bytes) => {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font(FONT, FontStyle::Normal, bytes).is_ok()
            }
            Err(_) => false,
        })
    })
}

fn draw_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> String + '_ {
    move |e| format!("plot {}: {e}", path.display())
}

/// Two panels as in the paper's Fig. 3/4: h(t) = cond (log y axis) and φz(t) in deg,
/// one line per run, legend.
pub fn plot_time_series(path: &Path, title: &str, runs: &[RunSeries]) -> Result<(), String> {
    time_series(path, title, runs, font_available())
}

/// The performance map of the paper's Fig. 5a: x axis path progress s, y axis φz in deg
/// (−180..180), colour = cond with a colormap saturated at 400 (dark red above), cells with
/// cond > 1e4 or a violation in magenta; plus overlays: one line per (name, Vec<(s, phi_deg)>)
/// in distinct colours (φz wrapped into [−180, 180], the line broken where it wraps), legend.
pub fn plot_map(
    path: &Path,
    title: &str,
    map: &PerfMap,
    overlays: &[(String, Vec<(f64, f64)>)],
) -> Result<(), String> {
    perf_map(path, title, map, overlays, font_available())
}

/// Splits `points` into runs of consecutive points that satisfy `ok`.
fn segments(
    points: impl Iterator<Item = (f64, f64)>,
    ok: impl Fn(f64, f64) -> bool,
) -> Vec<Vec<(f64, f64)>> {
    let mut out = vec![];
    let mut cur = vec![];
    for (x, y) in points {
        if ok(x, y) {
            cur.push((x, y));
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// `[lo, hi]` of the finite values, widened by `pad` of the span (or ±1 if degenerate).
fn padded_range(values: impl Iterator<Item = f64>, pad: f64) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return None;
    }
    let span = hi - lo;
    Some(if span > 0.0 {
        (lo - pad * span, hi + pad * span)
    } else {
        (lo - 1.0, hi + 1.0)
    })
}

fn time_series(path: &Path, title: &str, runs: &[RunSeries], text: bool) -> Result<(), String> {
    for r in runs {
        if r.t_s.len() != r.phi_z_deg.len() || r.t_s.len() != r.cond.len() {
            return Err(format!(
                "plot {}: run '{}' has {} times, {} φz and {} cond values",
                path.display(),
                r.name,
                r.t_s.len(),
                r.phi_z_deg.len(),
                r.cond.len()
            ));
        }
    }
    let e = draw_err(path);
    let all_t = || runs.iter().flat_map(|r| r.t_s.iter().copied());
    let (t0, t1) = padded_range(all_t(), 0.0).unwrap_or((0.0, 1.0));
    let (c_lo, c_hi) = runs
        .iter()
        .flat_map(|r| r.cond.iter().copied())
        .filter(|c| c.is_finite() && *c > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| {
            (lo.min(c), hi.max(c))
        });
    let (c0, c1) = if c_lo <= c_hi {
        (c_lo / 1.3, c_hi * 1.3)
    } else {
        (1.0, 10.0)
    };
    let (p0, p1) = padded_range(runs.iter().flat_map(|r| r.phi_z_deg.iter().copied()), 0.05)
        .unwrap_or((-180.0, 180.0));

    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let area = if text {
        root.titled(title, (FONT, 24)).map_err(&e)?
    } else {
        root.clone()
    };
    let (upper, lower) = area.split_vertically(area.dim_in_pixel().1 / 2);
    let label_style = (FONT, 16);

    // Upper panel: h = cond on a log axis.
    let mut top = ChartBuilder::on(&upper)
        .margin(10)
        .margin_right(25)
        .x_label_area_size(if text { 30 } else { 5 })
        .y_label_area_size(if text { 80 } else { 5 })
        .build_cartesian_2d(t0..t1, log_axis(c0, c1))
        .map_err(&e)?;
    let mut mesh = top.configure_mesh();
    mesh.light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12));
    if text {
        mesh.y_desc("h = cond [-]")
            .x_label_formatter(&|v| format_num(*v))
            .label_style(label_style)
            .axis_desc_style(label_style)
            .y_label_formatter(&|v| format_num(*v));
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(&e)?;
    for (k, r) in runs.iter().enumerate() {
        let colour = RUN_COLOURS[k % RUN_COLOURS.len()];
        let style = colour.stroke_width(2);
        let segs = segments(r.t_s.iter().copied().zip(r.cond.iter().copied()), |t, c| {
            t.is_finite() && c.is_finite() && c > 0.0
        });
        for (n, seg) in segs.into_iter().enumerate() {
            let anno = top.draw_series(LineSeries::new(seg, style)).map_err(&e)?;
            if n == 0 {
                anno.label(r.name.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 25, y)], colour.stroke_width(3))
                });
            }
        }
    }
    if text && !runs.is_empty() {
        top.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(label_style)
            .draw()
            .map_err(&e)?;
    }

    // Lower panel: φz in degrees.
    let mut bottom = ChartBuilder::on(&lower)
        .margin(10)
        .margin_right(25)
        .x_label_area_size(if text { 45 } else { 5 })
        .y_label_area_size(if text { 80 } else { 5 })
        .build_cartesian_2d(t0..t1, p0..p1)
        .map_err(&e)?;
    let mut mesh = bottom.configure_mesh();
    mesh.light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12));
    if text {
        mesh.x_desc("time t [s]")
            .x_label_formatter(&|v| format_num(*v))
            .y_label_formatter(&|v| format_num(*v))
            .y_desc("φz [deg]")
            .label_style(label_style)
            .axis_desc_style(label_style);
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(&e)?;
    for (k, r) in runs.iter().enumerate() {
        let style = RUN_COLOURS[k % RUN_COLOURS.len()].stroke_width(2);
        let segs = segments(
            r.t_s.iter().copied().zip(r.phi_z_deg.iter().copied()),
            |t, p| t.is_finite() && p.is_finite(),
        );
        for seg in segs {
            bottom
                .draw_series(LineSeries::new(seg, style))
                .map_err(&e)?;
        }
    }
    root.present().map_err(&e)
}

/// Colour of one map cell.
fn cell_colour(cond: f64, violation: bool) -> RGBColor {
    if violation || cond.is_nan() || cond > MAP_COND_INVALID {
        INVALID
    } else if cond > MAP_COND_SATURATION {
        DARK_RED
    } else {
        colormap(cond / MAP_COND_SATURATION)
    }
}

/// Jet-like colour scale: 0 → blue, cyan, yellow, 1 → red (clamped to [0, 1]).
fn colormap(t: f64) -> RGBColor {
    let x = 0.125 + 0.75 * t.clamp(0.0, 1.0);
    let ch = |c: f64| ((1.5 - (4.0 * x - c).abs()).clamp(0.0, 1.0) * 255.0).round() as u8;
    RGBColor(ch(3.0), ch(2.0), ch(1.0))
}

/// Index of the grid value nearest to `x` in the strictly increasing `grid`, or `None`
/// when `x` lies more than half an end cell outside the grid.
fn nearest(grid: &[f64], x: f64) -> Option<usize> {
    let n = grid.len();
    if n > 1 {
        let lo = grid[0] - 0.5 * (grid[1] - grid[0]);
        let hi = grid[n - 1] + 0.5 * (grid[n - 1] - grid[n - 2]);
        if !(lo..=hi).contains(&x) {
            return None;
        }
    }
    let i = grid.partition_point(|&g| g < x);
    Some(if i == 0 {
        0
    } else if i == n || x - grid[i - 1] <= grid[i] - x {
        i - 1
    } else {
        i
    })
}

/// Wraps φz into [−180, 180) and splits the line where it wraps, interpolating the
/// crossing of ±180 so the pieces reach the border. Non-finite points break the line.
fn wrap_overlay(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let wrap = |p: f64| (p + 180.0).rem_euclid(360.0) - 180.0;
    let mut out = vec![];
    let mut cur: Vec<(f64, f64)> = vec![];
    for &(s, p) in points {
        if !(s.is_finite() && p.is_finite()) {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            continue;
        }
        let w = wrap(p);
        let y = match cur.last() {
            None => w,
            Some(&(s_prev, y_prev)) => {
                // Continue along the shortest angular step; `u` may leave [−180, 180].
                let u = y_prev + (w - y_prev + 180.0).rem_euclid(360.0) - 180.0;
                let border = if u > 180.0 {
                    Some(180.0)
                } else if u < -180.0 {
                    Some(-180.0)
                } else {
                    None
                };
                if let Some(border) = border {
                    let s_c = s_prev + (border - y_prev) / (u - y_prev) * (s - s_prev);
                    cur.push((s_c, border));
                    out.push(std::mem::take(&mut cur));
                    cur.push((s_c, -border));
                    u - 2.0 * border
                } else {
                    u
                }
            }
        };
        cur.push((s, y));
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn check_grid(path: &Path, name: &str, grid: &[f64]) -> Result<(), String> {
    if grid.is_empty() {
        return Err(format!("plot {}: map has no {name} values", path.display()));
    }
    if grid.iter().any(|v| !v.is_finite()) || grid.windows(2).any(|w| w[1] <= w[0]) {
        return Err(format!(
            "plot {}: map {name} values must be finite and strictly increasing",
            path.display()
        ));
    }
    Ok(())
}

/// A `Ranged` axis (linear or log inner axis) with explicit tick positions.
struct Ticks<R> {
    inner: R,
    ticks: Vec<f64>,
}

impl<R: Ranged<ValueType = f64>> Ranged for Ticks<R> {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: plotters::coord::ranged1d::KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        // None when asked for none (no-font mode); thin out when there is not enough room.
        let max = hint.max_num_points();
        if max == 0 {
            return vec![];
        }
        let every = self.ticks.len().div_ceil(max);
        self.ticks.iter().copied().step_by(every).collect()
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

/// φz axis from −180 to 180 deg with ticks every 45 deg.
fn phi_axis() -> Ticks<plotters::coord::types::RangedCoordf64> {
    Ticks {
        inner: (-180f64..180f64).into(),
        ticks: (-4..=4).map(|k| f64::from(k * 45)).collect(),
    }
}

/// Log axis over `[lo, hi]` (both > 0) with ticks at 1, 2, 5 × 10^k (only 10^k when the
/// range spans many decades).
fn log_axis(lo: f64, hi: f64) -> Ticks<LogCoord<f64>> {
    let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let mantissas: &[f64] = if k1 - k0 <= 3 {
        &[1.0, 2.0, 5.0]
    } else {
        &[1.0]
    };
    let step = (((k1 - k0) as usize).div_ceil(10)).max(1);
    let ticks = (k0..=k1)
        .step_by(step)
        .flat_map(|k| mantissas.iter().map(move |m| m * 10f64.powi(k)))
        .filter(|v| (lo..=hi).contains(v))
        .collect();
    Ticks {
        inner: (lo..hi).log_scale().into(),
        ticks,
    }
}

/// Tick label: up to 3 decimals without trailing zeros; `1e5` style for large or tiny values.
fn format_num(v: f64) -> String {
    if v == 0.0 || (1e-3..1e5).contains(&v.abs()) {
        let s = format!("{v:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    } else {
        format!("{v:.0e}")
    }
}

/// A legend entry of the map: a line with halo, or a filled swatch.
enum Key {
    Line(RGBColor, RGBColor),
    Swatch(RGBColor),
}

fn perf_map(
    path: &Path,
    title: &str,
    map: &PerfMap,
    overlays: &[(String, Vec<(f64, f64)>)],
    text: bool,
) -> Result<(), String> {
    check_grid(path, "s", &map.s)?;
    check_grid(path, "φz", &map.phi_deg)?;
    let (ns, np) = (map.s.len(), map.phi_deg.len());
    if map.cond.len() != ns * np || map.violation.len() != ns * np {
        return Err(format!(
            "plot {}: map of {ns} × {np} cells has {} cond and {} violation values",
            path.display(),
            map.cond.len(),
            map.violation.len()
        ));
    }
    let e = draw_err(path);
    let (s0, s1) = if ns > 1 {
        (map.s[0], map.s[ns - 1])
    } else {
        (map.s[0] - 0.5, map.s[0] + 0.5)
    };

    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let area = if text {
        root.titled(title, (FONT, 24)).map_err(&e)?
    } else {
        root.clone()
    };
    let label_style = (FONT, 16);
    let mut keys: Vec<(Key, String)> = overlays
        .iter()
        .enumerate()
        .map(|(n, (name, _))| {
            let (colour, halo) = OVERLAY_COLOURS[n % OVERLAY_COLOURS.len()];
            (Key::Line(colour, halo), name.clone())
        })
        .collect();
    keys.push((
        Key::Swatch(DARK_RED),
        format!("cond > {MAP_COND_SATURATION:.0}"),
    ));
    keys.push((
        Key::Swatch(INVALID),
        format!("cond > {MAP_COND_INVALID:.0e} or joint-limit violation"),
    ));
    let legend = if text {
        legend_layout(&area, &keys, label_style).map_err(&e)?
    } else {
        vec![]
    };
    let rows = legend.iter().map(|&(_, row)| row + 1).max().unwrap_or(0);
    let legend_h = if rows > 0 { 14 + LEGEND_ROW * rows } else { 0 };
    let (area, legend_area) = area.split_vertically(area.dim_in_pixel().1 - legend_h);
    let (main, cbar) = area.split_horizontally(area.dim_in_pixel().0 - 110);
    let x_label_h = if text { 45 } else { 5 };

    let mut chart = ChartBuilder::on(&main)
        .margin(10)
        .x_label_area_size(x_label_h)
        .y_label_area_size(if text { 70 } else { 5 })
        .build_cartesian_2d(s0..s1, phi_axis())
        .map_err(&e)?;
    let mut mesh = chart.configure_mesh();
    mesh.disable_mesh();
    if text {
        mesh.x_desc("path progress s [-]")
            .x_label_formatter(&|v| format_num(*v))
            .y_desc("φz [deg]")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style(label_style)
            .axis_desc_style(label_style);
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(&e)?;

    // The cells: one pixel at a time, each pixel takes the nearest grid point.
    let ((px0, py0), (px1, py1)) = {
        let a = chart.backend_coord(&(s0, -180.0));
        let b = chart.backend_coord(&(s1, 180.0));
        (a, b)
    };
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let col_idx: Vec<Option<usize>> = xr
        .clone()
        .map(|px| {
            let s = if px1 != px0 {
                s0 + (px - px0) as f64 / (px1 - px0) as f64 * (s1 - s0)
            } else {
                s0
            };
            nearest(&map.s, s)
        })
        .collect();
    for py in yr {
        let phi = if py1 != py0 {
            -180.0 + (py - py0) as f64 / (py1 - py0) as f64 * 360.0
        } else {
            0.0
        };
        let Some(j) = nearest(&map.phi_deg, phi) else {
            continue;
        };
        for (px, i) in xr.clone().zip(&col_idx) {
            if let Some(i) = *i {
                let k = i * np + j;
                root.draw_pixel((px, py), &cell_colour(map.cond[k], map.violation[k]))
                    .map_err(&e)?;
            }
        }
    }

    // Overlays with a contrasting halo so they stay visible on every colour.
    for (n, (_, points)) in overlays.iter().enumerate() {
        let (colour, halo) = OVERLAY_COLOURS[n % OVERLAY_COLOURS.len()];
        for seg in wrap_overlay(points) {
            chart
                .draw_series(LineSeries::new(seg.iter().copied(), halo.stroke_width(5)))
                .map_err(&e)?;
            chart
                .draw_series(LineSeries::new(seg, colour.stroke_width(2)))
                .map_err(&e)?;
        }
    }

    // Colour bar to the right of the map, same vertical extent as the plotting area.
    let mut bar = ChartBuilder::on(&cbar)
        .margin(10)
        .margin_right(5)
        .x_label_area_size(x_label_h)
        .right_y_label_area_size(if text { 75 } else { 5 })
        .build_cartesian_2d(0f64..1f64, 0f64..MAP_COND_SATURATION)
        .map_err(&e)?;
    let mut mesh = bar.configure_mesh();
    mesh.disable_mesh().disable_x_axis().x_labels(0);
    if text {
        mesh.y_desc("h = cond [-]")
            .y_labels(9)
            .y_label_formatter(&|v| format_num(*v))
            .label_style(label_style)
            .axis_desc_style(label_style);
    } else {
        mesh.y_labels(0);
    }
    mesh.draw().map_err(&e)?;
    let (bxr, byr) = bar.plotting_area().get_pixel_range();
    let (_, by0) = bar.backend_coord(&(0.0, 0.0));
    let (_, by1) = bar.backend_coord(&(0.0, MAP_COND_SATURATION));
    for py in byr {
        let t = if by1 != by0 {
            (py - by0) as f64 / (by1 - by0) as f64
        } else {
            0.0
        };
        let c = colormap(t);
        for px in bxr.clone() {
            root.draw_pixel((px, py), &c).map_err(&e)?;
        }
    }
    bar.plotting_area()
        .draw(&Rectangle::new(
            [(0.0, 0.0), (1.0, MAP_COND_SATURATION)],
            BLACK,
        ))
        .map_err(&e)?;

    if text {
        draw_legend(&legend_area, &keys, &legend, label_style).map_err(&e)?;
    }
    root.present().map_err(&e)
}

/// Height of one legend row in pixels.
const LEGEND_ROW: u32 = 26;
/// Left edge of the legend rows (under the plotting area, past the y labels).
const LEGEND_X0: i32 = 80;

fn legend_font<'a, DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    style: (&'a str, u32),
) -> TextStyle<'a> {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    let font: TextStyle = style.into_font().into_text_style(area);
    font.pos(Pos::new(HPos::Left, VPos::Center))
}

/// Position `(x, row)` of each legend entry, wrapping into more rows when one row is full.
fn legend_layout<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    keys: &[(Key, String)],
    style: (&str, u32),
) -> Result<Vec<(i32, u32)>, DrawingAreaErrorKind<DB::ErrorType>> {
    let font = legend_font(area, style);
    let width = area.dim_in_pixel().0 as i32 - 10;
    let (mut x, mut row) = (LEGEND_X0, 0);
    let mut out = vec![];
    for (_, label) in keys {
        let w = 38 + area.estimate_text_size(label, &font)?.0 as i32;
        if x > LEGEND_X0 && x + w > width {
            (x, row) = (LEGEND_X0, row + 1);
        }
        out.push((x, row));
        x += w + 28;
    }
    Ok(out)
}

/// The legend below the map: key symbol and label per entry, at the `legend_layout` positions.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    keys: &[(Key, String)],
    layout: &[(i32, u32)],
    style: (&str, u32),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let font = legend_font(area, style);
    for ((key, label), &(x, row)) in keys.iter().zip(layout) {
        let y = 7 + (LEGEND_ROW * row + LEGEND_ROW / 2) as i32;
        match key {
            Key::Line(colour, halo) => {
                area.draw(&PathElement::new(
                    vec![(x, y), (x + 30, y)],
                    halo.stroke_width(5),
                ))?;
                area.draw(&PathElement::new(
                    vec![(x, y), (x + 30, y)],
                    colour.stroke_width(2),
                ))?;
            }
            Key::Swatch(colour) => {
                area.draw(&Rectangle::new(
                    [(x, y - 7), (x + 30, y + 7)],
                    colour.filled(),
                ))?;
            }
        }
        area.draw_text(label, &font, (x + 38, y))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn out(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join("motiongen-plot-test");
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    fn synthetic_runs() -> Vec<RunSeries> {
        (0..3)
            .map(|k| {
                let t_s: Vec<f64> = (0..=2000).map(|i| i as f64 * 0.005).collect();
                let phi_z_deg = t_s
                    .iter()
                    .map(|t| 40.0 * k as f64 + 60.0 * (t * (1.0 + k as f64 * 0.3)).sin())
                    .collect();
                let cond = t_s
                    .iter()
                    .map(|t| {
                        3.0 + 10f64.powf(1.0 + 1.5 * (-((t - 3.0 - k as f64) / 1.5).powi(2)).exp())
                    })
                    .collect();
                RunSeries {
                    name: format!("run {k}: case {}", ["a", "b", "c"][k]),
                    t_s,
                    phi_z_deg,
                    cond,
                }
            })
            .collect()
    }

    fn synthetic_map() -> PerfMap {
        let s: Vec<f64> = (0..1062).map(|i| i as f64 / 1061.0).collect();
        let phi_deg: Vec<f64> = (0..361).map(|j| j as f64 - 180.0).collect();
        let mut cond = vec![];
        let mut violation = vec![];
        for &si in &s {
            for &p in &phi_deg {
                let valley = 90.0 * (6.0 * si).sin();
                let d = ((p - valley + 180.0).rem_euclid(360.0) - 180.0) / 60.0;
                cond.push(5.0 + 300.0 * d * d + if (0.45..0.5).contains(&si) { 1e5 } else { 0.0 });
                violation.push(si > 0.8 && p > 120.0);
            }
        }
        PerfMap {
            s,
            phi_deg,
            cond,
            violation,
        }
    }

    fn synthetic_overlays() -> Vec<(String, Vec<(f64, f64)>)> {
        vec![
            (
                "optimal".into(),
                (0..=500)
                    .map(|i| {
                        let s = i as f64 / 500.0;
                        (s, 90.0 * (6.0 * s).sin())
                    })
                    .collect(),
            ),
            (
                "drifting (wraps)".into(),
                (0..=500)
                    .map(|i| {
                        let s = i as f64 / 500.0;
                        (s, -100.0 + 700.0 * s)
                    })
                    .collect(),
            ),
            (
                "a long overlay name that makes the legend wrap into a second row".into(),
                vec![(0.1, 10.0), (0.9, 20.0)],
            ),
            (
                "third".into(),
                (0..=500)
                    .map(|i| {
                        let s = i as f64 / 500.0;
                        (s, -150.0 + 20.0 * s)
                    })
                    .collect(),
            ),
        ]
    }

    #[test]
    fn plot_time_series_writes_png() {
        let p = out("time_series.png");
        plot_time_series(&p, "Fig. 3: synthetic runs", &synthetic_runs()).unwrap();
        assert!(std::fs::metadata(&p).unwrap().len() > 1000);
        let q = out("time_series_notext.png");
        time_series(&q, "no text", &synthetic_runs(), false).unwrap();
        assert!(std::fs::metadata(&q).unwrap().len() > 1000);
    }

    #[test]
    fn plot_map_writes_png() {
        let p = out("map.png");
        plot_map(
            &p,
            "Fig. 5a: synthetic performance map",
            &synthetic_map(),
            &synthetic_overlays(),
        )
        .unwrap();
        assert!(std::fs::metadata(&p).unwrap().len() > 1000);
        let q = out("map_notext.png");
        perf_map(
            &q,
            "no text",
            &synthetic_map(),
            &synthetic_overlays(),
            false,
        )
        .unwrap();
        assert!(std::fs::metadata(&q).unwrap().len() > 1000);
    }

    #[test]
    fn bad_input_is_an_error() {
        let mut m = synthetic_map();
        m.cond.pop();
        assert!(plot_map(&out("bad.png"), "t", &m, &[]).is_err());
        let mut runs = synthetic_runs();
        runs[1].cond.pop();
        assert!(plot_time_series(&out("bad.png"), "t", &runs).is_err());
    }

    #[test]
    fn wrapping_breaks_and_reaches_the_border() {
        let segs = wrap_overlay(&[(0.0, 170.0), (1.0, 190.0), (2.0, 200.0)]);
        assert_eq!(segs.len(), 2);
        assert_eq!(segs[0].last().unwrap(), &(0.5, 180.0));
        assert_eq!(segs[1][0], (0.5, -180.0));
        assert!((segs[1][1].1 + 170.0).abs() < 1e-9);
        assert_eq!(nearest(&[0.0, 1.0, 2.0], 1.4), Some(1));
        assert_eq!(nearest(&[0.0, 1.0, 2.0], 1.6), Some(2));
        assert_eq!(nearest(&[0.0, 1.0, 2.0], -0.4), Some(0));
        assert_eq!(nearest(&[0.0, 1.0, 2.0], 2.5), Some(2));
        assert_eq!(nearest(&[0.0, 1.0, 2.0], -5.0), None);
        assert_eq!(nearest(&[0.0, 1.0, 2.0], 2.6), None);
        assert_eq!(nearest(&[3.0], -5.0), Some(0));
        assert_eq!(cell_colour(500.0, false), DARK_RED);
        assert_eq!(cell_colour(f64::NAN, false), INVALID);
        assert_eq!(cell_colour(1.0, true), INVALID);
        assert_eq!(colormap(1.0), RGBColor(255, 0, 0));
    }
}
