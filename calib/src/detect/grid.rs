//! Robust ordering of hole candidates into the board's grid, in OpenCV's object-point order.
//!
//! Both layouts are square lattices: the symmetric grid directly, the asymmetric one rotated by
//! 45 degrees with spacing s√2 (its holes sit where `X + Y` is even in units of `s`). From seed
//! holes the lattice is grown hole by hole, each step predicted from the steps already taken next
//! to it (so strong lens distortion and perspective are followed locally). The grown lattice is
//! then matched to the board's lattice under every unimodular change of basis and translation;
//! a view is accepted only when the board is covered and the match is unique up to the fixed
//! orientation rule, never guessed.

use std::collections::{HashMap, VecDeque};

use nalgebra::{Matrix2, Point2, Vector2};
use sensors::{Board, Pattern};

use super::blobs::Blob;

/// Seeds tried at most (the best-supported candidates first).
const MAX_SEEDS: usize = 40;
/// Candidates kept at most (by support) before ordering.
const MAX_CANDIDATES: usize = 600;
/// A predicted hole must lie within this fraction of the local step.
const STEP_TOLERANCE: f64 = 0.3;
/// Neighbouring holes' areas may differ at most by this factor.
const AREA_RATIO: f64 = 3.0;

/// Why a view's candidates could not be ordered into the board's grid.
#[derive(Debug, Clone, PartialEq)]
pub enum GridFailure {
    /// Fewer candidates than the board has holes.
    TooFewCandidates {
        /// Candidates found.
        found: usize,
    },
    /// A partial grid whose missing holes fall outside the image (where they cannot be predicted:
    /// a partial grid that runs to the image border): the board is partly outside.
    PartlyOutside {
        /// Holes in the largest grid found.
        found: usize,
    },
    /// Only part of the grid could be ordered.
    Incomplete {
        /// Holes in the largest grid found.
        found: usize,
    },
    /// More than one placement of the board fits the lattice.
    Ambiguous {
        /// Number of distinct placements.
        placements: usize,
    },
    /// A complete grid with a hole away from where its neighbours' local homography puts it.
    Inconsistent {
        /// The hole's index in OpenCV order.
        hole: usize,
        /// Its distance from the predicted position, pixels.
        offset_px: f64,
        /// The local hole spacing there, pixels.
        step_px: f64,
    },
}

impl GridFailure {
    /// The reason in words, for reports and errors.
    pub fn describe(&self, board_len: usize) -> String {
        match self {
            GridFailure::TooFewCandidates { found } => format!("only {found} hole candidates found, the board has {board_len}"),
            GridFailure::PartlyOutside { found } => {
                format!("board partly outside the image: a grid of {found} of {board_len} holes runs to the image border")
            }
            GridFailure::Incomplete { found } => format!("only {found} of {board_len} holes could be ordered into a consistent grid"),
            GridFailure::Ambiguous { placements } => format!("the grid fits the board in {placements} ways; ordering would be a guess"),
            GridFailure::Inconsistent { hole, offset_px, step_px } => format!(
                "grid not consistent: hole {hole} lies {offset_px:.1} px from where its neighbours' homography puts it (spacing {step_px:.1} px)"
            ),
        }
    }
}

/// The board's lattice coordinates of each hole (OpenCV order).
pub(super) fn board_lattice(board: &Board) -> Vec<(i32, i32)> {
    let [per_row, rows] = board.pattern_size;
    let mut out = Vec::with_capacity(board.len());
    for i in 0..rows as i32 {
        for j in 0..per_row as i32 {
            out.push(match board.pattern {
                Pattern::SymmetricCircles => (j, i),
                Pattern::AsymmetricCircles => {
                    let x = 2 * j + i % 2;
                    ((x + i) / 2, (i - x) / 2)
                }
            });
        }
    }
    out
}

/// Fewest holes a grown lattice needs before it is completed by local-homography prediction.
const MIN_CELLS_TO_COMPLETE: usize = 6;

