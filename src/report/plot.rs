//! SVG plots (plotters): curvature and radius of curvature versus time with their 1-sigma
//! bands, as in the paper's mission-planning figures (circles flat, ellipses oscillating,
//! spirals drifting).

use std::path::Path;

use hifitime::Epoch;
use plotters::chart::SeriesAnno;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::curvature::CurvatureHistory;
use crate::output::OutputError;
use crate::time;

fn plot_err(path: &Path, e: impl std::fmt::Display) -> OutputError {
    OutputError::Unrepresentable {
        path: path.to_path_buf(),
        format: "svg".into(),
        reason: e.to_string(),
    }
}

/// How plots, the console and the page show an acceleration (files keep km/s^2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AccelUnit {
    /// On plots and the page the finest of m/s^2, µm/s^2, nm/s^2 in which the estimate stays
    /// below 1e4 ([`AccelUnit::for_extent`]); km/s^2 on the console.
    #[default]
    Auto,
    KmS2,
    MS2,
    UmS2,
    NmS2,
}

impl AccelUnit {
    /// The names `--units` takes.
    pub const NAMES: [&'static str; 5] = ["auto", "km/s2", "m/s2", "um/s2", "nm/s2"];

    /// The unit of `name` (one of [`AccelUnit::NAMES`]).
    pub fn parse(name: &str) -> Option<AccelUnit> {
        Some(match name {
            "auto" => AccelUnit::Auto,
            "km/s2" => AccelUnit::KmS2,
            "m/s2" => AccelUnit::MS2,
            "um/s2" => AccelUnit::UmS2,
            "nm/s2" => AccelUnit::NmS2,
            _ => return None,
        })
    }

    /// Its `--units` name.
    pub fn name(self) -> &'static str {
        match self {
            AccelUnit::Auto => "auto",
            AccelUnit::KmS2 => "km/s2",
            AccelUnit::MS2 => "m/s2",
            AccelUnit::UmS2 => "um/s2",
            AccelUnit::NmS2 => "nm/s2",
        }
    }

    /// Its value in one km/s^2 (auto: km/s^2's, 1).
    pub fn per_km_s2(self) -> f64 {
        match self {
            AccelUnit::Auto | AccelUnit::KmS2 => 1.0,
            AccelUnit::MS2 => 1e3,
            AccelUnit::UmS2 => 1e9,
            AccelUnit::NmS2 => 1e12,
        }
    }

    /// Its symbol as labels print it.
    pub fn symbol(self) -> &'static str {
        match self {
            AccelUnit::Auto | AccelUnit::KmS2 => "km/s^2",
            AccelUnit::MS2 => "m/s^2",
            AccelUnit::UmS2 => "µm/s^2",
            AccelUnit::NmS2 => "nm/s^2",
        }
    }

    /// The unit auto picks for values reaching `extent_km_s2` (the largest |estimate| plus
    /// its sigma): the finest of nm/s^2, µm/s^2 and m/s^2 in which they stay below 1e4
    /// (nm/s^2 below 1e-8 km/s^2, µm/s^2 below 1e-5 km/s^2); m/s^2 for a non-finite extent.
    pub fn for_extent(extent_km_s2: f64) -> AccelUnit {
        if !extent_km_s2.is_finite() {
            AccelUnit::MS2
        } else if extent_km_s2 < 1e-8 {
            AccelUnit::NmS2
        } else if extent_km_s2 < 1e-5 {
            AccelUnit::UmS2
        } else {
            AccelUnit::MS2
        }
    }

    /// This unit with auto settled by `extent_km_s2` ([`AccelUnit::for_extent`]).
    pub fn settle(self, extent_km_s2: f64) -> AccelUnit {
        match self {
            AccelUnit::Auto => AccelUnit::for_extent(extent_km_s2),
            u => u,
        }
    }
}

/// The time axis of a plot. Data are hours from `origin`; with a calendar origin the ticks
/// sit at round times of its calendar (in its time scale: UTC, GPS, TT...) and read as
/// dates and times; without one (an input with no epoch) they are hours.
#[derive(Debug, Clone, Copy)]
pub struct TimeAxis {
    pub origin: Option<Epoch>,
}

/// Tick steps of a calendar axis, s: about 4 to 9 ticks per axis.
const CALENDAR_STEPS: [f64; 21] = [
    1.0, 2.0, 5.0, 10.0, 15.0, 30.0, 60.0, 120.0, 300.0, 600.0, 900.0, 1800.0, 3600.0, 7200.0,
    10800.0, 21600.0, 43200.0, 86400.0, 172800.0, 432000.0, 864000.0,
];

impl TimeAxis {
    /// The tick positions (hours from the origin) over `t0..t1` hours, and the step, s.
    fn ticks(&self, t0: f64, t1: f64) -> (Vec<f64>, f64) {
        let Some(origin) = self.origin else {
            let r: RangedCoordf64 = (t0..t1.max(t0 + 1e-9)).into();
            return (r.key_points(8), 0.0);
        };
        let span = ((t1 - t0) * 3600.0).max(1e-6);
        let step = CALENDAR_STEPS
            .iter()
            .copied()
            .find(|s| span / s <= 8.0)
            .unwrap_or_else(|| (span / 8.0 / 86400.0).ceil() * 86400.0);
        // Round times of each calendar day of the origin's scale, from that day's midnight
        // (so a day with a UTC leap second is 86401 s long, and the ticks after it stay on
        // round times), placed at their elapsed time from the origin.
        let scale = origin.time_scale;
        let (y, mo, d, ..) = origin.to_gregorian(scale);
        let first_day = days_from_civil(y, mo, d);
        let (lo, hi) = (t0 * 3600.0, t1 * 3600.0);
        let days = ((hi - lo) / 86400.0).ceil() as i64 + 2;
        let start_day = first_day + (lo / 86400.0).floor() as i64 - 1;
        let mut out = Vec::new();
        for day in start_day..=start_day + days.min(20_000) {
            if out.len() >= 64 {
                break;
            }
            let (yy, mm, dd) = civil_from_days(day);
            let midnight = Epoch::from_gregorian(yy, mm, dd, 0, 0, 0, 0, scale);
            let Some(at_ns) = time::offset_ns(origin, midnight) else {
                continue;
            };
            let at = at_ns as f64 * 1e-9;
            if step >= 86400.0 {
                let every = (step / 86400.0).round() as i64;
                if (day - first_day).rem_euclid(every.max(1)) == 0
                    && at >= lo - 1e-6
                    && at <= hi + 1e-6
                {
                    out.push(at / 3600.0);
                }
                continue;
            }
            let mut j = 0.0;
            while j * step < 86400.0 && out.len() < 64 {
                let x = at + j * step;
                if x >= lo - 1e-6 && x <= hi + 1e-6 {
                    out.push(x / 3600.0);
                }
                j += 1.0;
            }
        }
        (out, step)
    }

