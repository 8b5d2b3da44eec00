//! The picture of a run file (`atwood run --out`): four panels. The blow-up, `Kbar_6` against
//! `t* - t` on log axes with the fitted power law and its window shaded; the local exponent
//! against `t* - t`; the chain's shapes over the pulley (drawn to scale) at the stored
//! snapshots, those at lift-off and at the snap marked; the collapse profiles `kappa / Kbar`
//! against the rescaled arc length. A panel whose data the run did not record says so.

use super::read::H5;
use super::{Picture, PlotError, drawing};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

/// Curves taken at times: the times and, for each, its points.
pub type Timed = (Vec<f64>, Vec<Vec<(f64, f64)>>);

/// What a run file holds that its picture draws (`/run0000`).
#[derive(Debug, Clone, Default)]
pub struct RunData {
    /// `pi2`, the pulley's radius (L).
    pub pi2: f64,
    /// Segments per L: nodes `0..=n` are the free side at rest.
    pub segments_per_length: f64,
    /// Status and regime (texts).
    pub status: String,
    /// Measured times: lift-off, snap (`t*`), `NaN` where not measured.
    pub t_lo: f64,
    /// The fitted snapping time.
    pub t_star: f64,
    /// The fitted exponent, its window `[t_from, t_to]` and `Kbar_6` at both ends.
    pub alpha: f64,
    /// The fit window.
    pub window: [f64; 2],
    /// `Kbar_6` at the window's ends.
    pub window_kbar: [f64; 2],
    /// `(t* - t, local exponent)` rows.
    pub alpha_local: Vec<(f64, f64)>,
    /// `series/t` and `series/kbar`, where recorded.
    pub kbar: Option<(Vec<f64>, Vec<f64>)>,
    /// Shape snapshots: times and node positions (`[snapshot][node]`).
    pub shapes: Option<Timed>,
    /// Collapse profiles: times and `(stilde, kappa / Kbar)` per profile.
    pub collapse: Option<Timed>,
}

impl RunData {
    /// Reads run 0 of the run file `h5`.
    pub fn read(h5: &H5) -> Result<RunData, PlotError> {
        let g = "/run0000";
        let one = |k: &str| -> Result<f64, PlotError> {
            let p = format!("{g}/summary/{k}");
            Ok(if h5.has(&p) {
                h5.column(&p)?.first().copied().unwrap_or(f64::NAN)
            } else {
                f64::NAN
            })
        };
        let two = |k: &str| -> Result<[f64; 2], PlotError> {
            let p = format!("{g}/summary/{k}");
            let v = if h5.has(&p) { h5.column(&p)? } else { vec![] };
            Ok([
                v.first().copied().unwrap_or(f64::NAN),
                v.get(1).copied().unwrap_or(f64::NAN),
            ])
        };
        let status = {
            let p = format!("{g}/summary/status");
            if h5.has(&p) {
                h5.texts(&p)?.into_iter().next().unwrap_or_default()
            } else {
                String::new()
            }
        };
        let alpha_local = {
            let p = format!("{g}/summary/alpha_local");
            if h5.has(&p) {
                let v = h5.column(&p)?;
                v.chunks_exact(2).map(|c| (c[0], c[1])).collect()
            } else {
                vec![]
            }
        };
        let kbar = if h5.has(&format!("{g}/series/kbar")) {
            Some((
                h5.column(&format!("{g}/series/t"))?,
                h5.column(&format!("{g}/series/kbar"))?,
            ))
        } else {
            None
        };
        let shapes = if h5.has(&format!("{g}/shape/x")) {
            let t = h5.column(&format!("{g}/shape/t"))?;
            let (x, shape) = h5.numbers(&format!("{g}/shape/x"))?;
            let n = shape.get(1).copied().unwrap_or(0);
            let snaps = x
                .chunks_exact(2 * n.max(1))
                .map(|s| s.chunks_exact(2).map(|p| (p[0], p[1])).collect())
                .collect();
            Some((t, snaps))
        } else {
            None
        };
        let collapse = if h5.has(&format!("{g}/collapse/stilde")) {
            let t = h5.column(&format!("{g}/collapse/t"))?;
            let (s, shape) = h5.numbers(&format!("{g}/collapse/stilde"))?;
            let k = h5.column(&format!("{g}/collapse/kappa_over_kbar"))?;
            let n = shape.get(1).copied().unwrap_or(0).max(1);
            let profiles = s
                .chunks_exact(n)
                .zip(k.chunks_exact(n))
                .map(|(s, k)| s.iter().copied().zip(k.iter().copied()).collect())
                .collect();
            Some((t, profiles))
        } else {
            None
        };
        Ok(RunData {
            pi2: one("pi2")?,
            segments_per_length: one("segments_per_length")?,
            status,
            t_lo: one("t_lo")?,
            t_star: one("t_star")?,
            alpha: one("alpha")?,
            window: two("alpha_window")?,
            window_kbar: two("alpha_window_kbar")?,
            alpha_local,
            kbar,
            shapes,
            collapse,
        })
    }

