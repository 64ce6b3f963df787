//! Writing several arrays in parallel, block by block: each task takes one block of indices
//! and writes that block of every array, so structure-of-arrays output needs neither an
//! interleaved copy nor a transpose afterwards.

/// `vectors` (each `n` long) cut into runs of `block` and gathered by block: entry b holds
/// run b of every vector, in their order. There are ⌈n/block⌉ entries even where there are no
/// vectors, so a task per block still runs for what it writes elsewhere.
pub fn blocks_of<'a, T>(
    vectors: impl IntoIterator<Item = &'a mut Vec<T>>,
    n: usize,
    block: usize,
) -> Vec<Vec<&'a mut [T]>> {
    let mut blocks: Vec<Vec<&mut [T]>> = (0..n.div_ceil(block)).map(|_| Vec::new()).collect();
    for v in vectors {
        debug_assert_eq!(v.len(), n);
        for (b, run) in blocks.iter_mut().zip(v.chunks_mut(block)) {
            b.push(run);
        }
    }
    blocks
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Block b holds elements b·block.. of every vector, the last block the remainder, and
    /// there is a block per run even without vectors.
    #[test]
    fn each_block_holds_its_run_of_every_vector() {
        let (n, block) = (10, 4);
        let mut a: Vec<u32> = (0..n as u32).collect();
        let mut b: Vec<u32> = (100..100 + n as u32).collect();
        let blocks = blocks_of([&mut a, &mut b], n, block);
        assert_eq!(blocks.len(), 3);
        for (k, runs) in blocks.iter().enumerate() {
            assert_eq!(runs.len(), 2);
            let want: Vec<u32> = (k * block..(k * block + block).min(n)).map(|i| i as u32).collect();
            assert_eq!(runs[0], &want[..]);
            assert_eq!(runs[1], &want.iter().map(|v| v + 100).collect::<Vec<_>>()[..]);
        }
        let none: Vec<Vec<&mut [u32]>> = blocks_of(std::iter::empty::<&mut Vec<u32>>(), n, block);
        assert_eq!(none.len(), 3);
        assert!(none.iter().all(Vec::is_empty));
    }
}
