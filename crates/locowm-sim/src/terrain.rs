//! Height-field terrains: tile generators, the training grid with difficulty rows, and fast
//! height queries by sampling the field (never by ray casts).
//!
//! Layout: vertex `(ix, iy)` sits at world `(x0 + ix·res, y0 + iy·res)`; heights are stored
//! row-major by y (`h[iy·nx + ix]`). The rapier collider is the same grid (parry's Y-up field
//! rotated so that its rows run along world +X and its columns along world +Y), and
//! [`HeightMap::height_at`] interpolates on parry's own triangle split, so the sampled height
//! is the height the wheels touch.

use rapier3d::glamx::Mat3;
use rapier3d::prelude::*;

/// The authors' height-field-to-mesh conversion turns every step between neighbouring
/// vertices steeper than this slope (rise over one grid spacing) into a vertical wall
/// (reference §9.1). Features whose steps exceed it are built as [`Block`]s here.
pub const SLOPE_THRESHOLD: f32 = 0.75;

/// An axis-aligned box standing on the ground, its sides vertical: a terrain feature the
/// authors' mesh conversion gives vertical walls (an evaluation bump above the slope
/// threshold, the one-sided bridge). Its top spans the feature's first to last raised vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Block {
    /// World x range, m.
    pub x: [f32; 2],
    /// World y range, m.
    pub y: [f32; 2],
    /// Height of the top face, m.
    pub top: f32,
}

impl Block {
    /// Whether world `(x, y)` lies over the block's top face (edges included).
    #[inline]
    pub fn covers(&self, x: f32, y: f32) -> bool {
        x >= self.x[0] && x <= self.x[1] && y >= self.y[0] && y <= self.y[1]
    }
}

/// Side of a cell of the block lookup grid, m.
const BLOCK_CELL: f32 = 1.0;

/// Heights on a regular grid, in metres, plus the vertical-walled [`Block`]s standing on it.
#[derive(Clone, Debug, PartialEq)]
pub struct HeightMap {
    /// Vertices along x.
    pub nx: usize,
    /// Vertices along y.
    pub ny: usize,
    /// Grid spacing, m.
    pub res: f32,
    /// World x of vertex column 0.
    pub x0: f32,
    /// World y of vertex row 0.
    pub y0: f32,
    /// `h[iy·nx + ix]`: the height-field collider. Under a block it is 0 (the block is the
    /// feature).
    pub h: Vec<f32>,
    blocks: Vec<Block>,
    /// Block lookup: cell `c` of a [`BLOCK_CELL`] grid over the map holds
    /// `block_items[block_start[c]..block_start[c + 1]]`. Empty when there are no blocks.
    block_start: Vec<u32>,
    block_items: Vec<u32>,
}

impl HeightMap {
    /// A flat map covering `[x0, x0 + (nx−1)·res] × [y0, y0 + (ny−1)·res]`.
    pub fn flat(nx: usize, ny: usize, res: f32, x0: f32, y0: f32) -> Self {
        Self {
            nx,
            ny,
            res,
            x0,
            y0,
            h: vec![0.0; nx * ny],
            blocks: Vec::new(),
            block_start: Vec::new(),
            block_items: Vec::new(),
        }
    }

    /// The blocks standing on the field.
    pub fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    fn block_cells(&self) -> (usize, usize) {
        let (sx, sy) = self.size();
        ((sx / BLOCK_CELL) as usize + 1, (sy / BLOCK_CELL) as usize + 1)
    }

    fn block_cell(&self, x: f32, y: f32) -> (usize, usize) {
        let (cx, cy) = self.block_cells();
        let fx = ((x - self.x0) / BLOCK_CELL).clamp(0.0, (cx - 1) as f32);
        let fy = ((y - self.y0) / BLOCK_CELL).clamp(0.0, (cy - 1) as f32);
        (fx as usize, fy as usize)
    }

