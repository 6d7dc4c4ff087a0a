//! Contact, PD, wall, reset and determinism behaviour of the PushT world.

use pst_pusht_sim::geometry::{distance_to_t, AGENT_RADIUS, KEYPOINT, TARGET, WORLD_SIZE};
use pst_pusht_sim::rng::SplitMix64;
use pst_pusht_sim::{ActionMode, PushTBatch, PushTWorld, SimError, State};

/// Chi et al.'s PD response to a 100 px step command after env steps 1..7 (critically
/// damped, ω = 10 rad/s), read from their env.
#[test]
fn pd_step_response_matches_chi_et_al() {
    let expected = [29.6, 61.6, 80.8, 90.7, 95.6, 97.9, 99.0];
    let mut w = PushTWorld::new(State::at_rest([300.0, 300.0], [1000.0, 1000.0, 0.0]));
    for e in expected {
        w.step([400.0, 300.0]);
        let moved = w.state().agent[0] - 300.0;
        assert!((moved - e).abs() < 0.05, "{moved} vs {e}");
        assert_eq!(w.state().agent[1], 300.0);
    }
}

#[test]
fn push_through_the_stem_axis_translates_without_turning() {
    // Disc just above the middle of the bar's top edge, pushing down the T's axis (+y).
    let top = TARGET[1] - KEYPOINT[1];
    let mut w = PushTWorld::new(State::at_rest([750.0, top - 30.0], [750.0, 750.0, 0.0]));
    for _ in 0..30 {
        w.step([750.0, 1000.0]);
    }
    let b = w.state().block;
    assert!(b[1] - 750.0 > 100.0, "the T moved {} px", b[1] - 750.0);
    assert!(b[2].abs() < 1e-4, "turned by {} rad", b[2]);
    assert!(
        (b[0] - 750.0).abs() < 1e-2,
        "drifted sideways by {} px",
        b[0] - 750.0
    );
}

#[test]
fn off_axis_push_turns_the_t() {
    let top = TARGET[1] - KEYPOINT[1];
    let mut w = PushTWorld::new(State::at_rest([790.0, top - 30.0], [750.0, 750.0, 0.0]));
    for _ in 0..20 {
        w.step([790.0, 1000.0]);
    }
    // A push at x > 0 along +y turns the T towards positive θ (torque r × F > 0).
    assert!(w.state().block[2] > 0.2, "θ = {}", w.state().block[2]);
}

#[test]
fn walls_stop_the_agent_at_full_speed() {
    // The fastest approach the PD allows: a full-width step command, then a command past the
    // wall while it still flies at ~5,000 px/s.
    let mut batch = PushTBatch::new(1, ActionMode::Absolute, Some(1)).unwrap();
    batch.reset(&[0], &[[750.0, 300.0, 0.0]]).unwrap();
    let (mut obs, mut reward) = (vec![[0.0; 5]], vec![0.0]);
    for _ in 0..10 {
        batch
            .step(&[[WORLD_SIZE, 750.0]], &mut obs, &mut reward)
            .unwrap();
    }
    let mut fastest: f64 = 0.0;
    for _ in 0..30 {
        batch.step(&[[-1e6, 750.0]], &mut obs, &mut reward).unwrap();
        fastest = fastest.max(batch.state(0).agent_velocity[0].abs());
        assert!(obs[0][0] >= AGENT_RADIUS - 0.5, "agent at {:?}", obs[0]);
    }
    assert!(fastest > 3000.0, "{fastest}");
    assert!(obs[0][0] < AGENT_RADIUS + 1.0);
}

#[test]
fn a_t_pinned_against_a_wall_stops_the_agent() {
    // θ = π: the bar lies flat on the bottom wall (y = 1500), the stem points up.
    let key = [750.0, WORLD_SIZE - KEYPOINT[1] - 0.5];
    let stem_end = key[1] - (120.0 - KEYPOINT[1]);
    let mut w = PushTWorld::new(State::at_rest(
        [750.0, stem_end - 40.0],
        [key[0], key[1], std::f64::consts::PI],
    ));
    for _ in 0..100 {
        w.step([750.0, WORLD_SIZE - AGENT_RADIUS]);
        let s = w.state();
        let gap = distance_to_t(s.agent, s.block) - AGENT_RADIUS;
        // Soft contacts under the full PD force sink by a px or two; the stem is 30 px wide.
        assert!(
            gap > -2.0,
            "agent {:?} is {gap} px inside the T {:?}",
            s.agent,
            s.block
        );
    }
    let b = w.state().block;
    assert!(w.state().agent[1] < stem_end + 3.0, "{:?}", w.state());
    assert!(
        b[1] + KEYPOINT[1] <= WORLD_SIZE + 1.0,
        "the T went through the wall: {b:?}"
    );
}

#[test]
fn setting_a_state_is_exact_and_forgets_the_past() {
    let pose = [812.345_678_9, 655.5, 2.0];
    let fresh = State::at_rest(TARGET, pose);
    let mut a = PushTWorld::new(State::at_rest(TARGET, [600.0, 700.0, 1.0]));
    for _ in 0..20 {
        a.step([820.0, 700.0]);
    }
    a.set_state(fresh);
    assert_eq!(*a.state(), fresh);
    let mut b = PushTWorld::new(fresh);
    for _ in 0..40 {
        a.step([812.0, 580.0]);
        b.step([812.0, 580.0]);
        assert_eq!(a.state(), b.state());
    }
}