    /// A tick's text: the calendar time at `hours` from the origin, to the step's precision.
    fn tick_label(&self, hours: f64, step: f64, span_h: f64) -> String {
        let Some(origin) = self.origin else {
            return format!("{}", (hours * 1e6).round() / 1e6);
        };
        // Labels show whole seconds at most: half a second added and the text cut is the
        // nearest second, whatever rounding the tick's hours carry (a tick 1e4 h out is
        // only known to some ns as f64 hours).
        let at = time::add_ns(origin, (hours * 3.6e12).round() as i64 + 500_000_000);
        let text = time::format_calendar_in(at, origin.time_scale, 0);
        let date = text.get(5..10).unwrap_or("");
        let hm = text.get(11..16).unwrap_or("");
        let hms = text.get(11..19).unwrap_or("");
        if step >= 86400.0 {
            date.to_string()
        } else if span_h >= 23.99 {
            format!("{date} {hm}")
        } else if step < 60.0 {
            hms.to_string()
        } else {
            hm.to_string()
        }
    }

    /// The axis' description.
    fn desc(&self, t0: f64) -> String {
        match self.origin {
            None => "time (h)".into(),
            Some(origin) => {
                let at = time::add_ns(origin, (t0 * 3.6e12).round() as i64);
                let text = time::format_calendar_in(at, origin.time_scale, 0);
                format!(
                    "time, {} (from {})",
                    time::scale_name(origin.time_scale),
                    text.get(..19).unwrap_or(&text).replace('T', " "),
                )
            }
        }
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (Hinnant's days_from_civil).
fn days_from_civil(y: i32, m: u8, d: u8) -> i64 {
    let (y, m, d) = (i64::from(y) - i64::from(m <= 2), i64::from(m), i64::from(d));
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The proleptic Gregorian date of a day since 1970-01-01 (Hinnant's civil_from_days).
fn civil_from_days(z: i64) -> (i32, u8, u8) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u8;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u8;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y as i32, m, d)
}

/// The x axis of a chart: time, or any quantity with its description.
#[derive(Clone, Copy)]
pub enum XAxis<'s> {
    Time(TimeAxis),
    Plain(&'s str),
}

/// An f64 axis with its ticks where we put them (calendar times), labelled by the chart's
/// formatter.
#[derive(Clone)]
struct KeyedAxis {
    inner: RangedCoordf64,
    keys: Vec<f64>,
}

impl Ranged for KeyedAxis {
    type ValueType = f64;
    type FormatOption = DefaultFormatting;

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.keys.clone()
        }
    }

    fn axis_pixel_range(&self, limit: (i32, i32)) -> std::ops::Range<i32> {
        self.inner.axis_pixel_range(limit)
    }
}

/// A chart of one drawing area.
type TimeChart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<KeyedAxis, RangedCoordf64>>;

/// The axes every plot here shares: `x` (time or a quantity) with its ticks, a value on y
/// with `y_desc`, the mesh drawn; the y ticks printed by [`tick_text`].
#[allow(clippy::too_many_arguments)]
fn xy_chart<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    caption_size: u32,
    x: XAxis<'_>,
    t: (f64, f64),
    y: (f64, f64),
    y_desc: Option<&str>,
    path: &Path,
) -> Result<TimeChart<'a, 'b>, OutputError> {
    let t1 = t.1.max(t.0 + 1e-9);
    let (keys, step, desc, axis) = match x {
        XAxis::Time(axis) => {
            let (k, s) = axis.ticks(t.0, t1);
            (k, s, axis.desc(t.0), Some(axis))
        }
        XAxis::Plain(d) => {
            let r: RangedCoordf64 = (t.0..t1).into();
            (r.key_points(10), 0.0, d.to_string(), None)
        }
    };
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .caption(caption, ("sans-serif", caption_size))
        .x_label_area_size(35)
        .y_label_area_size(90)
        .build_cartesian_2d(
            KeyedAxis {
                inner: (t.0..t1).into(),
                keys,
            },
            y.0..y.1,
        )
        .map_err(|e| plot_err(path, e))?;
    // A tick within 1e-9 of the axis' scale from zero is zero (plotters' tick arithmetic
    // leaves values such as -2.1e-22 there).
    let scale = y.0.abs().max(y.1.abs());
    let y_step = (y.1 - y.0) / 10.0;
    let y_formatter = move |v: &f64| tick_text(*v, scale, y_step);
    let span_h = t1 - t.0;
    let x_formatter = move |v: &f64| match axis {
        Some(a) => a.tick_label(*v, step, span_h),
        None => tick_text(*v, t.0.abs().max(t1.abs()), (t1 - t.0) / 10.0),
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(desc)
        .x_label_formatter(&x_formatter)
        .y_label_formatter(&y_formatter);
    if let Some(d) = y_desc {
        mesh.y_desc(d);
    }
    mesh.draw().map_err(|e| plot_err(path, e))?;
    Ok(chart)
}

/// A tick's text for ticks about `step` apart on an axis reaching `scale` from zero: `0`
/// within 1e-9 of the scale from zero; fixed decimals (as many as the step needs) for a
/// scale from 0.01 to 1e5; else scientific, with as many digits as the step needs.
pub fn tick_text(v: f64, scale: f64, step: f64) -> String {
    if v.abs() <= scale * 1e-9 {
        return "0".to_string();
    }
    let step = if step > 0.0 && step.is_finite() {
        step
    } else {
        scale.max(f64::MIN_POSITIVE)
    };
    if (1e-2..1e5).contains(&scale) {
        let d = (-step.log10().floor()).clamp(0.0, 9.0) as usize;
        format!("{v:.d$}")
    } else {
        let d = (scale / step).log10().ceil().clamp(1.0, 8.0) as usize;
        format!("{v:.d$e}")
    }
}

/// The x range of points (x, value, sigma) and the y range of their 1-sigma band, padded by
/// 5 % (at least 1e-9 of the top, so that a flat series still has a height).
fn band_extent<'p>(
    points: impl Iterator<Item = &'p (f64, f64, f64)> + Clone,
) -> ((f64, f64), (f64, f64)) {
    let (x0, x1) = points
        .clone()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (lo, hi) = points.fold((f64::MAX, f64::MIN), |(a, b), p| {
        (a.min(p.1 - p.2), b.max(p.1 + p.2))
    });
    let pad = ((hi - lo) * 0.05).max(hi.abs() * 1e-9).max(1e-300);
    ((x0, x1), (lo - pad, hi + pad))
}

/// A value (blue line) with its 1-sigma band, from points (t, value, sigma) in the chart's
/// units.
/// Buckets of a thinned series (see [`thin`]): twice the plots' width in pixels.
const THIN_BUCKETS: usize = 2000;