    /// Replaces the blocks and rebuilds their lookup grid.
    pub fn set_blocks(&mut self, blocks: Vec<Block>) {
        self.blocks = blocks;
        self.block_start.clear();
        self.block_items.clear();
        if self.blocks.is_empty() {
            return;
        }
        let (cx, cy) = self.block_cells();
        let mut cells: Vec<Vec<u32>> = vec![Vec::new(); cx * cy];
        for (k, b) in self.blocks.iter().enumerate() {
            let (i0, j0) = self.block_cell(b.x[0], b.y[0]);
            let (i1, j1) = self.block_cell(b.x[1], b.y[1]);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    cells[j * cx + i].push(k as u32);
                }
            }
        }
        self.block_start.push(0);
        for c in cells {
            self.block_items.extend(c);
            self.block_start.push(self.block_items.len() as u32);
        }
    }

    /// Height of the highest block over world `(x, y)`, if any.
    #[inline]
    pub fn block_height_at(&self, x: f32, y: f32) -> Option<f32> {
        if self.blocks.is_empty() {
            return None;
        }
        let (cx, _) = self.block_cells();
        let (i, j) = self.block_cell(x, y);
        let c = j * cx + i;
        let items = &self.block_items[self.block_start[c] as usize..self.block_start[c + 1] as usize];
        items
            .iter()
            .map(|&k| &self.blocks[k as usize])
            .filter(|b| b.covers(x, y))
            .map(|b| b.top)
            .reduce(f32::max)
    }

    /// Height at vertex `(ix, iy)`.
    #[inline]
    pub fn at(&self, ix: usize, iy: usize) -> f32 {
        self.h[iy * self.nx + ix]
    }

    /// Terrain height under world `(x, y)`: the field interpolated on the collider's
    /// triangles, or the top of a block standing there if that is higher. Points outside the
    /// map read the nearest edge.
    #[inline]
    pub fn height_at(&self, x: f32, y: f32) -> f32 {
        let field = self.field_height_at(x, y);
        match self.block_height_at(x, y) {
            Some(top) => top.max(field),
            None => field,
        }
    }

    /// The height field alone under world `(x, y)` (no blocks), interpolated on the
    /// collider's triangles.
    #[inline]
    pub fn field_height_at(&self, x: f32, y: f32) -> f32 {
        let fx = ((x - self.x0) / self.res).clamp(0.0, (self.nx - 1) as f32);
        let fy = ((y - self.y0) / self.res).clamp(0.0, (self.ny - 1) as f32);
        let ix = (fx as usize).min(self.nx - 2);
        let iy = (fy as usize).min(self.ny - 2);
        // parry: row i ↔ x, column j ↔ y; triangles (p00, p10, p01) and (p10, p11, p01) with
        // p10 = (i+1, j), p01 = (i, j+1). v along x, u along y.
        let (v, u) = (fx - ix as f32, fy - iy as f32);
        let h00 = self.at(ix, iy);
        let h10 = self.at(ix + 1, iy);
        let h01 = self.at(ix, iy + 1);
        let h11 = self.at(ix + 1, iy + 1);
        if u + v <= 1.0 {
            h00 + v * (h10 - h00) + u * (h01 - h00)
        } else {
            h11 + (1.0 - v) * (h01 - h11) + (1.0 - u) * (h10 - h11)
        }
    }

    /// Extent along x and y, m.
    pub fn size(&self) -> (f32, f32) {
        ((self.nx - 1) as f32 * self.res, (self.ny - 1) as f32 * self.res)
    }

    /// The rapier shape (shared: every world's collider can point at the same field) and
    /// its pose.
    pub fn collider_shape(&self) -> (SharedShape, Pose) {
        let (sx, sy) = self.size();
        let heights = Array2::new(self.nx, self.ny, self.h.clone());
        let shape = SharedShape::heightfield_with_flags(
            heights,
            Vector::new(sy, 1.0, sx),
            HeightFieldFlags::FIX_INTERNAL_EDGES,
        );
        // local x → world Y, local y → world Z, local z → world X
        let rot = Rotation::from_mat3(&Mat3::from_cols(Vector::Y, Vector::Z, Vector::X));
        let pose = Pose::from_parts(Vector::new(self.x0 + sx / 2.0, self.y0 + sy / 2.0, 0.0), rot);
        (shape, pose)
    }
}

/// One kind of terrain tile. `s` (difficulty or tier) in `[0, 1]` scales the feature.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TileKind {
    /// Flat plane.
    Flat,
    /// Perlin-like rough ground, heights `0 … max_height·s` (reference §9.3).
    Perlin {
        /// Height at difficulty 1, m (0.10 in training).
        max_height: f32,
        /// Noise frequency relative to the pixel count (0.7 / 0.75).
        frequency: f32,
        /// Octaves (2).
        octaves: u32,
    },
    /// Independent uniform heights per vertex in `[0, max_height]`, quantised to 5 mm;
    /// difficulty-independent, as in the authors' framework (reference §9.2 / §12.15).
    RandomUniform {
        /// Maximum height, m (0.05 stage 1, 0.10 transport).
        max_height: f32,
    },
    /// Sinusoidal waves along x: `A sin(2πx/λ)`, `A = amplitude·s`, `λ = 1.55 + 0.1·s`.
    Wave {
        /// Amplitude at difficulty 1, m (0.10).
        amplitude: f32,
    },
    /// Evaluation slope ridge: up-ramp of slope `0.30·s` over 1 m starting `start` m ahead
    /// of the tile centre, a `plateau` m plateau, 1 m down-ramp (lanes: 1.0 / 0.4; success
    /// track: 2.0 / 0.5).
    SlopeRidge {
        /// Ramp start ahead of the tile centre, m.
        start: f32,
        /// Plateau length, m.
        plateau: f32,
    },
    /// Evaluation speed bumps: 0.2 m long blocks of height `0.12·s`, every 1 m.
    Bumps,
    /// Evaluation one-sided bridge: the +y half raised by `0.25·s`.
    Bridge,
    /// Transport-training speed bumps (reference §9.3): 8 trapezoid bumps along x of height
    /// `max_height·s`, each U(0.2, 0.4) m wide with a plateau fraction U(0, 0.4), constant
    /// along y except two flat gaps of U(0.5, 1.0) m per bump (one in each half of the tile
    /// width), and a 2 × 2 m flat spawn square at the tile centre. Drawn per tile.
    SpeedBumps {
        /// Height at difficulty 1, m (0.20).
        max_height: f32,
    },
}