/// Orders candidates into the board: `Ok(indices)` gives, for each board hole in OpenCV order,
/// the index of its blob in `blobs` followed by `weak` (index `blobs.len() + j` is `weak[j]`).
///
/// The lattice is grown from the (strong) `blobs` only. When that alone does not cover the
/// board, it is completed by local-homography prediction (see [`super::complete`]), where a
/// `weak` candidate (found only at relaxed thresholds) may fill a hole that sits where its
/// neighbours predict. Every placed grid must pass the local-homography consistency check.
pub fn order_grid(blobs: &[Blob], weak: &[Blob], board: &Board, width: u32, height: u32) -> Result<Vec<usize>, GridFailure> {
    order_grid_rescued(blobs, weak, board, width, height, &|_, _, _| None).map(|(order, _)| order)
}

/// A search of the image for one hole at a predicted position: `(position px, local spacing px,
/// neighbours' median area px²)` to the hole's candidate, or `None` when no hole is there.
pub type Rescue<'a> = dyn Fn(Point2<f64>, f64, f64) -> Option<Blob> + 'a;

/// [`order_grid`], and when the largest lattice misses exactly one hole of a placement on the
/// board, `rescue` searches the image at that hole's predicted position (a corner hole cut by the
/// plate's blurred edge has no candidate at any threshold); the lattice with the rescued hole must
/// then pass the same placement and consistency checks. Indices from `blobs.len() + weak.len()`
/// on refer to the returned rescued holes.
pub fn order_grid_rescued(
    blobs: &[Blob],
    weak: &[Blob],
    board: &Board,
    width: u32,
    height: u32,
    rescue: &Rescue,
) -> Result<(Vec<usize>, Vec<Blob>), GridFailure> {
    let n = board.len();
    if blobs.len() + weak.len() < n {
        return Err(GridFailure::TooFewCandidates { found: blobs.len() + weak.len() });
    }
    let mut order: Vec<usize> = (0..blobs.len()).collect();
    order.sort_by(|&a, &b| blobs[b].support.cmp(&blobs[a].support).then(blobs[b].area.total_cmp(&blobs[a].area)));
    order.truncate(MAX_CANDIDATES);
    order.extend(blobs.len()..blobs.len() + weak.len());
    let n_strong = order.len() - weak.len();
    let pool: Vec<&Blob> = order.iter().map(|&i| if i < blobs.len() { &blobs[i] } else { &weak[i - blobs.len()] }).collect();
    let pts = &pool[..n_strong];

    let target = board_lattice(board);
    let mut best_partial: Option<Lattice> = None;
    let mut tried = 0;
    let mut ambiguous = None;
    let mut inconsistent = None;
    for seed in 0..pts.len() {
        if tried >= MAX_SEEDS {
            break;
        }
        let Some((a, b)) = seed_basis(pts, seed) else { continue };
        tried += 1;
        let mut lattice = grow(pts, seed, a, b);
        if lattice.cells.len() >= n {
            if let Some(assign) = attempt(&lattice, &pool, &target, &mut ambiguous, &mut inconsistent) {
                return Ok((assign.into_iter().map(|k| order[k]).collect(), Vec::new()));
            }
        }
        if lattice.cells.len() >= MIN_CELLS_TO_COMPLETE {
            let before = lattice.cells.len();
            super::complete::complete(&mut lattice.cells, &pool, width, height, 2 * n);
            if lattice.cells.len() > before && lattice.cells.len() >= n {
                if let Some(assign) = attempt(&lattice, &pool, &target, &mut ambiguous, &mut inconsistent) {
                    return Ok((assign.into_iter().map(|k| order[k]).collect(), Vec::new()));
                }
            }
        }
        if best_partial.as_ref().is_none_or(|l| lattice.cells.len() > l.cells.len()) {
            best_partial = Some(lattice);
        }
    }
    if let Some(f) = inconsistent {
        return Err(f);
    }
    if let Some(placements) = ambiguous {
        return Err(GridFailure::Ambiguous { placements });
    }
    let Some(l) = best_partial else { return Err(GridFailure::Incomplete { found: 0 }) };
    // One hole short: search the image where the placements missing one hole predict it.
    if l.cells.len() + 1 == n {
        let mut rescued: Vec<Blob> = Vec::new();
        let mut cells = l.cells.clone();
        for cell in missing_cells(&l, &target) {
            let (Some((p, step)), Some(area)) =
                (super::complete::predict(&l.cells, &pool, cell), super::complete::neighbour_area(&l.cells, &pool, cell))
            else {
                continue;
            };
            if p.x < 0.0 || p.y < 0.0 || p.x > width as f64 - 1.0 || p.y > height as f64 - 1.0 {
                continue;
            }
            if let Some(b) = rescue(p, step, area) {
                cells.insert(cell, pool.len() + rescued.len());
                rescued.push(b);
            }
        }
        if !rescued.is_empty() {
            let mut pool2 = pool.clone();
            pool2.extend(rescued.iter());
            let lattice = Lattice { cells, step: l.step };
            let (mut amb, mut inc) = (None, None);
            match attempt(&lattice, &pool2, &target, &mut amb, &mut inc) {
                Some(assign) => {
                    let base = blobs.len() + weak.len();
                    let idx = assign.into_iter().map(|k| if k < order.len() { order[k] } else { base + k - order.len() }).collect();
                    return Ok((idx, rescued));
                }
                None => {
                    if let Some(f) = inc {
                        return Err(f);
                    }
                    if let Some(placements) = amb {
                        return Err(GridFailure::Ambiguous { placements });
                    }
                }
            }
        }
    }
    let found = l.cells.len().min(n);
    // Does the partial grid run to the border? (a hole within one step of the edge)
    let step = l.step;
    let near_border = l.cells.values().any(|&k| {
        let c = pool[k].centre;
        c.x < step || c.y < step || c.x > width as f64 - 1.0 - step || c.y > height as f64 - 1.0 - step
    });
    // Where the missing holes would be, when the partial grid can say: outside the image, or not.
    let outside = missing_holes_outside(&l, &pool, &target, width, height).unwrap_or(near_border);
    if outside && found > 1 {
        Err(GridFailure::PartlyOutside { found })
    } else {
        Err(GridFailure::Incomplete { found })
    }
}