fn random_run(num_envs: usize, threads: Option<usize>, steps: usize) -> Vec<[f64; 5]> {
    let mut batch = PushTBatch::new(num_envs, ActionMode::Absolute, threads).unwrap();
    let poses = pst_pusht_sim::sample_poses(pst_pusht_sim::Split::Id, num_envs, 9);
    batch
        .reset(&(0..num_envs).collect::<Vec<_>>(), &poses)
        .unwrap();
    let mut rngs: Vec<SplitMix64> = (0..num_envs as u64).map(SplitMix64::new).collect();
    let mut obs = vec![[0.0; 5]; num_envs];
    let mut reward = vec![0.0; num_envs];
    let mut trace = Vec::new();
    for _ in 0..steps {
        // Commands near each T, so that contacts happen often.
        let actions: Vec<[f64; 2]> = (0..num_envs)
            .map(|i| {
                let (s, rng) = (batch.state(i), &mut rngs[i]);
                [
                    s.block[0] + rng.range(-150.0, 150.0),
                    s.block[1] + rng.range(-150.0, 150.0),
                ]
            })
            .collect();
        batch.step(&actions, &mut obs, &mut reward).unwrap();
        trace.extend_from_slice(&obs);
    }
    trace
}

#[test]
fn batches_equal_single_envs_bit_for_bit_with_any_thread_count() {
    let serial = random_run(6, Some(1), 60);
    for threads in [None, Some(2), Some(3)] {
        assert_eq!(random_run(6, threads, 60), serial, "threads {threads:?}");
    }
    // Env 0 of the batch against the same env alone.
    let alone = random_run(1, Some(1), 60);
    let first: Vec<[f64; 5]> = serial.chunks(6).map(|c| c[0]).collect();
    assert_eq!(alone, first);
}

fn check_random_actions(steps_per_env: usize) {
    let n = 16;
    let mut batch = PushTBatch::new(n, ActionMode::Delta, None).unwrap();
    let mut rng = SplitMix64::new(2);
    let mut obs = vec![[0.0; 5]; n];
    let mut reward = vec![0.0; n];
    for _ in 0..steps_per_env {
        let actions: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.range(-400.0, 400.0), rng.range(-400.0, 400.0)])
            .collect();
        batch.step(&actions, &mut obs, &mut reward).unwrap();
        for o in &obs {
            assert!(o.iter().all(|v| v.is_finite()), "{o:?}");
            for c in [o[0], o[1]] {
                assert!(
                    (AGENT_RADIUS - 1.0..=WORLD_SIZE - AGENT_RADIUS + 1.0).contains(&c),
                    "agent {o:?}"
                );
            }
            for c in [o[2], o[3]] {
                assert!((0.0..=WORLD_SIZE).contains(&c), "T {o:?}");
            }
        }
    }
}

/// ~4 s in release mode.
#[test]
fn a_million_random_actions_never_give_nan_nor_leave_the_world() {
    check_random_actions(62_500); // 16 envs
}

#[test]
fn bad_input_is_refused_by_name() {
    let mut batch = PushTBatch::new(2, ActionMode::Absolute, Some(1)).unwrap();
    let (mut obs, mut reward) = (vec![[0.0; 5]; 2], vec![0.0; 2]);
    let err = batch
        .step(&[[1.0, f64::NAN], [0.0, 0.0]], &mut obs, &mut reward)
        .unwrap_err();
    assert!(matches!(
        err,
        SimError::Value {
            name: "actions",
            ..
        }
    ));
    let err = batch
        .step(&[[1.0, 1.0]], &mut obs, &mut reward)
        .unwrap_err();
    assert!(
        matches!(
            err,
            SimError::Shape {
                name: "actions",
                ..
            }
        ),
        "{err}"
    );
    for pose in [
        [750.0, 750.0, 0.0],
        [20.0, 750.0, 0.0],
        [f64::INFINITY, 700.0, 0.0],
    ] {
        let err = batch.reset(&[0], &[pose]).unwrap_err();
        assert!(
            matches!(
                err,
                SimError::Value {
                    name: "block_pose",
                    ..
                }
            ),
            "{err}"
        );
    }
    assert!(matches!(
        batch.reset(&[5], &[[900.0, 900.0, 0.0]]),
        Err(SimError::Value {
            name: "indices",
            ..
        })
    ));
}

#[test]
fn commands_outside_the_walls_are_clamped() {
    let mut batch = PushTBatch::new(1, ActionMode::Absolute, Some(1)).unwrap();
    let (mut obs, mut reward) = (vec![[0.0; 5]], vec![0.0]);
    for _ in 0..100 {
        batch.step(&[[1e9, -1e9]], &mut obs, &mut reward).unwrap();
    }
    assert!(
        (obs[0][0] - (WORLD_SIZE - AGENT_RADIUS)).abs() < 0.5,
        "{:?}",
        obs[0]
    );
    assert!((obs[0][1] - AGENT_RADIUS).abs() < 0.5, "{:?}", obs[0]);
}