    /// The fitted power law's prefactor: `Kbar_6 = c (t* - t)^-alpha` through the window's end.
    pub fn prefactor(&self) -> f64 {
        self.window_kbar[1] * (self.t_star - self.window[1]).powf(self.alpha)
    }

    /// The blow-up's points `(t* - t, Kbar_6)` before `t*` (positive both).
    pub fn blow_up(&self) -> Vec<(f64, f64)> {
        let Some((t, k)) = &self.kbar else {
            return vec![];
        };
        t.iter()
            .zip(k)
            .filter(|&(&t, &k)| t < self.t_star && k > 0.0)
            .map(|(&t, &k)| (self.t_star - t, k))
            .collect()
    }
}

/// The picture of a run, ready to draw.
pub struct RunPicture<'a> {
    data: &'a RunData,
    /// What the file lacks for this picture.
    notes: Vec<String>,
}

impl<'a> RunPicture<'a> {
    /// The picture of `data` (`path` names the file in errors).
    pub fn new(data: &'a RunData, path: &Path) -> Result<RunPicture<'a>, PlotError> {
        let mut notes = Vec::new();
        let fitted = data.t_star.is_finite() && data.alpha.is_finite();
        if data.kbar.is_none() {
            notes.push("no blow-up: the run did not record `kbar` (output.series)".into());
        } else if !fitted {
            notes.push("no fitted power law: the run has no fitted t* and alpha".into());
        }
        if data.alpha_local.is_empty() {
            notes.push("no local exponent: none measured".into());
        }
        if data.shapes.is_none() {
            notes.push("no shapes: the run did not record `shape`".into());
        }
        if data.collapse.is_none() {
            notes.push("no collapse profiles: the run did not record `collapse`".into());
        }
        let nothing = (data.kbar.is_none() || !fitted)
            && data.alpha_local.is_empty()
            && data.shapes.is_none()
            && data.collapse.is_none();
        if nothing {
            return Err(PlotError::Nothing {
                path: path.to_path_buf(),
                why: format!(
                    "{}; run it again with output.series = [\"kbar\", \"shape\", \"collapse\"]",
                    notes.join("; ")
                ),
            });
        }
        Ok(RunPicture { data, notes })
    }

    fn draw_blow_up<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), String> {
        let d = self.data;
        let pts = d.blow_up();
        if pts.is_empty() || !d.alpha.is_finite() {
            return say(area, "blow-up: no Kbar series or no fitted t*");
        }
        let (x0, x1) = positive_range(pts.iter().map(|p| p.0));
        let (y0, y1) = positive_range(pts.iter().map(|p| p.1));
        let mut chart = ChartBuilder::on(area)
            .caption("blow-up: Kbar_6 against t* - t", ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
            .map_err(drawing)?;
        chart
            .configure_mesh()
            .x_desc("t* - t (sqrt(L/a))")
            .x_label_formatter(&|v: &f64| super::sweep::num(*v))
            .y_label_formatter(&|v: &f64| super::sweep::num(*v))
            .y_desc("Kbar_6")
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(drawing)?;
        // The fit window, shaded.
        let (w0, w1) = (d.t_star - d.window[1], d.t_star - d.window[0]);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(w0.max(x0), y0), (w1.min(x1), y1)],
                RGBColor(0, 114, 178).mix(0.12).filled(),
            )))
            .map_err(drawing)?
            .label(format!(
                "fit window [{:.4}, {:.4}]",
                d.window[0], d.window[1]
            ))
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 16, y + 5)],
                    RGBColor(0, 114, 178).mix(0.3).filled(),
                )
            });
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), BLACK.stroke_width(1)))
            .map_err(drawing)?
            .label("Kbar_6 (series)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK));
        let c = d.prefactor();
        let law: Vec<(f64, f64)> = (0..=60)
            .map(|k| {
                let s = x0 * (x1 / x0).powf(k as f64 / 60.0);
                (s, c * s.powf(-d.alpha))
            })
            .filter(|p| p.1 >= y0 && p.1 <= y1)
            .collect();
        let orange = RGBColor(213, 94, 0);
        chart
            .draw_series(LineSeries::new(law, orange.stroke_width(2)))
            .map_err(drawing)?
            .label(format!("(t* - t)^-alpha, alpha = {:.4}", d.alpha))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], orange.stroke_width(2))
            });
        legend(&mut chart)
    }

    fn draw_local_exponent<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), String> {
        let d = self.data;
        let pts: Vec<(f64, f64)> = d
            .alpha_local
            .iter()
            .copied()
            .filter(|p| p.0 > 0.0 && p.1.is_finite())
            .collect();
        if pts.is_empty() {
            return say(area, "local exponent: none measured");
        }
        let (x0, x1) = positive_range(pts.iter().map(|p| p.0));
        let ys = pts
            .iter()
            .map(|p| p.1)
            .chain(d.alpha.is_finite().then_some(d.alpha));
        let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
        let pad = 0.1 * (hi - lo).max(0.05);
        let mut chart = ChartBuilder::on(area)
            .caption(
                "local exponent -d ln Kbar_6 / d ln(t* - t)",
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d((x0..x1).log_scale(), (lo - pad)..(hi + pad))
            .map_err(drawing)?;
        chart
            .configure_mesh()
            .x_desc("t* - t (sqrt(L/a))")
            .x_label_formatter(&|v: &f64| super::sweep::num(*v))
            .y_desc("local exponent")
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(drawing)?;
        let blue = RGBColor(0, 114, 178);
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), blue.stroke_width(2)))
            .map_err(drawing)?;
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, blue.filled())))
            .map_err(drawing)?
            .label("local exponent")
            .legend(move |(x, y)| Circle::new((x + 8, y), 4, blue.filled()));
        if d.alpha.is_finite() {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x0, d.alpha), (x1, d.alpha)],
                    6,
                    4,
                    BLACK.stroke_width(1),
                ))
                .map_err(drawing)?
                .label(format!("fitted alpha = {:.4}", d.alpha))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK));
        }
        legend(&mut chart)
    }

    fn draw_shapes<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let d = self.data;
        let Some((times, snaps)) = &d.shapes else {
            return say(area, "shapes: not recorded");
        };
        let mut chart = shape_chart(area, d, "shapes over the pulley (to scale)")?;
        let (t_first, t_last) = (times[0], *times.last().unwrap_or(&times[0]));
        let marked = |t: f64| nearest(times, t);
        let i_lo = d.t_lo.is_finite().then(|| marked(d.t_lo));
        let i_snap = Some(times.len() - 1);
        for (i, (t, shape)) in times.iter().zip(snaps).enumerate() {
            let u = if t_last > t_first {
                (t - t_first) / (t_last - t_first)
            } else {
                0.0
            };
            let colour = ViridisRGB.get_color(u as f32);
            let width = if Some(i) == i_lo || Some(i) == i_snap {
                3
            } else {
                1
            };
            chart
                .draw_series(LineSeries::new(
                    shape.iter().copied(),
                    colour.stroke_width(width),
                ))
                .map_err(drawing)?;
        }
        if let Some(i) = i_lo {
            let c = ViridisRGB
                .get_color(((times[i] - t_first) / (t_last - t_first).max(f64::EPSILON)) as f32);
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(drawing)?
                .label(format!(
                    "t = {:.3}, nearest t_LO = {:.3} (thick)",
                    times[i], d.t_lo
                ))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(3))
                });
        }
        let c = ViridisRGB.get_color(1.0);
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(drawing)?
            .label(format!(
                "t = {t_last:.3}, the last snapshot{} (thick)",
                if d.t_star.is_finite() {
                    format!(", t* = {:.3}", d.t_star)
                } else {
                    String::new()
                }
            ))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(3)));
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(drawing)?
            .label(format!(
                "{} snapshots, coloured by time from {t_first:.2}",
                times.len()
            ));
        legend_at(&mut chart, SeriesLabelPosition::LowerLeft)
    }

    fn draw_collapse<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), String> {
        let d = self.data;
        let Some((times, profiles)) = &d.collapse else {
            return say(area, "collapse profiles: not recorded");
        };
        let finite = || {
            profiles
                .iter()
                .flatten()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
        };
        let y1 = finite().fold(0f64, |m, p| m.max(p.1));
        // The range where some profile holds more than a twentieth of the peak, widened by a
        // fifth: the profile's core (its tails are flat and long).
        let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in finite().filter(|p| p.1 > 0.05 * y1) {
            x0 = x0.min(p.0);
            x1 = x1.max(p.0);
        }
        if x1 <= x0 || x1.is_nan() {
            return say(area, "collapse profiles: empty");
        }
        let margin = 0.2 * (x1 - x0);
        let (x0, x1) = (x0 - margin, x1 + margin);
        let mut chart = ChartBuilder::on(area)
            .caption(
                "collapse: kappa / Kbar_6 against (s - <s>) Kbar_6",
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(x0..x1, 0.0..(1.05 * y1))
            .map_err(drawing)?;
        chart
            .configure_mesh()
            .x_desc("(s - <s>) Kbar_6")
            .y_desc("kappa / Kbar_6")
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(drawing)?;
        let colours = super::CURVES;
        for (k, (t, p)) in times.iter().zip(profiles).enumerate() {
            let c = colours[k % colours.len()];
            // A curve per stretch of measured nodes: no line across a gap.
            for stretch in p.split(|q| !(q.0.is_finite() && q.1.is_finite())) {
                let inside = stretch.iter().copied().filter(|q| q.0 >= x0 && q.0 <= x1);
                chart
                    .draw_series(LineSeries::new(inside, c.stroke_width(1)))
                    .map_err(drawing)?;
            }
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(drawing)?
                .label(format!("t = {t:.5}"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
        }
        legend(&mut chart)
    }
}

impl Picture for RunPicture<'_> {
    /// What the picture shows, a line each.
    fn drawn(&self) -> Vec<String> {
        let d = self.data;
        let mut out = Vec::new();
        if d.kbar.is_some() && d.t_star.is_finite() {
            out.push(format!(
                "Kbar_6 against t* - t (t* = {:.6}), the fit alpha = {:.4} over [{:.4}, {:.4}]",
                d.t_star, d.alpha, d.window[0], d.window[1]
            ));
        }
        if !d.alpha_local.is_empty() {
            out.push(format!("{} local exponents", d.alpha_local.len()));
        }
        if let Some((t, _)) = &d.shapes {
            out.push(format!("{} shapes over the pulley", t.len()));
        }
        if let Some((t, _)) = &d.collapse {
            out.push(format!("{} collapse profiles", t.len()));
        }
        out
    }

    fn notes(&self) -> &[String] {
        &self.notes
    }

    fn size(&self) -> (u32, u32) {
        (1200, 900)
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
        area.fill(&WHITE).map_err(drawing)?;
        let (top, body) = area.split_vertically(30);
        top.draw(&Text::new(
            format!(
                "run: pi2 = {}, status {}",
                super::sweep::num(self.data.pi2),
                self.data.status
            ),
            (10, 6),
            ("sans-serif", 18).into_font(),
        ))
        .map_err(drawing)?;
        let panels = body.split_evenly((2, 2));
        self.draw_blow_up(&panels[0])?;
        self.draw_local_exponent(&panels[1])?;
        self.draw_shapes(&panels[2])?;
        self.draw_collapse(&panels[3])
    }
}

/// A chart for the chain's shapes on `area`: equal scales, framing the pulley (drawn) and the
/// free side's nodes of every snapshot (those of the free side at rest, where the arch forms;
/// the pulled side runs out of the frame), titled `title`.
#[allow(clippy::type_complexity)]
fn shape_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    d: &RunData,
    title: &str,
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>, String> {
    let snaps = d.shapes.as_ref().map_or(&[][..], |s| s.1.as_slice());
    let (w, h) = area.dim_in_pixel();
    let free = if d.segments_per_length.is_finite() {
        d.segments_per_length as usize + 1
    } else {
        usize::MAX
    };
    let (mut x0, mut x1, mut y0, mut y1) = (-d.pi2, d.pi2, -d.pi2, d.pi2);
    for p in snaps.iter().flat_map(|s| s.iter().take(free)) {
        x0 = x0.min(p.0);
        x1 = x1.max(p.0);
        y0 = y0.min(p.1);
        y1 = y1.max(p.1);
    }
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let aspect = (w.saturating_sub(70)) as f64 / (h.saturating_sub(80)) as f64;
    let half_h = (0.5 * (y1 - y0)).max(0.5 * (x1 - x0) / aspect) * 1.05;
    let half_w = half_h * aspect;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d((cx - half_w)..(cx + half_w), (cy - half_h)..(cy + half_h))
        .map_err(drawing)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (L)")
        .y_desc("y (L)")
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(drawing)?;
    let pulley: Vec<(f64, f64)> = (0..=90)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 90.0;
            (d.pi2 * a.cos(), d.pi2 * a.sin())
        })
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(
            pulley,
            RGBColor(200, 200, 200).filled(),
        )))
        .map_err(drawing)?;
    Ok(chart)
}

