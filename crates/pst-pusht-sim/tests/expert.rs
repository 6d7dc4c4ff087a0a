//! The scripted expert solves the task from seeded starts within the horizon.

use pst_pusht_sim::geometry::SUCCESS_DISTANCE;
use pst_pusht_sim::{sample_poses, ActionMode, Expert, PushTBatch, Split};

/// Final success count and the latest first-success step over `n` starts of `split`.
fn rollout(split: Split, n: usize, seed: u64, horizon: usize) -> (usize, usize, Vec<[f64; 5]>) {
    let mut batch = PushTBatch::new(n, ActionMode::Absolute, None).unwrap();
    batch
        .reset(&(0..n).collect::<Vec<_>>(), &sample_poses(split, n, seed))
        .unwrap();
    let expert = Expert::new(n, seed).unwrap();
    let (mut obs, mut reward, mut actions) = (vec![[0.0; 5]; n], vec![0.0; n], vec![[0.0; 2]; n]);
    batch.observe(&mut obs).unwrap();
    let mut first = vec![None; n];
    let mut trace = Vec::new();
    for t in 0..horizon {
        expert.act(&obs, &mut actions).unwrap();
        batch.step(&actions, &mut obs, &mut reward).unwrap();
        trace.extend_from_slice(&obs);
        for (f, r) in first.iter_mut().zip(&reward) {
            if f.is_none() && -r <= SUCCESS_DISTANCE {
                *f = Some(t + 1);
            }
        }
    }
    let solved = reward.iter().filter(|r| -**r <= SUCCESS_DISTANCE).count();
    (
        solved,
        first.iter().flatten().copied().max().unwrap_or(horizon),
        trace,
    )
}

#[test]
fn expert_solves_at_least_95_percent_of_200_id_starts_well_inside_the_horizon() {
    let (solved, latest, _) = rollout(Split::Id, 200, 2024, 300);
    assert!(solved >= 190, "{solved}/200");
    assert!(latest <= 150, "latest first success at step {latest}");
}

#[test]
fn expert_solves_ood_starts_inside_the_horizon() {
    let (solved, _, _) = rollout(Split::Ood, 100, 77, 300);
    assert!(solved >= 95, "{solved}/100");
}

#[test]
fn expert_varies_between_seeds_and_repeats_for_one_seed() {
    let n = 4;
    let pose = sample_poses(Split::Id, 1, 3)[0];
    let run = |seed: u64| {
        let mut batch = PushTBatch::new(n, ActionMode::Absolute, Some(1)).unwrap();
        batch
            .reset(&(0..n).collect::<Vec<_>>(), &vec![pose; n])
            .unwrap();
        let expert = Expert::new(n, seed).unwrap();
        let (mut obs, mut reward, mut actions) =
            (vec![[0.0; 5]; n], vec![0.0; n], vec![[0.0; 2]; n]);
        batch.observe(&mut obs).unwrap();
        for _ in 0..30 {
            expert.act(&obs, &mut actions).unwrap();
            batch.step(&actions, &mut obs, &mut reward).unwrap();
        }
        obs
    };
    let a = run(1);
    assert_eq!(a, run(1));
    // The same start, four envs: four different paths.
    for i in 1..n {
        assert_ne!(a[0], a[i]);
    }
    assert_ne!(a, run(2));
}
