//! The plane cells' lookup: blocks of 4×4×4 cells, each with an occupancy mask, and the planes
//! of a block's cells side by side, found by rank (a popcount of the mask).
//!
//! The hit refinement looks up one to three plane cells per hit, each at a random place among
//! millions of cells, so a lookup costs what its cache misses cost. A hash table of cells (a std
//! `HashMap`, a SwissTable) reads a group of control bytes and then the slot, two misses in a
//! table of ~40 bytes per cell. Map surfaces fill the cells of a block in clusters (a plane
//! through a block meets about 16 of its 64 cells), so the blocks are far fewer than the cells
//! (65 k for the 1.2 M cells of the paper-scale site): their table (open addressing, at most half
//! full, 3 MB there) mostly stays in cache, and a lookup is then one miss, on the plane itself.
//!
//! Memory: 28 bytes per cell with a plane, plus 48–96 bytes per block.

use super::planes::Plane;

/// A block key no block has: block coordinates are below 2²¹.
const VACANT: u64 = u64::MAX;
/// Fewest block slots, so that the home slot's shift stays below 64.
const MIN_SLOTS: usize = 16;

/// A block's slot: its key, which of its cells have a plane (bit `(z·4 + y)·4 + x` of the cell's
/// local coordinates), and where its planes start.
#[derive(Debug, Clone, Copy)]
struct Block {
    key: u64,
    cells: u64,
    first: u32,
}

/// See the module docs.
pub(crate) struct PlaneTable {
    blocks: Vec<Block>,
    /// 64 − log₂ of the number of block slots: the home slot is the top bits of the key's product.
    shift: u32,
    planes: Vec<Plane>,
}

/// The key of the block holding cell `c` and the cell's bit in the block's mask.
#[inline]
fn block_of(c: [i64; 3]) -> (u64, u32) {
    let key = ((c[2] as u64 >> 2) << 42) | ((c[1] as u64 >> 2) << 21) | (c[0] as u64 >> 2);
    (key, (((c[2] & 3) * 4 + (c[1] & 3)) * 4 + (c[0] & 3)) as u32)
}

impl PlaneTable {
    /// The table of `cells` (distinct cells, coordinates in `0..2²¹`).
    pub fn new(cells: &[([i64; 3], Plane)]) -> PlaneTable {
        let mut order: Vec<(u64, u32, u32)> = cells
            .iter()
            .enumerate()
            .map(|(i, &(c, _))| {
                let (key, bit) = block_of(c);
                (key, bit, i as u32)
            })
            .collect();
        order.sort_unstable();
        let mut found: Vec<Block> = Vec::new();
        let mut planes = Vec::with_capacity(cells.len());
        for &(key, bit, i) in &order {
            if found.last().is_none_or(|b| b.key != key) {
                found.push(Block { key, cells: 0, first: planes.len() as u32 });
            }
            if let Some(block) = found.last_mut() {
                block.cells |= 1 << bit;
            }
            planes.push(cells[i as usize].1);
        }
        let n = found.len().saturating_mul(2).next_power_of_two().max(MIN_SLOTS);
        let mut table = PlaneTable { blocks: vec![Block { key: VACANT, cells: 0, first: 0 }; n], shift: 64 - n.trailing_zeros(), planes };
        for block in found {
            let mut i = table.home(block.key);
            while table.blocks[i].key != VACANT {
                i = (i + 1) & (n - 1);
            }
            table.blocks[i] = block;
        }
        table
    }

    /// Fibonacci hashing: the multiply spreads the packed x, y and z into the top bits.
    #[inline]
    fn home(&self, key: u64) -> usize {
        (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize
    }

    /// Where cell `c`'s plane is stored, if it has one.
    #[inline]
    fn find(&self, c: [i64; 3]) -> Option<usize> {
        let (key, bit) = block_of(c);
        let mask = self.blocks.len() - 1;
        let mut i = self.home(key);
        // At most half the slots are taken, so the probe meets a vacant one.
        loop {
            let block = &self.blocks[i];
            if block.key == key {
                let below = block.cells & ((1u64 << bit) - 1);
                return (block.cells >> bit & 1 == 1).then(|| block.first as usize + below.count_ones() as usize);
            }
            if block.key == VACANT {
                return None;
            }
            i = (i + 1) & mask;
        }
    }

    /// The plane of cell `c` (coordinates in `0..2²¹`), if it has one.
    #[inline]
    pub fn get(&self, c: [i64; 3]) -> Option<Plane> {
        self.find(c).map(|i| self.planes[i])
    }

    /// Number of cells held.
    pub fn len(&self) -> usize {
        self.planes.len()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.blocks.len() * std::mem::size_of::<Block>() + self.planes.len() * std::mem::size_of::<Plane>()
    }
}