/// Whether a board hole that a partial lattice misses lies outside the image: over the
/// placements of the lattice on the board that cover the most of its cells (every unimodular
/// basis change and translation, as in [`place`]), each missing hole's position predicted by the
/// local homography of its neighbours ([`super::complete::predict`]). `None` when those
/// placements cover less than half the lattice or no missing hole can be predicted.
fn missing_holes_outside(l: &Lattice, pool: &[&Blob], target: &[(i32, i32)], width: u32, height: u32) -> Option<bool> {
    let mut best = 0;
    let mut placements: Vec<([i32; 4], i32, i32)> = Vec::new();
    for [t00, t01, t10, t11] in unimodular_bases() {
        let cells: std::collections::HashSet<(i32, i32)> = l.cells.keys().map(|&(m, n)| (t00 * m + t01 * n, t10 * m + t11 * n)).collect();
        let mut shifts: Vec<(i32, i32)> = cells.iter().flat_map(|&(u, v)| target.iter().map(move |&(a, b)| (u - a, v - b))).collect();
        shifts.sort();
        shifts.dedup();
        for (dx, dy) in shifts {
            let covered = target.iter().filter(|&&(a, b)| cells.contains(&(a + dx, b + dy))).count();
            if covered > best {
                best = covered;
                placements.clear();
            }
            if covered == best {
                placements.push(([t00, t01, t10, t11], dx, dy));
            }
        }
    }
    if 2 * best < l.cells.len() {
        return None;
    }
    let (mut predicted, mut outside) = (false, false);
    for ([t00, t01, t10, t11], dx, dy) in placements {
        let det = t00 * t11 - t01 * t10;
        for &(a, b) in target {
            let (u, v) = (a + dx, b + dy);
            // Back to lattice coordinates: the inverse of a unimodular matrix is its adjugate times det.
            let cell = (det * (t11 * u - t01 * v), det * (-t10 * u + t00 * v));
            if l.cells.contains_key(&cell) {
                continue;
            }
            if let Some((p, _)) = super::complete::predict(&l.cells, pool, cell) {
                predicted = true;
                outside |= p.x < 0.0 || p.y < 0.0 || p.x > width as f64 - 1.0 || p.y > height as f64 - 1.0;
            }
        }
    }
    predicted.then_some(outside)
}

