use super::*;
use crate::simulate::TruthSample;

fn burn(start_s: f64, stop_s: f64, dv: f64) -> TruthBurn {
    TruthBurn {
        force: None,
        start_s,
        stop_s,
        delta_v_km_s: Some(dv),
        mean_accel_km_s2: None,
        frame: None,
        direction: None,
        thrust_n: None,
        isp_s: None,
    }
}

fn est_burn(start_s: f64, stop_s: f64, dv: f64) -> EstimatedBurn {
    EstimatedBurn {
        start_s,
        stop_s,
        delta_v_km_s: Some(dv),
        sigma_start_s: None,
        sigma_stop_s: None,
        sigma_delta_v_km_s: None,
        arc: Some(0),
    }
}

/// Samples at 0, 10, .., 90 s: truth a_true(t), estimate a_true + `err`, sigma `sigma`.
fn series(
    err: [f64; 3],
    sigma: [f64; 3],
    truth_a: impl Fn(f64) -> [f64; 3],
) -> (Vec<EstimateSample>, Truth) {
    let t: Vec<f64> = (0..10).map(|k| 10.0 * k as f64).collect();
    let est = t
        .iter()
        .enumerate()
        .map(|(k, &t_s)| {
            let a = truth_a(t_s);
            EstimateSample {
                t_s,
                a: [a[0] + err[0], a[1] + err[1], a[2] + err[2]],
                sigma,
                manoeuvre: None,
                arc: 0,
                line: k + 2,
            }
        })
        .collect();
    let truth = Truth {
        samples: t
            .iter()
            .enumerate()
            .map(|(k, &t_s)| TruthSample {
                t_s,
                a: truth_a(t_s),
                line: k + 2,
            })
            .collect(),
        burns: Some(vec![]),
    };
    (est, truth)
}

fn run(
    est: &[EstimateSample],
    burns: &EstimatedBurns,
    truth: &Truth,
    limits: &Limits,
) -> Result<Score, ScoreError> {
    score(
        &Inputs {
            accel_path: Path::new("accel.csv"),
            truth_path: Path::new("truth.csv"),
            estimate: est,
            burns,
            truth,
        },
        limits,
    )
}

fn no_burns() -> EstimatedBurns {
    EstimatedBurns {
        source: BurnSource::Report,
        edge_resolution_s: None,
        burns: vec![],
    }
}

#[test]
fn a_constant_error_has_its_norm_as_rms_and_its_ratio_as_rms_z() {
    // e = (3, 4, 0) e-9: |e| = 5e-9 at every sample, so RMS = 5e-9 exactly (to rounding);
    // sigma 1e-9 on each axis: (e/sigma)^2 = 9, 16, 0, mean 25/3.
    let (est, truth) = series([3e-9, 4e-9, 0.0], [1e-9; 3], |_| [1e-7, -2e-7, 0.0]);
    let s = run(&est, &no_burns(), &truth, &Limits::default()).unwrap();
    let rms = s.regions.whole.rms_km_s2.unwrap();
    assert!((rms - 5e-9).abs() < 1e-22, "{rms:e}");
    let z = s.regions.whole.rms_z.unwrap();
    assert!((z - (25.0f64 / 3.0).sqrt()).abs() < 1e-12, "{z}");
    assert_eq!(s.samples.matched, 10);
    assert_eq!(s.regions.whole.z_terms, 30);
    // No true burns: nothing inside, everything outside, no edges.
    assert_eq!(s.regions.inside.unwrap().samples, 0);
    assert_eq!(s.regions.inside.unwrap().rms_km_s2, None);
    assert_eq!(s.regions.outside.unwrap().samples, 10);
    assert!(s.pass && s.limits.is_empty());
}

