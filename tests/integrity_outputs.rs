//! Outputs are written completely or not at all, to the destination the user named: through
//! symbolic links, into FIFOs and devices, to standard output for `-`; two outputs on one
//! path and output folders in use are refused before any work; a set of outputs is never a
//! mix of an old run's files and a new run's (issue 16, items 3 and 4).

mod common;

use std::fs;
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use common::{kappa, kappa_bin, text};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

/// The first `n` lines of the shipped 6-hour coasting LEO (10 s steps, 1 m noise).
fn leo_head(dir: &Path, n: usize) -> PathBuf {
    let all = fs::read_to_string(fixture("sim/leo-coast-1m.csv")).unwrap();
    let head: String = all.lines().take(n).map(|l| format!("{l}\n")).collect();
    let p = dir.join("n.csv");
    fs::write(&p, head).unwrap();
    p
}

#[test]
fn a_symlinked_output_replaces_the_target_and_the_link_stays() {
    let dir = tempfile::tempdir().unwrap();
    let input = leo_head(dir.path(), 40);
    fs::write(dir.path().join("real.csv"), "old").unwrap();
    std::os::unix::fs::symlink("real.csv", dir.path().join("link.csv")).unwrap();
    let out = kappa(
        &["convert", input.to_str().unwrap(), "link.csv"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let link = fs::symlink_metadata(dir.path().join("link.csv")).unwrap();
    assert!(
        link.file_type().is_symlink(),
        "the link was replaced by a file"
    );
    let written = fs::read_to_string(dir.path().join("real.csv")).unwrap();
    assert!(written.contains("t,x,y,z"), "{written}");
}

#[test]
fn a_fifo_output_is_written_into_and_stays_a_fifo() {
    let dir = tempfile::tempdir().unwrap();
    let input = leo_head(dir.path(), 40);
    let fifo = dir.path().join("pipe.csv");
    let st = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(st.success());
    // A reader on the other end, as a user's `kappa convert ... pipe & cat pipe` would be.
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || fs::read_to_string(fifo).unwrap())
    };
    let out = kappa(
        &["convert", input.to_str().unwrap(), "pipe.csv"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let got = reader.join().unwrap();
    let regular = kappa(
        &["convert", input.to_str().unwrap(), "regular.csv"],
        dir.path(),
    );
    assert_eq!(regular.status.code(), Some(0));
    assert_eq!(
        got,
        fs::read_to_string(dir.path().join("regular.csv")).unwrap()
    );
    let m = fs::symlink_metadata(&fifo).unwrap();
    assert!(m.file_type().is_fifo(), "the FIFO was replaced");
}

#[test]
fn dash_is_standard_output_and_no_file_named_dash_appears() {
    let dir = tempfile::tempdir().unwrap();
    let input = leo_head(dir.path(), 40);
    let out = kappa(
        &["convert", input.to_str().unwrap(), "-", "--to", "csv"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let csv = text(&out.stdout);
    assert!(csv.contains("t,x,y,z"), "{csv}");
    assert!(!dir.path().join("-").exists());
    // The summary line went to stderr, so stdout is the CSV alone and reads back.
    let back = dir.path().join("back.csv");
    fs::write(&back, &out.stdout).unwrap();
    let again = kappa(&["inspect", back.to_str().unwrap()], dir.path());
    assert_eq!(again.status.code(), Some(0), "{}", text(&again.stderr));
    // fit to stdout: the table on stdout, "wrote" on stderr.
    let fit = kappa(&["fit", input.to_str().unwrap(), "--out", "-"], dir.path());
    assert_eq!(fit.status.code(), Some(0), "{}", text(&fit.stderr));
    assert!(text(&fit.stdout).contains("sigma_x"));
    assert!(!text(&fit.stdout).contains("wrote"));
    assert!(!dir.path().join("-").exists());
}

#[test]
fn dash_is_standard_input() {
    let dir = tempfile::tempdir().unwrap();
    let input = leo_head(dir.path(), 40);
    let child = Command::new(kappa_bin())
        .args(["inspect", "--json", "-"])
        .current_dir(dir.path())
        .stdin(fs::File::open(&input).unwrap())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(child.status.code(), Some(0), "{}", text(&child.stderr));
    let v: serde_json::Value = serde_json::from_slice(&child.stdout).unwrap();
    assert_eq!(v[0]["file"], "<stdin>");
    let from_file = kappa(&["inspect", "--json", input.to_str().unwrap()], dir.path());
    let w: serde_json::Value = serde_json::from_slice(&from_file.stdout).unwrap();
    assert_eq!(v[0]["sha256"], w[0]["sha256"]);
    assert_eq!(v[0]["objects"], w[0]["objects"]);
}

#[test]
fn dev_full_is_an_error_and_stays_a_device() {
    let dir = tempfile::tempdir().unwrap();
    let input = leo_head(dir.path(), 40);
    let out = kappa(
        &[
            "convert",
            input.to_str().unwrap(),
            "/dev/full",
            "--to",
            "csv",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("/dev/full"),
        "{}",
        text(&out.stderr)
    );
    let m = fs::symlink_metadata("/dev/full").unwrap();
    assert!(m.file_type().is_char_device(), "/dev/full was replaced");
}

#[test]
fn two_outputs_on_one_path_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // An input that does not exist: a refusal that names the two outputs came before any
    // reading, let alone any work.
    let missing = "missing.csv";
    let scenario = fixture("scenarios/leo-coast.toml");
    let cap = fixture("capability/ion-engine.toml");
    fs::write(d.join("existing.csv"), "keep").unwrap();
    std::os::unix::fs::symlink("existing.csv", d.join("alias.csv")).unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec!["curvature", missing, "--out", "X.csv", "--plot", "X.csv"],
        vec![
            "curvature",
            missing,
            "--out",
            "existing.csv",
            "--plot",
            "alias.csv",
        ],
        vec!["curvature", missing, "--out", "X.csv", "--plot", "./X.csv"],
        vec![
            "control",
            scenario.to_str().unwrap(),
            "--out",
            "X.csv",
            "--control",
            "X.csv",
        ],
        vec![
            "screen",
            missing,
            "--capability",
            cap.to_str().unwrap(),
            "--out",
            "X",
            "--csv",
            "X",
        ],
        vec!["template", "fit", missing, "--out", "X", "--plot", "X"],
        vec![
            "simulate",
            scenario.to_str().unwrap(),
            "--out",
            "X.csv",
            "--truth",
            "X.csv",
        ],
    ];
    for args in &cases {
        let out = kappa(args, d);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("two outputs of one run would go to one file"),
            "{args:?}: {err}"
        );
    }
    assert_eq!(fs::read_to_string(d.join("existing.csv")).unwrap(), "keep");
    assert!(!d.join("X.csv").exists() && !d.join("X").exists());
}

#[test]
fn an_output_folder_in_use_is_refused_before_the_analysis() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::create_dir(d.join("out")).unwrap();
    fs::write(d.join("out/notes.txt"), "mine").unwrap();
    // The input does not exist: the folder is checked first.
    let out = kappa(&["analyze", "missing.csv", "--out", "out"], d);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("notes.txt") && err.contains("choose a new or empty folder"),
        "{err}"
    );
    assert_eq!(fs::read_to_string(d.join("out/notes.txt")).unwrap(), "mine");
    // A file where the folder should be.
    fs::write(d.join("file"), "x").unwrap();
    let out = kappa(&["analyze", "missing.csv", "--out", "file"], d);
    assert!(
        text(&out.stderr).contains("is not a folder"),
        "{}",
        text(&out.stderr)
    );
}

