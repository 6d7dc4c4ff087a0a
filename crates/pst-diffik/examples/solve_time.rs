//! Time of one QP solve on the vx300s Jacobian at the env's home pose (a 1 cm, 0.05 rad step).
//!
//!     cargo run --release -p pst-diffik --example solve_time

use std::time::Instant;

use pst_diffik::DiffIk;

fn main() {
    let jac = [
        0.0, 0.183, -0.038, 0.0, 0.022, 0.0, //
        0.301, 0.0, 0.0, -0.065, 0.0, 0.0, //
        0.0, -0.301, -0.513, 0.0, -0.219, 0.0, //
        0.0, 0.0, 0.0, 0.98, 0.0, 0.995, //
        0.0, 1.0, 1.0, 0.0, 1.0, 0.0, //
        1.0, 0.0, 0.0, -0.199, 0.0, 0.1,
    ];
    let ik = DiffIk::new(
        vec![-3.14158, -1.85005, -1.76278, -3.14158, -1.8675, -3.14158],
        vec![3.14158, 1.25664, 1.6057, 3.14158, 2.23402, 3.14158],
        vec![3.0; 6],
        0.1,
        [1.0, 1.0, 1.0, 0.1, 0.1, 0.1],
        1e-4,
        1e-5,
    )
    .unwrap();
    let q = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];
    let site = [0.3, 0.0, 0.31, 1.0, 0.0, 0.0, 0.0];
    let h = (0.025f64).sin();
    let target = [0.31, 0.0, 0.31, (0.025f64).cos(), 0.0, h, 0.0];
    let calls = 5000;
    let t0 = Instant::now();
    for _ in 0..calls {
        std::hint::black_box(ik.solve(&jac, &site, &target, &q, &q).unwrap());
    }
    let per = t0.elapsed().as_secs_f64() / calls as f64;
    println!("one QP solve (6 joints, 12 bounds): {:.1} us", per * 1e6);
}
