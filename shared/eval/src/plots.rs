//! PNG figures in the style of the paper's figures 11-16.

use crate::run::Trace;
use control::Scheme;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

const SIZE: (u32, u32) = (1200, 700);
/// Plot every n-th control cycle (1 kHz is far more than a figure shows).
const DECIMATE: usize = 10;

#[derive(Debug, thiserror::Error)]
#[error("plot {path}: {message}")]
pub struct PlotError {
    path: String,
    message: String,
}

pub(crate) fn plot_err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

const COLOURS: [RGBColor; 4] = [
    RGBColor(200, 60, 40),
    RGBColor(230, 150, 20),
    RGBColor(40, 110, 200),
    RGBColor(30, 150, 60),
];

/// The colour `s` is drawn in, in every figure.
pub fn colour(s: Scheme) -> RGBColor {
    COLOURS[usize::from(s.code())]
}

type TimeChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Axes over time `0..end_s` with a caption (may be empty) and a y label.
fn time_axes<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    path: &Path,
    caption: &str,
    end_s: f64,
    y: std::ops::Range<f64>,
    y_desc: &str,
) -> Result<TimeChart<'a, 'b>, PlotError> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 26))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..end_s, y)
        .map_err(|e| plot_err(path, e))?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(y_desc)
        .draw()
        .map_err(|e| plot_err(path, e))?;
    Ok(chart)
}

/// Head room above the data, as a share of its span, that keeps the legend
/// clear of it.
const LEGEND_ROOM: f64 = 0.4;

/// The largest finite value of `values`, or `floor` if none is larger.
fn max_or(values: impl Iterator<Item = f64>, floor: f64) -> f64 {
    values.filter(|v| v.is_finite()).fold(floor, f64::max)
}

/// The series' labels, framed on a half-transparent white, top right, in
/// the head room the axes leave ([`LEGEND_ROOM`]).
fn legend<'a, 'b: 'a>(chart: &mut TimeChart<'a, 'b>, path: &Path) -> Result<(), PlotError> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| plot_err(path, e))
}

/// Reference and real distal displacement of DOF-1, with `Phi_L` below
/// (the paper's figures 11-14).
pub fn tracking(path: &Path, scheme: Scheme, trace: &Trace) -> Result<(), PlotError> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let (top, bottom) = root.split_vertically(500);
    let end = trace.time_s.last().copied().unwrap_or(1.0);
    let rows = || (0..trace.time_s.len()).step_by(DECIMATE);
    let caption = format!("{scheme}: reference and distal displacement (DOF-1)");
    let mm = || {
        let rows = trace.chi_ref_m.iter().zip(&trace.chi_out_m);
        rows.flat_map(|(r, o)| [r[0] * 1e3, o[0] * 1e3])
    };
    let (lo_mm, hi_mm) = (-max_or(mm().map(|v| -v), 0.0), max_or(mm(), 7.0));
    let y_mm = lo_mm - 1.0..hi_mm + LEGEND_ROOM * (hi_mm - lo_mm);
    let mut chart = time_axes(&top, path, &caption, end, y_mm, "displacement (mm)")?;
    chart
        .draw_series(LineSeries::new(
            rows().map(|i| (trace.time_s[i], trace.chi_ref_m[i][0] * 1e3)),
            BLACK.stroke_width(2),
        ))
        .map_err(|e| plot_err(path, e))?
        .label("reference")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    chart
        .draw_series(LineSeries::new(
            rows().map(|i| (trace.time_s[i], trace.chi_out_m[i][0] * 1e3)),
            colour(scheme).stroke_width(2),
        ))
        .map_err(|e| plot_err(path, e))?
        .label("distal output")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour(scheme)));
    legend(&mut chart, path)?;
    let phi_deg = max_or(trace.phi_l_rad.iter().map(|p| p.to_degrees()), 200.0);
    let mut phi = time_axes(&bottom, path, "", end, 0.0..1.25 * phi_deg, "Phi_L (deg)")?;
    phi.draw_series(LineSeries::new(
        rows().map(|i| (trace.time_s[i], trace.phi_l_rad[i].to_degrees())),
        BLUE,
    ))
    .map_err(|e| plot_err(path, e))?;
    root.present().map_err(|e| plot_err(path, e))
}

/// Tracking error of DOF-1 for every scheme (the paper's figure 15).
pub fn errors(path: &Path, traces: &[(Scheme, &Trace)]) -> Result<(), PlotError> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let end = traces
        .first()
        .and_then(|t| t.1.time_s.last().copied())
        .unwrap_or(1.0);
    let caption = "Displacement error of DOF-1, all schemes";
    let error_mm = |t: &Trace, i: usize| (t.chi_ref_m[i][0] - t.chi_out_m[i][0]) * 1e3;
    let all = traces
        .iter()
        .flat_map(|&(_, t)| (0..t.time_s.len()).map(move |i| error_mm(t, i).abs()));
    let bound_mm = max_or(all, 2.0) * (1.0 + 2.0 * LEGEND_ROOM);
    let y_mm = -bound_mm..bound_mm;
    let mut chart = time_axes(&root, path, caption, end, y_mm, "reference - output (mm)")?;
    for &(scheme, t) in traces {
        let pts = (0..t.time_s.len())
            .step_by(DECIMATE)
            .map(|i| (t.time_s[i], error_mm(t, i)));
        chart
            .draw_series(LineSeries::new(pts, colour(scheme)))
            .map_err(|e| plot_err(path, e))?
            .label(scheme.name())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour(scheme)));
    }
    legend(&mut chart, path)?;
    root.present().map_err(|e| plot_err(path, e))
}