/// Places a lattice on the board and checks the placed grid's consistency: `Some(assignment)`
/// (board hole to `pool` index) or `None`, noting an ambiguity or inconsistency for the reason.
fn attempt(
    lattice: &Lattice,
    pool: &[&Blob],
    target: &[(i32, i32)],
    ambiguous: &mut Option<usize>,
    inconsistent: &mut Option<GridFailure>,
) -> Option<Vec<usize>> {
    match place(lattice, pool, target) {
        Placement::One(assign) => {
            let cells: HashMap<(i32, i32), usize> = target.iter().copied().zip(assign.iter().copied()).collect();
            match super::complete::worst_inconsistency(&cells, pool, target, super::complete::ORDER_TOLERANCE) {
                None => Some(assign),
                Some((hole, offset_px, step_px)) => {
                    *inconsistent = Some(GridFailure::Inconsistent { hole, offset_px, step_px });
                    None
                }
            }
        }
        Placement::Many(p) => {
            *ambiguous = Some(p);
            None
        }
        Placement::None => None,
    }
}

/// The two shortest independent steps from a seed to its neighbours (a reduced lattice basis).
fn seed_basis(pts: &[&Blob], seed: usize) -> Option<(Vector2<f64>, Vector2<f64>)> {
    let c = pts[seed].centre;
    let r = pts[seed].radius();
    let mut near: Vec<Vector2<f64>> = pts
        .iter()
        .enumerate()
        .filter(|&(k, p)| k != seed && area_ok(pts[seed], p))
        .map(|(_, p)| p.centre - c)
        .filter(|d| d.norm() > 1.5 * r)
        .collect();
    near.sort_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()));
    near.truncate(8);
    let a = *near.first()?;
    let b = near.iter().skip(1).find(|d| {
        let s = (a.x * d.y - a.y * d.x).abs() / (a.norm() * d.norm());
        s > 0.5 && d.norm() < 2.0 * a.norm()
    })?;
    Some((a, *b))
}

fn area_ok(a: &Blob, b: &Blob) -> bool {
    let r = a.area / b.area;
    r < AREA_RATIO && r > 1.0 / AREA_RATIO
}

/// A grown lattice: lattice cell to candidate index.
struct Lattice {
    cells: HashMap<(i32, i32), usize>,
    /// The seed's step length in pixels.
    step: f64,
}

/// Grows a lattice from a seed with basis steps `a` (+m) and `b` (+n).
fn grow(pts: &[&Blob], seed: usize, a: Vector2<f64>, b: Vector2<f64>) -> Lattice {
    let mut cells: HashMap<(i32, i32), usize> = HashMap::new();
    let mut used = vec![false; pts.len()];
    cells.insert((0, 0), seed);
    used[seed] = true;
    let mut queue = VecDeque::from([(0, 0)]);
    while let Some((m, n)) = queue.pop_front() {
        let here = cells[&(m, n)];
        for (dm, dn, basis) in [(1, 0, a), (-1, 0, -a), (0, 1, b), (0, -1, -b)] {
            let to = (m + dm, n + dn);
            if cells.contains_key(&to) {
                continue;
            }
            let step = local_step(&cells, pts, (m, n), (dm, dn)).unwrap_or(basis);
            let predicted = pts[here].centre + step;
            let tol = STEP_TOLERANCE * step.norm();
            let hit = pts
                .iter()
                .enumerate()
                .filter(|&(k, p)| !used[k] && area_ok(pts[here], p))
                .map(|(k, p)| (k, (p.centre - predicted).norm()))
                .filter(|&(_, d)| d < tol)
                .min_by(|x, y| x.1.total_cmp(&y.1));
            if let Some((k, _)) = hit {
                used[k] = true;
                cells.insert(to, k);
                queue.push_back(to);
            }
        }
    }
    Lattice { cells, step: a.norm().min(b.norm()) }
}

/// The step along lattice direction `e` at `at`, averaged from the steps already taken along `e`
/// at `at` (backwards) and at its two neighbours across `e` (forwards and backwards).
fn local_step(cells: &HashMap<(i32, i32), usize>, pts: &[&Blob], at: (i32, i32), e: (i32, i32)) -> Option<Vector2<f64>> {
    let pos = |c: (i32, i32)| cells.get(&c).map(|&k| pts[k].centre);
    let add = |c: (i32, i32), k: i32| (c.0 + k * e.0, c.1 + k * e.1);
    let across = (e.1, e.0);
    let mut sum = Vector2::zeros();
    let mut count = 0.0;
    let mut take = |from: (i32, i32), to: (i32, i32), weight: f64| {
        if let (Some(p), Some(q)) = (pos(from), pos(to)) {
            sum += weight * (q - p);
            count += weight;
        }
    };
    take(add(at, -1), at, 2.0);
    for s in [-1, 1] {
        let side = (at.0 + s * across.0, at.1 + s * across.1);
        take(side, add(side, 1), 1.0);
        take(add(side, -1), side, 0.5);
    }
    (count > 0.0).then(|| sum / count)
}