#[test]
fn regions_split_at_the_true_edges() {
    // A burn on [30, 60): samples 30, 40, 50 inside. The estimate errs by 2e-9 inside and
    // by 1e-9 outside (x only).
    let (mut est, mut truth) = series([0.0; 3], [1e-9; 3], |_| [0.0; 3]);
    truth.burns = Some(vec![burn(30.0, 60.0, 1e-3)]);
    for s in &mut est {
        s.a[0] = if (30.0..60.0).contains(&s.t_s) {
            2e-9
        } else {
            1e-9
        };
    }
    let limits = Limits {
        edge_tolerance_s: Some(10.0),
        ..Limits::default()
    };
    let s = run(&est, &no_burns(), &truth, &limits).unwrap();
    let (inside, outside) = (s.regions.inside.unwrap(), s.regions.outside.unwrap());
    assert_eq!((inside.samples, outside.samples), (3, 7));
    assert!((inside.rms_km_s2.unwrap() - 2e-9).abs() < 1e-24);
    assert!((outside.rms_km_s2.unwrap() - 1e-9).abs() < 1e-24);
    // Whole: sqrt((3 * 4 + 7 * 1) / 10) e-9.
    assert!((s.regions.whole.rms_km_s2.unwrap() - 1.9f64.sqrt() * 1e-9).abs() < 1e-22);
    // Edges within 10 s of 30 or 60: 20, 30, 40, 50, 60, 70.
    assert_eq!(s.edge_window_s, 10.0);
    assert_eq!(s.regions.edges.unwrap().samples, 6);
    // The burn is not found: the edge limit fails, with the count said.
    assert_eq!(
        (s.burns.found, s.burns.missed, s.burns.false_burns),
        (0, 1, 0)
    );
    assert!(!s.pass);
    assert_eq!(s.failed, ["--edge-tolerance-s"]);
}

#[test]
fn burns_pair_by_overlap_and_the_rest_are_missed_or_false() {
    let (est, mut truth) = series([0.0; 3], [1e-9; 3], |_| [0.0; 3]);
    truth.burns = Some(vec![
        burn(10.0, 40.0, 2e-3),
        burn(50.0, 60.0, 1e-3),
        burn(80.0, 85.0, 1e-3),
    ]);
    let estimated = EstimatedBurns {
        source: BurnSource::Report,
        edge_resolution_s: None,
        burns: vec![
            // Overlaps burn 0 by 28 s and burn 1 by 5 s; burn 0 takes it.
            est_burn(12.0, 55.0, 2.2e-3),
            // Overlaps burn 1 by 4 s only, but burn 1 is free.
            est_burn(56.0, 70.0, 0.9e-3),
            // Overlaps nothing: false.
            est_burn(86.0, 90.0, 1e-3),
        ],
    };
    let limits = Limits {
        edge_tolerance_s: Some(12.0),
        max_dv_error_percent: Some(15.0),
        max_false: Some(1),
        max_missed: Some(0),
        ..Limits::default()
    };
    let s = run(&est, &estimated, &truth, &limits).unwrap();
    let b = &s.burns;
    assert_eq!((b.truth, b.estimated), (Some(3), 3));
    assert_eq!((b.found, b.missed, b.false_burns), (2, 1, 1));
    assert_eq!(b.missed_truth, [2]);
    assert_eq!(b.false_estimates, [2]);
    let m0 = &b.matches[0];
    assert_eq!((m0.truth, m0.estimate, m0.overlap_s), (0, 0, 28.0));
    assert_eq!((m0.start_error_s, m0.stop_error_s), (2.0, 15.0));
    assert!((m0.delta_v_error_percent.unwrap() - 10.0).abs() < 1e-9);
    assert_eq!(m0.edges_within_tolerance, Some(false));
    let m1 = &b.matches[1];
    assert_eq!((m1.truth, m1.estimate), (1, 1));
    assert_eq!((m1.start_error_s, m1.stop_error_s), (6.0, 10.0));
    assert!((m1.delta_v_error_percent.unwrap() + 10.0).abs() < 1e-9);
    assert_eq!(m1.edges_within_tolerance, Some(true));
    // Edge: 15 s > 12 s (and a missed burn); dv: 10 % within 15 % but a burn is missed;
    // false: 1 <= 1; missed: 1 > 0.
    let by = |flag: &str| s.limits.iter().find(|c| c.flag == flag).unwrap().clone();
    assert_eq!(by("--edge-tolerance-s").value, Some(15.0));
    assert!(!by("--edge-tolerance-s").pass);
    assert!(!by("--max-dv-error").pass);
    assert!(by("--max-false").pass);
    assert!(!by("--max-missed").pass);
    assert_eq!(
        s.failed,
        ["--edge-tolerance-s", "--max-dv-error", "--max-missed"]
    );
}

