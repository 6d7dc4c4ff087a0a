//! The batch drivers: one loop over frames (or points) for every transform, serial for small
//! batches and chunked over rayon's pool for large ones.

use rayon::prelude::*;

use crate::error::{Fault, TransformError};

/// Batches of at least this many rows (points; or frames and their entities together) run in
/// parallel; smaller ones stay on the calling thread, where a per-control-step call of a few
/// rows would only pay rayon's wake-up cost.
pub const PARALLEL_MIN_ROWS: usize = 4096;
/// Rows per parallel task: large enough to amortise scheduling, small enough to balance.
const CHUNK_ROWS: usize = 4096;

fn check_len(arg: &'static str, expected: usize, got: usize) -> Result<(), TransformError> {
    if expected == got {
        Ok(())
    } else {
        Err(TransformError::Length {
            arg,
            expected: expected.to_string(),
            got,
        })
    }
}

fn at(arg: &'static str, row: usize, entity: Option<usize>) -> impl Fn(Fault) -> TransformError {
    move |fault| TransformError::Value {
        arg,
        row,
        entity,
        fault,
    }
}

/// For every row `n` of `frame` (rows of `F` values), prepares the frame once and applies it to
/// the `k` entities (rows of `E` values) of row `n`, writing `out` (the entities' layout).
/// On bad input it returns the error of the first bad row, the frame before its entities.
pub(crate) fn per_frame<const F: usize, const E: usize, P: Sync, Prepare, Apply>(
    frame: &[f64],
    entity_arg: &'static str,
    entities: &[f64],
    k: usize,
    out: &mut [f64],
    prepare: Prepare,
    apply: Apply,
) -> Result<(), TransformError>
where
    Prepare: Fn(&[f64; F]) -> Result<P, Fault> + Sync,
    Apply: Fn(&P, &[f64; E], &mut [f64; E]) -> Result<(), Fault> + Sync,
{
    if frame.len() % F != 0 {
        return Err(TransformError::Length {
            arg: "frame",
            expected: format!("a multiple of {F}"),
            got: frame.len(),
        });
    }
    let rows = frame.len() / F;
    let per_row = k.saturating_mul(E);
    // Saturated products cannot match a real slice length, so an absurd `k` is refused too.
    check_len(entity_arg, rows.saturating_mul(per_row), entities.len())?;
    check_len("out", entities.len(), out.len())?;

    // The entities of frame `row` from index `first` on.
    let entity_run = |row: usize, prepared: &P, first: usize, entities: &[f64], out: &mut [f64]| {
        let pairs = entities.chunks_exact(E).zip(out.chunks_exact_mut(E));
        for (j, (e, o)) in pairs.enumerate() {
            apply(prepared, as_array(e), as_array_mut(o)).map_err(at(
                entity_arg,
                row,
                Some(first + j),
            ))?;
        }
        Ok(())
    };
    // The frames from `first` on, with all their entities.
    let run = |first: usize, frame: &[f64], entities: &[f64], out: &mut [f64]| {
        for (i, f) in frame.chunks_exact(F).enumerate() {
            let row = first + i;
            let prepared = prepare(as_array(f)).map_err(at("frame", row, None))?;
            let span = i * per_row..(i + 1) * per_row;
            entity_run(row, &prepared, 0, &entities[span.clone()], &mut out[span])?;
        }
        Ok(())
    };

    // Work counts frames and entities alike: a few frames with many entities go parallel too.
    if rows.saturating_mul(k + 1) < PARALLEL_MIN_ROWS {
        return run(0, frame, entities, out);
    }
    if per_row == 0 {
        // No entities to chunk alongside: the frames are still checked.
        return run(0, frame, &[], &mut []);
    }
    if k >= CHUNK_ROWS {
        // Frames one after the other, each one's entities split across the pool.
        let pairs = frame.chunks_exact(F).zip(
            entities
                .chunks_exact(per_row)
                .zip(out.chunks_exact_mut(per_row)),
        );
        for (row, (f, (entities, out))) in pairs.enumerate() {
            let prepared = prepare(as_array(f)).map_err(at("frame", row, None))?;
            first_error(
                entities
                    .par_chunks(CHUNK_ROWS * E)
                    .zip(out.par_chunks_mut(CHUNK_ROWS * E))
                    .enumerate()
                    .map(|(c, (e, o))| entity_run(row, &prepared, c * CHUNK_ROWS, e, o)),
            )?;
        }
        return Ok(());
    }
    let frames_per_chunk = CHUNK_ROWS / (k + 1);
    first_error(
        frame
            .par_chunks(frames_per_chunk * F)
            .zip(entities.par_chunks(frames_per_chunk * per_row))
            .zip(out.par_chunks_mut(frames_per_chunk * per_row))
            .enumerate()
            .map(|(c, ((f, e), o))| run(c * frames_per_chunk, f, e, o)),
    )
}

