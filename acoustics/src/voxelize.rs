//! Voxelisation: which grid cells are tissue (removed from the air domain).
//!
//! * Analytic shapes and occupancy grids: a cell is tissue if its centre is inside
//!   (unbiased staircase of a solid body).
//! * Hex meshes (nodes + 8-node connectivity, VTK order; e.g. the deformed ear from the
//!   elastic fit): conservative — every cell that any point of an element touches, sampled
//!   at ≤ h/3 spacing in each parametric direction of the trilinear map, is tissue.
//! * Thin walls: Q1 nodes are shared by the 8 cells around them, so two air cells that
//!   meet only at an edge or a vertex are coupled. A one-cell wall with diagonal steps
//!   therefore leaks. [`close_pinches`] finds every node whose surrounding air cells fall
//!   into more than one face-connected group within its 2×2×2 block and fills all groups
//!   but the largest, until none is left; then air regions coupled through nodes are
//!   exactly the face-connected ones, and a closed wall stays closed.

use crate::error::{AcousticsError, Result};
use crate::grid::Grid;

/// Marks as tissue every cell whose centre satisfies `inside`.
pub fn fill_centres(grid: &mut Grid, inside: impl Fn([f64; 3]) -> bool) {
    let n = grid.n;
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                if inside(grid.cell_centre(i, j, k)) {
                    let c = grid.cell_index(i, j, k);
                    grid.tissue[c] = true;
                }
            }
        }
    }
}

/// Solid sphere (cell-centre rule).
pub fn fill_sphere(grid: &mut Grid, centre: [f64; 3], radius: f64) {
    fill_centres(grid, |p| {
        let d = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
        d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < radius * radius
    });
}

/// Sets the occupancy directly: `occupancy[cell_index]` true for tissue.
pub fn set_occupancy(grid: &mut Grid, occupancy: &[bool]) -> Result<()> {
    if occupancy.len() != grid.tissue.len() {
        return Err(AcousticsError::InvalidParameter {
            name: "occupancy",
            value: format!("{} cells", occupancy.len()),
            expected: "one flag per grid cell",
        });
    }
    grid.tissue.copy_from_slice(occupancy);
    Ok(())
}

