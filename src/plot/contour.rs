//! Contour lines of a scalar field sampled on a regular grid, by marching
//! squares.
//!
//! For a level `c`, each grid cell with corners `v00, v10, v11, v01` is
//! classified by which corners lie above `c` (`v > c`). Every cell edge whose
//! two ends fall on different sides is crossed at the linear interpolant
//! `p = a + t (b - a)`, `t = (c - v_a) / (v_b - v_a)`, and the crossings are
//! joined inside the cell: two crossings give one segment; four (a saddle)
//! give two, separated according to the cell-centre value
//! `(v00 + v10 + v11 + v01) / 4`. Cells with a non-finite corner are skipped.
//! An edge's crossing is computed from the edge alone, so neighbouring cells
//! share bit-identical end points and [`contour_lines`] can chain the
//! segments into polylines.

use std::collections::HashMap;

/// A scalar field on a regular (rectilinear) grid: `values[j * xs.len() + i]`
/// is the value at `(xs[i], ys[j])`. `xs` and `ys` are increasing.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Grid {
    /// Grid abscissae, increasing.
    pub xs: Vec<f64>,
    /// Grid ordinates, increasing.
    pub ys: Vec<f64>,
    /// Row-major values, `ys.len()` rows of `xs.len()`.
    pub values: Vec<f64>,
}

impl Grid {
    /// Samples `f` on the `nx` x `ny` grid spanning `[x0, x1] x [y0, y1]`.
    pub fn sample(
        (x0, x1): (f64, f64),
        (y0, y1): (f64, f64),
        nx: usize,
        ny: usize,
        f: impl Fn(f64, f64) -> f64,
    ) -> Grid {
        let lin = |a: f64, b: f64, n: usize| -> Vec<f64> {
            (0..n)
                .map(|k| a + (b - a) * k as f64 / (n.max(2) - 1) as f64)
                .collect()
        };
        let (xs, ys) = (lin(x0, x1, nx), lin(y0, y1, ny));
        let values = ys
            .iter()
            .flat_map(|&y| xs.iter().map(move |&x| (x, y)))
            .map(|(x, y)| f(x, y))
            .collect();
        Grid { xs, ys, values }
    }

    /// Checks that the value count matches the axes.
    pub fn check(&self) -> anyhow::Result<()> {
        if self.values.len() != self.xs.len() * self.ys.len() {
            anyhow::bail!(
                "contour grid has {} values but {} x {} grid points",
                self.values.len(),
                self.xs.len(),
                self.ys.len()
            );
        }
        Ok(())
    }

    fn at(&self, i: usize, j: usize) -> f64 {
        self.values[j * self.xs.len() + i]
    }
}

/// A contour segment between two points.
pub type Segment = ((f64, f64), (f64, f64));

/// `n` evenly spaced levels strictly between the smallest and largest finite
/// value: `min + (max - min) k / (n + 1)`, `k = 1..=n`. Empty when the field
/// is constant or has no finite value.
pub fn contour_levels(grid: &Grid, n: usize) -> Vec<f64> {
    let Some((lo, hi)) = super::finite_range(grid.values.iter().copied(), false) else {
        return Vec::new();
    };
    if hi <= lo {
        return Vec::new();
    }
    (1..=n)
        .map(|k| lo + (hi - lo) * k as f64 / (n + 1) as f64)
        .collect()
}

/// Marching-squares segments of the `level` contour (see the module docs).
/// Empty for a malformed grid (see [`Grid::check`]).
pub fn contour_segments(grid: &Grid, level: f64) -> Vec<Segment> {
    let (nx, ny) = (grid.xs.len(), grid.ys.len());
    let mut out = Vec::new();
    if nx < 2 || ny < 2 || grid.check().is_err() || !level.is_finite() {
        return out;
    }
    // Crossing on the edge between grid points (i0, j0) and (i1, j1), where
    // (i1, j1) is (i0 + 1, j0) or (i0, j0 + 1).
    let cross = |i0: usize, j0: usize, i1: usize, j1: usize| -> (f64, f64) {
        let (va, vb) = (grid.at(i0, j0), grid.at(i1, j1));
        let t = (level - va) / (vb - va);
        let (xa, ya) = (grid.xs[i0], grid.ys[j0]);
        let (xb, yb) = (grid.xs[i1], grid.ys[j1]);
        (xa + t * (xb - xa), ya + t * (yb - ya))
    };
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let v = [
                grid.at(i, j),
                grid.at(i + 1, j),
                grid.at(i + 1, j + 1),
                grid.at(i, j + 1),
            ];
            if v.iter().any(|x| !x.is_finite()) {
                continue;
            }
            let up = v.map(|x| x > level);
            let bottom = (up[0] != up[1]).then(|| cross(i, j, i + 1, j));
            let right = (up[1] != up[2]).then(|| cross(i + 1, j, i + 1, j + 1));
            let top = (up[3] != up[2]).then(|| cross(i, j + 1, i + 1, j + 1));
            let left = (up[0] != up[3]).then(|| cross(i, j, i, j + 1));
            match (bottom, right, top, left) {
                (Some(b), Some(r), Some(t), Some(l)) => {
                    // Saddle: if the centre is on v00's side, v00 and v11 are
                    // joined and v10, v01 are cut off; otherwise the reverse.
                    let centre = v.iter().sum::<f64>() / 4.0 > level;
                    if centre == up[0] {
                        out.push((b, r));
                        out.push((t, l));
                    } else {
                        out.push((l, b));
                        out.push((r, t));
                    }
                }
                _ => {
                    let pts: Vec<(f64, f64)> =
                        [bottom, right, top, left].into_iter().flatten().collect();
                    // A vertex exactly at the level makes crossings at the
                    // vertex itself; a zero-length segment carries nothing.
                    if let [a, b] = pts[..] {
                        out.push((a, b));
                    }
                }
            }
        }
    }
    // A vertex exactly at the level puts crossings on the vertex itself;
    // the zero-length segments this makes carry nothing.
    out.retain(|(a, b)| a != b);
    out
}

/// The `level` contour as polylines: [`contour_segments`] chained at shared
/// end points (a closed curve's last point repeats its first).
pub fn contour_lines(grid: &Grid, level: f64) -> Vec<Vec<(f64, f64)>> {
    let segs = contour_segments(grid, level);
    let key = |p: (f64, f64)| (p.0.to_bits(), p.1.to_bits());
    let mut at: HashMap<(u64, u64), Vec<usize>> = HashMap::new();
    for (k, (a, b)) in segs.iter().enumerate() {
        at.entry(key(*a)).or_default().push(k);
        at.entry(key(*b)).or_default().push(k);
    }
    let mut used = vec![false; segs.len()];
    // The unused segment touching `p`, and its other end.
    let mut next = |p: (f64, f64), used: &mut Vec<bool>| -> Option<(f64, f64)> {
        let list = at.get_mut(&key(p))?;
        let k = *list.iter().find(|&&k| !used[k])?;
        used[k] = true;
        let (a, b) = segs[k];
        Some(if key(a) == key(p) { b } else { a })
    };
    let mut lines = Vec::new();
    for k in 0..segs.len() {
        if used[k] {
            continue;
        }
        used[k] = true;
        let (a, b) = segs[k];
        let mut fwd = vec![a, b];
        while let Some(p) = next(*fwd.last().unwrap(), &mut used) {
            fwd.push(p);
        }
        let mut back = Vec::new();
        let mut p = a;
        while let Some(q) = next(p, &mut used) {
            back.push(q);
            p = q;
        }
        back.reverse();
        back.extend(fwd);
        lines.push(back);
    }
    lines
}
