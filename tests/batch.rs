//! The batch analysis: `kappa analyze FILE... [--all-objects | --object ID...] --out DIR
//! [--jobs N] [--resume]` on a real GNSS SP3 and on the fixtures: the folder per object, the
//! summary's columns and rows, the same numbers as one object's own run, resume, and the
//! exit codes (0 all ok, 1 some failed, 2 refused before any work or nothing readable).

mod common;

use std::path::Path;

use common::{kappa, real_data, text};

/// The columns of summary.csv, in order: the contract scripts rely on.
const COLUMNS: &str = "file,object,folder,arc,samples,start_epoch,stop_epoch,span_s,model,model_reason,manoeuvres,largest_dv_m_s,largest_dv_epoch,retained,rms_a_over_sigma_r,rms_a_over_sigma_t,rms_a_over_sigma_n,status,message,warnings,resumed,kappa_version";

const OBJECT_FILES: [&str; 9] = [
    "accel.csv",
    "curvature.csv",
    "report.json",
    "accel_rtn.svg",
    "curvature.svg",
    "report.html",
    "residual.svg",
    "manoeuvres.svg",
    "object.json",
];

fn sp3() -> String {
    real_data()
        .join("ESA0OPSRAP_20232390000_01D_15M_ORB.SP3")
        .display()
        .to_string()
}

fn summary(dir: &Path) -> Vec<csv::StringRecord> {
    let mut r = csv::Reader::from_path(dir.join("summary.csv")).expect("summary.csv");
    assert_eq!(
        r.headers().unwrap().iter().collect::<Vec<_>>().join(","),
        COLUMNS
    );
    r.records().map(|x| x.unwrap()).collect()
}

fn column(name: &str) -> usize {
    COLUMNS.split(',').position(|c| c == name).unwrap()
}

#[test]
fn every_selected_object_gets_its_folder_and_a_row_with_its_own_runs_numbers() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("batch");
    let o = kappa(
        &[
            "analyze",
            &sp3(),
            "--object",
            "G13",
            "R09",
            "G22",
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            "2",
        ],
        d.path(),
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let rows = summary(&out);
    // One row per object (one arc each), in the file's order of the objects.
    let objects: Vec<&str> = rows.iter().map(|r| &r[column("object")]).collect();
    assert_eq!(objects, ["G13", "G22", "R09"]);
    for r in &rows {
        assert_eq!(&r[column("status")], "ok");
        assert_eq!(&r[column("samples")], "96");
        assert_eq!(&r[column("span_s")], "85500");
        for f in OBJECT_FILES {
            assert!(out.join(&r[column("folder")]).join(f).is_file(), "{f}");
        }
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["objects"].as_array().unwrap().len(), 3);
    // The object's own run writes the same table to the byte, and the same report but for
    // the command line.
    let single = d.path().join("single");
    let o = kappa(
        &[
            "analyze",
            &sp3(),
            "--object",
            "R09",
            "--out",
            single.to_str().unwrap(),
        ],
        d.path(),
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    for f in ["accel.csv", "curvature.csv"] {
        assert_eq!(
            std::fs::read(single.join(f)).unwrap(),
            std::fs::read(out.join("R09").join(f)).unwrap(),
            "{f}"
        );
    }
    let report = |p: &Path| {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p.join("report.json")).unwrap()).unwrap();
        v["command_line"] = serde_json::Value::Null;
        v
    };
    assert!(
        report(&single) == report(&out.join("R09")),
        "report.json differs beyond the command line"
    );
}

