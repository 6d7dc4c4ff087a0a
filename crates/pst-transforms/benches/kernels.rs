//! The kernels alone, without Python or fresh allocations: each batched function against a
//! warm `copy_from_slice` of the same entity bytes into the same output (the floor of any
//! function that reads and writes them). Interleaved, median of 9.
//!
//!     cargo bench -p pst-transforms                        # rayon's default pool
//!     RAYON_NUM_THREADS=1 cargo bench -p pst-transforms    # one thread

use std::hint::black_box;
use std::time::Instant;

use pst_transforms::{project, se2, se3, TransformError};

const N: usize = 1_000_000;
const K: usize = 4;
const REPEATS: usize = 9;

#[path = "../tests/common/mod.rs"]
mod common;

use common::noise;

fn se3_rows(rows: usize, seed: u64) -> Vec<f64> {
    let mut r = noise(seed);
    (0..rows)
        .flat_map(|_| {
            let mut p = [r(), r(), r(), r(), r(), r(), r()];
            let n = p[3..].iter().map(|v| v * v).sum::<f64>().sqrt();
            p[3..].iter_mut().for_each(|v| *v /= n);
            p
        })
        .collect()
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

type Kernel = fn(&[f64], &[f64], usize, &mut [f64]) -> Result<(), TransformError>;
type Case<'a> = (&'a str, &'a [f64], &'a [f64], Kernel);

/// The projection of 3-D points, with the signature of the frame kernels (no frame).
fn project_3d(_: &[f64], points: &[f64], _: usize, out: &mut [f64]) -> Result<(), TransformError> {
    project::project_to_ball(points, 3, 0.5, out)
}

fn main() {
    let mut r = noise(1);
    let f3 = se3_rows(N, 2);
    let p3 = se3_rows(N * K, 3);
    let f2: Vec<f64> = (0..N * 3).map(|_| 3.0 * r()).collect();
    let p2: Vec<f64> = (0..N * K * 3).map(|_| 3.0 * r()).collect();
    let x3: Vec<f64> = (0..N * K * 3).map(|_| r()).collect();
    let cases: [Case; 5] = [
        ("se3::to_frame", &f3, &p3, se3::to_frame),
        ("se3::points_to_frame", &f3, &x3, se3::points_to_frame),
        ("se2::to_frame", &f2, &p2, se2::to_frame),
        (
            "se2::points_to_frame",
            &f2,
            &x3[..N * K * 2],
            se2::points_to_frame,
        ),
        ("project_to_ball", &[], &x3, project_3d),
    ];
    println!(
        "N = {N} frames, K = {K}, median of {REPEATS} (RAYON_NUM_THREADS={:?})",
        std::env::var("RAYON_NUM_THREADS").ok()
    );
    println!(
        "{:<22}{:>10}{:>10}{:>11}",
        "kernel", "ms", "copy ms", "x copy"
    );
    for (name, frame, entities, kernel) in cases {
        let mut out = vec![0.0; entities.len()];
        let (mut spent, mut copied) = (vec![], vec![]);
        for _ in 0..REPEATS {
            let start = Instant::now();
            out.copy_from_slice(entities);
            black_box(&mut out);
            copied.push(start.elapsed().as_secs_f64());
            let start = Instant::now();
            kernel(frame, entities, K, &mut out).expect("valid input");
            black_box(&mut out);
            spent.push(start.elapsed().as_secs_f64());
        }
        let ratios = spent.iter().zip(&copied).map(|(s, c)| s / c).collect();
        let (spent, copied) = (median(spent), median(copied));
        println!(
            "{name:<22}{:>10.1}{:>10.1}{:>11.2}",
            spent * 1e3,
            copied * 1e3,
            median(ratios)
        );
    }
}
