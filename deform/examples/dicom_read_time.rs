//! Read time of a DICOM series (BENCHMARKS.md, "lab data formats (issue 16)"):
//! `cargo run --release -p deform --example dicom_read_time -- SERIES_DIR [REPEATS]`.
//! Prints the wall time of `dicom::read_series` (HU values) and of `dicom::read`
//! (labels at −300 / 1500 HU), best of REPEATS (default 3).

use deform::limits::MemoryBudget;
use deform::volume::GrayThresholds;
use deform::volume_io::dicom;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let dir = std::path::PathBuf::from(
        args.next()
            .expect("usage: dicom_read_time SERIES_DIR [REPEATS]"),
    );
    let repeats: usize = args.next().map_or(3, |s| s.parse().expect("REPEATS"));
    let t = GrayThresholds {
        tissue_min: -300.0,
        landmark_min: 1500.0,
    };
    let (mut best_hu, mut best_labels) = (f64::INFINITY, f64::INFINITY);
    let mut dims = [0; 3];
    for _ in 0..repeats {
        let s = Instant::now();
        let series = dicom::read_series(&dir, MemoryBudget::default()).expect("read_series");
        best_hu = best_hu.min(s.elapsed().as_secs_f64());
        dims = series.dims;
        drop(series);
        let s = Instant::now();
        let v = dicom::read(&dir, Some(t)).expect("read");
        best_labels = best_labels.min(s.elapsed().as_secs_f64());
        assert_eq!(v.labels.len(), dims.iter().product::<usize>());
    }
    println!(
        "{{\"dims\": {dims:?}, \"threads\": {}, \"read_series_s\": {best_hu:.3}, \"read_labels_s\": {best_labels:.3}}}",
        rayon::current_num_threads()
    );
}