/// The points of a series worth drawing: when it has more than 4 points per bucket, per
/// bucket of equal x range the first and last points and those holding the minimum and the
/// maximum of each `keys` value, in their order. A line through them has the full series'
/// envelope at the plot's resolution, and a 10^6-sample arc plots in a few hundred kB.
pub fn thin<T: Copy>(points: &[T], x: impl Fn(&T) -> f64, keys: &[&dyn Fn(&T) -> f64]) -> Vec<T> {
    if points.len() <= 4 * THIN_BUCKETS {
        return points.to_vec();
    }
    let (x0, x1) = (x(&points[0]), x(&points[points.len() - 1]));
    let width = (x1 - x0) / THIN_BUCKETS as f64;
    if width.is_nan() || width <= 0.0 {
        return points.to_vec();
    }
    let mut out = Vec::with_capacity(THIN_BUCKETS * (2 + 2 * keys.len()));
    let mut start = 0;
    while start < points.len() {
        let bucket = ((x(&points[start]) - x0) / width).floor();
        let mut end = start + 1;
        while end < points.len() && ((x(&points[end]) - x0) / width).floor() <= bucket {
            end += 1;
        }
        let mut pick = vec![start, end - 1];
        for key in keys {
            let by = |a: &usize, b: &usize| key(&points[*a]).total_cmp(&key(&points[*b]));
            pick.extend((start..end).min_by(by));
            pick.extend((start..end).max_by(by));
        }
        pick.sort_unstable();
        pick.dedup();
        out.extend(pick.into_iter().map(|i| points[i]));
        start = end;
    }
    out
}

fn draw_band(
    chart: &mut TimeChart<'_, '_>,
    points: &[(f64, f64, f64)],
    path: &Path,
) -> Result<(), OutputError> {
    draw_band_min(chart, points, 0.0, path)
}

/// [`draw_band`] with the band at least `min_half` wide on each side (in y units): a sigma
/// far below a pixel stays visible.
fn draw_band_min(
    chart: &mut TimeChart<'_, '_>,
    points: &[(f64, f64, f64)],
    min_half: f64,
    path: &Path,
) -> Result<(), OutputError> {
    let points = &thin(points, |p| p.0, &[&|p| p.1, &|p| p.1 + p.2, &|p| p.1 - p.2]);
    let widened: Vec<(f64, f64, f64)> = points
        .iter()
        .map(|p| (p.0, p.1, p.2.max(min_half)))
        .collect();
    let points = &widened;
    // Values beyond the axis are drawn at its ends (an SVG is not clipped to the chart).
    let y = chart.as_coord_spec().y_spec().range();
    let clip = |v: f64| v.clamp(y.start, y.end);
    let band: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (p.0, clip(p.1 + p.2)))
        .chain(points.iter().rev().map(|p| (p.0, clip(p.1 - p.2))))
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.2))))
        .map_err(|e| plot_err(path, e))?;
    chart
        .draw_series(LineSeries::new(
            points.iter().map(|p| (p.0, clip(p.1))),
            &BLUE,
        ))
        .map_err(|e| plot_err(path, e))?;
    Ok(())
}

/// Shades intervals `marks` (start s, stop s, label) over the y range `y` of a chart whose
/// time axis (hours) spans `x`: each at least 0.3 % of the axis wide (a burn of minutes on a
/// 15-day arc shows), with its label at the top kept inside the axis when `labels`, and a
/// legend entry of that name when `legend` names one.
fn draw_marks(
    chart: &mut TimeChart<'_, '_>,
    marks: &[(f64, f64, String)],
    x: (f64, f64),
    y: (f64, f64),
    labels: bool,
    legend: Option<&str>,
    path: &Path,
) -> Result<(), OutputError> {
    let orange = RGBColor(255, 165, 0);
    for (k, (a, b, label)) in marks.iter().enumerate() {
        let (a_h, b_h) = (
            a / 3600.0,
            (b / 3600.0).max(a / 3600.0 + (x.1 - x.0) * 0.003),
        );
        let shade = chart
            .draw_series(std::iter::once(Rectangle::new(
                [(a_h, y.0), (b_h, y.1)],
                orange.mix(0.35).filled(),
            )))
            .map_err(|e| plot_err(path, e))?;
        if let (0, Some(name)) = (k, legend) {
            shade.label(name).legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 20, y + 5)], orange.mix(0.4).filled())
            });
        }
        if labels {
            chart
                .draw_series(std::iter::once(Text::new(
                    label.clone(),
                    (a_h.min(x.1 - (x.1 - x.0) * 0.1), y.1 - (y.1 - y.0) * 0.02),
                    ("sans-serif", 13).into_font().color(&RGBColor(160, 80, 0)),
                )))
                .map_err(|e| plot_err(path, e))?;
        }
    }
    Ok(())
}

/// Above this many samples in one panel a series is drawn as its envelope (see
/// [`envelope`]): a line through them would be a solid block on a long arc.
const ENVELOPE_ABOVE: usize = 1500;

/// Columns of an envelope.
const ENVELOPE_COLUMNS: usize = 500;

/// Per column of equal x range: the mean x, the least and greatest value and the mean
/// value of the points (x, value) in it, empty columns left out.
pub fn envelope(points: &[(f64, f64)], columns: usize) -> Vec<(f64, f64, f64, f64)> {
    let (x0, x1) = points
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let width = (x1 - x0) / columns.max(1) as f64;
    if points.is_empty() || width.is_nan() || width <= 0.0 {
        return points.iter().map(|p| (p.0, p.1, p.1, p.1)).collect();
    }
    let mut acc: Vec<(usize, f64, f64, f64, f64)> =
        vec![(0, 0.0, f64::MAX, f64::MIN, 0.0); columns.max(1)];
    for &(x, v) in points {
        let k = (((x - x0) / width) as usize).min(acc.len() - 1);
        let c = &mut acc[k];
        c.0 += 1;
        c.1 += x;
        c.2 = c.2.min(v);
        c.3 = c.3.max(v);
        c.4 += v;
    }
    acc.into_iter()
        .filter(|c| c.0 > 0)
        .map(|c| (c.1 / c.0 as f64, c.2, c.3, c.4 / c.0 as f64))
        .collect()
}

