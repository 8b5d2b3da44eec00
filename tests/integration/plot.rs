//! `atwood plot` and `atwood sweep --plot`: the regime map's classes follow the runs' statuses,
//! the exact compression boundary agrees with the runs' own regimes, SVG and PNG come out whole
//! with what the data asks for, and a file that lacks fields says what it leaves out.

use crate::common;

use atwood::exact::Exact;
use atwood::plot::read::H5;
use atwood::plot::sweep::{RegimeClass, SweepData, log_spaced};
use atwood::summary::Regime;
use std::path::Path;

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
    let out = common::atwood_in(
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
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout);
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
    let out = common::atwood_in(dir.path(), &["plot", "across.h5", "-o", "across.png"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let reader = decoder.read_info().unwrap();
    assert_eq!((reader.info().width, reader.info().height), (1300, 560));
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
    let out = common::atwood_in(
        dir.path(),
        &["sweep", "tlo.toml", "--quiet", "--backend", "cpu"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = common::atwood_in(dir.path(), &["plot", "tlo.h5"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout);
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
