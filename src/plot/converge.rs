//! The picture of a converge file (`atwood converge --out`): work against precision, each
//! quantity's error against the wall time on log-log axes, one curve per quantity and per
//! ladder (a CFL number, or a mesh whose step is laddered; per scheme and backend), the
//! observed orders in the legend.

use super::read::H5;
use super::{Picture, PlotError, drawing};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The quantities whose errors a converge file holds (`/converge/error_Q`), in its order.
pub const QUANTITIES: [&str; 4] = ["t_lo", "t_star", "t_kpeak", "alpha"];

/// One curve: a quantity on one ladder.
#[derive(Debug, Clone)]
pub struct Curve {
    /// The quantity (`t_lo`, ...).
    pub quantity: &'static str,
    /// The ladder: `cfl 0.25, shake, cpu` or `400 per L (dt ladder), shake, cpu`.
    pub ladder: String,
    /// `(wall s, relative error)` per rung with both positive and finite, coarse to fine.
    pub points: Vec<(f64, f64)>,
    /// The median of the rungs' observed orders (NaN where none).
    pub order: f64,
}

/// The curves of a converge file.
pub fn curves(h5: &H5) -> Result<Vec<Curve>, PlotError> {
    let texts = |k: &str| h5.texts(&format!("/converge/{k}"));
    let nums = |k: &str| h5.column(&format!("/converge/{k}"));
    let (backend, scheme) = (texts("backend")?, texts("scheme")?);
    let (spl, cfl, wall) = (nums("segments_per_length")?, nums("cfl")?, nums("wall_s")?);
    let ladder_of = |r: usize| {
        let step = if cfl[r].is_finite() {
            format!("cfl {}", super::sweep::num(cfl[r]))
        } else {
            format!("{} per L (dt ladder)", spl[r])
        };
        format!("{step}, {}, {}", scheme[r], backend[r])
    };
    // Each row's ladder, and the ladders in the order of their first rows.
    let ladder: Vec<String> = (0..backend.len()).map(ladder_of).collect();
    let mut ladders: Vec<&String> = Vec::new();
    for l in &ladder {
        if !ladders.contains(&l) {
            ladders.push(l);
        }
    }
    let mut out = Vec::new();
    for q in QUANTITIES {
        let err_path = format!("/converge/error_{q}");
        if !h5.has(&err_path) {
            continue;
        }
        let err = h5.column(&err_path)?;
        let order = nums(&format!("order_{q}")).unwrap_or_else(|_| vec![f64::NAN; err.len()]);
        for &l in &ladders {
            let rows: Vec<usize> = (0..err.len()).filter(|&r| ladder[r] == *l).collect();
            let points: Vec<(f64, f64)> = rows
                .iter()
                .filter(|&&r| err[r] > 0.0 && wall[r] > 0.0 && err[r].is_finite())
                .map(|&r| (wall[r], err[r]))
                .collect();
            let mut orders: Vec<f64> = rows
                .iter()
                .map(|&r| order[r])
                .filter(|o| o.is_finite())
                .collect();
            orders.sort_by(f64::total_cmp);
            let order = if orders.is_empty() {
                f64::NAN
            } else {
                orders[orders.len() / 2]
            };
            if !points.is_empty() {
                out.push(Curve {
                    quantity: q,
                    ladder: l.clone(),
                    points,
                    order,
                });
            }
        }
    }
    Ok(out)
}

/// The work-precision picture.
pub struct ConvergePicture {
    curves: Vec<Curve>,
    /// What the file lacks.
    notes: Vec<String>,
}

impl ConvergePicture {
    /// The picture of the converge file `h5` (`path` names it in errors).
    pub fn new(h5: &H5, path: &Path) -> Result<ConvergePicture, PlotError> {
        let curves = curves(h5)?;
        let mut notes = Vec::new();
        for q in QUANTITIES {
            if !curves.iter().any(|c| c.quantity == q) {
                notes.push(format!("{q}: no rung with a measured error"));
            }
        }
        if curves.is_empty() {
            return Err(PlotError::Nothing {
                path: path.to_path_buf(),
                why: notes.join("; "),
            });
        }
        Ok(ConvergePicture { curves, notes })
    }
}

fn order_text(o: f64) -> String {
    if o.is_finite() {
        format!("{o:.2}")
    } else {
        "-".into()
    }
}

impl Picture for ConvergePicture {
    /// What the picture shows, a line each.
    fn drawn(&self) -> Vec<String> {
        self.curves
            .iter()
            .map(|c| {
                format!(
                    "{} on {}: {} rungs, order {}",
                    c.quantity,
                    c.ladder,
                    c.points.len(),
                    order_text(c.order)
                )
            })
            .collect()
    }

    fn notes(&self) -> &[String] {
        &self.notes
    }

    fn size(&self) -> (u32, u32) {
        (1000, 700)
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        area.fill(&WHITE).map_err(drawing)?;
        let all = || self.curves.iter().flat_map(|c| c.points.iter());
        let fold = |f: fn(&(f64, f64)) -> f64| {
            all()
                .map(f)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v), b.max(v))
                })
        };
        let (x0, x1) = fold(|p| p.0);
        let (y0, y1) = fold(|p| p.1);
        let mut chart = ChartBuilder::on(area)
            .caption("work against precision", ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(
                (x0 / 1.5..x1 * 1.5).log_scale(),
                (y0 / 1.5..y1 * 1.5).log_scale(),
            )
            .map_err(drawing)?;
        chart
            .configure_mesh()
            .x_desc("wall time (s)")
            .y_desc("relative error")
            .x_label_formatter(&|v: &f64| super::sweep::num(*v))
            .y_label_formatter(&|v: &f64| format!("{v:.0e}"))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(drawing)?;
        let colours = super::CURVES;
        let mut ladders: Vec<&str> = Vec::new();
        for c in &self.curves {
            if !ladders.contains(&c.ladder.as_str()) {
                ladders.push(&c.ladder);
            }
        }
        for c in &self.curves {
            let qi = QUANTITIES
                .iter()
                .position(|q| *q == c.quantity)
                .unwrap_or(0);
            let li = ladders.iter().position(|l| *l == c.ladder).unwrap_or(0);
            let colour = colours[qi % colours.len()];
            let label = format!(
                "{} on {}: median order {}",
                c.quantity,
                c.ladder,
                order_text(c.order)
            );
            // Ladders told apart by the line (solid, dashed) and the marker (dot, square).
            if li % 2 == 0 {
                chart
                    .draw_series(LineSeries::new(
                        c.points.iter().copied(),
                        colour.stroke_width(2),
                    ))
                    .map_err(drawing)?;
            } else {
                chart
                    .draw_series(DashedLineSeries::new(
                        c.points.iter().copied(),
                        8,
                        5,
                        colour.stroke_width(2),
                    ))
                    .map_err(drawing)?;
            }
            let marker = |p: (f64, f64)| -> DynElement<'static, DB, (f64, f64)> {
                if li % 2 == 0 {
                    Circle::new(p, 5, colour.filled()).into_dyn()
                } else {
                    TriangleMarker::new(p, 6, colour.filled()).into_dyn()
                }
            };
            chart
                .draw_series(c.points.iter().map(|&p| marker(p)))
                .map_err(drawing)?
                .label(label)
                .legend(move |(x, y)| {
                    if li % 2 == 0 {
                        Circle::new((x + 8, y), 5, colour.filled()).into_dyn()
                    } else {
                        TriangleMarker::new((x + 8, y), 6, colour.filled()).into_dyn()
                    }
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 12))
            .draw()
            .map_err(drawing)
    }
}
