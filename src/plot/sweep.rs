//! The picture of a sweep file: over two axes of three values or more, the regime map (each
//! run coloured by its regime, marked where its health is not `resolved`, the exact boundary
//! of compression before lift-off over `pi2` and `pi3`) beside a field as colour with its
//! colour bar; otherwise the field against the sweep's longest axis, one curve per value of
//! the other.

use super::read::H5;
use super::{Picture, PlotError, drawing};
use crate::exact::Exact;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use std::path::Path;

/// One axis of a sweep (`/axes/NAME`).
#[derive(Debug, Clone)]
pub struct AxisData {
    /// The swept key (`chain.pi2`).
    pub key: String,
    /// Its name in the file (`pi2`).
    pub name: String,
    /// Its values, in file order.
    pub values: Vec<f64>,
    /// Whether the values are log-spaced (drawn on a log axis).
    pub log: bool,
}

impl AxisData {
    /// The range drawn: the values and half a step beyond each end (a ratio's square root on
    /// a log axis).
    pub fn bounds(&self) -> (f64, f64) {
        let (lo, hi) = finite_range(&self.values);
        let n = self.values.len();
        if self.log {
            let half = (hi / lo).powf(0.5 / (n - 1) as f64);
            (lo / half, hi * half)
        } else if n > 1 && hi > lo {
            let half = 0.5 * (hi - lo) / (n - 1) as f64;
            (lo - half, hi + half)
        } else {
            let half = 0.5 * lo.abs().max(1.0);
            (lo - half, hi + half)
        }
    }

    /// The cell edges around the values (in file order, assumed monotonic): midpoints
    /// (geometric on a log axis), and the bounds at the ends.
    pub fn edges(&self) -> Vec<f64> {
        let (lo, hi) = self.bounds();
        let increasing = self.values.first() <= self.values.last();
        let mut e = vec![if increasing { lo } else { hi }];
        e.extend(self.values.windows(2).map(|w| {
            if self.log {
                (w[0] * w[1]).sqrt()
            } else {
                0.5 * (w[0] + w[1])
            }
        }));
        e.push(if increasing { hi } else { lo });
        e
    }
}

/// A number in at most four significant digits.
pub fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-4 {
        format!("{v:.2e}")
    } else {
        let digits = (3 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    }
}

/// Whether `values` are log-spaced: positive, three or more, a constant ratio other than 1.
pub fn log_spaced(values: &[f64]) -> bool {
    if values.len() < 3 || values.iter().any(|v| v.is_nan() || *v <= 0.0) {
        return false;
    }
    let r = values[1] / values[0];
    (r - 1.0).abs() > 1e-9
        && values
            .windows(2)
            .all(|w| ((w[1] / w[0]) / r - 1.0).abs() < 1e-6)
}

/// A run's class on the regime map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum RegimeClass {
    /// `compressed_before_lift_off`.
    CompressedBeforeLiftOff,
    /// `compressed_after_lift_off`.
    CompressedAfterLiftOff,
    /// `snapped`.
    Snapped,
    /// `lifted_off`: lift-off, no snap.
    LiftedOff,
    /// `no_lift_off`.
    NoLiftOff,
    /// The run did not run (status `not_run`), or its regime is unknown.
    NotRun,
}

impl RegimeClass {
    /// Every class, in the legend's order.
    pub const ALL: [RegimeClass; 6] = [
        RegimeClass::CompressedBeforeLiftOff,
        RegimeClass::CompressedAfterLiftOff,
        RegimeClass::Snapped,
        RegimeClass::LiftedOff,
        RegimeClass::NoLiftOff,
        RegimeClass::NotRun,
    ];

    /// The class of a run of `status` and `regime` (the summary's fields, as stored).
    pub fn of(status: &str, regime: &str) -> RegimeClass {
        use crate::summary::Regime;
        if status == "not_run" {
            return RegimeClass::NotRun;
        }
        match Regime::ALL.iter().find(|r| r.as_str() == regime) {
            Some(Regime::CompressedBeforeLiftOff) => RegimeClass::CompressedBeforeLiftOff,
            Some(Regime::CompressedAfterLiftOff) => RegimeClass::CompressedAfterLiftOff,
            Some(Regime::Snapped) => RegimeClass::Snapped,
            Some(Regime::LiftedOff) => RegimeClass::LiftedOff,
            Some(Regime::NoLiftOff) => RegimeClass::NoLiftOff,
            None => RegimeClass::NotRun,
        }
    }