/// Draws a long series (x, value) as its [`envelope`] over [`ENVELOPE_COLUMNS`] columns:
/// the band of each column's extremes in `color` at `alpha`, and the line of its means,
/// whose series is returned for a legend entry.
fn draw_envelope<'c, 'a, 'b>(
    chart: &'c mut TimeChart<'a, 'b>,
    points: &[(f64, f64)],
    color: RGBColor,
    alpha: f64,
    path: &Path,
) -> Result<&'c mut SeriesAnno<'a, SVGBackend<'b>>, OutputError> {
    let env = envelope(points, ENVELOPE_COLUMNS);
    let band: Vec<(f64, f64)> = env
        .iter()
        .map(|c| (c.0, c.2))
        .chain(env.iter().rev().map(|c| (c.0, c.1)))
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(band, color.mix(alpha))))
        .map_err(|e| plot_err(path, e))?;
    chart
        .draw_series(LineSeries::new(env.iter().map(|c| (c.0, c.3)), color))
        .map_err(|e| plot_err(path, e))
}

/// Renders the SVG text of the curvature plot (two panels), `shaded_s` (start, stop, label)
/// marked (manoeuvres). A long series is drawn as its envelope per column with the column
/// means, not as a line.
pub fn curvature_svg(
    arcs: &[CurvatureHistory],
    shaded_s: &[(f64, f64, String)],
    axis: TimeAxis,
    path: &Path,
) -> Result<String, OutputError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 700)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let panels = root.split_evenly((2, 1));
        let series = |f: &dyn Fn(&crate::curvature::CurvatureSample) -> Option<(f64, f64)>| -> Vec<Vec<(f64, f64, f64)>> {
            arcs.iter()
                .map(|h| h.samples.iter().filter_map(|s| f(s).map(|(v, sg)| (s.t_s / 3600.0, v, sg))).collect())
                .collect()
        };
        let kappa = series(&|s| s.kappa_1_km.map(|k| (k, s.sigma_kappa_1_km.unwrap_or(0.0))));
        let rho = series(&|s| s.rho_km.map(|r| (r, s.sigma_rho_km.unwrap_or(0.0))));
        for (panel, (data, label)) in panels.iter().zip([
            (kappa, "curvature kappa (1/km)"),
            (rho, "radius of curvature rho (km)"),
        ]) {
            let all: Vec<&(f64, f64, f64)> = data.iter().flatten().collect();
            if all.is_empty() {
                continue;
            }
            let (t, y) = band_extent(all.iter().copied());
            let unit = if label.contains("1/km") { "1/km" } else { "km" };
            let mut chart = xy_chart(panel, label, 18, XAxis::Time(axis), t, y, Some(unit), path)?;
            draw_marks(&mut chart, shaded_s, t, y, true, None, path)?;
            for arc in &data {
                if arc.len() <= ENVELOPE_ABOVE {
                    draw_band(&mut chart, arc, path)?;
                    continue;
                }
                let xy: Vec<(f64, f64)> = arc.iter().map(|p| (p.0, p.1)).collect();
                draw_envelope(&mut chart, &xy, BLUE, 0.3, path)?;
            }
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    Ok(svg)
}

/// Curvature and radius of curvature of several inputs on one plot (the paper's
/// Figs. 13-14 view): each series (name, its arcs) in its own colour, time in hours from
/// its own first sample, a legend naming them.
pub fn curvature_overlay_svg(
    series: &[(String, Vec<CurvatureHistory>)],
    path: &Path,
) -> Result<String, OutputError> {
    let colors = [BLUE, RED, RGBColor(20, 140, 60), MAGENTA, BLACK, CYAN];
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 700)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let panels = root.split_evenly((2, 1));
        type Pick = fn(&crate::curvature::CurvatureSample) -> Option<f64>;
        let picks: [(Pick, &str, &str); 2] = [
            (|s| s.kappa_1_km, "curvature kappa (1/km)", "1/km"),
            (|s| s.rho_km, "radius of curvature rho (km)", "km"),
        ];
        // The legend where the curves are not: curvature falls outward, its radius rises.
        let corners = [
            SeriesLabelPosition::UpperRight,
            SeriesLabelPosition::LowerRight,
        ];
        for ((panel, (pick, label, unit)), corner) in panels.iter().zip(picks).zip(corners) {
            // Per series, its points (h from its own start, value).
            let data: Vec<Vec<Vec<(f64, f64)>>> = series
                .iter()
                .map(|(_, arcs)| {
                    let t0 = arcs
                        .first()
                        .and_then(|h| h.samples.first())
                        .map_or(0.0, |s| s.t_s);
                    arcs.iter()
                        .map(|h| {
                            h.samples
                                .iter()
                                .filter_map(|s| pick(s).map(|v| ((s.t_s - t0) / 3600.0, v)))
                                .filter(|p| p.1.is_finite())
                                .collect()
                        })
                        .collect()
                })
                .collect();
            let all: Vec<&(f64, f64)> = data.iter().flatten().flatten().collect();
            if all.is_empty() {
                continue;
            }
            let pts: Vec<(f64, f64, f64)> = all.iter().map(|p| (p.0, p.1, 0.0)).collect();
            let (t, y) = band_extent(pts.iter());
            let mut chart = xy_chart(
                panel,
                label,
                18,
                XAxis::Time(TimeAxis { origin: None }),
                t,
                y,
                Some(unit),
                path,
            )?;
            for (k, ((name, _), arcs)) in series.iter().zip(&data).enumerate() {
                let c = colors[k % colors.len()];
                for (j, arc) in arcs.iter().enumerate() {
                    let drawn = chart
                        .draw_series(LineSeries::new(
                            thin(arc, |p| p.0, &[&|p| p.1]),
                            c.stroke_width(2),
                        ))
                        .map_err(|e| plot_err(path, e))?;
                    if j == 0 {
                        drawn.label(name.as_str()).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                        });
                    }
                }
            }
            chart
                .configure_series_labels()
                .position(corner)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(|e| plot_err(path, e))?;
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    Ok(svg)
}

/// Renders an SVG of named time series (time in hours on x).
pub fn series_svg(
    title: &str,
    y_label: &str,
    axis: TimeAxis,
    t_s: &[f64],
    series: &[(&str, Vec<f64>)],
    path: &Path,
) -> Result<String, OutputError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 450)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let t: Vec<f64> = t_s.iter().map(|x| x / 3600.0).collect();
        let (t0, t1) = (
            t.first().copied().unwrap_or(0.0),
            t.last().copied().unwrap_or(1.0),
        );
        let all = series
            .iter()
            .flat_map(|(_, v)| v.iter().copied())
            .filter(|v| v.is_finite());
        let (lo, hi) = all.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
        let (lo, hi) = if lo > hi { (0.0, 1.0) } else { (lo, hi) };
        let pad = ((hi - lo) * 0.05).max(hi.abs() * 1e-9).max(1e-300);
        let mut chart = xy_chart(
            &root,
            title,
            18,
            XAxis::Time(axis),
            (t0, t1),
            (lo - pad, hi + pad),
            Some(y_label),
            path,
        )?;
        let colors = [RED, GREEN, BLUE, BLACK, MAGENTA, CYAN];
        for (k, (name, values)) in series.iter().enumerate() {
            let c = colors[k % colors.len()];
            chart
                .draw_series(LineSeries::new(
                    t.iter().copied().zip(values.iter().copied()),
                    &c,
                ))
                .map_err(|e| plot_err(path, e))?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| plot_err(path, e))?;
        root.present().map_err(|e| plot_err(path, e))?;
    }
    Ok(svg)
}

