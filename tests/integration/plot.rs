//! `atwood plot` and `atwood sweep --plot`: the regime map's classes follow the runs' statuses,
//! the exact compression boundary agrees with the runs' own regimes, SVG and PNG come out whole
//! with what the data asks for, and a file that lacks fields says what it leaves out.

use crate::common;

use atwood::exact::Exact;
use atwood::plot::read::H5;
use atwood::plot::sweep::{RegimeClass, SweepData, log_spaced};
use atwood::summary::Regime;
use std::path::Path;

/// The width and height of the PNG at `path`, decoded whole (a truncated file fails).
fn png_size(path: &Path) -> (u32, u32) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    (info.width, info.height)
}

use common::atwood_ok;

/// Every stored regime has its class and the not-run runs theirs, whatever the regime field
/// holds; an unknown regime is drawn as not run.
#[test]
fn the_regime_map_class_follows_the_status_and_regime() {
    let expect = [
        (
            Regime::CompressedBeforeLiftOff,
            RegimeClass::CompressedBeforeLiftOff,
        ),
        (
            Regime::CompressedAfterLiftOff,
            RegimeClass::CompressedAfterLiftOff,
        ),
        (Regime::Snapped, RegimeClass::Snapped),
        (Regime::LiftedOff, RegimeClass::LiftedOff),
        (Regime::NoLiftOff, RegimeClass::NoLiftOff),
    ];
    assert_eq!(expect.len(), Regime::ALL.len(), "every regime is mapped");
    for (regime, class) in expect {
        assert_eq!(RegimeClass::of("snapped", regime.as_str()), class);
        assert_eq!(RegimeClass::of("compressed", regime.as_str()), class);
        assert_eq!(
            RegimeClass::of("not_run", regime.as_str()),
            RegimeClass::NotRun
        );
    }
    assert_eq!(RegimeClass::of("snapped", "what"), RegimeClass::NotRun);
    // Distinct colours for distinct classes.
    for (i, a) in RegimeClass::ALL.iter().enumerate() {
        for b in &RegimeClass::ALL[i + 1..] {
            assert_ne!(a.colour(), b.colour(), "{a:?} and {b:?}");
        }
    }
    assert!(log_spaced(&[0.02, 0.2, 2.0]) && !log_spaced(&[0.0, 1.0, 2.0]));
    assert!(!log_spaced(&[0.1, 0.2]), "two values: linear");
}