    /// The legend's name.
    pub fn label(&self) -> &'static str {
        match self {
            RegimeClass::CompressedBeforeLiftOff => "compressed before lift-off",
            RegimeClass::CompressedAfterLiftOff => "compressed after lift-off",
            RegimeClass::Snapped => "snapped",
            RegimeClass::LiftedOff => "lifted off, no snap",
            RegimeClass::NoLiftOff => "no lift-off",
            RegimeClass::NotRun => "not run",
        }
    }

    /// Its colour: the Okabe-Ito palette, told apart with the common colour-vision deficiencies.
    pub fn colour(&self) -> RGBColor {
        match self {
            RegimeClass::CompressedBeforeLiftOff => RGBColor(213, 94, 0),
            RegimeClass::CompressedAfterLiftOff => RGBColor(230, 159, 0),
            RegimeClass::Snapped => RGBColor(0, 114, 178),
            RegimeClass::LiftedOff => RGBColor(0, 158, 115),
            RegimeClass::NoLiftOff => RGBColor(204, 121, 167),
            RegimeClass::NotRun => RGBColor(170, 170, 170),
        }
    }
}

/// How a run's health is marked (none where `resolved`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HealthMark {
    /// `under_resolved`: a ring.
    UnderResolved,
    /// `unconverged`: a cross.
    Unconverged,
    /// `unstable`: a triangle.
    Unstable,
}

impl HealthMark {
    /// Every mark, in the legend's order.
    pub const ALL: [HealthMark; 3] = [
        HealthMark::UnderResolved,
        HealthMark::Unconverged,
        HealthMark::Unstable,
    ];

    /// The mark of a run of `health` (as stored); none for `resolved` or unknown.
    pub fn of(health: &str) -> Option<HealthMark> {
        match health {
            "under_resolved" => Some(HealthMark::UnderResolved),
            "unconverged" => Some(HealthMark::Unconverged),
            "unstable" => Some(HealthMark::Unstable),
            _ => None,
        }
    }

    fn label(&self) -> &'static str {
        match self {
            HealthMark::UnderResolved => "under-resolved (ring)",
            HealthMark::Unconverged => "unconverged (cross)",
            HealthMark::Unstable => "unstable (triangle)",
        }
    }
}

/// What a sweep file holds that its picture draws.
#[derive(Debug, Clone)]
pub struct SweepData {
    /// The axes, first varying slowest.
    pub axes: Vec<AxisData>,
    /// Runs.
    pub n_runs: usize,
    /// Each axis's value for each run (`[axis][run]`).
    pub run_axes: Vec<Vec<f64>>,
    /// Each run's class where the file stores `regime` (and `status`).
    pub classes: Option<Vec<RegimeClass>>,
    /// Each run's health mark where the file stores `health`.
    pub health: Option<Vec<Option<HealthMark>>>,
    /// The numeric summary fields stored per run (`/runs/KEY`, one value each).
    pub fields: Vec<(String, Vec<f64>)>,
    /// The base scene's `t_lo_rtol` (the envelope of `t_lo_rel_err`).
    pub t_lo_rtol: Option<f64>,
}

impl SweepData {
    /// Reads the sweep file `h5` (named `path` in errors).
    pub fn read(h5: &H5, path: &Path) -> Result<SweepData, PlotError> {
        let keys = h5.root_texts("axes").unwrap_or_default();
        let mut axes = Vec::new();
        for key in keys.iter().filter(|k| !k.is_empty()) {
            let name = key.rsplit('.').next().unwrap_or(key).to_string();
            let values = h5.column(&format!("/axes/{name}"))?;
            axes.push(AxisData {
                key: key.clone(),
                log: log_spaced(&values),
                name,
                values,
            });
        }
        let done = h5.column("/runs/done")?;
        let n_runs = done.len();
        let run_axes = axes
            .iter()
            .map(|a| h5.column(&format!("/runs/{}", a.name)))
            .collect::<Result<Vec<_>, _>>()?;
        let status = h5
            .has("/runs/status")
            .then(|| h5.texts("/runs/status"))
            .transpose()?;
        let classes = if h5.has("/runs/regime") {
            let regime = h5.texts("/runs/regime")?;
            Some(
                (0..n_runs)
                    .map(|r| {
                        let st = status.as_ref().map_or("", |s| s[r].as_str());
                        let st = if done[r] == 0.0 { "not_run" } else { st };
                        RegimeClass::of(st, &regime[r])
                    })
                    .collect(),
            )
        } else {
            None
        };
        let health = h5
            .has("/runs/health")
            .then(|| h5.texts("/runs/health"))
            .transpose()?
            .map(|h| h.iter().map(|s| HealthMark::of(s)).collect());
        let mut fields = Vec::new();
        for f in crate::summary::FIELDS {
            let p = format!("/runs/{}", f.name);
            let number = matches!(
                f.store,
                crate::summary::Store::Column | crate::summary::Store::Grid
            );
            if number && h5.has(&p) {
                let (v, shape) = h5.numbers(&p)?;
                if shape.len() == 1 && v.len() == n_runs {
                    fields.push((f.name.to_string(), v));
                }
            }
        }
        let t_lo_rtol = h5
            .root_texts("sweep")
            .ok()
            .and_then(|t| crate::scene::Scene::from_text(path, &t[0], &[]).ok())
            .map(|s| s.t_lo_rtol);
        Ok(SweepData {
            axes,
            n_runs,
            run_axes,
            classes,
            health,
            fields,
            t_lo_rtol,
        })
    }

