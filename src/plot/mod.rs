//! Pictures of atwood's files (`atwood plot FILE.h5`): the file's kind decides what is drawn
//! (docs/plots.md). A sweep (`sweep.rs`): its regime map over two axes with the exact boundary
//! of compression before lift-off and a field as colour with contours, or a field against its
//! one long axis. A run (`run.rs`): the blow-up with its fit, the local exponent, the shapes,
//! the collapse profiles, and the chain in motion as a GIF. A converge file (`converge.rs`):
//! work against precision.
//!
//! SVG by default; PNG where the output's name ends in `.png`, its text drawn with the font
//! bundled in this folder (DejaVu Sans, `DejaVuSans-LICENSE.txt`), so that no system font
//! package is needed. Every picture is written atomically, and an existing file only with
//! `--force`. What a file does not hold is said (`Plotted::notes`), not an error: a picture of
//! a sweep without regimes draws its field alone.

pub mod converge;
pub mod run;

pub use crate::store::read;
pub mod sweep;

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Four colours of the Okabe-Ito palette (blue, vermillion, bluish green, reddish purple),
/// told apart with the common colour-vision deficiencies: curves of different things.
pub const CURVES: [RGBColor; 4] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
];

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The input could not be read, or is not one of atwood's files.
    #[error(transparent)]
    Read(#[from] crate::store::read::ReadError),
    /// The file holds nothing this picture can draw.
    #[error("{path}: nothing to draw: {why}")]
    Nothing {
        /// The input.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// The output name or the options are wrong.
    #[error("{0}")]
    Options(String),
    /// The output may not be written there.
    #[error(transparent)]
    Target(#[from] crate::store::TargetError),
    /// Drawing or writing failed.
    #[error("{path}: {what}")]
    Write {
        /// The output.
        path: PathBuf,
        /// What went wrong.
        what: String,
    },
}

/// What `atwood plot` is asked for.
#[derive(Debug, Clone, Default)]
pub struct PlotOptions {
    /// The picture (`.svg` or `.png`); default: the input's name with `.svg`.
    pub out: Option<PathBuf>,
    /// The summary field drawn as colour (a sweep); default `t_star` where it is stored.
    pub field: Option<String>,
    /// Instead of the picture, the chain in motion as a GIF here (a run file with shapes).
    pub movie: Option<PathBuf>,
    /// Replace an existing picture.
    pub force: bool,
}

impl PlotOptions {
    /// The default picture at `out` (`--plot` of `run` and `sweep`).
    pub fn picture(out: PathBuf, force: bool) -> PlotOptions {
        PlotOptions {
            out: Some(out),
            force,
            ..Default::default()
        }
    }
}

/// What was drawn.
#[derive(Debug, Clone)]
pub struct Plotted {
    /// The picture written.
    pub out: PathBuf,
    /// What the picture shows, one line each.
    pub drawn: Vec<String>,
    /// What the file does not hold and the picture therefore leaves out, one line each.
    pub notes: Vec<String>,
}

/// The picture's format, from its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Scalable vector graphics (text as text).
    Svg,
    /// A bitmap (text drawn with the bundled font).
    Png,
}

impl Format {
    /// The format of `path` by its extension (`.svg`, `.png`).
    pub fn of(path: &Path) -> Result<Format, PlotError> {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("svg") => Ok(Format::Svg),
            Some(e) if e.eq_ignore_ascii_case("png") => Ok(Format::Png),
            _ => Err(PlotError::Options(format!(
                "{}: a picture's name ends in .svg or .png",
                path.display()
            ))),
        }
    }
}

/// The picture's default name: the input's with `.svg`.
pub fn default_out(input: &Path) -> PathBuf {
    input.with_extension("svg")
}

/// Draws the picture that fits `input` (its kind is read from the file), or its movie.
pub fn plot(input: &Path, opts: &PlotOptions) -> Result<Plotted, PlotError> {
    if let Some(movie) = &opts.movie {
        return write_movie(input, movie, opts.force);
    }
    let out = opts.out.clone().unwrap_or_else(|| default_out(input));
    let format = Format::of(&out)?;
    crate::store::check_target(&out, opts.force, &[input])?;
    let h5 = read::H5::open(input)?;
    match h5.kind()? {
        read::FileKind::Sweep => {
            let data = sweep::SweepData::read(&h5, input)?;
            let picture = sweep::SweepPicture::new(&data, opts.field.as_deref(), input)?;
            write_picture(format, &picture, out)
        }
        read::FileKind::Run => {
            let data = run::RunData::read(&h5)?;
            write_picture(format, &run::RunPicture::new(&data, input)?, out)
        }
        read::FileKind::Converge => {
            let picture = converge::ConvergePicture::new(&h5, input)?;
            write_picture(format, &picture, out)
        }
    }
}

