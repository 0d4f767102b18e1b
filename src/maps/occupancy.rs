//! Log-odds occupancy grid.

/// What a cell is believed to be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellState {
    Free,
    Occupied,
    Unknown,
}

/// A 2D log-odds occupancy grid.
///
/// Cell (col, row) covers world x ∈ [origin_x + col·res, origin_x + (col+1)·res) and
/// y ∈ [origin_y + row·res, ...): row 0 is the *lowest* y (ROS map_server convention for the
/// origin; image writers flip rows so north is up).
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGrid {
    /// Cell size (m).
    pub resolution_m: f64,
    /// World coordinates (m) of the lower-left corner of cell (0, 0).
    pub origin_m: [f64; 2],
    pub width: usize,
    pub height: usize,
    /// Row-major log-odds, `log_odds[row * width + col]`; 0 = unknown.
    pub log_odds: Vec<f32>,
    /// |log-odds| below this counts as unknown.
    pub unknown_band: f32,
}

impl OccupancyGrid {
    pub fn state(&self, col: usize, row: usize) -> CellState {
        let l = self.log_odds[row * self.width + col];
        if l > self.unknown_band {
            CellState::Occupied
        } else if l < -self.unknown_band {
            CellState::Free
        } else {
            CellState::Unknown
        }
    }

    /// Occupancy probability of a cell, 1 / (1 + e^−l).
    pub fn probability(&self, col: usize, row: usize) -> f64 {
        1.0 / (1.0 + (-(self.log_odds[row * self.width + col] as f64)).exp())
    }

    /// The cell containing world point (x, y), if inside the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let c = ((x - self.origin_m[0]) / self.resolution_m).floor();
        let r = ((y - self.origin_m[1]) / self.resolution_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((c as usize, r as usize))
    }
}