/// Runs `kappa` with the fault hook that aborts it after `n` renames of its commit.
fn kappa_aborting(args: &[&str], dir: &Path, n: usize) -> Output {
    Command::new(kappa_bin())
        .args(args)
        .current_dir(dir)
        .env("KAPPA_TEST_ABORT_AFTER_RENAMES", n.to_string())
        .output()
        .expect("kappa runs")
}

#[test]
fn a_run_killed_between_renames_never_leaves_old_beside_new() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scenario = fixture("scenarios/leo-coast.toml");
    let scen = scenario.to_str().unwrap();
    // simulate writes two files; each run marks its files by its seed.
    for n in 1..=4 {
        for f in ["e.csv", "t.csv"] {
            fs::write(d.join(f), "old\n").unwrap();
        }
        let out = kappa_aborting(
            &["simulate", scen, "--out", "e.csv", "--truth", "t.csv"],
            d,
            n,
        );
        assert_ne!(
            out.status.code(),
            Some(0),
            "abort after rename {n} did not happen"
        );
        let state: Vec<&str> = ["e.csv", "t.csv"]
            .iter()
            .filter_map(|f| fs::read_to_string(d.join(f)).ok())
            .map(|s| if s == "old\n" { "old" } else { "new" })
            .collect();
        assert!(
            !(state.contains(&"old") && state.contains(&"new")),
            "after {n} renames: {state:?}"
        );
        // Clean the stray copies a kill leaves, as a user would.
        for e in fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.file_name().unwrap().to_string_lossy().contains(".kappa-") {
                fs::remove_file(p).unwrap();
            }
        }
    }
    // Without the fault the set is complete and new.
    let out = kappa(&["simulate", scen, "--out", "e.csv", "--truth", "t.csv"], d);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert_ne!(fs::read_to_string(d.join("e.csv")).unwrap(), "old\n");
    assert_ne!(fs::read_to_string(d.join("t.csv")).unwrap(), "old\n");
}

