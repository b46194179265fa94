//! The grid of the success-rate map: G×G cells of placement targets covering ±[`GridSpec::half_m`] around the
//! object's start; cells whose centre lies outside the paper's 0.2–2.0 m target range are not run.

/// The grid of placement targets, relative to the object's start.
#[derive(Debug, Clone, PartialEq)]
pub struct GridSpec {
    /// Cells per side.
    pub n: usize,
    /// Half-width of the square covered, m.
    pub half_m: f64,
    /// Targets nearer the object than this are skipped, m.
    pub min_m: f64,
    /// Targets farther from the object than this are skipped, m.
    pub max_m: f64,
}

impl GridSpec {
    /// `n`×`n` cells over ±2 m, targets 0.2–2.0 m from the object (the paper's range).
    pub fn paper(n: usize) -> Self {
        Self {
            n,
            half_m: 2.0,
            min_m: 0.2,
            max_m: 2.0,
        }
    }

    /// Width of one cell, m.
    pub fn cell_m(&self) -> f64 {
        2.0 * self.half_m / self.n.max(1) as f64
    }

    /// Offset of cell (`ix`, `iy`)'s centre from the object, m.
    pub fn offset(&self, ix: usize, iy: usize) -> [f64; 2] {
        let c = self.cell_m();
        [
            -self.half_m + (ix as f64 + 0.5) * c,
            -self.half_m + (iy as f64 + 0.5) * c,
        ]
    }

    /// Whether a target at `offset` from the object is in range.
    pub fn in_range(&self, offset: [f64; 2]) -> bool {
        let d = offset[0].hypot(offset[1]);
        d >= self.min_m && d <= self.max_m
    }
}

/// One cell that is run.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub ix: usize,
    pub iy: usize,
    /// Target minus the object's start, m.
    pub offset: [f64; 2],
    /// The placement target (world x, y), m.
    pub target: [f64; 2],
}

/// The cells of `spec` around an object starting at `object_xy` whose targets are in range, row by row (y, then x,
/// ascending).
pub fn grid_cells(object_xy: [f64; 2], spec: &GridSpec) -> Vec<Cell> {
    let mut cells = Vec::new();
    for iy in 0..spec.n {
        for ix in 0..spec.n {
            let offset = spec.offset(ix, iy);
            if spec.in_range(offset) {
                cells.push(Cell {
                    ix,
                    iy,
                    offset,
                    target: [object_xy[0] + offset[0], object_xy[1] + offset[1]],
                });
            }
        }
    }
    cells
}

/// The outcome of one cell.
#[derive(Debug, Clone, PartialEq)]
pub struct CellResult {
    pub cell: Cell,
    pub trials: usize,
    pub successes: usize,
}

impl CellResult {
    pub fn rate(&self) -> f64 {
        self.successes as f64 / self.trials.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_skips_cells_outside_the_target_range() {
        // 5×5 over ±2 m: centres at -1.6, -0.8, 0, 0.8, 1.6. The centre cell (0 m) and the four corners (2.26 m)
        // are out of range.
        let spec = GridSpec::paper(5);
        let cells = grid_cells([1.5, 0.0], &spec);
        assert_eq!(cells.len(), 25 - 1 - 4);
        for c in &cells {
            let d = c.offset[0].hypot(c.offset[1]);
            assert!((0.2..=2.0).contains(&d), "{c:?} at {d} m");
            assert!((c.target[0] - 1.5 - c.offset[0]).abs() < 1e-12);
            assert!((c.target[1] - c.offset[1]).abs() < 1e-12);
        }
        assert!(!cells.iter().any(|c| (c.ix, c.iy) == (2, 2)));
        for corner in [(0, 0), (0, 4), (4, 0), (4, 4)] {
            assert!(!cells.iter().any(|c| (c.ix, c.iy) == corner));
        }
        assert!(cells.iter().any(|c| (c.ix, c.iy) == (1, 1))); // 1.13 m
    }

    #[test]
    fn grid_of_two_has_four_cells_at_one_metre_offsets() {
        let cells = grid_cells([1.5, 0.0], &GridSpec::paper(2));
        let targets: Vec<[f64; 2]> = cells.iter().map(|c| c.target).collect();
        assert_eq!(
            targets,
            vec![[0.5, -1.0], [2.5, -1.0], [0.5, 1.0], [2.5, 1.0]]
        );
    }

    #[test]
    fn range_limits_are_inclusive_and_a_one_cell_grid_is_empty() {
        let spec = GridSpec::paper(4);
        assert!(spec.in_range([0.2, 0.0]) && spec.in_range([0.0, 2.0]));
        assert!(!spec.in_range([0.19, 0.0]) && !spec.in_range([2.01, 0.0]));
        // One cell: its centre is the object itself.
        assert!(grid_cells([1.5, 0.0], &GridSpec::paper(1)).is_empty());
    }
}
