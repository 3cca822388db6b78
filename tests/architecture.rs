//! The crate's layering (ARCHITECTURE.md): every module of `src/` may import only the
//! modules before it in [`ORDER`]; the leaves import nothing of the crate; no library module
//! below the command layer imports the aggregate `error`. Reads the sources as text, so it
//! fails on a `crate::` path in code (comments and doc comments are skipped).
//!
//! `cargo test --release --test architecture -- --nocapture` prints the module graph (each
//! module and the modules it imports, with how many paths). With `KAPPA_SRC=<dir>` it reads
//! another tree's `src/` (e.g. an old commit's, checked out with `git worktree add`) and
//! prints its graph and the violations there.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The stages in order; a module may import only those before it. Modules of one rank
/// (the leaves) may not import each other.
const ORDER: &[(&str, usize)] = &[
    ("input", 0),
    ("numeric", 0),
    ("output", 0),
    ("time", 0),
    ("ephemeris", 1),
    ("frames", 2),
    ("load", 3),
    ("dynamics", 4),
    ("fit", 5),
    ("curvature", 6),
    ("template", 7),
    ("fundamental", 8),
    ("simulate", 9),
    ("control", 10),
    ("inverse", 11),
    ("feasibility", 12),
    ("report", 13),
    ("score", 14),
    ("error", 15),
    ("commands", 16),
    ("cli", 17),
];

fn rank(module: &str) -> Option<usize> {
    ORDER.iter().find(|(m, _)| *m == module).map(|(_, r)| *r)
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The text with `//` comments (line and doc) and string literals blanked, so that only code
/// is searched.
fn code_only(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let b = text.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'"' && (i == 0 || b[i - 1] != b'\'') {
            i += 1;
            out.push_str("\"\"");
            while i < b.len() && b[i] != b'"' {
                if b[i] == b'\\' {
                    i += 1;
                }
                // Keep the line count.
                if b.get(i) == Some(&b'\n') {
                    out.push('\n');
                }
                i += 1;
            }
            i += 1;
        } else {
            out.push(b[i] as char);
            i += 1;
        }
    }
    out
}