/// The basis changes of a square lattice tried when matching it to the board: the 2x2 integer
/// matrices `[t00, t01, t10, t11]` (row-major) with entries in {-1, 0, 1} and determinant +-1, in
/// lexicographic order.
fn unimodular_bases() -> impl Iterator<Item = [i32; 4]> {
    const VALS: [i32; 3] = [-1, 0, 1];
    VALS.into_iter()
        .flat_map(|a| VALS.into_iter().flat_map(move |b| VALS.into_iter().flat_map(move |c| VALS.into_iter().map(move |d| [a, b, c, d]))))
        .filter(|t| (t[0] * t[3] - t[1] * t[2]).abs() == 1)
}

enum Placement {
    None,
    One(Vec<usize>),
    Many(usize),
}

/// The grown-lattice cells that would complete a placement of the board missing exactly one hole
/// (every unimodular basis change and translation, as in [`place`]).
fn missing_cells(l: &Lattice, target: &[(i32, i32)]) -> Vec<(i32, i32)> {
    let mut out = Vec::new();
    for [t00, t01, t10, t11] in unimodular_bases() {
        let det = t00 * t11 - t01 * t10;
        let map: HashMap<(i32, i32), usize> = l.cells.iter().map(|(&(m, n), &k)| ((t00 * m + t01 * n, t10 * m + t11 * n), k)).collect();
        let mut anchors: Vec<(i32, i32)> = map.keys().flat_map(|&(u, v)| target.iter().map(move |&(a, b)| (u - a, v - b))).collect();
        anchors.sort();
        anchors.dedup();
        for (dx, dy) in anchors {
            let absent: Vec<(i32, i32)> = target.iter().map(|&(u, v)| (u + dx, v + dy)).filter(|c| !map.contains_key(c)).take(2).collect();
            if let [(u, v)] = absent[..] {
                // Back to grown-lattice coordinates: the inverse of a unimodular matrix is its adjugate times det.
                let cell = (det * (t11 * u - t01 * v), det * (-t10 * u + t00 * v));
                if !out.contains(&cell) {
                    out.push(cell);
                }
            }
        }
    }
    out.sort();
    out
}