#[test]
fn zero_sigmas_are_exact_or_over_confident() {
    let (mut est, truth) = series([0.0; 3], [1e-9; 3], |_| [1e-8; 3]);
    // Sample 0: sigma_x 0 and no error on x: exact. Sample 1: sigma_y 0 with an error.
    est[0].sigma[0] = 0.0;
    est[1].sigma[1] = 0.0;
    est[1].a[1] += 1e-12;
    let limits = Limits {
        max_rms_z: Some(10.0),
        ..Limits::default()
    };
    let s = run(&est, &no_burns(), &truth, &limits).unwrap();
    assert_eq!((s.samples.zero_sigma, s.samples.overconfident), (2, 1));
    assert_eq!(s.regions.whole.z_terms, 28);
    assert_eq!(s.regions.whole.rms_z, Some(0.0));
    assert_eq!(s.failed, ["--max-rms-z"]);
}

#[test]
fn unmatched_samples_are_counted_and_none_in_common_is_an_error() {
    let (mut est, mut truth) = series([0.0; 3], [1e-9; 3], |_| [0.0; 3]);
    est.remove(0);
    truth.samples.pop();
    // t agrees to 1e-7 s: the same sample.
    est[0].t_s += 1e-7;
    let s = run(&est, &no_burns(), &truth, &Limits::default()).unwrap();
    assert_eq!(
        (
            s.samples.matched,
            s.samples.truth_only,
            s.samples.estimate_only
        ),
        (8, 1, 1)
    );
    for e in &mut est {
        e.t_s += 1000.0;
    }
    let err = run(&est, &no_burns(), &truth, &Limits::default()).unwrap_err();
    assert!(matches!(err, ScoreError::NoCommonSamples { .. }), "{err}");
    assert!(err.to_string().contains("accel.csv"), "{err}");
}

#[test]
fn a_repeated_t_is_a_located_error() {
    let (mut est, truth) = series([0.0; 3], [1e-9; 3], |_| [0.0; 3]);
    est[4].t_s = est[3].t_s + 5e-7;
    let Err(ScoreError::Input(e)) = run(&est, &no_burns(), &truth, &Limits::default()) else {
        panic!("a duplicate t is refused");
    };
    assert_eq!((e.kind, e.line), (InputErrorKind::DuplicateEpoch, 6));
}

#[test]
fn limits_outside_their_domain_and_burn_limits_without_true_burns_are_refused() {
    let (est, mut truth) = series([0.0; 3], [1e-9; 3], |_| [0.0; 3]);
    for bad in [
        Limits {
            max_rms_km_s2: Some(f64::NAN),
            ..Limits::default()
        },
        Limits {
            edge_tolerance_s: Some(-1.0),
            ..Limits::default()
        },
        Limits {
            max_rms_z: Some(f64::INFINITY),
            ..Limits::default()
        },
        Limits {
            min_rms_z: Some(2.0),
            max_rms_z: Some(1.0),
            ..Limits::default()
        },
    ] {
        let e = run(&est, &no_burns(), &truth, &bad).unwrap_err();
        assert!(matches!(e, ScoreError::Setting { .. }), "{e}");
    }
    truth.burns = None;
    let e = run(
        &est,
        &no_burns(),
        &truth,
        &Limits {
            max_missed: Some(0),
            ..Limits::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            ScoreError::NoTruthBurns {
                limit: "--max-missed",
                ..
            }
        ),
        "{e}"
    );
    // Without burns in the truth the regions that need them are unknown, not empty.
    let s = run(&est, &no_burns(), &truth, &Limits::default()).unwrap();
    assert_eq!(s.regions.inside, None);
    assert_eq!(s.burns.truth, None);
}

#[test]
fn rms_limits_pass_at_and_fail_above() {
    let (est, truth) = series([1e-9, 0.0, 0.0], [1e-9; 3], |_| [0.0; 3]);
    let at = |x: f64| Limits {
        max_rms_km_s2: Some(x),
        min_rms_z: Some(0.5),
        ..Limits::default()
    };
    // RMS is 1e-9 (to rounding: limits 1e-6 relative either side); rms_z = sqrt(1/3) = 0.577.
    assert!(
        run(&est, &no_burns(), &truth, &at(1.000001e-9))
            .unwrap()
            .pass
    );
    let s = run(&est, &no_burns(), &truth, &at(0.999999e-9)).unwrap();
    assert_eq!(s.failed, ["--max-rms"]);
    let s = run(
        &est,
        &no_burns(),
        &truth,
        &Limits {
            min_rms_z: Some(0.6),
            ..Limits::default()
        },
    )
    .unwrap();
    assert_eq!(s.failed, ["--min-rms-z"]);
}