/// Deterministic pseudo-random value in `[0, 1)` for integer coordinates (a hash, so tiles
/// need no RNG state and a given seed always gives the same field).
fn hash01(seed: u64, a: i64, b: i64, c: i64) -> f32 {
    let mut z = seed
        ^ (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (c as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 24) as f32
}

/// Periodic value noise on an `n × n` pixel tile: per octave a `g × g` grid of U(−1, 1)
/// values (g = max(2, n·frequency·2^o)), bilinearly zoomed with wrap, weighted 0.5^o,
/// normalised by the weight sum → `[−1, 1]`.
fn perlin_like(n: usize, ix: usize, iy: usize, frequency: f32, octaves: u32, seed: u64) -> f32 {
    let mut total = 0.0f32;
    let mut weights = 0.0f32;
    for o in 0..octaves {
        let g = ((n as f32 * frequency * (1 << o) as f32) as usize).clamp(2, n.max(2));
        let amp = 0.5f32.powi(o as i32);
        let fx = ix as f32 / n as f32 * g as f32;
        let fy = iy as f32 / n as f32 * g as f32;
        let (gx, gy) = (fx as usize, fy as usize);
        let (tx, ty) = (fx - gx as f32, fy - gy as f32);
        let v = |a: usize, b: usize| 2.0 * hash01(seed, o as i64, (a % g) as i64, (b % g) as i64) - 1.0;
        let top = v(gx, gy) * (1.0 - tx) + v(gx + 1, gy) * tx;
        let bot = v(gx, gy + 1) * (1.0 - tx) + v(gx + 1, gy + 1) * tx;
        total += amp * (top * (1.0 - ty) + bot * ty);
        weights += amp;
    }
    (total / weights).clamp(-1.0, 1.0)
}

/// Width of the linear ramp to zero at every tile edge, m. Tiles of different kinds then
/// meet without a cliff and without the authors' one-pixel zero notch (docs/decisions.md).
pub const EDGE_TAPER: f32 = 0.25;

/// Height of a tile of `kind` at local offset `(dx, dy)` from its centre, for a tile of
/// `size_x × size_y` sampled at `res`. `seed` fixes the random kinds.
#[allow(clippy::too_many_arguments)]
pub fn tile_height(kind: TileKind, s: f32, dx: f32, dy: f32, size_x: f32, size_y: f32, res: f32, seed: u64) -> f32 {
    let (half, half_y) = (size_x / 2.0, size_y / 2.0);
    let size = size_x;
    let raw = match kind {
        TileKind::Flat => 0.0,
        TileKind::Perlin {
            max_height,
            frequency,
            octaves,
        } => {
            let n = (size / res).round() as usize;
            let ix = (((dx + half) / res).round() as usize).min(n);
            let iy = (((dy + half) / res).round() as usize).min(n);
            let v = perlin_like(n, ix % n.max(1), iy % n.max(1), frequency, octaves, seed);
            max_height * s * (v + 1.0) / 2.0
        }
        TileKind::RandomUniform { max_height } => {
            let ix = ((dx + half) / res).round() as i64;
            let iy = ((dy + half) / res).round() as i64;
            let steps = (max_height / 0.005).round() as i64;
            let k = (hash01(seed, 7, ix, iy) * (steps + 1) as f32) as i64;
            k.min(steps) as f32 * 0.005
        }
        TileKind::Wave { amplitude } => {
            let lambda = 1.55 + 0.10 * s;
            amplitude * s * (std::f32::consts::TAU * dx / lambda).sin()
        }
        TileKind::SlopeRidge { start, plateau } => {
            let slope = 0.30 * s;
            let x = dx - start;
            if (0.0..1.0).contains(&x) {
                slope * x
            } else if (1.0..1.0 + plateau).contains(&x) {
                slope
            } else if (1.0 + plateau..2.0 + plateau).contains(&x) {
                slope * (2.0 + plateau - x)
            } else {
                0.0
            }
        }
        TileKind::Bumps => match bump_centre(dx, half) {
            Some(_) => BUMP_HEIGHT * s,
            None => 0.0,
        },
        TileKind::SpeedBumps { max_height } => speed_bump_height(max_height * s, dx, dy, size_x, size_y, seed),
        TileKind::Bridge => {
            if dy >= 0.0 {
                BRIDGE_HEIGHT * s
            } else {
                0.0
            }
        }
    };
    // Taper to zero at the tile edge (the bridge keeps its height along x: it is one
    // continuous raised lane in evaluation).
    let ex = (half - dx.abs()) / EDGE_TAPER;
    let ey = (half_y - dy.abs()) / EDGE_TAPER;
    let fade = match kind {
        TileKind::Bridge => ey.clamp(0.0, 1.0),
        _ => ex.min(ey).clamp(0.0, 1.0),
    };
    raw * fade
}

/// Height of an evaluation bump block at tier 100 %, m (reference §9.4).
pub const BUMP_HEIGHT: f32 = 0.12;
/// Length of an evaluation bump block along x, m: its top spans the first to the last raised
/// vertex, `c − 0.1 … c + 0.1` at 0.1 m.
pub const BUMP_LENGTH: f32 = 0.2;
/// Rise of the one-sided bridge at tier 100 %, m (reference §9.4).
pub const BRIDGE_HEIGHT: f32 = 0.25;
/// Bumps keep clear of the tile's ends by this much, m.
const BUMP_MARGIN: f32 = 0.3;
/// Tolerance of the vertex tests, m: grid coordinates carry float rounding, and every block
/// must raise the same vertices in every row and tier.
const GRID_EPS: f32 = 1e-3;

/// Centre (offset from the tile centre along x) of the evaluation bump block over `dx`, if
/// any: blocks centred at ±0.5, ±1.5, … m, [`BUMP_LENGTH`] long, wholly inside a 0.3 m end
/// margin. Decided by the distance to the nearest centre, with a tolerance, so that every
/// block raises the same three vertices (at 0.1 m) whatever the rounding of `dx`.
pub fn bump_centre(dx: f32, half: f32) -> Option<f32> {
    let c = if dx < 0.0 { -1.0 } else { 1.0 } * (dx.abs().floor() + 0.5);
    let on = (dx - c).abs() <= BUMP_LENGTH / 2.0 + GRID_EPS;
    let clear = c.abs() + BUMP_LENGTH / 2.0 <= half - BUMP_MARGIN + GRID_EPS;
    (on && clear).then_some(c)
}

/// Quantises a height to the 5 mm vertical step of the authors' height fields.
fn quantise(h: f32) -> f32 {
    (h / 0.005).round() * 0.005
}

fn speed_bump_height(h: f32, dx: f32, dy: f32, size_x: f32, size_y: f32, seed: u64) -> f32 {
    if dx.abs() < 1.0 && dy.abs() < 1.0 {
        return 0.0; // spawn square
    }
    let inner = size_x - 2.0 * EDGE_TAPER;
    let x = dx + size_x / 2.0 - EDGE_TAPER; // from the inner edge
    let pitch = inner / 8.0;
    let k = (x / pitch - 0.5).floor().max(0.0) as i64;
    let mut best = 0.0f32;
    // a bump is narrower than its pitch, so only the bump starting at or before x matters
    for k in [k, k - 1] {
        if !(0..8).contains(&k) {
            continue;
        }
        let start = pitch * (k as f32 + 0.5);
        let width = 0.2 + 0.2 * hash01(seed, k, 1, 0);
        let plateau = width * 0.4 * hash01(seed, k, 2, 0);
        let ramp = (width - plateau) / 2.0;
        let u = x - start;
        if !(0.0..width).contains(&u) {
            continue;
        }
        // two lateral gaps, one in each half of the width
        let half = size_y / 2.0;
        let in_gap = (0..2).any(|band| {
            let len = 0.5 + 0.5 * hash01(seed, k, 3, band);
            let lo = -half + band as f32 * half;
            let g0 = lo + (half - len) * hash01(seed, k, 4, band);
            (g0..g0 + len).contains(&dy)
        });
        if in_gap {
            continue;
        }
        let v = if u < ramp {
            h * u / ramp.max(1e-6)
        } else if u < ramp + plateau {
            h
        } else {
            h * (width - u) / ramp.max(1e-6)
        };
        best = best.max(v);
    }
    best
}

/// A grid of tiles: `rows` along x (difficulty increases with the row), `cols` along y
/// (one kind per column), surrounded by a flat border.
#[derive(Clone, Debug, PartialEq)]
pub struct TerrainGrid {
    /// Tile length along x, m.
    pub tile: f32,
    /// Tile width along y, m.
    pub tile_y: f32,
    /// A fixed tier per column (evaluation lanes), overriding the row difficulty.
    pub column_tier: Option<Vec<f32>>,
    /// Features exist only for `dx` in this range from the tile centre (success track).
    pub feature_band: Option<(f32, f32)>,
    /// Flat border around the grid, m.
    pub border: f32,
    /// Grid spacing, m.
    pub res: f32,
    /// Difficulty rows.
    pub rows: usize,
    /// Kind of each column.
    pub columns: Vec<TileKind>,
    /// Seed for the random kinds.
    pub seed: u64,
}

impl TerrainGrid {
    /// Stage-1 training terrain (reference §9.2): 10 rows × 20 columns of 8 m tiles at
    /// 0.1 m, columns 0–6 flat, 7–13 Perlin (0–0.10 m × difficulty), 14–19 random 0–0.05 m.
    pub fn stage1() -> Self {
        let mut columns = vec![TileKind::Flat; 7];
        columns.extend(
            [TileKind::Perlin {
                max_height: 0.10,
                frequency: 0.7,
                octaves: 2,
            }; 7],
        );
        columns.extend([TileKind::RandomUniform { max_height: 0.05 }; 6]);
        Self {
            tile: 8.0,
            tile_y: 8.0,
            column_tier: None,
            feature_band: None,
            border: 20.0,
            res: 0.1,
            rows: 10,
            columns,
            seed: 42,
        }
    }

    /// Transport (Stage-2) training terrain (reference §9.3): 10 rows × 20 columns of 8 m
    /// tiles at 0.05 m, columns 0–3 flat, 4–7 random 0–0.10 m, 8–10 Perlin (0–0.10 m ×
    /// difficulty, frequency 0.75), 11–19 speed bumps (0–0.20 m × difficulty).
    pub fn transport() -> Self {
        let mut columns = vec![TileKind::Flat; 4];
        columns.extend([TileKind::RandomUniform { max_height: 0.10 }; 4]);
        columns.extend(
            [TileKind::Perlin {
                max_height: 0.10,
                frequency: 0.75,
                octaves: 2,
            }; 3],
        );
        columns.extend([TileKind::SpeedBumps { max_height: 0.20 }; 9]);
        Self {
            res: 0.05,
            columns,
            ..Self::stage1()
        }
    }

    /// A diagnostic grid, not the paper's (which has no step in training, reference §9.2):
    /// the stage-1 grid with columns 0–4 flat, 5–9 Perlin, 10–14 random and 15–19 the
    /// evaluation's one-sided bridge at the tile's difficulty (a 0 … 0.25 m step along the
    /// tile's centre line, so every spawn straddles it).
    pub fn stage1_bridge() -> Self {
        let g = Self::stage1();
        let mut columns = vec![g.columns[0]; 5];
        columns.extend([g.columns[7]; 5]);
        columns.extend([g.columns[14]; 5]);
        columns.extend([TileKind::Bridge; 5]);
        Self { columns, ..g }
    }

    /// A diagnostic grid, not the paper's: the stage-1 layout (10 rows × 20 columns of 8 m
    /// tiles) with every tile the evaluation's one-sided bridge at the 50 % tier, fixed per
    /// column, so no terrain curriculum moves it (see [`TerrainGrid::column_tier`]).
    pub fn bridge_drill() -> Self {
        let g = Self::stage1();
        Self {
            columns: vec![TileKind::Bridge; 20],
            column_tier: Some(vec![0.5; 20]),
            ..g
        }
    }

    /// One row of rough tiles at full difficulty: 4 Perlin then 4 random-uniform columns.
    pub fn rough() -> Self {
        let g = Self::stage1();
        let mut columns = vec![g.columns[7]; 4];
        columns.extend([g.columns[14]; 4]);
        Self { rows: 1, columns, ..g }
    }

    /// A single flat tile (tests, benchmarks).
    pub fn flat() -> Self {
        Self {
            rows: 1,
            columns: vec![TileKind::Flat],
            seed: 0,
            ..Self::stage1()
        }
    }

    /// The 16 evaluation lanes (reference §9.4): 4 identical rows of 8 m × 4 m tiles; column
    /// c is type c / 4 (slope ridge, bumps, Perlin, one-sided bridge) at tier
    /// [25, 50, 75, 100] % (c mod 4).
    pub fn eval_lanes() -> Self {
        let kinds = [
            TileKind::SlopeRidge {
                start: 1.0,
                plateau: 0.4,
            },
            TileKind::Bumps,
            TileKind::Perlin {
                max_height: 0.10,
                frequency: 0.75,
                octaves: 2,
            },
            TileKind::Bridge,
        ];
        let columns = (0..16).map(|c| kinds[c / 4]).collect();
        let tiers = (0..16).map(|c| [0.25, 0.5, 0.75, 1.0][c % 4]).collect();
        Self {
            tile: 8.0,
            tile_y: 4.0,
            column_tier: Some(tiers),
            feature_band: None,
            rows: 4,
            columns,
            ..Self::stage1()
        }
    }

    /// The payload success track (reference §9.5): one row of 12 m × 4 m tiles, the 16
    /// conditions, features only in the band 2.0–4.5 m ahead of the tile centre.
    pub fn success_track() -> Self {
        let mut g = Self::eval_lanes();
        g.columns[..4].fill(TileKind::SlopeRidge {
            start: 2.0,
            plateau: 0.5,
        });
        Self {
            tile: 12.0,
            rows: 1,
            feature_band: Some((2.0, 4.5)),
            ..g
        }
    }

    /// The tier of tile `(row, col)`: the column's fixed tier on evaluation grids, else the
    /// tile's difficulty.
    pub fn tier(&self, row: usize, col: usize) -> f32 {
        match &self.column_tier {
            Some(t) => t[col],
            None => self.difficulty(row, col),
        }
    }

    /// Difficulty of tile `(row, col)`: `(row + u) / rows` with `u ~ U(0, 1)` drawn once per
    /// tile from the grid's seed, as the authors draw it (reference §9.1); 1 for a single row.
    pub fn difficulty(&self, row: usize, col: usize) -> f32 {
        if self.rows == 1 {
            1.0
        } else {
            let u = hash01(self.seed, 0x7E11, row as i64, col as i64);
            (row as f32 + u) / self.rows as f32
        }
    }

    /// Whether a tile of `kind` at tier `s` is built as vertical-walled [`Block`]s: its step
    /// (quantised to 5 mm, as the authors' integer heights are) is steeper than
    /// [`SLOPE_THRESHOLD`] over one grid spacing. Lower steps stay one-spacing ramps of the
    /// field, as the authors' conversion leaves them.
    pub fn is_wall(&self, kind: TileKind, s: f32) -> bool {
        let step = match kind {
            TileKind::Bumps => BUMP_HEIGHT * s,
            TileKind::Bridge => BRIDGE_HEIGHT * s,
            _ => return false,
        };
        quantise(step) > SLOPE_THRESHOLD * self.res + GRID_EPS * 0.1
    }

    /// Whether the bump block centred `c` ahead of the tile centre lies inside the feature
    /// band (every tile's band when there is none).
    fn bump_in_band(&self, c: f32) -> bool {
        match self.feature_band {
            Some((a, b)) => c - BUMP_LENGTH / 2.0 >= a - GRID_EPS && c + BUMP_LENGTH / 2.0 < b - GRID_EPS,
            None => true,
        }
    }

    /// The vertical-walled blocks of every wall tile (see [`TerrainGrid::is_wall`]).
    pub fn wall_blocks(&self) -> Vec<Block> {
        let mut out = Vec::new();
        let (half, half_y) = (self.tile / 2.0, self.tile_y / 2.0);
        for row in 0..self.rows {
            for (col, &kind) in self.columns.iter().enumerate() {
                let s = self.tier(row, col);
                if !self.is_wall(kind, s) {
                    continue;
                }
                let (cx, cy) = self.tile_centre(row, col);
                match kind {
                    TileKind::Bumps => {
                        let top = quantise(BUMP_HEIGHT * s);
                        let y = [cy - half_y + EDGE_TAPER, cy + half_y - EDGE_TAPER];
                        let n = (half - BUMP_MARGIN).ceil() as i32;
                        for k in -n..n {
                            let c = k as f32 + 0.5;
                            if bump_centre(c, half) != Some(c) || !self.bump_in_band(c) {
                                continue;
                            }
                            let x = [cx + c - BUMP_LENGTH / 2.0, cx + c + BUMP_LENGTH / 2.0];
                            out.push(Block { x, y, top });
                        }
                    }
                    TileKind::Bridge => {
                        let top = quantise(BRIDGE_HEIGHT * s);
                        let y = [cy, cy + half_y - EDGE_TAPER];
                        // continuous along x from tile to tile, or the band's first to last
                        // raised vertex
                        let x = match self.feature_band {
                            None => [cx - half, cx + half],
                            Some((a, b)) => {
                                let first = (a / self.res - GRID_EPS).ceil() * self.res;
                                let last = ((b / self.res - GRID_EPS).ceil() - 1.0) * self.res;
                                [cx + first, cx + last]
                            }
                        };
                        out.push(Block { x, y, top });
                    }
                    _ => unreachable!("is_wall holds only for bumps and bridges"),
                }
            }
        }
        out
    }

    /// World `(x, y)` of the centre of tile `(row, col)`. The grid is centred on the origin.
    pub fn tile_centre(&self, row: usize, col: usize) -> (f32, f32) {
        let (w, h) = (self.rows as f32 * self.tile, self.columns.len() as f32 * self.tile_y);
        (
            -w / 2.0 + (row as f32 + 0.5) * self.tile,
            -h / 2.0 + (col as f32 + 0.5) * self.tile_y,
        )
    }

    /// Builds the height map.
    pub fn build(&self) -> HeightMap {
        let (w, h) = (self.rows as f32 * self.tile, self.columns.len() as f32 * self.tile_y);
        let nx = ((w + 2.0 * self.border) / self.res).round() as usize + 1;
        let ny = ((h + 2.0 * self.border) / self.res).round() as usize + 1;
        let (x0, y0) = (-w / 2.0 - self.border, -h / 2.0 - self.border);
        let mut map = HeightMap::flat(nx, ny, self.res, x0, y0);
        for iy in 0..ny {
            for ix in 0..nx {
                let (x, y) = (x0 + ix as f32 * self.res, y0 + iy as f32 * self.res);
                let (gx, gy) = ((x + w / 2.0) / self.tile, (y + h / 2.0) / self.tile_y);
                if gx < 0.0 || gy < 0.0 || gx >= self.rows as f32 || gy >= self.columns.len() as f32 {
                    continue;
                }
                let (row, col) = (gx as usize, gy as usize);
                let (cx, cy) = self.tile_centre(row, col);
                let kind = self.columns[col];
                if let Some((a, b)) = self.feature_band {
                    let in_band = match kind {
                        TileKind::Bumps => bump_centre(x - cx, self.tile / 2.0).is_some_and(|c| self.bump_in_band(c)),
                        _ => (a..b).contains(&(x - cx)),
                    };
                    if !in_band {
                        continue;
                    }
                }
                let s = self.tier(row, col);
                if self.is_wall(kind, s) {
                    continue; // the field stays 0: the tile's blocks are the feature
                }
                // speed bumps are drawn per tile; the other random kinds share one pattern
                let seed = match kind {
                    TileKind::SpeedBumps { .. } => {
                        self.seed ^ ((row as u64) << 32 | col as u64).wrapping_mul(0xA24B_AED4_963E_E407)
                    }
                    _ => self.seed,
                };
                let v = tile_height(kind, s, x - cx, y - cy, self.tile, self.tile_y, self.res, seed);
                map.h[iy * nx + ix] = quantise(v);
            }
        }
        map.set_blocks(self.wall_blocks());
        map
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn height_at_interpolates_on_the_grid() {
        let mut m = HeightMap::flat(3, 3, 1.0, 0.0, 0.0);
        m.h[4] = 1.0; // vertex (1, 1)
        assert_eq!(m.height_at(1.0, 1.0), 1.0);
        assert_eq!(m.height_at(0.0, 0.0), 0.0);
        // the cell diagonal runs from (1, 0) to (0, 1), as in parry's triangulation
        assert_eq!(m.height_at(0.5, 0.5), 0.0);
        assert!((m.height_at(0.75, 0.75) - 0.5).abs() < 1e-6);
        assert!((m.height_at(1.5, 1.0) - 0.5).abs() < 1e-6);
        // outside: clamped to the edge
        assert_eq!(m.height_at(-5.0, -5.0), 0.0);
    }

    #[test]
    fn speed_bumps_follow_the_reference_layout() {
        let k = TileKind::SpeedBumps { max_height: 0.20 };
        let h = |dx: f32, dy: f32, seed: u64| tile_height(k, 1.0, dx, dy, 8.0, 8.0, 0.05, seed);
        // the spawn square is flat
        assert_eq!(h(0.5, 0.5, 3), 0.0);
        // walk x along a line: 8 bumps, each 0.2–0.4 m wide, peak 0.20 m (a triangle may peak
        // just below at 1 cm sampling)
        for y in [-2.9f32, 2.9] {
            let mut bumps = Vec::new();
            let mut start = None;
            for i in 0..=760 {
                let x = -3.8 + 0.01 * i as f32;
                let v = h(x, y, 3);
                match (v > 0.0, start) {
                    (true, None) => start = Some((x, v)),
                    (true, Some((x0, m))) => start = Some((x0, v.max(m))),
                    (false, Some((x0, m))) => {
                        bumps.push((x0, x - x0, m));
                        start = None;
                    }
                    _ => {}
                }
            }
            let on_line = bumps.len();
            assert!(
                (6..=8).contains(&on_line),
                "up to 8 bumps (gaps may cut some): {bumps:?}"
            );
            for (_, w, m) in &bumps {
                assert!(*w > 0.15 && *w < 0.42 && *m > 0.17 && *m <= 0.2 + 1e-6, "{bumps:?}");
            }
        }
        // half the height at difficulty 0.5; another tile, another layout
        assert!((0..800).all(|i| {
            let x = -3.8 + 0.0095 * i as f32;
            (tile_height(k, 0.5, x, 2.0, 8.0, 8.0, 0.05, 3) - 0.5 * h(x, 2.0, 3)).abs() < 1e-6
        }));
        assert!((0..800).any(|i| {
            let x = -3.8 + 0.0095 * i as f32;
            h(x, 2.0, 3) != h(x, 2.0, 4)
        }));
        // across y through a bump's crest: a flat gap of at least 0.5 m in each half
        let crest = (0..760)
            .map(|i| -3.8 + 0.01 * i as f32)
            .find(|&x| x.abs() > 1.0 && (h(x, -3.0, 3) - 0.2).abs() < 0.02 && (h(x, 3.0, 3) - 0.2).abs() < 0.02);
        let x = crest.expect("a bump crest raised at both y = ±3");
        for (lo, hi) in [(-3.7f32, 0.0f32), (0.0, 3.7)] {
            let (mut run, mut longest) = (0.0f32, 0.0f32);
            for i in 0..=((hi - lo) / 0.01) as usize {
                run = if h(x, lo + 0.01 * i as f32, 3) == 0.0 {
                    run + 0.01
                } else {
                    0.0
                };
                longest = longest.max(run);
            }
            assert!(longest >= 0.45, "gap in [{lo}, {hi}] at x = {x}: {longest} m");
        }
        let g = TerrainGrid::transport();
        assert_eq!((g.res, g.columns.len(), g.rows), (0.05, 20, 10));
        assert_eq!(g.columns[11], k);
    }

    #[test]
    fn tiles_scale_with_difficulty_and_fade_at_edges() {
        let k = TileKind::SlopeRidge {
            start: 1.0,
            plateau: 0.4,
        };
        assert!((tile_height(k, 1.0, 2.2, 0.0, 8.0, 8.0, 0.1, 0) - 0.30).abs() < 1e-6);
        assert!((tile_height(k, 0.5, 2.2, 0.0, 8.0, 8.0, 0.1, 0) - 0.15).abs() < 1e-6);
        assert!(
            (tile_height(k, 1.0, 1.5, 0.0, 8.0, 8.0, 0.1, 0) - 0.15).abs() < 1e-6,
            "half-way up the ramp"
        );
        assert!((tile_height(TileKind::Bridge, 1.0, 0.0, 3.99, 8.0, 8.0, 0.1, 0) - 0.25 * 0.04).abs() < 1e-6);
        assert_eq!(
            tile_height(TileKind::Bridge, 1.0, 3.99, 1.0, 8.0, 8.0, 0.1, 0),
            0.25,
            "bridge is continuous along x"
        );
        let p = TileKind::Perlin {
            max_height: 0.1,
            frequency: 0.7,
            octaves: 2,
        };
        for i in 0..50 {
            let v = tile_height(p, 1.0, -3.0 + i as f32 * 0.1, 0.3, 8.0, 8.0, 0.1, 42);
            assert!((0.0..=0.1).contains(&v));
        }
        assert_eq!(tile_height(p, 1.0, 4.0, 0.0, 8.0, 8.0, 0.1, 42), 0.0);
    }

    #[test]
    fn evaluation_lanes_and_success_track() {
        let g = TerrainGrid::eval_lanes();
        let m = g.build();
        // slope at tier 100 %: peak 0.30 m 2.2 m ahead of the tile centre; tier 25 %: 0.075 m
        let (cx, cy) = g.tile_centre(0, 3);
        assert!(
            (m.height_at(cx + 2.2, cy) - 0.30).abs() < 0.006,
            "{}",
            m.height_at(cx + 2.2, cy)
        );
        let (cx, cy) = g.tile_centre(0, 0);
        assert!((m.height_at(cx + 2.2, cy) - 0.075).abs() < 0.006);
        // bridge at tier 50 %: +y half raised 0.125 m, -y half at 0
        let (cx, cy) = g.tile_centre(2, 13);
        assert!((m.height_at(cx, cy + 1.0) - 0.125).abs() < 0.006 && m.height_at(cx, cy - 1.0).abs() < 1e-6);
        // bumps at tier 100 %: 0.12 m blocks centred 0.5 m ahead
        let (cx, cy) = g.tile_centre(0, 7);
        assert!((m.height_at(cx + 0.5, cy) - 0.12).abs() < 0.006 && m.height_at(cx + 1.0, cy).abs() < 1e-6);
        let s = TerrainGrid::success_track();
        let sm = s.build();
        let (cx, cy) = s.tile_centre(0, 3);
        assert_eq!(sm.height_at(cx + 1.5, cy), 0.0, "flat entry");
        assert!(
            (sm.height_at(cx + 3.25, cy) - 0.30).abs() < 0.006,
            "plateau 3.0–3.5 m ahead"
        );
        let (cx, cy) = s.tile_centre(0, 15);
        assert!(
            sm.height_at(cx + 1.0, cy + 1.0).abs() < 1e-6 && (sm.height_at(cx + 3.0, cy + 1.0) - 0.25).abs() < 0.006
        );
    }

    /// Plateaus (runs at the full height `top`, sampled every 1 cm along x) of the lane at
    /// `(row, col)` through `y`.
    fn plateaus(m: &HeightMap, g: &TerrainGrid, row: usize, col: usize, dy: f32, top: f32) -> Vec<(f32, f32)> {
        let (cx, cy) = g.tile_centre(row, col);
        let n = (g.tile / 0.01) as usize;
        let mut out = Vec::new();
        let mut start = None;
        for i in 0..=n {
            let x = cx - g.tile / 2.0 + 0.005 + 0.01 * i as f32;
            let up = (m.height_at(x, cy + dy) - top).abs() < 1e-4;
            match (up, start) {
                (true, None) => start = Some(x),
                (false, Some(x0)) => {
                    out.push((x0 - cx, x - 0.01 - x0));
                    start = None;
                }
                _ => {}
            }
        }
        out
    }

    #[test]
    fn issue_22_every_bump_is_a_0_2_m_block_in_every_row_and_tier() {
        for (g, per_tile) in [(TerrainGrid::eval_lanes(), 8usize), (TerrainGrid::success_track(), 2)] {
            let m = g.build();
            for col in 4..8 {
                let s = g.tier(0, col);
                let top = (BUMP_HEIGHT * s / 0.005).round() * 0.005;
                let wall = g.is_wall(TileKind::Bumps, s);
                assert_eq!(wall, s > 0.5, "tiers 75 and 100 % are above the slope threshold");
                for row in 0..g.rows {
                    for dy in [-1.5f32, 0.0, 0.7, 1.5] {
                        let runs = plateaus(&m, &g, row, col, dy, top);
                        assert_eq!(runs.len(), per_tile, "row {row} col {col} dy {dy}: {runs:?}");
                        for &(x0, w) in &runs {
                            // the top spans c − 0.1 … c + 0.1 (three raised vertices at 0.1 m)
                            let c = x0 + w / 2.0;
                            assert!((w - 0.2).abs() < 0.011, "row {row} col {col}: width {w} at {x0}");
                            assert!(
                                ((c - 0.5).rem_euclid(1.0)).min(1.0 - (c - 0.5).rem_euclid(1.0)) < 0.011,
                                "centre {c}"
                            );
                        }
                        if g.feature_band.is_some() {
                            let at = |k: usize| runs[k].0 + runs[k].1 / 2.0;
                            assert!((at(0) - 2.5).abs() < 0.011 && (at(1) - 3.5).abs() < 0.011, "{runs:?}");
                        }
                        // a wall rises within 1 cm; a ramp over one spacing (0.1 m)
                        let (cx, cy) = g.tile_centre(row, col);
                        let x0 = cx + runs[0].0;
                        let foot = m.height_at(x0 - 0.02, cy + dy);
                        if wall {
                            assert_eq!(foot, 0.0, "vertical wall before the block at {x0}");
                        } else {
                            assert!(foot > 0.0 && foot < top, "one-spacing ramp before the block");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn issue_22_the_bridge_edge_is_a_wall_above_the_slope_threshold() {
        for g in [TerrainGrid::eval_lanes(), TerrainGrid::success_track()] {
            let m = g.build();
            for col in 12..16 {
                let s = g.tier(0, col);
                let top = (BRIDGE_HEIGHT * s / 0.005).round() * 0.005;
                let (cx, cy) = g.tile_centre(0, col);
                let x = cx + 3.0;
                assert!((m.height_at(x, cy + 0.02) - top).abs() < 1e-6, "tier {s}");
                assert!((m.height_at(x, cy + 1.7) - top).abs() < 1e-6, "tier {s}");
                let below = m.height_at(x, cy - 0.02);
                if s > 0.25 {
                    assert_eq!(below, 0.0, "tier {s}: vertical edge");
                    assert!(m.blocks().iter().any(|b| b.covers(x, cy + 0.5)));
                } else {
                    assert!(below > 0.0 && below < top, "tier {s}: a one-spacing ramp ({below})");
                }
            }
        }
        // the field under a block is flat: the block alone is the feature
        let g = TerrainGrid::eval_lanes();
        let m = g.build();
        let (cx, cy) = g.tile_centre(1, 15);
        assert_eq!(m.field_height_at(cx, cy + 1.0), 0.0);
        assert_eq!(m.height_at(cx, cy + 1.0), 0.25);
        // continuous along x from row to row: no notch at the tile boundary
        let edge = cx + g.tile / 2.0;
        assert!((-5..=5).all(|k| m.height_at(edge + 0.01 * k as f32, cy + 1.0) == 0.25));
        // training grids have no blocks
        assert!(TerrainGrid::stage1().build().blocks().is_empty());
    }

    #[test]
    fn issue_22_row_difficulty_is_drawn_per_tile() {
        let g = TerrainGrid::stage1();
        let mut all = Vec::new();
        for row in 0..g.rows {
            for col in 0..g.columns.len() {
                let d = g.difficulty(row, col);
                assert!(
                    d >= row as f32 / 10.0 && d < (row + 1) as f32 / 10.0,
                    "({row}, {col}): {d}"
                );
                assert_eq!(d, g.difficulty(row, col), "deterministic");
                all.push(d);
            }
        }
        // spread over each row's tenth, not its centre: the per-tile offsets look uniform
        let u: Vec<f32> = all
            .iter()
            .enumerate()
            .map(|(k, d)| d * 10.0 - (k / 20) as f32)
            .collect();
        let mean = u.iter().sum::<f32>() / u.len() as f32;
        assert!((mean - 0.5).abs() < 0.1, "mean offset {mean}");
        assert!(u.iter().filter(|&&v| v < 0.25).count() > 20 && u.iter().filter(|&&v| v > 0.75).count() > 20);
        assert_eq!(TerrainGrid::rough().difficulty(0, 3), 1.0);
    }

    #[test]
    fn stage1_bridge_diagnostic_grid_steps_with_the_row() {
        let g = TerrainGrid::stage1_bridge();
        assert_eq!(g.columns.len(), 20);
        assert!(g.columns[..5].iter().all(|k| *k == TileKind::Flat));
        assert!(g.columns[15..].iter().all(|k| *k == TileKind::Bridge));
        let m = g.build();
        for row in [0, 4, 9] {
            let col = 17;
            let (cx, cy) = g.tile_centre(row, col);
            let d = g.difficulty(row, col);
            let top = (0.25 * d / 0.005).round() * 0.005;
            // raised on the +y side of the centre line, level with the ground on the other
            assert!((m.height_at(cx + 1.0, cy + 1.0) - top).abs() < 1e-6, "row {row}: {top}");
            assert_eq!(m.height_at(cx + 1.0, cy - 1.0), 0.0, "row {row}");
            // a wall where the step is steeper than the threshold over one spacing
            assert_eq!(g.is_wall(TileKind::Bridge, d), top > 0.075 + 1e-6, "row {row}: {top}");
        }
        // the drill: every tile a 0.125 m wall at the tile's centre line, whatever its row
        let drill = TerrainGrid::bridge_drill();
        let dm = drill.build();
        for (row, col) in [(0, 0), (9, 19), (4, 7)] {
            let (cx, cy) = drill.tile_centre(row, col);
            assert_eq!(drill.tier(row, col), 0.5);
            assert!((dm.height_at(cx, cy + 0.5) - 0.125).abs() < 1e-6, "({row}, {col})");
            assert_eq!(dm.height_at(cx, cy - 0.5), 0.0, "({row}, {col})");
        }
        // the other columns are the stage-1 kinds
        assert_eq!(g.columns[7], TerrainGrid::stage1().columns[7]);
        assert_eq!(g.columns[12], TerrainGrid::stage1().columns[14]);
    }

    #[test]
    fn grid_layout() {
        let g = TerrainGrid::stage1();
        assert_eq!(g.tile_centre(0, 0), (-36.0, -76.0));
        let m = g.build();
        assert_eq!(m.size(), (120.0, 200.0));
        // rough columns have relief in the hardest row, flat ones none
        let relief = |col: usize| {
            let (cx, cy) = g.tile_centre(9, col);
            (0..40)
                .map(|k| m.height_at(cx - 2.0 + k as f32 * 0.1, cy))
                .fold(0.0f32, f32::max)
        };
        assert_eq!(relief(0), 0.0);
        assert!(relief(8) > 0.02 && relief(15) > 0.01, "{} {}", relief(8), relief(15));
    }
}