/// Matches the grown lattice to the board's lattice: every unimodular basis change with entries
/// in {-1, 0, 1}, every translation putting a board hole on a grown cell. Mirror-image matches
/// are used only when no direct one exists; a remaining 180-degree (or 90-degree) ambiguity of a
/// symmetric grid is resolved by the rule "the board's +x axis points as far to the image's right
/// as possible" (then "as far down"), the same for every camera of the rig.
fn place(l: &Lattice, pts: &[&Blob], target: &[(i32, i32)]) -> Placement {
    let mut found: Vec<Vec<usize>> = Vec::new();
    let base = target[0];
    for [t00, t01, t10, t11] in unimodular_bases() {
        let map: HashMap<(i32, i32), usize> = l.cells.iter().map(|(&(m, n), &k)| ((t00 * m + t01 * n, t10 * m + t11 * n), k)).collect();
        for &anchor in map.keys() {
            let (dx, dy) = (anchor.0 - base.0, anchor.1 - base.1);
            let assign: Option<Vec<usize>> = target.iter().map(|&(u, v)| map.get(&(u + dx, v + dy)).copied()).collect();
            if let Some(a) = assign {
                if !found.contains(&a) {
                    found.push(a);
                }
            }
        }
    }
    if found.is_empty() {
        return Placement::None;
    }
    // Keep direct (not mirrored) placements if any.
    let oriented: Vec<(Vec<usize>, Matrix2<f64>)> = found
        .into_iter()
        .map(|a| {
            let m = board_axes(&a, pts, target);
            (a, m)
        })
        .collect();
    let direct: Vec<_> = oriented.iter().filter(|(_, m)| m.determinant() > 0.0).cloned().collect();
    let pool = if direct.is_empty() { oriented } else { direct };
    // Different hole sets would be a real ambiguity (a lattice larger than the board).
    let mut sets: Vec<Vec<usize>> = pool
        .iter()
        .map(|(a, _)| {
            let mut s = a.clone();
            s.sort();
            s
        })
        .collect();
    sets.sort();
    sets.dedup();
    let mut pool = pool;
    if sets.len() > 1 {
        // A lattice larger than the board: take the placement whose holes were found at clearly
        // more thresholds and scales (real holes) than any other; otherwise it is ambiguous.
        let support = |s: &Vec<usize>| s.iter().map(|&k| pts[k].support as f64 * pts[k].area.sqrt()).sum::<f64>();
        let mut scored: Vec<(f64, &Vec<usize>)> = sets.iter().map(|s| (support(s), s)).collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        let best = if scored[0].0 >= 1.2 * scored[1].0 {
            scored[0].1.clone()
        } else {
            // Support does not tell them apart (e.g. a dark background patch in line with the
            // board's edge holes): take the hole set that lies clearly better on one plane
            // projectively, else it stays ambiguous.
            let fit = |set: &Vec<usize>| {
                pool.iter()
                    .find(|(a, _)| {
                        let mut x = a.clone();
                        x.sort();
                        &x == set
                    })
                    .and_then(|(a, _)| homography_rms(a, pts, target))
                    .unwrap_or(f64::INFINITY)
            };
            let mut fitted: Vec<(f64, &Vec<usize>)> = sets.iter().map(|s| (fit(s), s)).collect();
            fitted.sort_by(|a, b| a.0.total_cmp(&b.0));
            if !(fitted[0].0 <= HOMOGRAPHY_TIE_MAX_STEP * l.step && 3.0 * fitted[0].0 <= fitted[1].0) {
                return Placement::Many(sets.len());
            }
            fitted[0].1.clone()
        };
        pool.retain(|(a, _)| {
            let mut s = a.clone();
            s.sort();
            s == best
        });
    }
    let best = pool.into_iter().max_by(|(_, m1), (_, m2)| {
        let key = |m: &Matrix2<f64>| {
            let x = Vector2::new(m[(0, 0)], m[(1, 0)]).normalize();
            (x.x * 1e3).round() + x.y * 1e-3
        };
        key(m1).total_cmp(&key(m2))
    });
    match best {
        Some((a, _)) => Placement::One(a),
        None => Placement::None,
    }
}

/// Least-squares affine map's 2x2 part from board lattice (u, v) to image pixels for an assignment,
/// expressed along the board's X axis (u - v) and Y axis (u + v) for the rotated lattice: the
/// columns are the image directions of board +X and +Y.
/// Largest homography RMS, in lattice steps, of a hole set that breaks a support tie between
/// placements (see [`place`]): a lens's distortion over one board stays well below it.
const HOMOGRAPHY_TIE_MAX_STEP: f64 = 0.05;

/// RMS (pixels) of the candidates' centres about the homography from the board's lattice
/// coordinates of `target` to them (None when it cannot be fitted).
fn homography_rms(assign: &[usize], pts: &[&Blob], target: &[(i32, i32)]) -> Option<f64> {
    let obj: Vec<nalgebra::Point3<f64>> = target.iter().map(|&(u, v)| nalgebra::Point3::new(u as f64, v as f64, 0.0)).collect();
    let img: Vec<Point2<f64>> = assign.iter().map(|&k| pts[k].centre).collect();
    let h = crate::zhang::homography(&obj, &img)?;
    let sq: f64 = obj
        .iter()
        .zip(&img)
        .map(|(o, i)| {
            let q = h * nalgebra::Vector3::new(o.x, o.y, 1.0);
            (Point2::new(q.x / q.z, q.y / q.z) - i).norm_squared()
        })
        .sum();
    Some((sq / obj.len() as f64).sqrt())
}

