//! Success rate and first-success steps of the scripted expert over 200 seeded starts:
//! `cargo run --release -p pst-pusht-sim --example expert_success [id|ood]`.
use pst_pusht_sim::*;
use std::time::Instant;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let split = if args.get(1).map(|s| s == "ood").unwrap_or(false) {
        Split::Ood
    } else {
        Split::Id
    };
    let n = 200;
    let horizon = 300;
    let poses = sample_poses(split, n, 123);
    let mut batch = PushTBatch::new(n, ActionMode::Absolute, Some(2)).unwrap();
    let idx: Vec<usize> = (0..n).collect();
    batch.reset(&idx, &poses).unwrap();
    let expert = Expert::new(n, 5).unwrap();
    let mut obs = vec![[0.0; 5]; n];
    let mut rew = vec![0.0; n];
    let mut act = vec![[0.0; 2]; n];
    batch.observe(&mut obs).unwrap();
    let mut first_success = vec![None; n];
    let t = Instant::now();
    for step in 0..horizon {
        expert.act(&obs, &mut act).unwrap();
        batch.step(&act, &mut obs, &mut rew).unwrap();
        for i in 0..n {
            if first_success[i].is_none() && -rew[i] <= 20.0 {
                first_success[i] = Some(step);
            }
        }
    }
    let el = t.elapsed();
    let final_ok = rew.iter().filter(|r| -**r <= 20.0).count();
    let ever = first_success.iter().filter(|s| s.is_some()).count();
    let mut steps: Vec<usize> = first_success.iter().flatten().cloned().collect();
    steps.sort();
    println!(
        "{:?}: final success {}/{}  ever {}  median first {:?} p90 {:?} max {:?}  time {:?}",
        split,
        final_ok,
        n,
        ever,
        steps.get(steps.len() / 2),
        steps.get(steps.len() * 9 / 10),
        steps.last(),
        el
    );
    let mut fails: Vec<(usize, f64)> = (0..n)
        .filter(|&i| -rew[i] > 20.0)
        .map(|i| (i, -rew[i]))
        .collect();
    fails.truncate(8);
    for (i, d) in fails {
        println!(
            "  fail {} init {:?} final dist {:.1} obs {:?}",
            i, poses[i], d, obs[i]
        );
    }
}
