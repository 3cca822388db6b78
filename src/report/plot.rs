//! SVG plots (plotters): curvature and radius of curvature versus time with their 1-sigma
//! bands, as in the paper's mission-planning figures (circles flat, ellipses oscillating,
//! spirals drifting).

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::curvature::CurvatureHistory;
use crate::output::OutputError;

fn plot_err(path: &Path, e: impl std::fmt::Display) -> OutputError {
    OutputError::Unrepresentable {
        path: path.to_path_buf(),
        format: "svg".into(),
        reason: e.to_string(),
    }
}

/// A chart of one drawing area.
type TimeChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The axes every plot here shares: time in hours on x, a value on y with `decimals` in
/// scientific notation, the mesh drawn.
#[allow(clippy::too_many_arguments)]
fn time_chart<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    caption_size: u32,
    t: (f64, f64),
    y: (f64, f64),
    y_desc: Option<&str>,
    decimals: usize,
    path: &Path,
) -> Result<TimeChart<'a, 'b>, OutputError> {
    xy_chart(
        area,
        caption,
        caption_size,
        "time (h)",
        t,
        y,
        y_desc,
        decimals,
        path,
    )
}

/// [`time_chart`] with any quantity on x.
#[allow(clippy::too_many_arguments)]
fn xy_chart<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    caption_size: u32,
    x_desc: &str,
    t: (f64, f64),
    y: (f64, f64),
    y_desc: Option<&str>,
    decimals: usize,
    path: &Path,
) -> Result<TimeChart<'a, 'b>, OutputError> {
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .caption(caption, ("sans-serif", caption_size))
        .x_label_area_size(35)
        .y_label_area_size(90)
        .build_cartesian_2d(t.0..t.1.max(t.0 + 1e-9), y.0..y.1)
        .map_err(|e| plot_err(path, e))?;
    // A tick within 1e-9 of the axis' scale from zero is zero (plotters' tick arithmetic
    // leaves values such as -2.1e-22 there).
    let scale = y.0.abs().max(y.1.abs());
    let formatter = move |v: &f64| tick_text(*v, scale, decimals);
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_desc).y_label_formatter(&formatter);
    if let Some(d) = y_desc {
        mesh.y_desc(d);
    }
    mesh.draw().map_err(|e| plot_err(path, e))?;
    Ok(chart)
}

/// A y tick's text: `0` within 1e-9 of `scale` from zero, else scientific with `decimals`.
pub fn tick_text(v: f64, scale: f64, decimals: usize) -> String {
    if v.abs() <= scale * 1e-9 {
        "0".to_string()
    } else {
        format!("{v:.decimals$e}")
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
    let band: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (p.0, p.1 + p.2))
        .chain(points.iter().rev().map(|p| (p.0, p.1 - p.2)))
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.2))))
        .map_err(|e| plot_err(path, e))?;
    chart
        .draw_series(LineSeries::new(points.iter().map(|p| (p.0, p.1)), &BLUE))
        .map_err(|e| plot_err(path, e))?;
    Ok(())
}

/// Shades intervals `marks` (start s, stop s, label) over the y range `y` of a chart whose
/// time axis (hours) spans `x`: each at least 0.3 % of the axis wide (a burn of minutes on a
/// 15-day arc shows), with its label at the top kept inside the axis when `labels`, and a
/// legend entry "manoeuvre" when `legend`.
fn draw_marks(
    chart: &mut TimeChart<'_, '_>,
    marks: &[(f64, f64, String)],
    x: (f64, f64),
    y: (f64, f64),
    labels: bool,
    legend: bool,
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
        if k == 0 && legend {
            shade.label("manoeuvre").legend(move |(x, y)| {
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

/// Renders the SVG text of the curvature plot (two panels), `shaded_s` (start, stop, label)
/// marked (manoeuvres). A long series is drawn as its envelope per column with the column
/// means, not as a line.
pub fn curvature_svg(
    arcs: &[CurvatureHistory],
    shaded_s: &[(f64, f64, String)],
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
            let mut chart = time_chart(panel, label, 18, t, y, Some(unit), 4, path)?;
            draw_marks(&mut chart, shaded_s, t, y, true, false, path)?;
            for arc in &data {
                if arc.len() <= ENVELOPE_ABOVE {
                    draw_band(&mut chart, arc, path)?;
                    continue;
                }
                let xy: Vec<(f64, f64)> = arc.iter().map(|p| (p.0, p.1)).collect();
                let env = envelope(&xy, ENVELOPE_COLUMNS);
                let band: Vec<(f64, f64)> = env
                    .iter()
                    .map(|c| (c.0, c.2))
                    .chain(env.iter().rev().map(|c| (c.0, c.1)))
                    .collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.3))))
                    .map_err(|e| plot_err(path, e))?;
                chart
                    .draw_series(LineSeries::new(env.iter().map(|c| (c.0, c.3)), &BLUE))
                    .map_err(|e| plot_err(path, e))?;
            }
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    Ok(svg)
}

/// Renders an SVG of named time series (time in hours on x).
pub fn series_svg(
    title: &str,
    y_label: &str,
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
        let mut chart = time_chart(
            &root,
            title,
            18,
            (t0, t1),
            (lo - pad, hi + pad),
            Some(y_label),
            3,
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
/// the best estimate and its band, so that a large raw excursion does not flatten it.
pub fn band_panels_svg(
    title: &str,
    time_axis: &str,
    panels: &[BandPanel],
    shaded_s: &[(f64, f64, String)],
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
            let (lo, hi) = all.iter().fold((f64::MAX, f64::MIN), |(a, b), p| {
                (a.min(p.1 - p.2), b.max(p.1 + p.2))
            });
            let pad = ((hi - lo) * 0.08).max(hi.abs() * 1e-9).max(1e-300);
            let (lo, hi) = (lo - pad, hi + pad);
            let mut chart = xy_chart(
                area,
                &panel.label,
                16,
                time_axis,
                (t0, t1),
                (lo, hi),
                Some(&panel.y_desc),
                3,
                path,
            )?;
            draw_marks(&mut chart, shaded_s, (t0, t1), (lo, hi), first, first, path)?;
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
            let mut chart = xy_chart(area, label, 18, x_desc, x, y, None, 4, path)?;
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
    fn a_tick_at_rounding_noise_from_zero_is_zero() {
        assert_eq!(tick_text(-2.118e-22, 1e-6, 3), "0");
        assert_eq!(tick_text(2.0e-7, 1e-6, 3), "2.000e-7");
        assert_eq!(tick_text(0.0, 0.0, 3), "0");
    }
}