/// One panel of [`band_panels_svg`]: a label and per arc the points (t_s, value, sigma, raw).
pub struct BandPanel {
    pub label: String,
    /// The y axis' label (quantity and unit).
    pub y_desc: String,
    pub arcs: Vec<Vec<(f64, f64, f64, f64)>>,
}

/// Renders stacked panels of a best estimate with its 1-sigma band (blue), the raw estimate
/// (grey) and shaded intervals (orange, e.g. manoeuvres), time in hours. The y range follows
/// the best estimate and its band, so that a large raw excursion does not flatten it; with
/// `focus` ([`focus_outside`]) only outside the intervals' [`zoom_span`]s, what they hold
/// drawn clipped at the axis' ends.
pub fn band_panels_svg(
    title: &str,
    axis: TimeAxis,
    panels: &[BandPanel],
    shaded_s: &[(f64, f64, String)],
    focus: bool,
    path: &Path,
) -> Result<String, OutputError> {
    let mut svg = String::new();
    {
        let height = 60 + 300 * panels.len() as u32;
        let root = SVGBackend::with_string(&mut svg, (1000, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let root = root
            .titled(title, ("sans-serif", 20))
            .map_err(|e| plot_err(path, e))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        let mut first = true;
        for (area, panel) in areas.iter().zip(panels) {
            let all: Vec<&(f64, f64, f64, f64)> = panel.arcs.iter().flatten().collect();
            if all.is_empty() {
                continue;
            }
            let (t0, t1) = all.iter().fold((f64::MAX, f64::MIN), |(a, b), p| {
                (a.min(p.0 / 3600.0), b.max(p.0 / 3600.0))
            });
            let away = |p: &&&(f64, f64, f64, f64)| {
                !shaded_s.iter().any(|(a, b, _)| {
                    let (lo, hi) = zoom_span(*a, *b, 0.0);
                    p.0 >= lo && p.0 <= hi
                })
            };
            let outside: Vec<&&(f64, f64, f64, f64)> = all.iter().filter(away).collect();
            let ranged: Vec<&(f64, f64, f64, f64)> = if focus && !outside.is_empty() {
                outside.into_iter().copied().collect()
            } else {
                all.clone()
            };
            let (lo, hi) = ranged.iter().fold((f64::MAX, f64::MIN), |(a, b), p| {
                (a.min(p.1 - p.2), b.max(p.1 + p.2))
            });
            let pad = ((hi - lo) * 0.08).max(hi.abs() * 1e-9).max(1e-300);
            let (lo, hi) = (lo - pad, hi + pad);
            let mut chart = xy_chart(
                area,
                &panel.label,
                16,
                XAxis::Time(axis),
                (t0, t1),
                (lo, hi),
                Some(&panel.y_desc),
                path,
            )?;
            draw_marks(
                &mut chart,
                shaded_s,
                (t0, t1),
                (lo, hi),
                first,
                first.then_some("manoeuvre"),
                path,
            )?;
            // A band narrower than a pixel is drawn a pixel wide on each side.
            let min_half = (hi - lo) / f64::from(area.dim_in_pixel().1.max(1));
            for (j, arc) in panel.arcs.iter().enumerate() {
                let clip = |v: f64| v.clamp(lo, hi);
                let grey = RGBColor(150, 150, 150);
                let raw = chart
                    .draw_series(LineSeries::new(
                        thin(arc, |p| p.0, &[&|p| p.3])
                            .iter()
                            .map(|p| (p.0 / 3600.0, clip(p.3))),
                        grey,
                    ))
                    .map_err(|e| plot_err(path, e))?;
                if first && j == 0 {
                    raw.label("raw estimate")
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
                }
                let hours: Vec<(f64, f64, f64)> =
                    arc.iter().map(|p| (p.0 / 3600.0, p.1, p.2)).collect();
                draw_band_min(&mut chart, &hours, min_half, path)?;
            }
            if first {
                // The legend's entries for the estimate and its band (drawn by draw_band).
                chart
                    .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                    .map_err(|e| plot_err(path, e))?
                    .label("estimate")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
                chart
                    .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                    .map_err(|e| plot_err(path, e))?
                    .label("1-sigma band")
                    .legend(|(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 20, y + 5)], BLUE.mix(0.2).filled())
                    });
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperLeft)
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .draw()
                    .map_err(|e| plot_err(path, e))?;
            }
            first = false;
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    Ok(svg)
}

/// Whether a plot of `t0_s..t1_s` should take its y range outside the intervals `marks`:
/// they cover less than 1 % of it (a reboost on a 15-day arc), so that the estimate between
/// them can be read, each interval being shown up close by [`zoom_svg`].
pub fn focus_outside(marks: &[(f64, f64, String)], t0_s: f64, t1_s: f64) -> bool {
    let covered: f64 = marks.iter().map(|(a, b, _)| b - a).sum();
    !marks.is_empty() && covered < 0.01 * (t1_s - t0_s)
}

/// Most manoeuvres [`zoom_svg`] shows, one row each (the page says how many more).
pub const ZOOM_ROWS: usize = 12;

/// The span a zoom panel shows about a manoeuvre `a..b` (s) of samples `step_s` apart: the
/// manoeuvre plus, on each side, its duration, at least 5 minutes and 5 steps.
pub fn zoom_span(a: f64, b: f64, step_s: f64) -> (f64, f64) {
    let margin = (b - a).max(300.0).max(5.0 * step_s);
    (a - margin, b + margin)
}