/// A sweep across the exact boundary of compression before lift-off: every run more than one
/// grid step of `pi3` from the boundary is compressed before lift-off exactly where the boundary
/// says so; `sweep --plot` draws its map next to its output, with one marker per run, and the
/// PNG of the same file decodes at the picture's size.
#[test]
fn the_regime_map_and_its_boundary_agree_with_the_runs() {
    let dir = common::tmp();
    // To t = 2: every run reaches its compression (t_c = sqrt((2 + pi pi2) / pi3) <= 1.9)
    // or its lift-off. Each at the resolution its pulley needs (an under-resolved run's regime
    // is the mesh's, not the model's: at 60 per L the runs at pi2 = 0.05 all compress).
    let text = "[chain]\npi2 = 0.1\npi3 = 0.0\n\n[numerics]\nsegments_per_length = 60\n\
                resolution = \"auto\"\nt_end = 2.0\n\n[[sweep.axis]]\nkey = \"chain.pi2\"\nlog = [0.05, 0.5]\nn = 3\n\n\
                [[sweep.axis]]\nkey = \"chain.pi3\"\nlin = [1.0, 3.0]\nn = 5\n";
    std::fs::write(dir.path().join("across.toml"), text).unwrap();
    let said = atwood_ok(
        dir.path(),
        &[
            "sweep",
            "across.toml",
            "--quiet",
            "--backend",
            "cpu",
            "--plot",
        ],
    );
    assert!(said.contains("wrote across.svg"), "{said}");
    assert!(said.contains("exact boundary"), "{said}");

    let h5 = H5::open(&dir.path().join("across.h5")).unwrap();
    let data = SweepData::read(&h5, Path::new("across.h5")).unwrap();
    let classes = data.classes.as_ref().expect("the sweep stores regimes");
    let health = data.health.as_ref().expect("the sweep stores health");
    assert!(
        health.iter().all(|h| h.is_none()),
        "every run resolved: {health:?}"
    );
    let step = 0.5;
    let mut checked = 0;
    for r in 0..data.n_runs {
        let (pi2, pi3) = (data.run_axes[0][r], data.run_axes[1][r]);
        let boundary = Exact::compression_boundary(pi2);
        if (pi3 - boundary).abs() <= step {
            continue;
        }
        checked += 1;
        assert_eq!(
            classes[r] == RegimeClass::CompressedBeforeLiftOff,
            pi3 > boundary,
            "pi2 = {pi2}, pi3 = {pi3}: {:?}, boundary {boundary}",
            classes[r]
        );
    }
    assert!(checked >= 8, "{checked} runs away from the boundary");
    assert!(classes.contains(&RegimeClass::CompressedBeforeLiftOff));
    assert!(
        classes
            .iter()
            .any(|c| *c != RegimeClass::CompressedBeforeLiftOff)
    );

    let svg = std::fs::read_to_string(dir.path().join("across.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    // A dot per run and one per regime in the legend; a ring per under-resolved run and one
    // in the legend.
    let regimes = {
        let mut c = classes.clone();
        c.sort();
        c.dedup();
        c.len()
    };
    let rings = health
        .iter()
        .filter(|h| **h == Some(atwood::plot::sweep::HealthMark::UnderResolved))
        .count();
    let expected = data.n_runs + regimes + rings + usize::from(rings > 0);
    assert_eq!(svg.matches("<circle").count(), expected, "{svg}");
    // The field map: a cell per run.
    assert!(svg.matches("<rect").count() >= data.n_runs);

    let png = dir.path().join("across.png");
    atwood_ok(dir.path(), &["plot", "across.h5", "-o", "across.png"]);
    assert_eq!(png_size(&png), (1300, 560));
    // An existing picture is kept without --force.
    let again = common::atwood_in(dir.path(), &["plot", "across.h5", "-o", "across.png"]);
    assert!(!again.status.success());
    assert!(
        String::from_utf8_lossy(&again.stderr).contains("--force"),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
}

/// A sweep that stores `t_lo` alone over one axis: the field against the axis, with what it
/// cannot draw said; a field it does not store is refused with the ones it does; a picture name
/// that is neither SVG nor PNG is refused before anything is read.
#[test]
fn a_sweep_without_regimes_draws_what_it_has_and_says_what_not() {
    let dir = common::tmp();
    let text = "[chain]\npi2 = 0.2\npi3 = 0.0\n\n[numerics]\nsegments_per_length = 60\n\
                t_end = 0.9\n\n[[sweep.axis]]\nkey = \"chain.pi2\"\nvalues = [0.1, 0.2, 0.4]\n\n\
                [sweep]\nfields = [\"status\", \"t_lo\", \"t_lo_rel_err\"]\n";
    std::fs::write(dir.path().join("tlo.toml"), text).unwrap();
    atwood_ok(
        dir.path(),
        &["sweep", "tlo.toml", "--quiet", "--backend", "cpu"],
    );
    let said = atwood_ok(dir.path(), &["plot", "tlo.h5"]);
    assert!(said.contains("t_lo_rel_err against pi2"), "{said}");
    assert!(said.contains("not drawn: health not marked"), "{said}");
    let svg = std::fs::read_to_string(dir.path().join("tlo.svg")).unwrap();
    // Two markers' circles per run (fill and ring) and the legend's dot.
    assert_eq!(svg.matches("<circle").count(), 2 * 3 + 1, "{svg}");

    let out = common::atwood_in(
        dir.path(),
        &["plot", "tlo.h5", "--field", "t_star", "-o", "x.svg"],
    );
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("--field t_star") && e.contains("t_lo_rel_err"),
        "{e}"
    );
    assert!(!dir.path().join("x.svg").exists());

    let out = common::atwood_in(dir.path(), &["plot", "tlo.h5", "-o", "x.pdf"]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("x.pdf") && e.contains(".svg or .png"), "{e}");
}

/// `run --out --plot` (the reference scene, 400 per L: its blow-up is fitted): the run's four
/// panels, one line per shape snapshot and per collapse profile in the SVG; `plot --movie`: a
/// GIF with a frame per snapshot; the phases of the motion in order. A run file without series
/// draws what its summary holds and says what not.
#[test]
fn a_run_is_drawn_with_its_blow_up_shapes_and_movie() {
    use atwood::plot::run::{RunData, phase_at};
    let dir = common::tmp();
    let scene = common::sweep_file("reference.toml");
    let scene = scene.to_str().unwrap();
    let said = atwood_ok(
        dir.path(),
        &[
            "run",
            scene,
            "--set",
            "output.series=[\"kbar\", \"shape\", \"collapse\"]",
            "--out",
            "run.h5",
            "--plot",
        ],
    );
    for what in [
        "wrote run.svg",
        "Kbar_6 against t* - t",
        "shapes over the pulley",
        "collapse profiles",
    ] {
        assert!(said.contains(what), "{what}: {said}");
    }
    let data = RunData::read(&H5::open(&dir.path().join("run.h5")).unwrap()).unwrap();
    let (shapes, profiles) = (
        data.shapes.as_ref().unwrap().0.len(),
        data.collapse.as_ref().unwrap().0.len(),
    );
    assert!(
        shapes > 10 && profiles > 0,
        "{shapes} shapes, {profiles} profiles"
    );
    let svg = std::fs::read_to_string(dir.path().join("run.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    // A line per snapshot and per profile, the series, the power law, the local exponents.
    assert!(
        svg.matches("<polyline").count() >= shapes + profiles + 3,
        "{svg}"
    );
    // The power law passes through the window's end.
    let c = data.prefactor();
    let k_end = c * (data.t_star - data.window[1]).powf(-data.alpha);
    assert!((k_end / data.window_kbar[1] - 1.0).abs() < 1e-12);

    // The phases, in order over the snapshots.
    let phases: Vec<&str> = data
        .shapes
        .as_ref()
        .unwrap()
        .0
        .iter()
        .map(|&t| phase_at(&data, t))
        .collect();
    assert_eq!(phases[0], "sliding");
    assert_eq!(*phases.last().unwrap(), "snap", "{phases:?}");
    assert!(phases.contains(&"arch"), "{phases:?}");
    let order = |p: &str| {
        ["sliding", "arch", "snap"]
            .iter()
            .position(|q| *q == p)
            .unwrap()
    };
    assert!(
        phases.windows(2).all(|w| order(w[0]) <= order(w[1])),
        "{phases:?}"
    );

    atwood_ok(dir.path(), &["plot", "run.h5", "-o", "run.png"]);
    assert_eq!(png_size(&dir.path().join("run.png")), (1200, 900));
    atwood_ok(dir.path(), &["plot", "run.h5", "--movie", "chain.gif"]);
    let mut decoder = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(dir.path().join("chain.gif")).unwrap())
        .unwrap();
    let mut frames = 0;
    while decoder.read_next_frame().unwrap().is_some() {
        frames += 1;
    }
    assert_eq!(frames, shapes);

    // Without series: the local exponents of the summary alone, and what is not drawn.
    let said = atwood_ok(dir.path(), &["run", scene, "--out", "bare.h5", "--plot"]);
    assert!(said.contains("not drawn: no shapes"), "{said}");
    assert!(said.contains("not drawn: no blow-up"), "{said}");
    let out = common::atwood_in(dir.path(), &["plot", "bare.h5", "--movie", "m.gif"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no shapes"));
    assert!(!dir.path().join("m.gif").exists());
}

/// A converge file: error against wall time, a curve per quantity and ladder with its rungs,
/// the median observed order of each in what `plot` prints.
#[test]
fn a_converge_file_is_drawn_as_work_against_precision() {
    let dir = common::tmp();
    let ladder = "[chain]\npi2 = 0.5\n[numerics]\nsegments_per_length = 50\nt_end = 1.0\n\n\
                  [converge]\nsegments_per_length = [50, 100, 200]\n\
                  reference_segments_per_length = 400\n";
    std::fs::write(dir.path().join("l.toml"), ladder).unwrap();
    atwood_ok(dir.path(), &["converge", "l.toml", "--out", "wp.h5"]);
    let h5 = H5::open(&dir.path().join("wp.h5")).unwrap();
    let curves = atwood::plot::converge::curves(&h5).unwrap();
    // To t = 1 there is a lift-off but no snap: the t_lo curve alone, three rungs.
    assert_eq!(curves.len(), 1, "{curves:?}");
    assert_eq!((curves[0].quantity, curves[0].points.len()), ("t_lo", 3));
    assert!(curves[0].order.is_finite());
    let said = atwood_ok(dir.path(), &["plot", "wp.h5", "-o", "wp.svg"]);
    assert!(
        said.contains("t_lo on cfl 0.5, shake, cpu: 3 rungs, order"),
        "{said}"
    );
    assert!(
        said.contains("not drawn: t_star: no rung with a measured error"),
        "{said}"
    );
    let svg = std::fs::read_to_string(dir.path().join("wp.svg")).unwrap();
    // Three rungs' dots and the legend's.
    assert_eq!(svg.matches("<circle").count(), 4, "{svg}");
    atwood_ok(dir.path(), &["plot", "wp.h5", "-o", "wp.png"]);
    assert_eq!(png_size(&dir.path().join("wp.png")), (1000, 700));
}

/// The contours of a linear field lie on its level lines exactly (marching squares
/// interpolates linearly, on a log axis in the log), cells with a missing corner have none,
/// and the levels are round and inside the range.
#[test]
fn contours_follow_the_level_lines_of_a_linear_field() {
    use atwood::plot::sweep::{AxisData, contour_segments, nice_levels};
    let axis = |name: &str, values: Vec<f64>, log: bool| AxisData {
        key: format!("chain.{name}"),
        name: name.into(),
        values,
        log,
    };
    let ax = axis("pi3", vec![0.0, 1.0, 2.0, 3.0], false);
    let ay = axis("pi2", vec![0.01, 0.1, 1.0], true);
    // f = x + 2 log10(y), rows over y.
    let f = |x: f64, y: f64| x + 2.0 * y.log10();
    let mut values: Vec<f64> = ay
        .values
        .iter()
        .flat_map(|&y| ax.values.iter().map(move |&x| f(x, y)))
        .collect();
    let segs = contour_segments(&values, &ax, &ay, 0.5);
    assert!(segs.len() >= 3, "{segs:?}");
    for (a, b) in &segs {
        for p in [a, b] {
            assert!((f(p.0, p.1) - 0.5).abs() < 1e-12, "{p:?}");
        }
    }
    // A missing value removes the cells around it.
    values[5] = f64::NAN;
    let fewer = contour_segments(&values, &ax, &ay, 0.5);
    assert!(fewer.len() < segs.len(), "{fewer:?}");
    assert_eq!(nice_levels(1.27, 1.98, 6), vec![1.4, 1.6, 1.8]);
    assert_eq!(
        nice_levels(1.27, 1.98, 8),
        vec![1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9]
    );
    assert_eq!(nice_levels(0.0, 1.0, 4), vec![0.5]);
    assert!(nice_levels(1.0, 1.0, 6).is_empty());
}