/// The crate modules a text names: `crate::m` and every top-level name in `crate::{a, b}`.
fn imports(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(k) = rest.find("crate::") {
        let before = rest[..k].chars().last();
        rest = &rest[k + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue; // e.g. `kappa_crate::`
        }
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            let mut depth = 0usize;
            let mut item = String::new();
            for c in group[..end].chars() {
                match c {
                    '{' => depth += 1,
                    '}' => depth = depth.saturating_sub(1),
                    ',' if depth == 0 => {
                        out.push(item.trim().to_string());
                        item.clear();
                    }
                    _ => item.push(c),
                }
            }
            out.push(item.trim().to_string());
        } else {
            out.push(
                rest.chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect(),
            );
        }
    }
    out.into_iter()
        .map(|s| s.split("::").next().unwrap_or("").trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

type Graph = BTreeMap<String, BTreeMap<String, usize>>;

/// module -> (imported module -> number of paths), and every import's file and line.
fn graph(src: &Path) -> (Graph, Vec<(String, String, String)>) {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut g = Graph::new();
    let mut sites = Vec::new();
    for f in files {
        let rel = f
            .strip_prefix(src)
            .expect("under src")
            .to_string_lossy()
            .to_string();
        if rel == "lib.rs" || rel == "main.rs" || rel.starts_with("bin/") {
            continue;
        }
        let module = rel
            .split('/')
            .next()
            .expect("a path")
            .trim_end_matches(".rs")
            .to_string();
        let text = std::fs::read_to_string(&f).expect("utf-8 source");
        for (n, line) in code_only(&text).lines().enumerate() {
            for m in imports(line) {
                if m == module || m == "self" || m == "super" {
                    continue;
                }
                *g.entry(module.clone())
                    .or_default()
                    .entry(m.clone())
                    .or_default() += 1;
                sites.push((module.clone(), m, format!("src/{rel}:{}", n + 1)));
            }
        }
        g.entry(module).or_default();
    }
    (g, sites)
}

fn print_graph(g: &Graph) {
    let mut modules: Vec<&String> = g.keys().collect();
    modules.sort_by_key(|m| (rank(m).unwrap_or(usize::MAX), m.to_string()));
    for m in modules {
        let to: Vec<String> = g[m].iter().map(|(t, c)| format!("{t}({c})")).collect();
        let r = rank(m).map_or("?".to_string(), |r| r.to_string());
        println!("{r:>2} {m:<12} -> {}", to.join(" "));
    }
}

/// Every import of a module that is not before it in ORDER, with its site.
fn violations(g: &Graph, sites: &[(String, String, String)]) -> Vec<String> {
    let mut out = BTreeSet::new();
    for m in g.keys() {
        if rank(m).is_none() {
            out.insert(format!(
                "module `{m}` is not in the layering (add it to ORDER and ARCHITECTURE.md)"
            ));
        }
    }
    for (from, to, site) in sites {
        let (Some(a), Some(b)) = (rank(from), rank(to)) else {
            continue;
        };
        if b >= a {
            out.insert(format!(
                "{site}: `{from}` (rank {a}) imports `{to}` (rank {b})"
            ));
        }
    }
    out.into_iter().collect()
}

/// The strongly connected components with more than one module (import circles).
fn circles(g: &Graph) -> Vec<Vec<String>> {
    let reach = |from: &str| -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![from.to_string()];
        while let Some(m) = stack.pop() {
            for t in g
                .get(&m)
                .map(|x| x.keys().cloned().collect::<Vec<_>>())
                .unwrap_or_default()
            {
                if seen.insert(t.clone()) {
                    stack.push(t);
                }
            }
        }
        seen
    };
    let mut out: Vec<Vec<String>> = Vec::new();
    for m in g.keys() {
        let mine: Vec<String> = g
            .keys()
            .filter(|o| *o == m || (reach(m).contains(*o) && reach(o).contains(m)))
            .cloned()
            .collect();
        if mine.len() > 1 && !out.contains(&mine) {
            out.push(mine);
        }
    }
    out
}

fn source_root() -> PathBuf {
    match std::env::var_os("KAPPA_SRC") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src"),
    }
}

#[test]
fn no_module_imports_a_later_stage_and_there_is_no_circle() {
    let src = source_root();
    let (g, sites) = graph(&src);
    println!(
        "module graph of {} (rank, module -> imports(paths)):",
        src.display()
    );
    print_graph(&g);
    let circles = circles(&g);
    for c in &circles {
        println!("circle: {}", c.join(" <-> "));
    }
    let bad = violations(&g, &sites);
    for v in &bad {
        println!("violation: {v}");
    }
    assert!(circles.is_empty(), "import circles: {circles:?}");
    assert!(
        bad.is_empty(),
        "{} imports break the layering:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn the_checker_sees_a_backward_import_and_a_circle() {
    // The checker itself: a graph with a backward edge and a circle must be flagged, or the
    // test above would pass whatever the code does.
    let code = code_only(
        "use crate::inverse::X; // crate::report\nlet s = \"crate::commands\";\nuse crate::{fit, numeric::Tolerance};",
    );
    let found = imports(&code);
    assert_eq!(found, ["inverse", "fit", "numeric"]);
    let mut g = Graph::new();
    g.entry("fit".into())
        .or_default()
        .insert("inverse".into(), 1);
    g.entry("inverse".into())
        .or_default()
        .insert("fit".into(), 1);
    let sites = vec![(
        "fit".to_string(),
        "inverse".to_string(),
        "src/fit/x.rs:1".to_string(),
    )];
    assert_eq!(violations(&g, &sites).len(), 1);
    assert_eq!(
        circles(&g),
        vec![vec!["fit".to_string(), "inverse".to_string()]]
    );
}