    /// The field `name`'s values, if stored.
    pub fn field(&self, name: &str) -> Option<&[f64]> {
        self.fields
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }
}

/// Calls `$f(args..., x range, y range)` with each axis as a linear or a log range (plotters'
/// coordinate types differ; the drawing code is generic over them).
macro_rules! on_ranges {
    ($ax:expr, $ay:expr, $f:expr, ($($arg:expr),*)) => {{
        let ((x0, x1), (y0, y1)) = ($ax.bounds(), $ay.bounds());
        match ($ax.log, $ay.log) {
            (false, false) => $f($($arg,)* x0..x1, y0..y1),
            (true, false) => $f($($arg,)* (x0..x1).log_scale(), y0..y1),
            (false, true) => $f($($arg,)* x0..x1, (y0..y1).log_scale()),
            (true, true) => $f($($arg,)* (x0..x1).log_scale(), (y0..y1).log_scale()),
        }
    }};
}

/// Which picture a sweep gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    /// Regime map and field map over two axes of three values or more.
    Maps,
    /// The field against axis `long`, one curve per value of axis `short` (if any).
    Curves { long: usize, short: Option<usize> },
}

/// The picture of a sweep, ready to draw.
pub struct SweepPicture<'a> {
    data: &'a SweepData,
    layout: Layout,
    field: Option<String>,
    /// What the file lacks for this picture.
    notes: Vec<String>,
}

/// The fields of the default choice, in order.
const MAP_FIELDS: [&str; 4] = ["t_star", "t_lo", "alpha", "t_kpeak"];
const CURVE_FIELDS: [&str; 3] = ["t_lo_rel_err", "t_star", "t_lo"];

