//! Cut-cell solve of a closed STL surface (millimetres) with a monopole, for studies of
//! the boundary and its preconditioner.
//! Usage: cutcell_stl SURFACE.stl X,Y,Z(mm) FREQ_HZ PPW [double=1] [alpha=1e-3] [s=4] [eta=0.5]
//! With STAIRCASE=1 the same surface is an unbiased cell-centre staircase
//! (`voxelize::fill_triangles_parity`) instead, for the prototype comparison.
//! With GEOMETRY_ONLY=1 it stops after the cut (printing the solid volume).
//! PML_R, PML_WAVELENGTHS and PML_CELLS set the layer's nominal reflection and least
//! thickness (in wavelengths and in cells).
//! TOL sets the Krylov relative-residual tolerance (default: the solver's); MG_PRE,
//! MG_POST, MG_OMEGA, IDR_S and BETA (the preconditioner's shift) the other solver knobs.
//! INIT_STL=other.stl with INIT_SOURCE=x,y,z (mm) solves that surface first on the same
//! grid and starts from its solution (the previous instant as the initial guess); GUESS=0
//! keeps that grid but starts from zero.
//! With SHIFT=a,b,c the lattice is moved by (a, b, c)·h (a shift-invariance check).
//! MARGIN_MM sets the air margin (default 0.3 λ, at least 6 cells), MULTIPLE the multiple
//! the cell counts are rounded to (default: `grid::auto_multiple`).
//! With OUT=file.json, writes the far field on the 5° cell-centre az/el grid
//! (`lobes::AzElGrid::with_step_degrees(5)`) as `{directions_deg, re, im, ...}`, the
//! layout of the bempp peer (validation/peers/bempp), for `compare.py`.
use acoustics::cutcell::{self, CutGeometry, CutParams};
use acoustics::grid::{Grid, GridSpec, SPEED_OF_SOUND};
use acoustics::helmholtz::SolverParams;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let tris = acoustics::voxelize::read_binary_stl(std::path::Path::new(&a[1]), 1e-3).unwrap();
    let x0: Vec<f64> = a[2]
        .split(',')
        .map(|v| v.parse::<f64>().unwrap() * 1e-3)
        .collect();
    let f: f64 = a[3].parse().unwrap();
    let ppw: f64 = a[4].parse().unwrap();
    let double = a.get(5).is_none_or(|v| v != "0");
    let alpha: f64 = a.get(6).map_or(1e-3, |v| v.parse().unwrap());
    let s: usize = a.get(7).map_or(4, |v| v.parse().unwrap());
    let mut lo = [x0[0], x0[1], x0[2]];
    let mut hi = lo;
    for p in tris.iter().flatten() {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    // INIT_STL=other.stl INIT_SOURCE=x,y,z (mm): first solve that surface on the same
    // grid (its box joins this one's) and start this solve from its solution.
    let init = std::env::var("INIT_STL").ok().map(|p| {
        let t = acoustics::voxelize::read_binary_stl(std::path::Path::new(&p), 1e-3).unwrap();
        let s: Vec<f64> = std::env::var("INIT_SOURCE")
            .expect("INIT_SOURCE with INIT_STL")
            .split(',')
            .map(|v| v.parse::<f64>().unwrap() * 1e-3)
            .collect();
        (t, [s[0], s[1], s[2]])
    });
    if let Some((t, s)) = &init {
        for p in t.iter().flatten().chain(std::iter::once(s)) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    let lambda = SPEED_OF_SOUND / f;
    let h = lambda / ppw;
    // SHIFT=a,b,c moves the lattice by (a,b,c)·h: a second-order boundary is nearly
    // invariant under it, a geometry the lattice does not resolve is not.
    if let Ok(v) = std::env::var("SHIFT") {
        for (k, s) in v.split(',').enumerate().take(3) {
            lo[k] -= s.parse::<f64>().unwrap() * h;
        }
    }
    // MARGIN_MM=m sets the air margin (default 0.3 λ, at least 6 cells; `pinna cycle`
    // uses 2 mm); MULTIPLE=m rounds the cell counts to multiples of m (default: auto).
    let margin = std::env::var("MARGIN_MM").map_or((0.3 * lambda).max(6.0 * h), |v| {
        v.parse::<f64>().unwrap() * 1e-3
    });
    let mut spec = GridSpec::new(lo, hi, h, margin, f);
    if let Ok(v) = std::env::var("MULTIPLE") {
        spec.multiple = v.parse().unwrap();
    }
    // PML_R=R and PML_WAVELENGTHS=W change the layer (nominal reflection, thickness).
    if let Ok(v) = std::env::var("PML_R") {
        spec.pml.reflection = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("PML_WAVELENGTHS") {
        spec.pml.min_wavelengths = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("PML_CELLS") {
        spec.pml.min_cells = v.parse().unwrap();
    }
    let mut grid = Grid::new(&spec).unwrap();
    let k = 2.0 * std::f64::consts::PI * f / SPEED_OF_SOUND;
    let case = Case {
        object_box: [lo, hi],
        f,
        ppw,
    };
    if std::env::var("STAIRCASE").is_ok_and(|v| v == "1") {
        acoustics::voxelize::fill_triangles_parity(&mut grid, &tris);
        let src = acoustics::source::Source::Monopole([x0[0], x0[1], x0[2]]);
        let sol =
            acoustics::helmholtz::solve(&grid, k, &src, &SolverParams::default(), &mut |_, _| {})
                .unwrap();
        eprintln!(
            "staircase: {} unknowns, {} iterations",
            sol.info.unknowns, sol.info.iterations
        );
        write_far_field(&grid, &sol, &case, 0, 0);
        return;
    }
    let t = std::time::Instant::now();
    let eta: f64 = a.get(8).map_or(0.5, |v| v.parse().unwrap());
    let params = CutParams {
        subdivisions: s,
        fictitious: alpha,
        double_nodes: double,
        small_piece: eta,
    };
    let geo = CutGeometry::new(&grid, &tris, params).unwrap();
    grid.tissue.copy_from_slice(&geo.solid);
    eprintln!("grid {:?}, cut cells {}, extra {}, closed-air unknowns {}, constrained {}, geometry {:.1} s", grid.n, geo.cut_cells, geo.extra(), geo.closed_air_unknowns, geo.constraints.len(), t.elapsed().as_secs_f64());
    let h3 = h * h * h;
    let solid_volume = geo.solid.iter().filter(|&&v| v).count() as f64 * h3
        + geo
            .specials
            .iter()
            .map(|c| (1.0 - c.pieces.iter().map(|p| p.air_fraction).sum::<f64>()) * h3)
            .sum::<f64>();
    eprintln!("solid volume {:.4} mm³", solid_volume * 1e9);
    if std::env::var("GEOMETRY_ONLY").is_ok_and(|v| v == "1") {
        return;
    }
    let mut solver = SolverParams::default();
    let knob = |name: &str| std::env::var(name).ok().map(|v| v.parse::<f64>().unwrap());
    if let Some(v) = knob("TOL") {
        solver.krylov.tol = v;
    }
    if let Some(v) = knob("MG_PRE") {
        solver.mg.pre = v as usize;
    }
    if let Some(v) = knob("MG_POST") {
        solver.mg.post = v as usize;
    }
    if let Some(v) = knob("MG_OMEGA") {
        solver.mg.omega = v;
    }
    if let Some(v) = knob("IDR_S") {
        solver.krylov.method = acoustics::krylov::Method::Idrs(v as usize);
    }
    if let Some(v) = knob("BETA") {
        solver.shift = v;
    }
    // GUESS=0 keeps INIT_STL's grid but starts from zero (the comparison).
    let use_guess = std::env::var("GUESS").map_or(true, |v| v != "0");
    let guess = init.filter(|_| use_guess).map(|(t, s)| {
        let mut g = grid.clone();
        let geo0 = CutGeometry::new(&g, &t, params).unwrap();
        g.tissue.copy_from_slice(&geo0.solid);
        let sol0 = cutcell::solve(&g, &geo0, k, s, &solver, &mut |_, _| {}).unwrap();
        eprintln!(
            "initial guess: {} iterations for the other surface",
            sol0.info.iterations
        );
        sol0.u
    });
    let sol = cutcell::solve_from(
        &grid,
        &geo,
        k,
        [x0[0], x0[1], x0[2]],
        &solver,
        guess.as_deref(),
        &mut |it, r| {
            if it % 100 == 0 {
                eprintln!("  {it}: {r:.2e}");
            }
        },
    )
    .unwrap();
    eprintln!(
        "{} unknowns, {} iterations, levels {:?}, setup {:.1} s, solve {:.1} s",
        sol.info.unknowns,
        sol.info.iterations,
        sol.info.level_unknowns,
        sol.info.setup_seconds,
        sol.info.solve_seconds
    );
    write_far_field(&grid, &sol, &case, geo.extra(), geo.cut_cells);
}

/// What the far-field report needs of the case.
struct Case {
    /// Lower and upper corners of the object box, m.
    object_box: [[f64; 3]; 2],
    /// Frequency, Hz.
    f: f64,
    /// Nodes per wavelength (the spacing is λ / ppw).
    ppw: f64,
}

/// With OUT=file.json, the far field on the 5° cell-centre grid and the solve report
/// (`extra` doubled nodes and `cut_cells` of the cut-cell geometry; 0 for a staircase).
fn write_far_field(
    grid: &Grid,
    sol: &acoustics::helmholtz::Solution,
    case: &Case,
    extra: usize,
    cut_cells: usize,
) {
    let Case {
        object_box: [lo, hi],
        f,
        ppw,
    } = *case;
    let lambda = SPEED_OF_SOUND / f;
    let (h, k) = (
        lambda / ppw,
        2.0 * std::f64::consts::PI * f / SPEED_OF_SOUND,
    );
    if let Ok(out) = std::env::var("OUT") {
        let step = 5.0f64;
        let (naz, nel) = ((360.0 / step) as usize, (180.0 / step) as usize);
        let mut dd = Vec::new();
        for row in 0..nel {
            for col in 0..naz {
                dd.push([
                    -180.0 + (col as f64 + 0.5) * step,
                    -90.0 + (row as f64 + 0.5) * step,
                ]);
            }
        }
        let dirs: Vec<[f64; 3]> = dd
            .iter()
            .map(|d| acoustics::farfield::direction(d[0].to_radians(), d[1].to_radians()))
            .collect();
        let cut = acoustics::farfield::Cutoff::for_grid(grid, lo, hi, h).unwrap();
        let ff = acoustics::farfield::FarField::new(grid, &sol.u, k, &cut).unwrap();
        let u = ff.eval_many(&dirs);
        let j = format!(
            "{{\"frequency_hz\": {f}, \"ppw\": {ppw}, \"h_m\": {h}, \"unknowns\": {}, \"iterations\": {}, \"extra\": {}, \"cut_cells\": {}, \"setup_s\": {}, \"solve_s\": {}, \"directions_deg\": {:?}, \"re\": {:?}, \"im\": {:?}}}",
            sol.info.unknowns,
            sol.info.iterations,
            extra,
            cut_cells,
            sol.info.setup_seconds,
            sol.info.solve_seconds,
            dd,
            u.iter().map(|v| v.re).collect::<Vec<_>>(),
            u.iter().map(|v| v.im).collect::<Vec<_>>()
        );
        std::fs::write(out, j).unwrap();
    }
}
