//! Ingest benchmark: a 1e6-row, 7-column full-precision CSV (t, x, y, z, vx, vy, vz; about
//! 123 MB) read by kappa's reader and by the csv crate with serde (the baseline the issue
//! names), and the largest SP3 in `../shared/data/real/`. Also reports the peak heap growth of
//! one kappa read beyond the file's bytes, per sample, from a counting allocator.
//!
//! Run: `cargo bench --bench ingest`.

use std::hint::black_box;
use std::io::Write;
use std::path::{Path, PathBuf};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kappa::ephemeris::{ReadOptions, read_bytes};

#[path = "common/alloc.rs"]
mod alloc;

const ROWS: usize = 1_000_000;

/// A LEO-like circular orbit sampled every 10 s, written at full (shortest round-trip) precision.
fn make_csv(path: &Path) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    writeln!(
        f,
        "# epoch: 2024-03-01T00:00:00 UTC\n# frame: EME2000\nt,x,y,z,vx,vy,vz"
    )
    .unwrap();
    let (r, w) = (7000.123456789_f64, 0.001078_f64);
    for i in 0..ROWS {
        let t = i as f64 * 10.0;
        let (s, c) = (w * t).sin_cos();
        let inc = 0.9_f64;
        writeln!(
            f,
            "{},{:?},{:?},{:?},{:?},{:?},{:?}",
            i * 10,
            r * c,
            r * s * inc.cos(),
            r * s * inc.sin(),
            -r * w * s,
            r * w * c * inc.cos(),
            r * w * c * inc.sin()
        )
        .unwrap();
    }
}

#[derive(serde::Deserialize)]
#[allow(dead_code)]
struct Row {
    t: f64,
    x: f64,
    y: f64,
    z: f64,
    vx: f64,
    vy: f64,
    vz: f64,
}

fn csv_serde(bytes: &[u8]) -> usize {
    let mut rdr = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .from_reader(bytes);
    let mut n = 0;
    let mut sum = 0.0;
    for row in rdr.deserialize::<Row>() {
        let row = row.unwrap();
        sum += row.x;
        n += 1;
    }
    black_box(sum);
    n
}

fn largest_sp3() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real");
    let mut best: Option<(u64, PathBuf)> = None;
    for e in std::fs::read_dir(dir).ok()? {
        let p = e.ok()?.path();
        if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("sp3")) {
            let len = std::fs::metadata(&p).ok()?.len();
            if best.as_ref().is_none_or(|(l, _)| len > *l) {
                best = Some((len, p));
            }
        }
    }
    best.map(|(_, p)| p)
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.csv");
    make_csv(&path);
    let bytes = std::fs::read(&path).unwrap();
    let options = ReadOptions::default();

    // Peak heap growth of one read beyond the file bytes already held.
    let base = alloc::reset_peak();
    let loaded = read_bytes(&path, &bytes, &options).unwrap();
    let peak = alloc::peak_since(base);
    let n = loaded.ephemerides[0].len();
    assert_eq!(n, ROWS);
    drop(loaded);
    eprintln!(
        "ingest memory: file {:.1} MB, {ROWS} samples, peak heap during read {:.1} MB = {:.1} bytes/sample beyond the file",
        bytes.len() as f64 / 1e6,
        peak as f64 / 1e6,
        peak as f64 / n as f64
    );

    let mut g = c.benchmark_group("csv_1e6_rows");
    g.sample_size(10);
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("kappa", |b| {
        b.iter(|| black_box(read_bytes(&path, &bytes, &options).unwrap()))
    });
    g.bench_function("csv_crate_serde", |b| {
        b.iter(|| black_box(csv_serde(&bytes)))
    });
    g.finish();

    if let Some(sp3) = largest_sp3() {
        let sbytes = std::fs::read(&sp3).unwrap();
        let mut g = c.benchmark_group("sp3_largest");
        g.sample_size(10);
        g.throughput(Throughput::Bytes(sbytes.len() as u64));
        g.bench_function(
            sp3.file_name().unwrap().to_string_lossy().into_owned(),
            |b| b.iter(|| black_box(read_bytes(&sp3, &sbytes, &options).unwrap())),
        );
        g.finish();
    } else {
        panic!("../shared/data/real/ is missing: the SP3 benchmark needs it");
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