/// One row per manoeuvre of `marks` (the first [`ZOOM_ROWS`]), the panels side by side,
/// each over the manoeuvre's [`zoom_span`]: the estimate with its band, the raw estimate
/// and the manoeuvre shaded, so that a burn of minutes on a 15-day arc can be read. With
/// no manoeuvre, a short page saying so.
pub fn zoom_svg(
    title: &str,
    axis: TimeAxis,
    panels: &[BandPanel],
    marks: &[(f64, f64, String)],
    path: &Path,
) -> Result<String, OutputError> {
    let mut svg = String::new();
    {
        let rows = marks.len().min(ZOOM_ROWS);
        let height = if rows == 0 {
            80
        } else {
            50 + 260 * rows as u32
        };
        let root = SVGBackend::with_string(&mut svg, (1200, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let root = root
            .titled(title, ("sans-serif", 20))
            .map_err(|e| plot_err(path, e))?;
        if rows == 0 {
            root.draw(&Text::new(
                "no manoeuvre detected",
                (20, 10),
                ("sans-serif", 16).into_font(),
            ))
            .map_err(|e| plot_err(path, e))?;
        }
        let areas = root.split_evenly((rows.max(1), panels.len().max(1)));
        // The median step of the first arc.
        let mut steps: Vec<f64> = panels
            .first()
            .and_then(|p| p.arcs.first())
            .map(|arc| arc.windows(2).map(|w| w[1].0 - w[0].0).collect())
            .unwrap_or_default();
        let step = if steps.is_empty() {
            0.0
        } else {
            let mid = steps.len() / 2;
            *steps.select_nth_unstable_by(mid, f64::total_cmp).1
        };
        for (k, (a, b, label)) in marks.iter().take(rows).enumerate() {
            let (lo_s, hi_s) = zoom_span(*a, *b, step);
            for (j, panel) in panels.iter().enumerate() {
                let area = &areas[k * panels.len() + j];
                let pts: Vec<(f64, f64, f64, f64)> = panel
                    .arcs
                    .iter()
                    .flatten()
                    .filter(|p| p.0 >= lo_s && p.0 <= hi_s)
                    .copied()
                    .collect();
                if pts.is_empty() {
                    continue;
                }
                let t = (pts[0].0 / 3600.0, pts[pts.len() - 1].0 / 3600.0);
                let (lo, hi) = pts.iter().fold((f64::MAX, f64::MIN), |(l, h), p| {
                    (l.min(p.1 - p.2), h.max(p.1 + p.2))
                });
                let pad = ((hi - lo) * 0.08).max(hi.abs() * 1e-9).max(1e-300);
                let y = (lo - pad, hi + pad);
                let caption = format!("{label}: {}", panel.label);
                let mut chart = xy_chart(
                    area,
                    &caption,
                    14,
                    XAxis::Time(axis),
                    t,
                    y,
                    Some(&panel.y_desc),
                    path,
                )?;
                let orange = RGBColor(255, 165, 0);
                // The manoeuvre's span, within the panel's.
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [((a / 3600.0).max(t.0), y.0), ((b / 3600.0).min(t.1), y.1)],
                        orange.mix(0.35).filled(),
                    )))
                    .map_err(|e| plot_err(path, e))?;
                let grey = RGBColor(150, 150, 150);
                chart
                    .draw_series(LineSeries::new(
                        pts.iter().map(|p| (p.0 / 3600.0, p.3.clamp(y.0, y.1))),
                        grey,
                    ))
                    .map_err(|e| plot_err(path, e))?;
                let min_half = (y.1 - y.0) / f64::from(area.dim_in_pixel().1.max(1));
                let hours: Vec<(f64, f64, f64)> =
                    pts.iter().map(|p| (p.0 / 3600.0, p.1, p.2)).collect();
                draw_band_min(&mut chart, &hours, min_half, path)?;
            }
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    Ok(svg)
}

/// One panel of [`residual_svg`]: a label and per arc the points (t_s, value).
pub struct ResidualPanel {
    pub label: String,
    pub arcs: Vec<Vec<(f64, f64)>>,
}

/// Stacked panels of the position residual (observed minus fitted) in `unit`, each
/// sample a dot (a long series: its envelope per column with the column means), the noise
/// level +-sigma of each arc (`noise`: start s, stop s, sigma) dashed in red, manoeuvres
/// shaded.
pub fn residual_svg(
    title: &str,
    axis: TimeAxis,
    unit: &str,
    panels: &[ResidualPanel],
    noise: &[(f64, f64, f64)],
    marks: &[(f64, f64, String)],
    path: &Path,
) -> Result<String, OutputError> {
    let mut svg = String::new();
    {
        let height = 60 + 280 * panels.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (1000, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let root = root
            .titled(title, ("sans-serif", 20))
            .map_err(|e| plot_err(path, e))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        let sigma_max = noise.iter().map(|n| n.2).fold(0.0, f64::max);
        for (k, (area, panel)) in areas.iter().zip(panels).enumerate() {
            let all: Vec<&(f64, f64)> = panel.arcs.iter().flatten().collect();
            if all.is_empty() {
                continue;
            }
            let t = all.iter().fold((f64::MAX, f64::MIN), |(a, b), p| {
                (a.min(p.0 / 3600.0), b.max(p.0 / 3600.0))
            });
            let top = all
                .iter()
                .map(|p| p.1.abs())
                .fold(3.0 * sigma_max, f64::max)
                .max(1e-300);
            let y = (-1.08 * top, 1.08 * top);
            let desc = format!("O-C ({unit})");
            let mut chart = xy_chart(
                area,
                &panel.label,
                16,
                XAxis::Time(axis),
                t,
                y,
                Some(&desc),
                path,
            )?;
            draw_marks(
                &mut chart,
                marks,
                t,
                y,
                false,
                (k == 0).then_some("manoeuvre"),
                path,
            )?;
            let dot = RGBColor(40, 90, 170);
            for (j, arc) in panel.arcs.iter().enumerate() {
                let hours: Vec<(f64, f64)> = arc.iter().map(|p| (p.0 / 3600.0, p.1)).collect();
                let drawn = if hours.len() <= ENVELOPE_ABOVE {
                    chart
                        .draw_series(hours.iter().map(|p| Circle::new(*p, 1, dot.filled())))
                        .map_err(|e| plot_err(path, e))?
                } else {
                    draw_envelope(&mut chart, &hours, dot, 0.4, path)?
                };
                if k == 0 && j == 0 {
                    drawn
                        .label("observed - fitted")
                        .legend(move |(x, y)| Circle::new((x + 10, y), 3, dot.filled()));
                }
            }
            let red = RGBColor(200, 30, 30);
            for (j, (a, b, sigma)) in noise.iter().enumerate() {
                for sign in [1.0, -1.0] {
                    let line = chart
                        .draw_series(DashedLineSeries::new(
                            [(a / 3600.0, sign * sigma), (b / 3600.0, sign * sigma)],
                            6,
                            4,
                            red.stroke_width(2),
                        ))
                        .map_err(|e| plot_err(path, e))?;
                    if k == 0 && j == 0 && sign > 0.0 {
                        let text = tick_text(*sigma, *sigma, sigma / 100.0);
                        line.label(format!("noise +-1 sigma ({text} {unit})"))
                            .legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2))
                            });
                    }
                }
            }
            if k == 0 {
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperLeft)
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .draw()
                    .map_err(|e| plot_err(path, e))?;
            }
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    Ok(svg)
}