/// The error of the first failing task, in the order of the tasks (not of their completion).
fn first_error(
    results: impl IndexedParallelIterator<Item = Result<(), TransformError>>,
) -> Result<(), TransformError> {
    results.find_map_first(Result::err).map_or(Ok(()), Err)
}

/// Applies `apply` to every row of `d` values of `input`, writing `out` (same layout).
pub(crate) fn per_row<Apply>(
    arg: &'static str,
    input: &[f64],
    d: usize,
    out: &mut [f64],
    apply: Apply,
) -> Result<(), TransformError>
where
    Apply: Fn(&[f64], &mut [f64]) -> Result<(), Fault> + Sync,
{
    per_block(arg, input, d, out, |first, input, out| {
        rows(arg, first, input, d, out, &apply)
    })
}

/// The serial loop of [`per_row`] over one block whose first row is `first`.
#[inline(always)]
pub(crate) fn rows<Apply>(
    arg: &'static str,
    first: usize,
    input: &[f64],
    d: usize,
    out: &mut [f64],
    apply: &Apply,
) -> Result<(), TransformError>
where
    Apply: Fn(&[f64], &mut [f64]) -> Result<(), Fault>,
{
    let pairs = input.chunks_exact(d).zip(out.chunks_exact_mut(d));
    for (i, (p, o)) in pairs.enumerate() {
        apply(p, o).map_err(at(arg, first + i, None))?;
    }
    Ok(())
}

/// Splits `input` (rows of `d` values) and `out` (same layout) into blocks of whole rows and
/// runs `block(first_row, input_block, out_block)` on each: on rayon's pool for large inputs.
/// Returns the error of the first block that fails.
pub(crate) fn per_block<Block>(
    arg: &'static str,
    input: &[f64],
    d: usize,
    out: &mut [f64],
    block: Block,
) -> Result<(), TransformError>
where
    Block: Fn(usize, &[f64], &mut [f64]) -> Result<(), TransformError> + Sync,
{
    check_len("out", input.len(), out.len())?;
    if d == 0 {
        return Ok(());
    }
    if input.len() % d != 0 {
        return Err(TransformError::Length {
            arg,
            expected: format!("a multiple of {d}"),
            got: input.len(),
        });
    }
    if input.len() / d < PARALLEL_MIN_ROWS {
        return block(0, input, out);
    }
    first_error(
        input
            .par_chunks(CHUNK_ROWS * d)
            .zip(out.par_chunks_mut(CHUNK_ROWS * d))
            .enumerate()
            .map(|(c, (p, o))| block(c * CHUNK_ROWS, p, o)),
    )
}

#[inline(always)]
pub(crate) fn as_array<const N: usize>(row: &[f64]) -> &[f64; N] {
    row.try_into().expect("rows come from chunks_exact(N)")
}

#[inline(always)]
pub(crate) fn as_array_mut<const N: usize>(row: &mut [f64]) -> &mut [f64; N] {
    row.try_into().expect("rows come from chunks_exact_mut(N)")
}