#[test]
fn an_analysis_folder_is_the_old_set_or_the_new_set() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let input = leo_head(d, 400);
    let names = [
        "accel.csv",
        "curvature.csv",
        "report.json",
        "accel_rtn.svg",
        "curvature.svg",
    ];
    fs::create_dir(d.join("out")).unwrap();
    for n in names {
        fs::write(d.join("out").join(n), "old\n").unwrap();
    }
    // The swap is one rename: abort right after it, and the folder holds the new set whole.
    let args = [
        "analyze",
        input.to_str().unwrap(),
        "--out",
        "out",
        "--model",
        "two-body,zonal:6",
    ];
    let out = kappa_aborting(&args, d, 1);
    assert_ne!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let mut kinds: Vec<bool> = names
        .iter()
        .map(|n| fs::read_to_string(d.join("out").join(n)).unwrap() == "old\n")
        .collect();
    kinds.dedup();
    assert_eq!(kinds, vec![false], "the folder is a mix or the old set");
    // The files are complete: the report parses.
    let report = fs::read_to_string(d.join("out/report.json")).unwrap();
    serde_json::from_str::<serde_json::Value>(&report).expect("complete JSON");
    // An ordinary run replaces the set again, and leaves nothing beside the folder.
    let out = kappa(&args, d);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let beside: Vec<String> = fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".kappa-"))
        .collect();
    // The aborted run left its old set in a stage folder; the next run does not add one.
    assert!(beside.len() <= 1, "{beside:?}");
}

#[test]
fn the_screen_table_quotes_names_paths_and_messages() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scen = fs::read_to_string(fixture("control/circle-hold-j2.toml")).unwrap();
    let odd = "c, \"x\".toml";
    fs::write(d.join(odd), scen).unwrap();
    // A candidate that fails: its message holds the path with its comma and quotes.
    fs::write(d.join("bad, \"y\".toml"), "name = 3\n").unwrap();
    let cap = fixture("capability/ion-engine.toml");
    let out = kappa(
        &[
            "screen",
            odd,
            "bad, \"y\".toml",
            "--capability",
            cap.to_str().unwrap(),
            "--csv",
            "t.csv",
        ],
        d,
    );
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let mut r = csv::Reader::from_path(d.join("t.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    assert_eq!(rows.len(), 2);
    assert!(rows.iter().all(|x| x.len() == 16));
    // The candidate is named by its file's stem.
    assert!(
        rows.iter()
            .any(|x| &x[0] == "c, \"x\"" && x[1].ends_with(odd)),
        "{rows:?}"
    );
    assert!(
        rows.iter()
            .any(|x| &x[3] == "error" && x[15].contains("bad, \"y\".toml")),
        "{rows:?}"
    );
}

#[test]
fn a_positions_only_sp3_converts_to_oem_with_the_fits_velocities() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The Sentinel-3A DORIS orbit (60 s, with velocity records), its V records removed.
    let full = common::real_data().join("ssas3a20.b18358.e19003.DG_.sp3");
    let original = fs::read_to_string(&full).unwrap();
    let positions_only: String = original
        .lines()
        .filter(|l| !l.starts_with('V'))
        .enumerate()
        .map(|(k, l)| {
            if k == 0 {
                l.replacen("#cV", "#cP", 1) + "\n"
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    fs::write(d.join("p.sp3"), positions_only).unwrap();
    let out = kappa(&["convert", "p.sp3", "p.oem"], d);
    refused_with(&out, "--velocities-from-fit");
    let out = kappa(&["convert", "p.sp3", "p.oem", "--velocities-from-fit"], d);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    // The fitted velocities against the file's own (dm/s in the SP3: 1e-7 km/s resolution).
    let out = kappa(&["convert", "p.oem", "fit.csv"], d);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let out = kappa(&["convert", full.to_str().unwrap(), "file.csv"], d);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let v = |name: &str| -> Vec<[f64; 3]> {
        let body: String = fs::read_to_string(d.join(name))
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#'))
            .map(|l| format!("{l}\n"))
            .collect();
        let mut r = csv::Reader::from_reader(body.as_bytes());
        r.records()
            .map(|x| {
                let x = x.unwrap();
                [4, 5, 6].map(|k| x[k].parse::<f64>().unwrap())
            })
            .collect()
    };
    let (fit, file) = (v("fit.csv"), v("file.csv"));
    assert_eq!(fit.len(), file.len());
    let comment = fs::read_to_string(d.join("p.oem")).unwrap();
    let line = comment
        .lines()
        .find(|l| l.contains("largest 1-sigma"))
        .expect("the OEM says where its velocities came from");
    let sigma: f64 = line
        .rsplit("1-sigma ")
        .next()
        .unwrap()
        .trim_end_matches(" km/s")
        .parse()
        .unwrap();
    // Away from the arc's ends (where a smoothing spline is biased; 10 samples each side)
    // the fitted velocity is within 3 of its largest sigma of the file's, per component.
    let n = fit.len();
    let worst = (10..n - 10)
        .flat_map(|k| (0..3).map(move |j| (k, j)))
        .map(|(k, j)| (fit[k][j] - file[k][j]).abs())
        .fold(0.0, f64::max);
    assert!(
        worst <= 3.0 * sigma,
        "worst {worst:e} km/s against 1-sigma {sigma:e}"
    );
}

#[track_caller]
fn refused_with(out: &Output, needle: &str) {
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains(needle), "{}", text(&out.stderr));
}