impl<'a> SweepPicture<'a> {
    /// The picture of `data` with `field` as colour (or on the vertical axis), or the default.
    pub fn new(
        data: &'a SweepData,
        field: Option<&str>,
        path: &Path,
    ) -> Result<SweepPicture<'a>, PlotError> {
        let layout = match data.axes.len() {
            0 => {
                return Err(PlotError::Nothing {
                    path: path.to_path_buf(),
                    why: "a sweep without axes (one run): `atwood run` it for its series".into(),
                });
            }
            1 => Layout::Curves {
                long: 0,
                short: None,
            },
            _ => {
                let (n0, n1) = (data.axes[0].values.len(), data.axes[1].values.len());
                if n0 >= 3 && n1 >= 3 {
                    Layout::Maps
                } else if n0 >= n1 {
                    Layout::Curves {
                        long: 0,
                        short: Some(1),
                    }
                } else {
                    Layout::Curves {
                        long: 1,
                        short: Some(0),
                    }
                }
            }
        };
        let mut notes = Vec::new();
        if data.axes.len() > 2 {
            notes.push(format!(
                "only the first two of {} axes are drawn; the runs of the others overlap",
                data.axes.len()
            ));
        }
        let field = match field {
            Some(f) => {
                if data.field(f).is_none() {
                    let stored: Vec<&str> = data.fields.iter().map(|(n, _)| n.as_str()).collect();
                    return Err(PlotError::Options(format!(
                        "--field {f}: not a numeric field of {}; stored: {}",
                        path.display(),
                        stored.join(", ")
                    )));
                }
                Some(f.to_string())
            }
            None => {
                let order: &[&str] = if layout == Layout::Maps {
                    &MAP_FIELDS
                } else {
                    &CURVE_FIELDS
                };
                let found = order.iter().find(|f| {
                    data.field(f)
                        .is_some_and(|v| v.iter().any(|x| x.is_finite()))
                });
                if found.is_none() {
                    notes.push(format!(
                        "no field to draw: none of {} is stored with a value",
                        order.join(", ")
                    ));
                }
                found.map(|f| f.to_string())
            }
        };
        if layout == Layout::Maps && data.classes.is_none() {
            notes.push("no regime map: the file does not store `regime`".into());
        }
        if data.health.is_none() {
            notes.push("health not marked: the file does not store `health`".into());
        }
        if layout != Layout::Maps && field.is_none() {
            return Err(PlotError::Nothing {
                path: path.to_path_buf(),
                why: notes.join("; "),
            });
        }
        if layout == Layout::Maps && field.is_none() && data.classes.is_none() {
            return Err(PlotError::Nothing {
                path: path.to_path_buf(),
                why: notes.join("; "),
            });
        }
        Ok(SweepPicture {
            data,
            layout,
            field,
            notes,
        })
    }

    /// Which axes are `pi2` and `pi3` (`(i_pi2, i_pi3)`), where the exact boundary is drawn.
    fn boundary_axes(&self) -> Option<(usize, usize)> {
        let find = |k: &str| self.data.axes.iter().take(2).position(|a| a.key == k);
        Some((find("chain.pi2")?, find("chain.pi3")?))
    }

    /// The regime map on `area` over the ranges `xr` (the second axis) and `yr` (the first),
    /// with its legend below.
    fn draw_regimes<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        xr: impl MapRange,
        yr: impl MapRange,
    ) -> Result<(), String> {
        let d = self.data;
        let Some(classes) = &d.classes else {
            return Ok(());
        };
        let (ax, ay) = (&d.axes[1], &d.axes[0]);
        let (plot_area, legend_area) =
            area.split_vertically(area.dim_in_pixel().1.saturating_sub(LEGEND_HEIGHT));
        let mut chart = map_chart(&plot_area, "regime of each run", (ax, xr), (ay, yr))?;
        let at = |r: usize| (d.run_axes[1][r], d.run_axes[0][r]);
        // The legend's entries: a glyph and a text each.
        let mut legend: Vec<(Glyph, String)> = Vec::new();
        for class in RegimeClass::ALL {
            let runs: Vec<usize> = (0..d.n_runs).filter(|&r| classes[r] == class).collect();
            if runs.is_empty() {
                continue;
            }
            let colour = class.colour();
            chart
                .draw_series(runs.iter().map(|&r| Circle::new(at(r), 7, colour.filled())))
                .map_err(drawing)?;
            legend.push((
                Glyph::Dot(colour),
                format!("{} ({})", class.label(), runs.len()),
            ));
        }
        if let Some(health) = &d.health {
            for mark in HealthMark::ALL {
                let runs: Vec<usize> = (0..d.n_runs).filter(|&r| health[r] == Some(mark)).collect();
                if runs.is_empty() {
                    continue;
                }
                let s = BLACK.stroke_width(2);
                chart
                    .draw_series(runs.iter().map(|&r| health_glyph(mark, at(r), s)))
                    .map_err(drawing)?;
                legend.push((
                    Glyph::Health(mark),
                    format!("{} ({})", mark.label(), runs.len()),
                ));
            }
        }
        if let Some((i2, i3)) = self.boundary_axes() {
            let line = boundary_line(&d.axes[i2], &d.axes[i3], i2 == 0);
            chart
                .draw_series(LineSeries::new(line, BLACK.stroke_width(2)))
                .map_err(drawing)?;
            legend.push((
                Glyph::Line(BLACK),
                "exact boundary of compression before lift-off".into(),
            ));
        }
        draw_legend(&legend_area, &legend)
    }

    /// The field as colour over the two axes, with its colour bar, on `area`.
    fn draw_field_map<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        xr: impl MapRange,
        yr: impl MapRange,
    ) -> Result<(), String> {
        let d = self.data;
        let Some(name) = &self.field else {
            return Ok(());
        };
        let values = d.field(name).expect("checked in new");
        let (lo, hi) = finite_range(values);
        let (rest, note_area) =
            area.split_vertically(area.dim_in_pixel().1.saturating_sub(LEGEND_HEIGHT));
        let (map_area, bar_area) =
            rest.split_horizontally(rest.dim_in_pixel().0.saturating_sub(110));
        let (ax, ay) = (&d.axes[1], &d.axes[0]);
        let title = format!("{name} ({})", units_of(name));
        let mut chart = map_chart(&map_area, &title, (ax, xr), (ay, yr))?;
        let (ex, ey) = (ax.edges(), ay.edges());
        let n1 = ax.values.len();
        let cells = (0..d.n_runs.min(ay.values.len() * n1)).map(|r| {
            let (i, j) = (r / n1, r % n1);
            let v = values[r];
            let style = if v.is_finite() {
                colour_of(v, lo, hi).filled()
            } else {
                MISSING.filled()
            };
            Rectangle::new([(ex[j], ey[i]), (ex[j + 1], ey[i + 1])], style)
        });
        chart.draw_series(cells).map_err(drawing)?;
        // Labelled contours, where the grid holds the runs in grid order.
        let mut legend = vec![(Glyph::Square(MISSING), format!("{name} not measured"))];
        if d.n_runs == ay.values.len() * n1 {
            let levels = nice_levels(lo, hi, 6);
            let font = ("sans-serif", 11).into_font().color(&WHITE);
            for &level in &levels {
                let segs = contour_segments(values, ax, ay, level);
                if segs.is_empty() {
                    continue;
                }
                chart
                    .draw_series(
                        segs.iter()
                            .map(|&(a, b)| PathElement::new(vec![a, b], WHITE.stroke_width(1))),
                    )
                    .map_err(drawing)?;
                // The label at the level's middle segment.
                let (a, b) = segs[segs.len() / 2];
                let at = (mid(ax, a.0, b.0), mid(ay, a.1, b.1));
                chart
                    .draw_series(std::iter::once(Text::new(num(level), at, font.clone())))
                    .map_err(drawing)?;
            }
            if !levels.is_empty() {
                legend.push((
                    Glyph::Line(RGBColor(150, 150, 150)),
                    format!("contours of {name}: white, labelled"),
                ));
            }
        }
        if let Some((i2, i3)) = self.boundary_axes() {
            let line = boundary_line(&d.axes[i2], &d.axes[i3], i2 == 0);
            chart
                .draw_series(LineSeries::new(line, BLACK.stroke_width(2)))
                .map_err(drawing)?;
            legend.push((
                Glyph::Line(BLACK),
                "the exact boundary, as on the left".into(),
            ));
        }
        // The colour bar.
        let mut bar = ChartBuilder::on(&bar_area)
            .margin_top(40)
            .margin_bottom(50)
            .margin_right(10)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..1.0, lo..hi.max(lo + f64::EPSILON))
            .map_err(drawing)?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_label_formatter(&|v| num(*v))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(drawing)?;
        let steps = 64;
        bar.draw_series((0..steps).map(|k| {
            let (a, b) = (
                lo + (hi - lo) * k as f64 / steps as f64,
                lo + (hi - lo) * (k + 1) as f64 / steps as f64,
            );
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                colour_of(0.5 * (a + b), lo, hi).filled(),
            )
        }))
        .map_err(drawing)?;
        draw_legend(&note_area, &legend)
    }

    /// The field against the long axis (range `xr`), one curve per value of the short one.
    fn draw_curves<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        long: usize,
        short: Option<usize>,
        xr: impl MapRange,
        _unused: impl MapRange,
    ) -> Result<(), String> {
        let d = self.data;
        let name = self.field.as_ref().expect("checked in new");
        let values = d.field(name).expect("checked in new");
        let ax = &d.axes[long];
        let (mut lo, mut hi) = finite_range(values);
        let envelope = (name == "t_lo_rel_err").then_some(d.t_lo_rtol).flatten();
        if let Some(e) = envelope {
            lo = lo.min(-e);
            hi = hi.max(e);
        }
        let pad = 0.08 * (hi - lo).max(f64::EPSILON);
        let (plot_area, legend_area) =
            area.split_vertically(area.dim_in_pixel().1.saturating_sub(LEGEND_HEIGHT));
        let mut chart = ChartBuilder::on(&plot_area)
            .caption(format!("{name} ({})", units_of(name)), ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(xr, (lo - pad)..(hi + pad))
            .map_err(drawing)?;
        chart
            .configure_mesh()
            .x_desc(axis_desc(ax))
            .x_label_formatter(&|v: &f64| num(*v))
            .y_desc(name.as_str())
            .y_label_formatter(&|y| num(*y))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(drawing)?;
        let mut legend: Vec<(Glyph, String)> = Vec::new();
        let (x0, x1) = ax.bounds();
        if let Some(e) = envelope {
            for y in [-e, e] {
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(x0, y), (x1, y)],
                        6,
                        4,
                        BLACK.stroke_width(1),
                    ))
                    .map_err(drawing)?;
            }
            legend.push((
                Glyph::Dashed(BLACK),
                format!("+-t_lo_rtol = {} (the accuracy the runs ask for)", num(e)),
            ));
        }
        let groups: Vec<(String, Vec<usize>)> = match short {
            None => vec![(ax.name.clone(), (0..d.n_runs).collect())],
            Some(s) => d.axes[s]
                .values
                .iter()
                .map(|&v| {
                    let runs = (0..d.n_runs).filter(|&r| d.run_axes[s][r] == v).collect();
                    (format!("{} = {}", d.axes[s].name, num(v)), runs)
                })
                .collect(),
        };
        let resolved = |r: usize| d.health.as_ref().is_none_or(|h| h[r].is_none());
        for (k, (label, runs)) in groups.iter().enumerate() {
            let colour = super::CURVES[k % super::CURVES.len()];
            let mut pts: Vec<(f64, f64, usize)> = runs
                .iter()
                .filter(|&&r| values[r].is_finite())
                .map(|&r| (d.run_axes[long][r], values[r], r))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    colour.stroke_width(2),
                ))
                .map_err(drawing)?;
            chart
                .draw_series(pts.iter().map(|&(x, y, r)| {
                    let fill = if resolved(r) { colour } else { WHITE };
                    EmptyElement::at((x, y))
                        + Circle::new((0, 0), 5, fill.filled())
                        + Circle::new((0, 0), 5, colour.stroke_width(2))
                }))
                .map_err(drawing)?;
            legend.push((Glyph::Dot(colour), label.clone()));
        }
        let unresolved = (0..d.n_runs).filter(|&r| !resolved(r)).count();
        if unresolved > 0 {
            legend.push((
                Glyph::Ring(BLACK),
                format!("hollow: not resolved ({unresolved} runs; their health says why)"),
            ));
        }
        draw_legend(&legend_area, &legend)
    }
}