/// A screened candidate's demand against its capability: above, the demand (|A^+ c| plus
/// the uncertainty margin) and the largest acceleration the subsystems give together
/// (directions ignored) in `unit`; below, the ratio of required to available acceleration
/// (a direction failure, infinite, drawn at the top of the axis) with the limit 1 dashed;
/// the infeasible intervals (`shaded_s`: start s, stop s, label) shaded in both.
#[allow(clippy::too_many_arguments)]
pub fn demand_svg(
    title: &str,
    axis: TimeAxis,
    unit: AccelUnit,
    t_s: &[f64],
    demand_km_s2: &[f64],
    available_km_s2: &[f64],
    ratio: &[f64],
    shaded_s: &[(f64, f64, String)],
    path: &Path,
) -> Result<String, OutputError> {
    let mut svg = String::new();
    if t_s.is_empty() {
        return Ok(svg);
    }
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 620)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let root = root
            .titled(title, ("sans-serif", 18))
            .map_err(|e| plot_err(path, e))?;
        let panels = root.split_evenly((2, 1));
        let t = (t_s[0] / 3600.0, t_s[t_s.len() - 1] / 3600.0);
        let f = unit.per_km_s2();
        let top = demand_km_s2
            .iter()
            .chain(available_km_s2)
            .filter(|x| x.is_finite())
            .fold(0.0_f64, |a, &b| a.max(b * f))
            .max(1e-300);
        let y = (0.0, top * 1.08);
        let mut chart = xy_chart(
            &panels[0],
            "demand and capability",
            15,
            XAxis::Time(axis),
            t,
            y,
            Some(unit.symbol()),
            path,
        )?;
        draw_marks(&mut chart, shaded_s, t, y, false, Some("infeasible"), path)?;
        let hours = |v: &[f64]| -> Vec<(f64, f64)> {
            thin(
                &t_s.iter()
                    .zip(v)
                    .map(|(a, b)| (a / 3600.0, (b * f).min(y.1)))
                    .collect::<Vec<_>>(),
                |p| p.0,
                &[&|p| p.1],
            )
        };
        let green = RGBColor(20, 140, 60);
        chart
            .draw_series(LineSeries::new(
                hours(available_km_s2),
                green.stroke_width(2),
            ))
            .map_err(|e| plot_err(path, e))?
            .label("capability (largest available)")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], green.stroke_width(2))
            });
        chart
            .draw_series(LineSeries::new(hours(demand_km_s2), &BLUE))
            .map_err(|e| plot_err(path, e))?
            .label("demand")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| plot_err(path, e))?;
        let finite_top = ratio
            .iter()
            .filter(|r| r.is_finite())
            .fold(1.0_f64, |a, &b| a.max(b));
        let y = (0.0, finite_top * 1.15);
        let mut chart = xy_chart(
            &panels[1],
            "required / available (above 1: infeasible; a direction failure at the top)",
            15,
            XAxis::Time(axis),
            t,
            y,
            Some("ratio"),
            path,
        )?;
        draw_marks(&mut chart, shaded_s, t, y, false, None, path)?;
        let r: Vec<(f64, f64)> = t_s
            .iter()
            .zip(ratio)
            .map(|(a, b)| (a / 3600.0, if b.is_finite() { *b } else { y.1 }))
            .collect();
        chart
            .draw_series(LineSeries::new(thin(&r, |p| p.0, &[&|p| p.1]), &BLUE))
            .map_err(|e| plot_err(path, e))?;
        chart
            .draw_series(DashedLineSeries::new(
                [(t.0, 1.0), (t.1, 1.0)],
                6,
                4,
                RED.stroke_width(2),
            ))
            .map_err(|e| plot_err(path, e))?;
        root.present().map_err(|e| plot_err(path, e))?;
    }
    Ok(svg)
}

/// One panel of [`xy_panels_svg`]: a caption and points (x, value, sigma).
pub type XyPanel = (String, Vec<(f64, f64, f64)>);