fn board_axes(assign: &[usize], pts: &[&Blob], target: &[(i32, i32)]) -> Matrix2<f64> {
    let n = assign.len() as f64;
    let obj: Vec<Vector2<f64>> = target.iter().map(|&(u, v)| Vector2::new(u as f64, v as f64)).collect();
    let img: Vec<Point2<f64>> = assign.iter().map(|&k| pts[k].centre).collect();
    let om = obj.iter().sum::<Vector2<f64>>() / n;
    let im = img.iter().map(|p| p.coords).sum::<Vector2<f64>>() / n;
    let (mut soo, mut sio) = (Matrix2::zeros(), Matrix2::zeros());
    for (o, i) in obj.iter().zip(&img) {
        let (o, i) = (o - om, i.coords - im);
        soo += o * o.transpose();
        sio += i * o.transpose();
    }
    let a = sio * soo.try_inverse().unwrap_or_else(Matrix2::identity);
    // Board X and Y directions in lattice coordinates: symmetric (1,0),(0,1) are the same as
    // the identity; for the rotated lattice X = (1,-1)/2... both keep the determinant's sign, and
    // the +X direction is a.column(0) - a.column(1) for the rotated one. Symmetric boards have
    // target[1] - target[0] = (1, 0).
    let e = (target[1].0 - target[0].0, target[1].1 - target[0].1);
    if e == (1, 0) {
        a
    } else {
        // Asymmetric: board +X (2 units of s between row neighbours) is lattice (1, -1).
        let x = a * Vector2::new(1.0, -1.0);
        let y = a * Vector2::new(1.0, 1.0);
        Matrix2::from_columns(&[x, y])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(x: f64, y: f64) -> Blob {
        Blob { centre: Point2::new(x, y), area: 20.0, cov: Matrix2::identity() * 1.5, support: 3 }
    }

    fn project(board: &Board, rot: f64, extra: &[(f64, f64)]) -> (Vec<Blob>, Vec<usize>) {
        let (c, s) = (rot.cos(), rot.sin());
        let mut blobs: Vec<Blob> = board
            .object_points()
            .iter()
            .map(|p| {
                let (x, y) = (p.x * 1000.0, p.y * 1000.0);
                // mild perspective
                let w = 1.0 + 0.0006 * x;
                blob(300.0 + (c * x - s * y) / w, 100.0 + (s * x + c * y) / w)
            })
            .collect();
        let truth: Vec<usize> = (0..blobs.len()).collect();
        for &(x, y) in extra {
            blobs.push(blob(x, y));
        }
        // Shuffle deterministically.
        let mut idx: Vec<usize> = (0..blobs.len()).collect();
        idx.sort_by_key(|&i| (i * 7919) % 101);
        let shuffled: Vec<Blob> = idx.iter().map(|&i| blobs[i].clone()).collect();
        let truth_in_shuffled = truth.iter().map(|&t| idx.iter().position(|&i| i == t).expect("present")).collect();
        (shuffled, truth_in_shuffled)
    }

    #[test]
    fn asymmetric_grid_is_ordered_like_opencv() {
        let board = Board::default();
        for rot in [0.0, 0.4, -0.5, 2.0, 3.0] {
            let (blobs, truth) = project(&board, rot, &[(20.0, 30.0), (700.0, 500.0), (310.0, 90.0)]);
            let got = order_grid(&blobs, &[], &board, 1000, 1000).expect("ordered");
            assert_eq!(got, truth, "rotation {rot}");
        }
    }

    #[test]
    fn symmetric_grid_orientation_rule() {
        let board = Board { pattern: Pattern::SymmetricCircles, pattern_size: [4, 3], spacing_m: 0.09, hole_diameter_m: 0.06 };
        let (blobs, truth) = project(&board, 0.2, &[]);
        assert_eq!(order_grid(&blobs, &[], &board, 1000, 1000).expect("ordered"), truth);
        // Upside down: the rule picks the ordering with +x to the right, i.e. reversed.
        let (blobs, truth) = project(&board, std::f64::consts::PI - 0.2, &[]);
        let got = order_grid(&blobs, &[], &board, 1000, 1000).expect("ordered");
        let rev: Vec<usize> = truth.iter().rev().copied().collect();
        assert_eq!(got, rev);
    }

    #[test]
    fn missing_hole_is_rejected_with_reason() {
        let board = Board::default();
        let (mut blobs, _) = project(&board, 0.1, &[(20.0, 30.0)]);
        blobs.remove(5);
        let e = order_grid(&blobs, &[], &board, 1000, 1000).unwrap_err();
        assert!(matches!(e, GridFailure::Incomplete { .. } | GridFailure::TooFewCandidates { .. }), "{e:?}");
        assert!(!e.describe(44).is_empty());
    }

    #[test]
    fn partly_outside_only_when_the_missing_holes_fall_outside_the_image() {
        let board = Board::default();
        // Four stray blobs far from the board, so there are as many candidates as holes.
        let (blobs, truth) = project(&board, 0.0, &[(20.0, 30.0), (40.0, 20.0), (900.0, 30.0), (950.0, 20.0)]);
        // The last row of the board (holes 40-43, the largest y) leaves the image when it ends 1 px above them.
        let last: Vec<usize> = truth[40..].to_vec();
        let top_of_last = last.iter().map(|&k| blobs[k].centre.y).fold(f64::INFINITY, f64::min);
        let bottom = last.iter().map(|&k| blobs[k].centre.y).fold(f64::NEG_INFINITY, f64::max);
        let kept: Vec<Blob> = (0..blobs.len()).filter(|k| !last.contains(k)).map(|k| blobs[k].clone()).collect();
        assert!(kept.iter().all(|b| b.centre.y < top_of_last - 1.0) && kept.len() == 44);
        let e = order_grid(&kept, &[], &board, 1000, (top_of_last - 1.0) as u32).unwrap_err();
        assert!(matches!(e, GridFailure::PartlyOutside { found: 40 }), "{e:?}");
        // The same holes missing with the image reaching 5 px past them: inside, so incomplete,
        // although the partial grid runs within a step of the border.
        let e = order_grid(&kept, &[], &board, 1000, (bottom + 5.0) as u32).unwrap_err();
        assert!(matches!(e, GridFailure::Incomplete { found: 40 }), "{e:?}");
    }

    #[test]
    fn missing_hole_is_filled_from_a_weak_candidate_where_predicted() {
        let board = Board::default();
        let (mut blobs, truth) = project(&board, 0.3, &[(20.0, 30.0)]);
        let k = truth[17];
        let hole = blobs[k].clone();
        // Hide hole 17 from the strong candidates; offer it as a weak one, with decoys.
        blobs[k] = blob(900.0, 900.0);
        let decoy = blob(hole.centre.x + 9.0, hole.centre.y + 6.0);
        let weak = vec![decoy, Blob { support: 0, ..hole.clone() }];
        let got = order_grid(&blobs, &weak, &board, 1000, 1000).expect("completed");
        let mut want = truth.clone();
        want[17] = blobs.len() + 1;
        assert_eq!(got, want);
        // A weak candidate half a step away from where the grid predicts the hole is not taken.
        let off = blob(hole.centre.x + 15.0, hole.centre.y);
        let e = order_grid(&blobs, &[off], &board, 1000, 1000).unwrap_err();
        assert!(matches!(e, GridFailure::Incomplete { found: 43 }), "{e:?}");
    }

    #[test]
    fn a_corner_hole_without_candidate_is_rescued_only_where_predicted() {
        let board = Board::default();
        let (mut blobs, truth) = project(&board, 0.2, &[(20.0, 30.0)]);
        let k = truth[0];
        let hole = blobs[k].clone();
        blobs[k] = blob(900.0, 900.0);
        // Nothing found at the predicted position: one hole short, rejected.
        let e = order_grid_rescued(&blobs, &[], &board, 1000, 1000, &|_, _, _| None).unwrap_err();
        assert!(matches!(e, GridFailure::Incomplete { found: 43 }), "{e:?}");
        // The image search finds the hole where its neighbours predict it.
        let asked = std::cell::Cell::new(0);
        let rescue = |p: Point2<f64>, step: f64, _area: f64| {
            asked.set(asked.get() + 1);
            ((p - hole.centre).norm() < 0.1 * step).then(|| Blob { support: 0, ..hole.clone() })
        };
        let (got, rescued) = order_grid_rescued(&blobs, &[], &board, 1000, 1000, &rescue).expect("rescued");
        assert_eq!(rescued.len(), 1);
        let mut want = truth.clone();
        want[0] = blobs.len();
        assert_eq!(got, want);
        assert!(asked.get() >= 1);
    }
}