/// A range of a map's axis: linear or log, of f64 values, labelled.
pub trait MapRange: AsRangedCoord<Value = f64, CoordDescType: ValueFormatter<f64>> {}

impl<T: AsRangedCoord<Value = f64, CoordDescType: ValueFormatter<f64>>> MapRange for T {}

/// A map's chart on `area`: `x` and `y` each an axis and its range, titled `title`.
#[allow(clippy::type_complexity)]
fn map_chart<'a, DB: DrawingBackend, X: MapRange, Y: MapRange>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    (ax, xr): (&AxisData, X),
    (ay, yr): (&AxisData, Y),
) -> Result<ChartContext<'a, DB, Cartesian2d<X::CoordDescType, Y::CoordDescType>>, String> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(xr, yr)
        .map_err(drawing)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(axis_desc(ax))
        .y_desc(axis_desc(ay))
        .x_label_formatter(&|v: &f64| num(*v))
        .y_label_formatter(&|v: &f64| num(*v))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(drawing)?;
    Ok(chart)
}

/// Pixels below a chart for its legend: six rows of one column.
const LEGEND_HEIGHT: u32 = 116;

/// The colour of a cell whose field was not measured.
const MISSING: RGBColor = RGBColor(225, 225, 225);

/// A legend entry's glyph.
#[derive(Debug, Clone, Copy)]
enum Glyph {
    Dot(RGBColor),
    Ring(RGBColor),
    Square(RGBColor),
    Health(HealthMark),
    Line(RGBColor),
    Dashed(RGBColor),
}