/// The phase of the motion at `t`: `sliding` before the lift-off, `snap` from the start of the
/// blow-up's fit window (where `Kbar_6` follows its power law), `arch` between.
pub fn phase_at(d: &RunData, t: f64) -> &'static str {
    // Before a lift-off, or with none measured (NaN).
    if t < d.t_lo || d.t_lo.is_nan() {
        "sliding"
    } else if d.t_star.is_finite() && t >= d.window[0] {
        "snap"
    } else {
        "arch"
    }
}

/// Milliseconds a movie frame shows.
pub const FRAME_MS: u16 = 150;

/// The chain in motion: a GIF of `d`'s shape snapshots, one frame each, with the time and the
/// phase ([`phase_at`]) written on it (`path` names the file in errors).
pub fn movie(d: &RunData, path: &Path) -> Result<Vec<u8>, PlotError> {
    let Some((times, snaps)) = &d.shapes else {
        return Err(PlotError::Nothing {
            path: path.to_path_buf(),
            why: "no shapes: run it again with output.series = [\"shape\"] (and a \
                  output.shape_interval for more frames)"
                .into(),
        });
    };
    super::register_font();
    let (w, h) = (640u32, 520u32);
    let failed = |what: String| PlotError::Write {
        path: path.to_path_buf(),
        what,
    };
    let mut bytes = Vec::new();
    {
        let mut enc = gif::Encoder::new(&mut bytes, w as u16, h as u16, &[])
            .map_err(|e| failed(e.to_string()))?;
        enc.set_repeat(gif::Repeat::Infinite)
            .map_err(|e| failed(e.to_string()))?;
        for (t, shape) in times.iter().zip(snaps) {
            let mut rgb = vec![0u8; 3 * (w * h) as usize];
            {
                let area = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
                area.fill(&WHITE).map_err(|e| failed(drawing(e)))?;
                let title = format!("t = {t:.3} sqrt(L/a): {}", phase_at(d, *t));
                let mut chart = shape_chart(&area, d, &title).map_err(failed)?;
                chart
                    .draw_series(LineSeries::new(
                        shape.iter().copied(),
                        RGBColor(0, 114, 178).stroke_width(3),
                    ))
                    .map_err(|e| failed(drawing(e)))?;
                area.present().map_err(|e| failed(drawing(e)))?;
            }
            let mut frame = gif::Frame::from_rgb_speed(w as u16, h as u16, &rgb, 10);
            frame.delay = FRAME_MS / 10;
            enc.write_frame(&frame).map_err(|e| failed(e.to_string()))?;
        }
    }
    Ok(bytes)
}

/// The index of the time in `times` nearest `t`.
fn nearest(times: &[f64], t: f64) -> usize {
    (0..times.len())
        .min_by(|&a, &b| (times[a] - t).abs().total_cmp(&(times[b] - t).abs()))
        .unwrap_or(0)
}

/// The range of the positive values, widened by 10 % on a log scale.
fn positive_range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| *x > 0.0 && x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if lo.is_finite() && hi > lo {
        (lo / 1.1, hi * 1.1)
    } else if lo.is_finite() {
        (lo / 2.0, lo * 2.0)
    } else {
        (0.1, 1.0)
    }
}

/// A panel that says why it is empty.
fn say<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, what: &str) -> Result<(), String> {
    let (_, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        format!("not drawn: {what}"),
        (20, h as i32 / 2),
        ("sans-serif", 16)
            .into_font()
            .color(&RGBColor(120, 120, 120)),
    ))
    .map_err(drawing)?;
    Ok(())
}

/// A chart's legend, in its upper right corner.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<(), String> {
    legend_at(chart, SeriesLabelPosition::UpperRight)
}

/// A chart's legend at `at`.
fn legend_at<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    at: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()
        .map_err(drawing)
}