#[test]
fn column_burns_have_midpoint_edges_and_the_mean_norm_times_duration() {
    let mut est: Vec<EstimateSample> = (0..10)
        .map(|k| EstimateSample {
            t_s: 10.0 * k as f64,
            a: [0.0; 3],
            sigma: [1.0; 3],
            manoeuvre: None,
            arc: 0,
            line: k + 2,
        })
        .collect();
    for k in 3..6 {
        est[k].manoeuvre = Some(0);
        est[k].a = [3e-7, 4e-7, 0.0];
    }
    // A burn on the last sample: the stop is that sample.
    est[9].manoeuvre = Some(1);
    est[9].a = [0.0, 0.0, 1e-7];
    let b = burns_from_column(&est);
    assert_eq!(b.source, BurnSource::ManoeuvreColumn);
    assert_eq!(b.edge_resolution_s, Some(10.0));
    assert_eq!((b.burns[0].start_s, b.burns[0].stop_s), (25.0, 55.0));
    assert!((b.burns[0].delta_v_km_s.unwrap() - 5e-7 * 30.0).abs() < 1e-20);
    assert_eq!((b.burns[1].start_s, b.burns[1].stop_s), (85.0, 90.0));
}

#[test]
fn accel_csv_and_report_json_are_read_with_located_errors() {
    let header = crate::report::ACCEL_HEADER;
    let names: Vec<&str> = header.split(',').collect();
    let ncols = names.len();
    let at = |name: &str| names.iter().position(|n| *n == name).expect(name);
    let (man, epoch) = (at("manoeuvre"), at("epoch"));
    let row = |t: &str, ax: &str, sig: &str, m: &str| {
        let mut f = vec!["0".to_string(); ncols];
        f[0] = t.into();
        f[1] = ax.into();
        f[4] = sig.into();
        f[man] = m.into();
        f[epoch] = "2024-03-01T00:00:00.000 UTC".into();
        f.join(",")
    };
    let text = format!(
        "{header}\n{}\n{}\n",
        row("0", "1e-9", "1e-10", ""),
        row("10", "2e-9", "1e-10", "0")
    );
    let a = read_accel(Path::new("accel.csv"), &text).unwrap();
    assert_eq!(a.samples.len(), 2);
    assert_eq!(a.samples[1].a[0], 2e-9);
    assert_eq!(a.samples[1].manoeuvre, Some(0));
    assert_eq!(a.samples[1].line, 3);
    for (bad, col) in [
        (row("0", "x", "1", ""), 2),
        (row("0", "1", "-1", ""), 5),
        (row("0", "1", "1", "a"), man + 1),
        (row("0", "", "1", ""), 2),
    ] {
        let e = read_accel(Path::new("accel.csv"), &format!("{header}\n{bad}\n")).unwrap_err();
        assert_eq!(e.line, 2, "{e}");
        assert!(
            matches!(e.column, Some(Column::Field { number, .. }) if number == col),
            "{e}"
        );
    }
    let report = r#"{"manoeuvres": [{"start_s": 10.0, "stop_s": 20.5, "delta_v_km_s": 1e-4, "sigma_start_s": 0.5, "sigma_stop_s": 0.25, "arc": 0}]}"#;
    let r = read_report_burns(Path::new("report.json"), report).unwrap();
    assert_eq!(r.burns[0].stop_s, 20.5);
    assert_eq!(r.burns[0].sigma_stop_s, Some(0.25));
    assert_eq!(r.burns[0].sigma_delta_v_km_s, None);
    a.check_report(Path::new("accel.csv"), &r, Path::new("report.json"))
        .unwrap();
    // A report with fewer burns than the column names is another run's.
    let none = read_report_burns(Path::new("report.json"), r#"{"manoeuvres": []}"#).unwrap();
    let e = a
        .check_report(Path::new("accel.csv"), &none, Path::new("report.json"))
        .unwrap_err();
    assert_eq!(e.line, 3);
    let e = read_report_burns(Path::new("report.json"), "{\n  \"manoeuvres\": [,]\n}").unwrap_err();
    assert_eq!(e.line, 2, "{e}");
    let e = read_report_burns(
        Path::new("report.json"),
        r#"{"manoeuvres": [{"start_s": 1}]}"#,
    )
    .unwrap_err();
    assert!(e.text.contains("stop_s"), "{e}");
    let e = read_report_burns(Path::new("report.json"), "{}").unwrap_err();
    assert_eq!(e.kind, InputErrorKind::MissingColumn);
}