/// The legend on `area`: its entries in two columns, or one where a text is long.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(Glyph, String)],
) -> Result<(), String> {
    let (w, _) = area.dim_in_pixel();
    let col = (w as i32 - 40) / 2;
    let font = ("sans-serif", 13).into_font().color(&BLACK);
    let wide = entries.iter().any(|(_, t)| t.len() > 48) || entries.len() <= 6;
    for (k, (glyph, text)) in entries.iter().enumerate() {
        let (cx, row) = if wide {
            (0, k as i32)
        } else {
            ((k as i32 % 2) * col, k as i32 / 2)
        };
        let (x, y) = (70 + cx, 12 + 18 * row);
        let s = BLACK.stroke_width(2);
        match *glyph {
            Glyph::Dot(c) => area.draw(&Circle::new((x, y), 6, c.filled())),
            Glyph::Ring(c) => area.draw(&Circle::new((x, y), 6, c.stroke_width(2))),
            Glyph::Square(c) => area.draw(&Rectangle::new(
                [(x - 6, y - 6), (x + 6, y + 6)],
                c.filled(),
            )),
            Glyph::Health(m) => area.draw(&health_glyph(m, (x, y), s)),
            Glyph::Line(c) => area.draw(&PathElement::new(
                vec![(x - 9, y), (x + 9, y)],
                c.stroke_width(2),
            )),
            Glyph::Dashed(c) => {
                area.draw(&PathElement::new(
                    vec![(x - 9, y), (x - 3, y)],
                    c.stroke_width(1),
                ))
                .map_err(drawing)?;
                area.draw(&PathElement::new(
                    vec![(x + 3, y), (x + 9, y)],
                    c.stroke_width(1),
                ))
            }
        }
        .map_err(drawing)?;
        area.draw(&Text::new(text.clone(), (x + 16, y - 8), font.clone()))
            .map_err(drawing)?;
    }
    Ok(())
}