#[test]
fn resume_keeps_matching_objects_and_redoes_the_rest() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("b");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "analyze",
            "--object",
            "G13",
            "G22",
            "--out",
            out.to_str().unwrap(),
            "--resume",
        ];
        let file = sp3();
        args.push(&file);
        args.extend_from_slice(extra);
        let o = kappa(&args, d.path());
        assert!(o.status.success(), "{}", text(&o.stderr));
        summary(&out)
            .iter()
            .map(|r| r[column("resumed")].to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(run(&[]), ["false", "false"]);
    let before = std::fs::read(out.join("G13/accel.csv")).unwrap();
    let stamp = std::fs::metadata(out.join("G13/accel.csv"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(run(&[]), ["true", "true"]);
    // Kept means not rewritten.
    assert_eq!(
        std::fs::metadata(out.join("G13/accel.csv"))
            .unwrap()
            .modified()
            .unwrap(),
        stamp
    );
    // An incomplete folder is done again; so is every object when a setting changes.
    std::fs::remove_file(out.join("G22/curvature.svg")).unwrap();
    assert_eq!(run(&[]), ["true", "false"]);
    assert_eq!(run(&["--false-alarm", "1e-4"]), ["false", "false"]);
    assert_eq!(std::fs::read(out.join("G13/accel.csv")).unwrap(), before);
}

#[test]
fn a_failing_object_does_not_stop_the_others_and_the_exit_code_says_so() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(
        d.path().join("tiny.csv"),
        "# object: tiny\n# frame: EME2000\nt,x,y,z\n0,7000,0,0\n10,6999,70,0\n",
    )
    .unwrap();
    let out = d.path().join("b");
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim/geo-rtn-1m.csv");
    let o = kappa(
        &[
            "analyze",
            "tiny.csv",
            fixture.to_str().unwrap(),
            "missing.csv",
            "--out",
            out.to_str().unwrap(),
            "--mode",
            "generic",
        ],
        d.path(),
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    let rows = summary(&out);
    let status: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (&r[column("file")], &r[column("status")]))
        .collect();
    assert_eq!(
        status,
        [
            ("tiny.csv", "error"),
            (fixture.to_str().unwrap(), "ok"),
            ("missing.csv", "error")
        ]
    );
    assert!(rows[0][column("message")].contains("no arc of at least"));
    assert!(rows[2][column("message")].contains("missing.csv"));
}

#[test]
fn refusals_come_before_any_work_with_exit_2() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("b");
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim/geo-rtn-1m.csv");
    // Several objects and no selection; an object no file holds; nothing readable.
    for (args, says) in [
        (
            vec!["analyze", &sp3(), fixture.to_str().unwrap()],
            "holds several objects",
        ),
        (
            vec!["analyze", &sp3(), "--object", "G13", "X99"],
            "no file holds object `X99`",
        ),
        (
            vec!["analyze", "missing.csv", "gone.csv"],
            "no input could be read",
        ),
    ] {
        let mut args = args.clone();
        args.extend(["--out", out.to_str().unwrap()]);
        let o = kappa(&args, d.path());
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(text(&o.stderr).contains(says), "{}", text(&o.stderr));
        assert!(!out.exists(), "nothing is written before the work");
    }
    // One file named twice (here by two spellings).
    let twice = format!(
        "{}/./{}",
        real_data().display(),
        "ESA0OPSRAP_20232390000_01D_15M_ORB.SP3"
    );
    let o = kappa(
        &[
            "analyze",
            &sp3(),
            &twice,
            "--object",
            "G13",
            "--out",
            out.to_str().unwrap(),
        ],
        d.path(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("are the same file"),
        "{}",
        text(&o.stderr)
    );
    assert!(!out.exists());
    // The summaries never over an input.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::copy(&fixture, out.join("summary.csv")).unwrap();
    let o = kappa(
        &[
            "analyze",
            "summary.csv",
            &sp3(),
            "--object",
            "G13",
            "--out",
            ".",
        ],
        &out,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert_eq!(
        std::fs::read(out.join("summary.csv")).unwrap(),
        std::fs::read(&fixture).unwrap()
    );
    std::fs::remove_dir_all(&out).unwrap();
    // --all-objects and --object together are a usage error.
    let o = kappa(
        &[
            "analyze",
            &sp3(),
            "--all-objects",
            "--object",
            "G13",
            "--out",
            "b",
        ],
        d.path(),
    );
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn objects_of_one_name_in_two_files_get_folders_named_by_file() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("b");
    let days = [
        real_data().join("GRG0MGXFIN_20201760000_01D_15M_ORB.SP3"),
        real_data().join("GRG0MGXFIN_20201770000_01D_15M_ORB.SP3"),
    ];
    let o = kappa(
        &[
            "analyze",
            days[0].to_str().unwrap(),
            days[1].to_str().unwrap(),
            "--object",
            "G01",
            "--out",
            out.to_str().unwrap(),
        ],
        d.path(),
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let folders: Vec<String> = summary(&out)
        .iter()
        .map(|r| r[column("folder")].to_string())
        .collect();
    assert_eq!(
        folders,
        [
            "GRG0MGXFIN_20201760000_01D_15M_ORB.G01",
            "GRG0MGXFIN_20201770000_01D_15M_ORB.G01"
        ]
    );
}

#[test]
fn objects_whose_names_meet_get_distinct_folders() {
    // Two objects whose names differ only in case and in a character the folder name
    // replaces, one named as a summary, and the same file name in two folders.
    let d = tempfile::tempdir().unwrap();
    let one = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim/geo-rtn-1m.csv");
    let text_of = |object: &str| {
        std::fs::read_to_string(&one)
            .unwrap()
            .lines()
            .map(|l| {
                if l.starts_with("# object:") {
                    format!("# object: {object}")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n")
            + "\n"
    };
    for (dir, object) in [("a", "SAT A"), ("b", "sat/a"), ("c", "summary.csv")] {
        std::fs::create_dir_all(d.path().join(dir)).unwrap();
        std::fs::write(d.path().join(dir).join("orbit.csv"), text_of(object)).unwrap();
    }
    let o = kappa(
        &[
            "analyze",
            "a/orbit.csv",
            "b/orbit.csv",
            "c/orbit.csv",
            "--all-objects",
            "--mode",
            "generic",
            "--out",
            "out",
        ],
        d.path(),
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let rows = summary(&d.path().join("out"));
    let folders: Vec<&str> = rows.iter().map(|r| &r[column("folder")]).collect();
    assert_eq!(folders, ["orbit.SAT_A", "orbit.sat_a-2", "summary.csv-2"]);
    for f in folders {
        assert!(
            d.path().join("out").join(f).join("object.json").is_file(),
            "{f}"
        );
    }
}

#[test]
fn folder_names_are_safe() {
    use kappa::commands::batch::sanitise;
    assert_eq!(sanitise("G01"), "G01");
    assert_eq!(sanitise("MARS GLOBAL SURVEYOR"), "MARS_GLOBAL_SURVEYOR");
    assert_eq!(sanitise("../etc"), ".._etc");
    assert_eq!(sanitise(".."), "_..");
    assert_eq!(sanitise(""), "_");
    assert_eq!(sanitise("a/b\\c"), "a_b_c");
}

/// `kappa screen` is a batch already (candidate files in parallel, a row per object of each,
/// failures as rows): `--jobs N` bounds its threads and changes no number; 0 is refused.
#[test]
fn screen_jobs_bound_the_threads_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cap = root.join("fixtures/capability/ion-engine.toml");
    let cands = [
        root.join("fixtures/control/leo-log-spiral.toml"),
        root.join("fixtures/control/circle-hold-j2.toml"),
    ];
    let mut tables = Vec::new();
    for jobs in [None, Some("1")] {
        let csv = format!("screen-{}.csv", jobs.unwrap_or("default"));
        let mut args = vec![
            "screen",
            "--capability",
            cap.to_str().unwrap(),
            "--csv",
            &csv,
            "--quiet",
        ];
        if let Some(j) = jobs {
            args.extend(["--jobs", j]);
        }
        args.extend(cands.iter().map(|c| c.to_str().unwrap()));
        let out = kappa(&args, d);
        assert!(
            matches!(out.status.code(), Some(0 | 1)),
            "{}",
            text(&out.stderr)
        );
        tables.push(std::fs::read_to_string(d.join(&csv)).unwrap());
    }
    assert_eq!(tables[0], tables[1]);
    assert_eq!(tables[0].lines().count(), 3, "{}", tables[0]); // header and two candidates
    let out = kappa(
        &[
            "screen",
            "--capability",
            cap.to_str().unwrap(),
            "--jobs",
            "0",
            cands[0].to_str().unwrap(),
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("--jobs"),
        "{}",
        text(&out.stderr)
    );
}