/// Trilinear map of a VTK-ordered hex at parametric (r, s, t) ∈ [0,1]³.
fn hex_map(x: &[[f64; 3]; 8], r: f64, s: f64, t: f64) -> [f64; 3] {
    let w = [
        (1.0 - r) * (1.0 - s) * (1.0 - t),
        r * (1.0 - s) * (1.0 - t),
        r * s * (1.0 - t),
        (1.0 - r) * s * (1.0 - t),
        (1.0 - r) * (1.0 - s) * t,
        r * (1.0 - s) * t,
        r * s * t,
        (1.0 - r) * s * t,
    ];
    let mut p = [0.0; 3];
    for (q, wq) in w.iter().enumerate() {
        for a in 0..3 {
            p[a] += wq * x[q][a];
        }
    }
    p
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Conservative voxelisation of a hex mesh (VTK node order), then [`close_pinches`].
/// Returns the number of cells marked.
pub fn fill_hex_mesh(
    grid: &mut Grid,
    nodes: &[[f64; 3]],
    elements: &[[usize; 8]],
) -> Result<usize> {
    let h = grid.h;
    for (e, el) in elements.iter().enumerate() {
        let mut x = [[0.0; 3]; 8];
        for (q, &id) in el.iter().enumerate() {
            let Some(p) = nodes.get(id) else {
                return Err(AcousticsError::Mesh(format!(
                    "element {e} refers to node {id}, but there are {} nodes",
                    nodes.len()
                )));
            };
            if p.iter().any(|v| !v.is_finite()) {
                return Err(AcousticsError::Mesh(format!(
                    "node {id} has a non-finite coordinate"
                )));
            }
            x[q] = *p;
        }
        // edges along r: 0-1, 3-2, 4-5, 7-6; s: 0-3, 1-2, 4-7, 5-6; t: 0-4, 1-5, 2-6, 3-7
        let lr = [
            dist(x[0], x[1]),
            dist(x[3], x[2]),
            dist(x[4], x[5]),
            dist(x[7], x[6]),
        ];
        let ls = [
            dist(x[0], x[3]),
            dist(x[1], x[2]),
            dist(x[4], x[7]),
            dist(x[5], x[6]),
        ];
        let lt = [
            dist(x[0], x[4]),
            dist(x[1], x[5]),
            dist(x[2], x[6]),
            dist(x[3], x[7]),
        ];
        let cnt = |l: [f64; 4]| -> usize {
            let m = l.iter().cloned().fold(0.0, f64::max);
            ((3.0 * m / h).ceil() as usize).clamp(1, 10_000) + 1
        };
        let (nr, ns, nt) = (cnt(lr), cnt(ls), cnt(lt));
        for it in 0..nt {
            let t = it as f64 / (nt - 1) as f64;
            for is in 0..ns {
                let s = is as f64 / (ns - 1) as f64;
                for ir in 0..nr {
                    let r = ir as f64 / (nr - 1) as f64;
                    let p = hex_map(&x, r, s, t);
                    if let Some(c) = grid.cell_of(p) {
                        let ci = grid.cell_index(c[0], c[1], c[2]);
                        grid.tissue[ci] = true;
                    }
                }
            }
        }
    }
    close_pinches(grid);
    Ok(grid.tissue.iter().filter(|&&t| t).count())
}

/// Fills air cells that meet other air cells of their node's 2×2×2 block only across an
/// edge or a vertex (see module doc). Returns the number of cells filled.
pub fn close_pinches(grid: &mut Grid) -> usize {
    let n = grid.n;
    let mut filled = 0;
    loop {
        let mut changed = 0;
        for k in 1..n[2] {
            for j in 1..n[1] {
                for i in 1..n[0] {
                    // cells around node (i, j, k): (i−1+dx, j−1+dy, k−1+dz)
                    let nn = grid.n;
                    let idx = |d: usize| {
                        (i - 1 + (d & 1))
                            + nn[0] * ((j - 1 + ((d >> 1) & 1)) + nn[1] * (k - 1 + (d >> 2)))
                    };
                    let mut air = [false; 8];
                    for (d, a) in air.iter_mut().enumerate() {
                        *a = !grid.tissue[idx(d)];
                    }
                    let nair = air.iter().filter(|&&a| a).count();
                    if nair < 2 {
                        continue;
                    }
                    // face-connected groups within the block (neighbours differ by one bit)
                    let mut comp = [usize::MAX; 8];
                    let mut sizes = Vec::new();
                    for s in 0..8 {
                        if !air[s] || comp[s] != usize::MAX {
                            continue;
                        }
                        let id = sizes.len();
                        let mut stack = vec![s];
                        comp[s] = id;
                        let mut size = 0;
                        while let Some(c) = stack.pop() {
                            size += 1;
                            for bit in [1, 2, 4] {
                                let nb = c ^ bit;
                                if air[nb] && comp[nb] == usize::MAX {
                                    comp[nb] = id;
                                    stack.push(nb);
                                }
                            }
                        }
                        sizes.push(size);
                    }
                    if sizes.len() < 2 {
                        continue;
                    }
                    let keep = (0..sizes.len())
                        .max_by_key(|&c| (sizes[c], usize::MAX - c))
                        .unwrap();
                    for d in 0..8 {
                        if air[d] && comp[d] != keep {
                            let ci = idx(d);
                            grid.tissue[ci] = true;
                            changed += 1;
                        }
                    }
                }
            }
        }
        filled += changed;
        if changed == 0 {
            break;
        }
    }
    filled
}

/// Face-connected components of air cells: component id per cell (usize::MAX for tissue)
/// and the number of components.
pub fn air_components(grid: &Grid) -> (Vec<usize>, usize) {
    let n = grid.n;
    let mut comp = vec![usize::MAX; grid.tissue.len()];
    let mut count = 0;
    for start in 0..grid.tissue.len() {
        if grid.tissue[start] || comp[start] != usize::MAX {
            continue;
        }
        comp[start] = count;
        let mut stack = vec![start];
        while let Some(c) = stack.pop() {
            let i = c % n[0];
            let j = (c / n[0]) % n[1];
            let k = c / (n[0] * n[1]);
            let mut push = |ii: usize, jj: usize, kk: usize| {
                let d = grid.cell_index(ii, jj, kk);
                if !grid.tissue[d] && comp[d] == usize::MAX {
                    comp[d] = count;
                    stack.push(d);
                }
            };
            if i > 0 {
                push(i - 1, j, k);
            }
            if i + 1 < n[0] {
                push(i + 1, j, k);
            }
            if j > 0 {
                push(i, j - 1, k);
            }
            if j + 1 < n[1] {
                push(i, j + 1, k);
            }
            if k > 0 {
                push(i, j, k - 1);
            }
            if k + 1 < n[2] {
                push(i, j, k + 1);
            }
        }
        count += 1;
    }
    (comp, count)
}

/// Reads a binary STL file: triangles with vertices scaled by `scale` (e.g. 1e-3 for mm).
pub fn read_binary_stl(path: &std::path::Path, scale: f64) -> Result<Vec<[[f64; 3]; 3]>> {
    // A FIFO or a device would be read forever: regular files only.
    let meta = std::fs::metadata(path)
        .map_err(|e| AcousticsError::Mesh(format!("{}: {e}", path.display())))?;
    if !meta.is_file() {
        return Err(AcousticsError::Mesh(format!(
            "{}: not a regular file (a folder, FIFO or device); expected a binary STL",
            path.display()
        )));
    }
    let bytes = std::fs::read(path)
        .map_err(|e| AcousticsError::Mesh(format!("{}: {e}", path.display())))?;
    if bytes.len() < 84 {
        return Err(AcousticsError::Mesh(format!(
            "{}: too short for a binary STL",
            path.display()
        )));
    }
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    if bytes.len() < 84 + 50 * n {
        return Err(AcousticsError::Mesh(format!(
            "{}: header says {n} triangles but the file holds {} bytes (expected {})",
            path.display(),
            bytes.len(),
            84 + 50 * n
        )));
    }
    let f = |o: usize| {
        f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as f64 * scale
    };
    Ok((0..n)
        .map(|t| {
            let b = 84 + 50 * t + 12;
            let mut tri = [[0.0; 3]; 3];
            for (v, p) in tri.iter_mut().enumerate() {
                for (a, c) in p.iter_mut().enumerate() {
                    *c = f(b + 12 * v + 4 * a);
                }
            }
            tri
        })
        .collect())
}

/// Writes triangles (metres) as a binary STL with vertices divided by `scale` (1e-3 for
/// millimetres, as [`read_binary_stl`] reads them back), atomically.
pub fn write_binary_stl(
    path: &std::path::Path,
    triangles: &[[[f64; 3]; 3]],
    scale: f64,
) -> Result<()> {
    let io = |e: std::io::Error| AcousticsError::Mesh(format!("{}: {e}", path.display()));
    let mut bytes = Vec::with_capacity(84 + 50 * triangles.len());
    let mut header = [0u8; 80];
    let text = b"pinna surface (binary STL)";
    header[..text.len()].copy_from_slice(text);
    bytes.extend_from_slice(&header);
    bytes.extend_from_slice(&(triangles.len() as u32).to_le_bytes());
    for t in triangles {
        let (u, v) = (
            [t[1][0] - t[0][0], t[1][1] - t[0][1], t[1][2] - t[0][2]],
            [t[2][0] - t[0][0], t[2][1] - t[0][1], t[2][2] - t[0][2]],
        );
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
            .sqrt()
            .max(f64::MIN_POSITIVE);
        for c in n {
            bytes.extend_from_slice(&((c / l) as f32).to_le_bytes());
        }
        for p in t {
            for c in p {
                bytes.extend_from_slice(&((c / scale) as f32).to_le_bytes());
            }
        }
        bytes.extend_from_slice(&[0, 0]);
    }
    pinna_util::write_bytes_atomic(path, &bytes).map_err(|e| io(e.source))
}

/// Marks cells whose centre is inside a closed triangle surface by ray parity along +z
/// (one ray per cell column; the ray is shifted by 1e-7 h to miss edges and vertices),
/// then [`close_pinches`]. Returns the number of tissue cells.
pub fn fill_triangles_parity(grid: &mut Grid, triangles: &[[[f64; 3]; 3]]) -> usize {
    let n = grid.n;
    let h = grid.h;
    let mut hits: Vec<Vec<f64>> = vec![Vec::new(); n[0] * n[1]];
    let (ex, ey) = (1.234567e-7 * h, 2.345678e-7 * h);
    for t in triangles {
        let (x0, x1) = (
            t.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min),
            t.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max),
        );
        let (y0, y1) = (
            t.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min),
            t.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max),
        );
        let i0 = (((x0 - grid.origin[0]) / h - 0.5).ceil().max(0.0)) as usize;
        let i1 = (((x1 - grid.origin[0]) / h - 0.5).floor()).min(n[0] as f64 - 1.0);
        let j0 = (((y0 - grid.origin[1]) / h - 0.5).ceil().max(0.0)) as usize;
        let j1 = (((y1 - grid.origin[1]) / h - 0.5).floor()).min(n[1] as f64 - 1.0);
        if i1 < 0.0 || j1 < 0.0 {
            continue;
        }
        for j in j0..=(j1 as usize) {
            for i in i0..=(i1 as usize) {
                let px = grid.origin[0] + h * (i as f64 + 0.5) + ex;
                let py = grid.origin[1] + h * (j as f64 + 0.5) + ey;
                // barycentric coordinates in the xy projection
                let (a, b, c) = (t[0], t[1], t[2]);
                let d = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1]);
                if d.abs() < 1e-300 {
                    continue;
                }
                let l1 = ((b[1] - c[1]) * (px - c[0]) + (c[0] - b[0]) * (py - c[1])) / d;
                let l2 = ((c[1] - a[1]) * (px - c[0]) + (a[0] - c[0]) * (py - c[1])) / d;
                let l3 = 1.0 - l1 - l2;
                if l1 < 0.0 || l2 < 0.0 || l3 < 0.0 {
                    continue;
                }
                hits[i + n[0] * j].push(l1 * a[2] + l2 * b[2] + l3 * c[2]);
            }
        }
    }
    for j in 0..n[1] {
        for i in 0..n[0] {
            let zs = &mut hits[i + n[0] * j];
            if zs.len() < 2 {
                continue;
            }
            zs.sort_by(|a, b| a.total_cmp(b));
            for pair in zs.chunks(2) {
                if pair.len() < 2 {
                    break;
                }
                for k in 0..n[2] {
                    let z = grid.origin[2] + h * (k as f64 + 0.5);
                    if z > pair[0] && z < pair[1] {
                        let c = grid.cell_index(i, j, k);
                        grid.tissue[c] = true;
                    }
                }
            }
        }
    }
    close_pinches(grid);
    grid.tissue.iter().filter(|&&t| t).count()
}