impl Picture for SweepPicture<'_> {
    /// What the picture shows, a line each.
    fn drawn(&self) -> Vec<String> {
        let mut out = Vec::new();
        let d = self.data;
        if let (Layout::Maps, Some(classes)) = (self.layout, &d.classes) {
            let counts: Vec<String> = RegimeClass::ALL
                .iter()
                .filter_map(|c| {
                    let n = classes.iter().filter(|x| *x == c).count();
                    (n > 0).then(|| format!("{} {n}", c.label()))
                })
                .collect();
            out.push(format!(
                "regime map of {} runs over {} and {}: {}",
                d.n_runs,
                d.axes[1].name,
                d.axes[0].name,
                counts.join(", ")
            ));
            if self.boundary_axes().is_some() {
                out.push("the exact boundary of compression before lift-off".into());
            }
        }
        if let Some(f) = &self.field {
            match self.layout {
                Layout::Maps => out.push(format!("{f} as colour (viridis)")),
                Layout::Curves { long, short } => out.push(format!(
                    "{f} against {}{}",
                    d.axes[long].name,
                    short.map_or(String::new(), |s| format!(
                        ", one curve per {}",
                        d.axes[s].name
                    ))
                )),
            }
        }
        out
    }

    fn notes(&self) -> &[String] {
        &self.notes
    }

    fn size(&self) -> (u32, u32) {
        match self.layout {
            Layout::Maps => (1300, 560),
            Layout::Curves { .. } => (900, 560),
        }
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        area.fill(&WHITE).map_err(drawing)?;
        match self.layout {
            Layout::Maps => {
                let (ax, ay) = (&self.data.axes[1], &self.data.axes[0]);
                let (left, right) = area.split_horizontally(620);
                if self.data.classes.is_some() {
                    on_ranges!(ax, ay, |a, x, y| self.draw_regimes(a, x, y), (&left))?;
                    on_ranges!(ax, ay, |a, x, y| self.draw_field_map(a, x, y), (&right))
                } else {
                    on_ranges!(ax, ay, |a, x, y| self.draw_field_map(a, x, y), (area))
                }
            }
            Layout::Curves { long, short } => {
                let ax = &self.data.axes[long];
                // The second range is not used (the field's own is taken).
                let flat = AxisData {
                    log: false,
                    ..ax.clone()
                };
                on_ranges!(
                    ax,
                    flat,
                    |a, x, y| self.draw_curves(a, long, short, x, y),
                    (area)
                )
            }
        }
    }
}

/// The mark of a health on the regime map, at `at` (the chart's or the legend's coordinates).
fn health_glyph<DB: DrawingBackend, C: Clone + 'static>(
    mark: HealthMark,
    at: C,
    s: ShapeStyle,
) -> DynElement<'static, DB, C> {
    match mark {
        HealthMark::UnderResolved => Circle::new(at, 10, s).into_dyn(),
        HealthMark::Unconverged => Cross::new(at, 6, s).into_dyn(),
        HealthMark::Unstable => TriangleMarker::new(at, 8, s).into_dyn(),
    }
}

/// The axis's description: its key, `(log)` on a log axis.
fn axis_desc(a: &AxisData) -> String {
    if a.log {
        format!("{} (log scale)", a.key)
    } else {
        a.key.clone()
    }
}

/// The smallest and largest finite values (0 and 1 where there are none).
fn finite_range(v: &[f64]) -> (f64, f64) {
    let (lo, hi) = v
        .iter()
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) }
}

/// At most `n` round levels (1, 2 or 5 times a power of ten apart, the smallest such step that
/// gives no more than `n`) strictly inside `(lo, hi)`, each the nearest f64 to its decimal.
pub fn nice_levels(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if hi <= lo || !lo.is_finite() || !hi.is_finite() || n == 0 {
        return vec![];
    }
    let raw = (hi - lo) / n as f64;
    let e = raw.log10().floor() as i32;
    let (m, e) = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|&m| (m, e))
        .find(|&(m, e)| m * 10f64.powi(e) >= raw)
        .unwrap_or((1.0, e + 1));
    // k m 10^e, divided rather than multiplied by a power below 1 (exact decimals).
    let value = |k: f64| {
        if e < 0 {
            k * m / 10f64.powi(-e)
        } else {
            k * m * 10f64.powi(e)
        }
    };
    let step = value(1.0);
    let mut out = Vec::new();
    let mut k = (lo / step).floor() + 1.0;
    while value(k) < hi {
        if value(k) > lo {
            out.push(value(k));
        }
        k += 1.0;
    }
    out
}

