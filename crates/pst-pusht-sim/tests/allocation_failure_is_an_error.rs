//! A count too large to allocate is an error, never an abort.
//!
//! Before (issue 11, defect 1), `RustPushTVec(10**7)` under a memory limit aborted Python ("memory
//! allocation of N bytes failed", SIGABRT). Sizes from the caller are now bounded
//! (`MAX_ENVS`) and their memory reserved fallibly, so the worst a count can do is an error.

use pst_pusht_sim::{ActionMode, Expert, PushTBatch, SimError, MAX_ENVS};

#[test]
fn more_envs_than_max_envs_is_a_value_error() {
    for n in [0, MAX_ENVS + 1, 10_000_000, usize::MAX] {
        match PushTBatch::new(n, ActionMode::Absolute, Some(1)) {
            Err(SimError::Value {
                name: "num_envs", ..
            }) => {}
            Err(other) => panic!("{n}: expected a num_envs value error, got {other:?}"),
            Ok(_) => panic!("{n}: expected a num_envs value error, got a batch"),
        }
    }
}

#[test]
fn an_expert_too_large_to_allocate_is_an_alloc_error() {
    // usize::MAX parameter sets cannot be reserved: an error, not an abort.
    match Expert::new(usize::MAX, 0) {
        Err(SimError::Alloc { name, .. }) => assert_eq!(name, "num_envs"),
        Err(other) => panic!("expected an allocation error, got {other:?}"),
        Ok(_) => panic!("expected an allocation error, got an expert"),
    }
}

#[test]
fn a_batch_within_the_bound_is_built() {
    let batch = PushTBatch::new(4, ActionMode::Absolute, Some(1)).unwrap();
    assert_eq!(batch.num_envs(), 4);
}