/// Renders `picture` in `format` and writes it to `out`, atomically; says what it shows and
/// what it leaves out.
fn write_picture(
    format: Format,
    picture: &impl Picture,
    out: PathBuf,
) -> Result<Plotted, PlotError> {
    write_out(&out, &render(format, picture, &out)?)?;
    Ok(Plotted {
        out,
        drawn: picture.drawn(),
        notes: picture.notes().to_vec(),
    })
}

/// Writes `bytes` to `out` atomically ([`crate::store::write_atomic`]).
fn write_out(out: &Path, bytes: &[u8]) -> Result<(), PlotError> {
    crate::store::write_atomic(out, bytes).map_err(|e| PlotError::Write {
        path: out.to_path_buf(),
        what: e.to_string(),
    })
}

/// The chain in motion of the run file `input`, as a GIF at `out`.
fn write_movie(input: &Path, out: &Path, force: bool) -> Result<Plotted, PlotError> {
    if !out
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gif"))
    {
        return Err(PlotError::Options(format!(
            "{}: a movie's name ends in .gif",
            out.display()
        )));
    }
    crate::store::check_target(out, force, &[input])?;
    let h5 = read::H5::open(input)?;
    if h5.kind()? != read::FileKind::Run {
        return Err(PlotError::Options(format!(
            "{}: --movie takes a run file (atwood run --out), with shapes",
            input.display()
        )));
    }
    let data = run::RunData::read(&h5)?;
    write_out(out, &run::movie(&data, input)?)?;
    let frames = data.shapes.as_ref().map_or(0, |s| s.0.len());
    Ok(Plotted {
        out: out.to_path_buf(),
        drawn: vec![format!(
            "{frames} frames of the chain over the pulley, {} ms each, time and phase on each",
            run::FRAME_MS
        )],
        notes: vec![],
    })
}

/// A drawing error as text (plotters' errors carry the backend's type).
pub(crate) fn drawing<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// A picture drawn on either backend.
pub trait Picture {
    /// What it shows, a line each.
    fn drawn(&self) -> Vec<String>;
    /// What the file lacks for it and it leaves out, a line each.
    fn notes(&self) -> &[String];
    /// Its size in pixels.
    fn size(&self) -> (u32, u32);
    /// Draws it on `area`.
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Renders `picture` into the bytes of a file in `format` (`out` names it in errors).
fn render(format: Format, picture: &impl Picture, out: &Path) -> Result<Vec<u8>, PlotError> {
    let size = picture.size();
    let failed = |what: String| PlotError::Write {
        path: out.to_path_buf(),
        what,
    };
    register_font();
    match format {
        Format::Svg => {
            let mut text = String::new();
            {
                let area = SVGBackend::with_string(&mut text, size).into_drawing_area();
                picture.draw(&area).map_err(failed)?;
                area.present().map_err(|e| failed(drawing(e)))?;
            }
            Ok(text.into_bytes())
        }
        Format::Png => {
            let mut rgb = vec![0u8; 3 * size.0 as usize * size.1 as usize];
            {
                let area = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
                picture.draw(&area).map_err(failed)?;
                area.present().map_err(|e| failed(drawing(e)))?;
            }
            let mut bytes = Vec::new();
            let mut enc = png::Encoder::new(&mut bytes, size.0, size.1);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().map_err(|e| failed(e.to_string()))?;
            w.write_image_data(&rgb)
                .map_err(|e| failed(e.to_string()))?;
            w.finish().map_err(|e| failed(e.to_string()))?;
            Ok(bytes)
        }
    }
}

/// The bundled font, registered once as plotters' `sans-serif` (PNG text; SVG text names the
/// family and leaves the glyphs to the viewer).
pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is bundled and valid: a failure here is a build defect.
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("DejaVuSans.ttf"),
        )
        .map_err(|_| ())
        .expect("the bundled font loads");
    });
}