/// An axis coordinate halfway between `a` and `b` (geometric on a log axis).
fn mid(axis: &AxisData, a: f64, b: f64) -> f64 {
    if axis.log {
        (a * b).sqrt()
    } else {
        0.5 * (a + b)
    }
}

/// The segments of the contour `level` of `values` (row-major over the grid: rows the values
/// of `ay`, columns those of `ax`), by marching squares over the cells between neighbouring
/// runs, linear in each axis's drawing scale (log on a log axis). A cell with a missing corner
/// has none; a saddle is split by its centre's mean.
pub fn contour_segments(
    values: &[f64],
    ax: &AxisData,
    ay: &AxisData,
    level: f64,
) -> Vec<((f64, f64), (f64, f64))> {
    let (nx, ny) = (ax.values.len(), ay.values.len());
    let scale = |a: &AxisData, v: f64| if a.log { v.log10() } else { v };
    let unscale = |a: &AxisData, u: f64| if a.log { 10f64.powf(u) } else { u };
    let mut out = Vec::new();
    for i in 0..ny.saturating_sub(1) {
        for j in 0..nx.saturating_sub(1) {
            // Corners counter-clockwise from (j, i): their grid values and positions.
            let c = [(i, j), (i, j + 1), (i + 1, j + 1), (i + 1, j)];
            let v: Vec<f64> = c.iter().map(|&(r, q)| values[r * nx + q]).collect();
            if v.iter().any(|x| !x.is_finite()) {
                continue;
            }
            let pos = |k: usize| {
                let (r, q) = c[k];
                (scale(ax, ax.values[q]), scale(ay, ay.values[r]))
            };
            // The crossing on edge k (corner k to k + 1).
            let cross = |k: usize| {
                let (a, b) = (k, (k + 1) % 4);
                let f = (level - v[a]) / (v[b] - v[a]);
                let (pa, pb) = (pos(a), pos(b));
                let u = (pa.0 + f * (pb.0 - pa.0), pa.1 + f * (pb.1 - pa.1));
                (unscale(ax, u.0), unscale(ay, u.1))
            };
            let above: Vec<bool> = v.iter().map(|&x| x > level).collect();
            let edges: Vec<usize> = (0..4).filter(|&k| above[k] != above[(k + 1) % 4]).collect();
            match edges.len() {
                2 => out.push((cross(edges[0]), cross(edges[1]))),
                4 => {
                    // A saddle: the centre's mean says which corners connect.
                    let centre = 0.25 * v.iter().sum::<f64>();
                    if (centre > level) == above[0] {
                        out.push((cross(0), cross(1)));
                        out.push((cross(2), cross(3)));
                    } else {
                        out.push((cross(3), cross(0)));
                        out.push((cross(1), cross(2)));
                    }
                }
                _ => {}
            }
        }
    }
    out
}

/// Viridis at `v` on `[lo, hi]`.
fn colour_of(v: f64, lo: f64, hi: f64) -> RGBColor {
    let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
    ViridisRGB.get_color(t.clamp(0.0, 1.0) as f32)
}

/// A field's units (the summary's table), `1` where unknown.
fn units_of(name: &str) -> &'static str {
    crate::summary::FIELDS
        .iter()
        .find(|f| f.name == name)
        .map_or("1", |f| f.units)
}

/// The exact boundary of compression before lift-off, `pi3 = compression_boundary(pi2)`, as
/// points of the map (x the second axis, y the first; `pi2_first` where `pi2` is the first),
/// over the `pi2` axis's range (log-spaced on a log axis) and within the `pi3` axis's.
pub fn boundary_line(pi2: &AxisData, pi3: &AxisData, pi2_first: bool) -> Vec<(f64, f64)> {
    let (a, b) = pi2.bounds();
    let (c, e) = pi3.bounds();
    let n = 400;
    (0..=n)
        .filter_map(|k| {
            let u = k as f64 / n as f64;
            let p2 = if pi2.log {
                a * (b / a).powf(u)
            } else {
                a + (b - a) * u
            };
            if p2.is_nan() || p2 <= 0.0 {
                return None;
            }
            let p3 = Exact::compression_boundary(p2);
            (p3 >= c && p3 <= e).then_some(if pi2_first { (p3, p2) } else { (p2, p3) })
        })
        .collect()
}