/// Stacked panels of values with optional 1-sigma bands against one x quantity (a template's
/// curvature and radius of curvature against its variable, for example). Each panel is a
/// caption and points (x, value, sigma); non-finite values are left out.
pub fn xy_panels_svg(x_desc: &str, panels: &[XyPanel], path: &Path) -> Result<String, OutputError> {
    let mut svg = String::new();
    {
        let height = 60 + 320 * panels.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (1000, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        for (area, (label, points)) in areas.iter().zip(panels) {
            let pts: Vec<(f64, f64, f64)> = points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
                .collect();
            if pts.is_empty() {
                continue;
            }
            let (x, y) = band_extent(pts.iter());
            let mut chart = xy_chart(area, label, 18, XAxis::Plain(x_desc), x, y, None, path)?;
            draw_band(&mut chart, &pts, path)?;
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_the_envelope_and_the_ends() {
        // 1e5 samples of a sine with one spike: the thinned series keeps at most
        // 2 + 2 keys points per bucket, the spike, the ends, and the extremes of the sine
        // (both within one bucket's step of +-1).
        let n = 100_000;
        let mut pts: Vec<(f64, f64)> = (0..n)
            .map(|i| (i as f64, (i as f64 * 0.001).sin()))
            .collect();
        pts[54_321].1 = 7.0;
        let out = thin(&pts, |p| p.0, &[&|p| p.1]);
        assert!(out.len() <= THIN_BUCKETS * 4 + 4, "{}", out.len());
        assert!(out.len() >= THIN_BUCKETS, "{}", out.len());
        assert_eq!(out.first(), pts.first());
        assert_eq!(out.last(), pts.last());
        assert!(out.iter().any(|p| p.1 == 7.0));
        let lo = out.iter().map(|p| p.1).fold(f64::MAX, f64::min);
        assert!(lo < -0.999_99, "{lo}");
        assert!(out.windows(2).all(|w| w[0].0 < w[1].0));
        // Short series are left alone.
        assert_eq!(thin(&pts[..100], |p| p.0, &[&|p| p.1]).len(), 100);
    }

    #[test]
    fn the_envelope_holds_every_extreme_per_column() {
        // 10 columns over a sine of 20 periods: each column's range holds its points.
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|i| (i as f64, (i as f64 * 0.01257).sin()))
            .collect();
        let env = envelope(&pts, 10);
        assert_eq!(env.len(), 10);
        for c in &env {
            assert!(c.1 <= c.3 && c.3 <= c.2, "{c:?}");
            assert!(c.1 < -0.99 && c.2 > 0.99, "{c:?}"); // two periods per column
        }
        assert!(env.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn auto_units_keep_the_estimate_below_1e4() {
        // 1e-6 km/s^2 (a 1 mm/s^2 burn) is 1000 µm/s^2; 2e-9 km/s^2 is 2 nm/s^2; 3e-5 km/s^2
        // would be 3e4 µm/s^2, so it is 0.03 m/s^2.
        assert_eq!(AccelUnit::for_extent(1e-6), AccelUnit::UmS2);
        assert_eq!(AccelUnit::for_extent(2e-9), AccelUnit::NmS2);
        assert_eq!(AccelUnit::for_extent(3e-5), AccelUnit::MS2);
        assert_eq!(AccelUnit::for_extent(f64::NAN), AccelUnit::MS2);
        assert_eq!(AccelUnit::KmS2.settle(1e-9), AccelUnit::KmS2);
        for name in AccelUnit::NAMES {
            assert_eq!(AccelUnit::parse(name).map(AccelUnit::name), Some(name));
        }
        assert_eq!(AccelUnit::parse("mm/s2"), None);
    }

    #[test]
    fn calendar_ticks_fall_on_round_times_of_the_origins_scale() {
        // Origin 2024-03-01 00:40:10 UTC, 0.5 h shown from 0: ticks every 5 min at
        // 00:45, 00:50, ... (the first 290 s after the origin), labelled HH:MM.
        let origin = Epoch::from_gregorian(2024, 3, 1, 0, 40, 10, 0, hifitime::TimeScale::UTC);
        let axis = TimeAxis {
            origin: Some(origin),
        };
        let (ticks, step) = axis.ticks(0.0, 0.5);
        assert_eq!(step, 300.0);
        assert!((ticks[0] * 3600.0 - 290.0).abs() < 1e-6, "{ticks:?}");
        assert_eq!(ticks.len(), 6, "{ticks:?}");
        assert_eq!(axis.tick_label(ticks[0], step, 0.5), "00:45");
        assert_eq!(axis.tick_label(ticks[1], step, 0.5), "00:50");
        // 15 days: ticks at midnight every 2 days from the origin's day, labelled MM-DD.
        let (ticks, step) = axis.ticks(0.0, 360.0);
        assert_eq!(step, 172_800.0);
        assert_eq!(axis.tick_label(ticks[0], step, 360.0), "03-03");
        assert!(
            axis.desc(0.0)
                .starts_with("time, UTC (from 2024-03-01 00:40:10")
        );
        // No calendar: hours.
        let hours = TimeAxis { origin: None };
        assert_eq!(hours.desc(0.0), "time (h)");
        assert!(!hours.ticks(0.0, 6.0).0.is_empty());
    }

    #[test]
    fn only_manoeuvres_under_one_percent_of_the_arc_leave_its_scale() {
        // A 210-s reboost on a 15-day arc: the arc's own scale; three 10-min burns on 6 h
        // (8 %): the burns'.
        let reboost = [(1000.0, 1210.0, String::new())];
        assert!(focus_outside(&reboost, 0.0, 15.0 * 86400.0));
        let burns: Vec<(f64, f64, String)> = (0..3)
            .map(|k| (k as f64 * 6000.0, k as f64 * 6000.0 + 600.0, String::new()))
            .collect();
        assert!(!focus_outside(&burns, 0.0, 21600.0));
        assert!(!focus_outside(&[], 0.0, 21600.0));
    }

    #[test]
    fn a_tick_far_from_the_origin_is_labelled_with_its_own_minute() {
        // 417 days out (10008 h), hours as f64 carry ~1e-12 h of rounding: the label is
        // still the tick's, 12:00, not 11:59; and in TT (32.184 s off TAI) too.
        for scale in [hifitime::TimeScale::UTC, hifitime::TimeScale::TT] {
            let origin = Epoch::from_gregorian(2024, 3, 1, 0, 0, 0, 0, scale);
            let axis = TimeAxis {
                origin: Some(origin),
            };
            let (ticks, step) = axis.ticks(10_000.0, 10_030.0);
            assert!(!ticks.is_empty());
            for &t in &ticks {
                let label = axis.tick_label(t, step, 30.0);
                assert!(label.ends_with(":00"), "{label}");
                let nudged = axis.tick_label(t - 1e-12, step, 30.0);
                assert_eq!(nudged, label);
            }
        }
    }

    #[test]
    fn calendar_ticks_stay_round_across_a_leap_second() {
        // 2016-12-31 ends with 23:59:60 UTC. An arc from 12:00 that day over 36 h of elapsed
        // time (to 2017-01-01 23:59:59): ticks every 6 h at 12:00, 18:00, then 00:00 one
        // second later than an 86400-s count would put it, 06:00, 12:00, 18:00, each
        // labelled so; the next midnight is a second past the axis.
        let origin = Epoch::from_gregorian(2016, 12, 31, 12, 0, 0, 0, hifitime::TimeScale::UTC);
        let axis = TimeAxis {
            origin: Some(origin),
        };
        let (ticks, step) = axis.ticks(0.0, 36.0);
        assert_eq!(step, 21_600.0);
        let labels: Vec<String> = ticks
            .iter()
            .map(|&h| axis.tick_label(h, step, 36.0))
            .collect();
        assert_eq!(
            labels,
            [
                "12-31 12:00",
                "12-31 18:00",
                "01-01 00:00",
                "01-01 06:00",
                "01-01 12:00",
                "01-01 18:00"
            ]
        );
        // The midnight after the leap second is 43201 s after the origin.
        assert!((ticks[2] * 3600.0 - 43_201.0).abs() < 1e-6, "{ticks:?}");
        for z in [-1000, 0, 17_000, 20_000, 60_000] {
            let (y, m, d) = civil_from_days(z);
            assert_eq!(days_from_civil(y, m, d), z);
        }
        assert_eq!(
            civil_from_days(days_from_civil(2024, 2, 29) + 1),
            (2024, 3, 1)
        );
    }

    #[test]
    fn a_zoom_shows_the_manoeuvre_and_at_least_five_steps_each_side() {
        assert_eq!(zoom_span(1000.0, 1600.0, 10.0), (400.0, 2200.0));
        assert_eq!(zoom_span(1000.0, 1100.0, 10.0), (700.0, 1400.0));
        assert_eq!(zoom_span(1000.0, 1100.0, 240.0), (-200.0, 2300.0));
    }

    #[test]
    fn a_tick_at_rounding_noise_from_zero_is_zero() {
        assert_eq!(tick_text(-2.118e-22, 1e-6, 1e-7), "0");
        // Scientific below 0.01: as many digits as the step needs.
        assert_eq!(tick_text(2.0e-7, 1e-6, 1e-7), "2.0e-7");
        assert_eq!(tick_text(2.5e-7, 1e-6, 5e-9), "2.500e-7");
        assert_eq!(tick_text(0.0, 0.0, 0.0), "0");
        // Fixed from 0.01 to 1e5: decimals from the step.
        assert_eq!(tick_text(6900.5, 6901.0, 0.1), "6900.5");
        assert_eq!(tick_text(250.0, 500.0, 50.0), "250");
        assert_eq!(tick_text(-1.5, 3.0, 0.3), "-1.5");
    }
}
