//! Voxelisation: a closed spherical shell thinner than a cell, given as a hex mesh, does
//! not leak — topologically (air inside and outside are not coupled through any node)
//! and physically (a source outside leaves the field inside exactly zero).
use std::f64::consts::PI;

use acoustics::grid::{Grid, GridSpec};
use acoustics::helmholtz::{solve, SolverParams};
use acoustics::source::Source;
use acoustics::voxelize::{air_components, fill_hex_mesh};

/// Latitude–longitude hex shell of inner radius r and thickness t (VTK order).
fn shell(r: f64, t: f64, nt: usize, np: usize) -> (Vec<[f64; 3]>, Vec<[usize; 8]>) {
    let mut nodes = Vec::new();
    for layer in 0..2 {
        let rr = r + t * layer as f64;
        for i in 0..=nt {
            let th = PI * i as f64 / nt as f64;
            for j in 0..np {
                let ph = 2.0 * PI * j as f64 / np as f64;
                nodes.push([
                    rr * th.sin() * ph.cos(),
                    rr * th.sin() * ph.sin(),
                    rr * th.cos(),
                ]);
            }
        }
    }
    let id = |layer: usize, i: usize, j: usize| layer * (nt + 1) * np + i * np + (j % np);
    let mut els = Vec::new();
    for i in 0..nt {
        for j in 0..np {
            els.push([
                id(0, i, j),
                id(0, i + 1, j),
                id(0, i + 1, j + 1),
                id(0, i, j + 1),
                id(1, i, j),
                id(1, i + 1, j),
                id(1, i + 1, j + 1),
                id(1, i, j + 1),
            ]);
        }
    }
    (nodes, els)
}

#[test]
fn thin_closed_shell_does_not_leak() {
    let f = 40e3;
    let lambda = 343.0 / f;
    let h = lambda / 8.0;
    let r = 2.3 * h;
    let (nodes, els) = shell(r, 0.3 * h, 16, 32);
    let spec = GridSpec::new([-r - h; 3], [r + h; 3], h, 4.0 * h, f);
    let mut grid = Grid::new(&spec).unwrap();
    let marked = fill_hex_mesh(&mut grid, &nodes, &els).unwrap();
    assert!(marked > 0);
    // topology: centre and corner air cells lie in different face components
    let (comp, count) = air_components(&grid);
    let centre = grid.cell_of([0.01 * h, 0.02 * h, 0.03 * h]).unwrap();
    let ci = comp[grid.cell_index(centre[0], centre[1], centre[2])];
    let co = comp[grid.cell_index(0, 0, 0)];
    assert!(
        ci != usize::MAX && co != usize::MAX && ci != co,
        "cavity connected to outside"
    );
    assert!(count >= 2);
    // no node is shared by air cells of different components
    let n = grid.n;
    for k in 1..n[2] {
        for j in 1..n[1] {
            for i in 1..n[0] {
                let mut seen = usize::MAX;
                for d in 0..8 {
                    let c = comp[grid.cell_index(
                        i - 1 + (d & 1),
                        j - 1 + ((d >> 1) & 1),
                        k - 1 + (d >> 2),
                    )];
                    if c == usize::MAX {
                        continue;
                    }
                    assert!(
                        seen == usize::MAX || seen == c,
                        "node {i},{j},{k} couples two air regions"
                    );
                    seen = c;
                }
            }
        }
    }
    // physics: a source outside leaves the cavity silent
    let k = 2.0 * PI / lambda;
    let src = [0.0, 0.0, r + 2.5 * h];
    let sol = solve(
        &grid,
        k,
        &Source::Monopole(src),
        &SolverParams::default(),
        &mut |_, _| {},
    )
    .unwrap();
    let mut inside_max: f64 = 0.0;
    let mut outside_max: f64 = 0.0;
    for kk in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let c = comp[grid.cell_index(i, j, kk)];
                if c == usize::MAX {
                    continue;
                }
                let v = sol.u[grid.node_index(i, j, kk)].norm();
                if c == ci {
                    inside_max = inside_max.max(v);
                } else {
                    outside_max = outside_max.max(v);
                }
            }
        }
    }
    assert!(outside_max > 0.0);
    // The discrete solution is exactly zero in the cavity (the matrix is block-diagonal
    // over the two air regions); the Krylov iterate carries the coarse-grid preconditioner's
    // coupling only at the level of the solver tolerance (1e-6). A leak through the wall
    // would be O(1) relative.
    assert!(
        inside_max < 1e-5 * outside_max,
        "field leaked into the cavity: {inside_max} (outside {outside_max})"
    );
}

#[test]
fn malformed_mesh_is_an_error() {
    let spec = GridSpec::new([-1e-3; 3], [1e-3; 3], 2e-4, 1e-3, 40e3);
    let mut grid = Grid::new(&spec).unwrap();
    let e = fill_hex_mesh(&mut grid, &[[0.0; 3]], &[[0, 1, 2, 3, 4, 5, 6, 7]]).unwrap_err();
    assert!(e.to_string().contains("node 1"), "{e}");
}

#[test]
fn stl_parity_fills_a_closed_cube() {
    // closed cube [−a, a]³ as 12 triangles; cells whose centres are inside are tissue
    let a = 1.05e-3;
    let v = |i: usize| -> [f64; 3] {
        [
            if i & 1 == 1 { a } else { -a },
            if i & 2 == 2 { a } else { -a },
            if i & 4 == 4 { a } else { -a },
        ]
    };
    let quads = [
        [0, 1, 3, 2],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 3, 7, 5],
    ];
    let mut tris = Vec::new();
    for q in quads {
        tris.push([v(q[0]), v(q[1]), v(q[2])]);
        tris.push([v(q[0]), v(q[2]), v(q[3])]);
    }
    let spec = GridSpec::new([-a; 3], [a; 3], 1e-4, 5e-4, 40e3);
    let mut grid = Grid::new(&spec).unwrap();
    let count = acoustics::voxelize::fill_triangles_parity(&mut grid, &tris);
    let mut expected = 0;
    for k in 0..grid.n[2] {
        for j in 0..grid.n[1] {
            for i in 0..grid.n[0] {
                let c = grid.cell_centre(i, j, k);
                if c.iter().all(|x| x.abs() < a) {
                    expected += 1;
                }
            }
        }
    }
    assert_eq!(count, expected);
}
