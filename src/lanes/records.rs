//! Where each lane's record starts in a table of records: what the gather's loads read.

/// The float each lane's record starts at in `table` (records of STRIDE floats), each row
/// clamped to the last record that 8 floats follow, so that 8 floats from any of them lie in
/// the table; for a table of fewer than 8 floats, or of more than u32::MAX (beyond any RSM
/// face `--rsm-size` allows), none (`records` loads nothing).
#[derive(Clone, Copy)]
pub struct Located<'t, const STRIDE: usize> {
    pub(super) table: &'t [f32],
    pub(super) at: [u32; 8],
}

impl<'t, const STRIDE: usize> Located<'t, STRIDE> {
    #[inline(always)]
    pub(super) fn new(table: &'t [f32], rows: [u32; 8]) -> Self {
        const { assert!(STRIDE > 0) };
        match table.len().checked_sub(8).filter(|_| table.len() <= u32::MAX as usize) {
            Some(end) => {
                let last = (end / STRIDE) as u32;
                Located {
                    table,
                    at: rows.map(|r| r.min(last) * STRIDE as u32),
                }
            }
            None => Located { table: &[], at: [0; 8] },
        }
    }

    /// The record lane `l` reads.
    #[inline(always)]
    pub fn row(&self, l: usize) -> usize {
        self.at[l] as usize / STRIDE
    }
}
