//! Chunked, parallel, deterministic sampling: work is cut into fixed-size chunks, each with its own
//! random stream, generated in parallel batches and concatenated in chunk order — so the output is
//! the same bytes whatever the thread count.

use rayon::prelude::*;

/// Runs `chunk(index)` for index 0, 1, 2 … in parallel batches, appending results in order, until
/// `enough(&acc)` holds or `max_chunks` chunks ran. `progress(done_chunks)` is called per batch.
pub fn chunks<T: Send>(
    max_chunks: usize,
    chunk: impl Fn(u64) -> Vec<T> + Sync,
    enough: impl Fn(usize) -> bool,
    progress: &mut dyn FnMut(usize),
) -> Vec<T> {
    let batch = rayon::current_num_threads().max(1) * 4;
    let mut out: Vec<T> = Vec::new();
    let mut next = 0usize;
    while next < max_chunks && !enough(out.len()) {
        let end = (next + batch).min(max_chunks);
        let parts: Vec<Vec<T>> = (next..end).into_par_iter().map(|i| chunk(i as u64)).collect();
        for p in parts {
            out.extend(p);
        }
        next = end;
        progress(next);
    }
    out
}