/// One box plot group: a label and per scheme its MSE values.
pub struct BoxGroup {
    pub label: String,
    pub values: Vec<(Scheme, Vec<f64>)>,
}

/// Box plots of MSE per group and scheme (the paper's figure 16), log scale.
/// Group names and the scheme key sit under the axis, clear of the data.
pub fn boxes(path: &Path, title: &str, groups: &[BoxGroup]) -> Result<(), PlotError> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let all = groups
        .iter()
        .flat_map(|g| g.values.iter().flat_map(|v| v.1.iter().copied()));
    let (lo, hi) = all.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = (lo.max(1e-6).log10().floor(), hi.max(1e-5).log10().ceil());
    let per_group = Scheme::ALL.len() + 1;
    let slots = groups.len() * per_group;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 26))
        .margin(10)
        .x_label_area_size(70)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..slots as f64, lo..hi)
        .map_err(|e| plot_err(path, e))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc("log10 MSE (mm^2)")
        .draw()
        .map_err(|e| plot_err(path, e))?;
    for (gi, g) in groups.iter().enumerate() {
        for (si, (scheme, values)) in g.values.iter().enumerate() {
            let x = (gi * per_group + si) as f64 + 0.5;
            draw_box(&mut chart, path, x, values, colour(*scheme))?;
        }
        let centre = (gi * per_group) as f64 + 0.5 * Scheme::ALL.len() as f64;
        let (px, py) = chart.backend_coord(&(centre, lo));
        let style = TextStyle::from(("sans-serif", 15)).pos(Pos::new(HPos::Center, VPos::Top));
        root.draw_text(&g.label, &style, (px, py + 8))
            .map_err(|e| plot_err(path, e))?;
    }
    let (_, py) = chart.backend_coord(&(0.0, lo));
    scheme_key(&root, path, py + 40)?;
    root.present().map_err(|e| plot_err(path, e))
}

/// One box: quartiles of `values` in log10, the median in black, whiskers
/// to the extremes.
fn draw_box(
    chart: &mut TimeChart<'_, '_>,
    path: &Path,
    x: f64,
    values: &[f64],
    c: RGBColor,
) -> Result<(), PlotError> {
    let mut v: Vec<f64> = values.iter().map(|x| x.max(1e-6).log10()).collect();
    if v.is_empty() {
        return Ok(());
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    let corners = [(x - 0.35, q(0.25)), (x + 0.35, q(0.75))];
    chart
        .draw_series([
            Rectangle::new(corners, c.mix(0.5).filled()),
            Rectangle::new(corners, c.stroke_width(2)),
        ])
        .map_err(|e| plot_err(path, e))?;
    chart
        .draw_series([
            PathElement::new(
                vec![(x - 0.35, q(0.5)), (x + 0.35, q(0.5))],
                BLACK.stroke_width(2),
            ),
            PathElement::new(vec![(x, q(0.0)), (x, q(0.25))], c),
            PathElement::new(vec![(x, q(0.75)), (x, q(1.0))], c),
        ])
        .map_err(|e| plot_err(path, e))?;
    Ok(())
}

/// A row of colour swatches with the schemes' names, centred at pixel row `y`.
fn scheme_key(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    path: &Path,
    y: i32,
) -> Result<(), PlotError> {
    const ENTRY_PX: i32 = 150;
    let style = TextStyle::from(("sans-serif", 15)).pos(Pos::new(HPos::Left, VPos::Center));
    let width = ENTRY_PX * Scheme::ALL.len() as i32;
    let left = (SIZE.0 as i32 - width) / 2;
    for (i, &scheme) in Scheme::ALL.iter().enumerate() {
        let x = left + ENTRY_PX * i as i32;
        root.draw(&Rectangle::new(
            [(x, y - 6), (x + 16, y + 6)],
            colour(scheme).filled(),
        ))
        .map_err(|e| plot_err(path, e))?;
        root.draw_text(scheme.name(), &style, (x + 24, y))
            .map_err(|e| plot_err(path, e))?;
    }
    Ok(())
}

/// Writes figures 11-15 of an experiment into `dir`.
pub fn experiment_figures(
    dir: &Path,
    traces: &[(Scheme, &Trace)],
) -> Result<Vec<std::path::PathBuf>, PlotError> {
    std::fs::create_dir_all(dir).map_err(|e| plot_err(dir, e))?;
    let mut written = vec![];
    for (n, &(scheme, t)) in traces.iter().enumerate() {
        let p = dir.join(format!("fig{}_{}.png", 11 + n, scheme.name()));
        tracking(&p, scheme, t)?;
        written.push(p);
    }
    let p = dir.join("fig15_errors.png");
    errors(&p, traces)?;
    written.push(p);
    Ok(written)
}
