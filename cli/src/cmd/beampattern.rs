//! `pinna beampattern`: receiver beampattern of one shape (a hex mesh in HDF5, a labelled
//! volume, or a closed triangle surface; see `--shape`) at a list
//! of frequencies, by Helmholtz FEM with a monopole at the ear-canal point (reciprocity),
//! or the radiated far field of a rigid velocity patch on the shape's surface.
//! Glue only: parse and validate, read the mesh, `acoustics::beampattern::sweep_hex_mesh`
//! (one grid per frequency), write
//! with `acoustics::sofa` (SOFA if the output ends in `.sofa`, else plain HDF5), or with
//! `--keep-farfield` a solution file (`acoustics::solution`: the plain HDF5 beampattern
//! plus each frequency's far-field data) that `pinna farfield` re-evaluates on new grids.
//! The direction grid (`--dir-step`, `--healpix`, `--grid-from`) is `cmd::farfield`'s.

use anyhow::{bail, Context, Result};
use std::path::PathBuf;

use acoustics::beampattern::{sweep_hex_mesh, Boundary, GridReport, HexShape, SweepGrids};
use acoustics::cutcell::CutParams;
use acoustics::helmholtz::{method_name, SolverParams};
use acoustics::krylov::Method;
use acoustics::source::Excitation;

/// Compute the receiver beampattern of a shape (monopole source), or the far field of a
/// rigid velocity patch on it.
#[derive(clap::Args)]
#[command(
    group(clap::ArgGroup::new("excitation").required(true).args(["source", "patch_centre"])),
    group(clap::ArgGroup::new("geometry").required(true).args(["shape", "surface"])),
    after_help = "Examples:\n  pinna beampattern --shape fit/frame012.h5 --source 0.001,0.002,-0.003 --freqs 60e3:5e3:80e3 --out frame012.sofa\n  pinna beampattern --shape block.h5 --patch-centre 0.0015,0.0015,0.003 --patch-radius 0.001 --patch-velocity 0,0,1 --out piston.sofa"
)]
pub struct Args {
    /// The solid, recognised by content: a hex mesh (HDF5 with `/nodes`, n×3 f64, metres,
    /// `/elements`, m×8, VTK hex order, and optionally `/displacement`, n×3, metres: the
    /// fit's U, so that `/nodes − /displacement` is the voxel lattice); a labelled volume
    /// (HDF5 `/volume`, NRRD, a DICOM series or slice folder, as `pinna inspect` reads
    /// them: its tissue voxels are the solid); or a closed surface (STL, PLY, OBJ; unit
    /// from `--units`), the same as `--surface`. With `--boundary cut` the smooth surface
    /// (the voxel model's marching surface, moved with U) is the sound-hard wall.
    #[arg(long)]
    pub shape: Option<PathBuf>,
    /// A closed triangle surface (STL binary or ASCII, PLY, OBJ) as the sound-hard wall instead of `--shape`
    /// (solid inside; cut-cell boundary only).
    #[arg(long)]
    pub surface: Option<PathBuf>,
    /// Length unit of a surface mesh (`--surface`, or `--shape` given an STL/PLY/OBJ):
    /// `mm` (default) or `m`.
    #[arg(long, alias = "units", default_value = "mm", value_parser = ["mm", "m"])]
    pub surface_unit: String,
    /// Sound-hard boundary: `cut` (cut cells against the smooth surface, second order
    /// in h, thin walls kept by node doubling), `staircase` (the conservative
    /// voxelisation of the hex mesh, first order; the only one for velocity patches), or
    /// `auto` (the default: `cut` for a monopole, `staircase` for a patch).
    #[arg(long, default_value = "auto", value_parser = ["auto", "cut", "staircase"])]
    pub boundary: String,
    /// Level-set sub-cells per grid cell and axis for `--boundary cut` (even, 2–8).
    #[arg(long, default_value_t = 4)]
    pub subdivisions: usize,
    /// Also write the sound-hard surface the cut cells use as a binary STL (millimetres),
    /// e.g. for a boundary-element peer on the same geometry.
    #[arg(long)]
    pub write_surface: Option<PathBuf>,
    /// Monopole source (ear-canal entrance) `x,y,z`, metres, in the mesh's frame; it must
    /// lie in air. Exactly one of `--source` and `--patch-centre` is given.
    #[arg(long)]
    pub source: Option<String>,
    /// Centre `x,y,z` of a rigid velocity patch, metres, in the mesh's frame (instead of
    /// `--source`): every air-boundary face of the voxelised shape whose points lie
    /// within `--patch-radius` of it moves with the constant velocity `--patch-velocity`.
    /// On each staircase face the normal derivative into the air is V·ν of the face's
    /// axis normal ν, so the volume flux through the staircase equals that through the
    /// true surface it replaces (its steps add none). The staircase lies up to one cell
    /// outside the mesh surface: a radius of at least one cell (λ/ppw) reaches it from a
    /// centre on the surface. `--json` reports each grid's patch faces and flux.
    #[arg(long, requires_all = ["patch_radius", "patch_velocity"])]
    pub patch_centre: Option<String>,
    /// Radius of the patch's ball around `--patch-centre`, metres (> 0).
    #[arg(long, requires = "patch_centre")]
    pub patch_radius: Option<f64>,
    /// Velocity vector `vx,vy,vz` of the patch (non-zero; the far field is linear in it:
    /// it is used as the normal derivative of u into the air, the constant iωρ left out).
    #[arg(long, requires = "patch_centre")]
    pub patch_velocity: Option<String>,
    /// Frequencies `start:step:stop` or a comma list, Hz.
    #[arg(long, default_value = "60e3:5e3:80e3")]
    pub freqs: String,
    /// Grid nodes per wavelength of each frequency: every frequency is solved on its own
    /// grid of spacing λ_f/ppw (no coarser than `--max-grid-mm` where given). Default: 18
    /// with the spacing capped at 0.25 mm (0.25 mm up to 76 kHz, 18 nodes/λ above), the
    /// coarsest rule that met the self-convergence goal (≤ 0.5 dB RMS, mainlobe IoU ≥ 0.9,
    /// level within 3 % against 1.5× finer) on the phantom pinna and the bat head with the
    /// cut boundary (0.272 mm missed it at 70 kHz; 12 nodes/λ, which meets the BEM peer
    /// within 0.46 dB on the thin-walled cavity, moves up to 0.88 dB on the phantom;
    /// BENCHMARKS.md). Coarser, or with `--boundary staircase`, the JSON (`resolution`)
    /// and stderr say it is not validated and give the error the convergence tables
    /// predict.
    #[arg(long)]
    pub ppw: Option<f64>,
    /// Largest grid spacing, mm: a frequency whose λ/ppw is coarser is solved at this
    /// spacing, in (0, 10] mm (default: 0.25 mm when `--ppw` is not given, no cap when it
    /// is).
    #[arg(long)]
    pub max_grid_mm: Option<f64>,
    /// The directions: `--dir-step D` (degrees; 10 when none is given), `--healpix
    /// NSIDE` or `--grid-from FILE.sofa`.
    #[command(flatten)]
    pub grid: crate::cmd::farfield::GridArgs,
    /// Also store each frequency's far-field data (the quadrature points of the
    /// transition layer: u, ∇u·∇χ, weights, lattice tables) in the output, so that
    /// `pinna farfield --solution OUT` evaluates new directions without solving again.
    /// Needs a plain-HDF5 `--out` (not `.sofa`); about 68 bytes per point on disk,
    /// `--json` reports the points per frequency.
    #[arg(long)]
    pub keep_farfield: bool,
    /// Krylov method around the shifted-Laplacian V-cycle: `idr4` (IDR(s) for any s ≥ 1
    /// as `idrS`; the default, measured fastest), `bicgstab`, or `fgmresM` (FGMRES
    /// restarted every M ≥ 1 steps; 2M + 4 vectors of memory). Tolerance 3e-5 (relative residual) for all.
    #[arg(long, default_value = "idr4", value_parser = parse_krylov)]
    pub krylov: Method,
    /// Refuse grids whose estimated memory exceeds this, GiB.
    #[arg(long, default_value_t = 16.0)]
    pub max_memory_gib: f64,
    /// Output file (`.sofa`: SOFA FreeFieldDirectivityTF; otherwise HDF5).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write one equirectangular OpenEXR gain map per frequency into this folder
    /// (`<out stem>_<Hz>Hz.exr`; channels `Y` = |u∞|/max, `gain_db`; up at the top).
    #[arg(long)]
    pub exr_dir: Option<PathBuf>,
    #[command(flatten)]
    pub quiet: crate::pipeline::progress::QuietArg,
    /// Print the grid and per-frequency solve reports as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `idrS`, `bicgstab` or `fgmresM` (S, M ≥ 1) as a Krylov method.
fn parse_krylov(s: &str) -> std::result::Result<Method, String> {
    let expected = || format!("{s}: expected idrS (S ≥ 1, e.g. idr4), bicgstab or fgmresM (M ≥ 1)");
    let count = |digits: &str| match digits.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(expected()),
    };
    let lower = s.trim().to_ascii_lowercase();
    if lower == "bicgstab" {
        Ok(Method::BiCgStab)
    } else if let Some(d) = lower.strip_prefix("idr") {
        count(d).map(Method::Idrs)
    } else if let Some(d) = lower.strip_prefix("fgmres") {
        count(d).map(Method::Fgmres)
    } else {
        Err(expected())
    }
}

fn parse_freqs(s: &str) -> Result<Vec<f64>> {
    let parts: Vec<&str> = s.split(':').collect();
    let v: Vec<f64> = if parts.len() == 3 {
        let p: Vec<f64> = parts
            .iter()
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .with_context(|| format!("--freqs {s}: expected start:step:stop in Hz"))?;
        if !(p[1] > 0.0 && p[2] >= p[0]) {
            bail!("--freqs {s}: expected step > 0 and stop ≥ start");
        }
        let n = ((p[2] - p[0]) / p[1] + 1e-9).floor() as usize;
        (0..=n).map(|i| p[0] + i as f64 * p[1]).collect()
    } else {
        s.split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .with_context(|| format!("--freqs {s}: expected a comma list of Hz"))?
    };
    if v.is_empty() || v.iter().any(|f| !(*f > 0.0 && f.is_finite())) {
        bail!("--freqs {s}: expected positive frequencies");
    }
    Ok(v)
}

/// Three finite numbers `x,y,z` of option `--{name}` (`what` names their unit).
fn parse_vector(name: &str, s: &str, what: &str) -> Result<[f64; 3]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("--{name} {s}: expected x,y,z ({what})"))?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        _ => bail!("--{name} {s}: expected three finite numbers x,y,z ({what})"),
    }
}

/// The excitation and its reference point (monopole position or patch centre), metres,
/// from `--source` or the `--patch-*` options (clap lets exactly one kind through).
fn parse_excitation(a: &Args) -> Result<(Excitation, [f64; 3])> {
    if let Some(s) = &a.source {
        return Ok((Excitation::Monopole, parse_vector("source", s, "metres")?));
    }
    let (Some(c), Some(r), Some(v)) = (&a.patch_centre, a.patch_radius, &a.patch_velocity) else {
        bail!("expected --source x,y,z or --patch-centre with --patch-radius and --patch-velocity");
    };
    let centre = parse_vector("patch-centre", c, "metres")?;
    if !(r > 0.0 && r.is_finite()) {
        bail!("--patch-radius {r}: expected a finite radius > 0 (metres)");
    }
    let velocity = parse_vector("patch-velocity", v, "velocity vector")?;
    if velocity.iter().all(|&x| x == 0.0) {
        bail!("--patch-velocity {v}: expected a non-zero velocity vector");
    }
    let excitation = Excitation::RigidPatch {
        radius_m: r,
        velocity,
    };
    Ok((excitation, centre))
}

/// The JSON record of the excitation: `{"kind": "monopole", "position_m"}` or
/// `{"kind": "patch", "centre_m", "radius_m", "velocity"}`.
fn excitation_json(excitation: &Excitation, reference_m: [f64; 3]) -> serde_json::Value {
    match *excitation {
        Excitation::Monopole => {
            serde_json::json!({"kind": excitation.kind(), "position_m": reference_m})
        }
        Excitation::RigidPatch { radius_m, velocity } => serde_json::json!({
            "kind": excitation.kind(), "centre_m": reference_m, "radius_m": radius_m,
            "velocity": velocity
        }),
    }
}

/// What a `--shape` file holds.
#[derive(Clone, Copy, Debug, PartialEq)]
enum ShapeFile {
    /// HDF5: deform's mesh file (`/nodes`, `/elements`) or a labelled volume (`/volume`),
    /// told apart by its datasets when it is read.
    Hdf5,
    /// A labelled volume: NRRD, DICOM, a slice folder.
    Volume,
    /// A closed triangle surface: STL, PLY, OBJ.
    Surface,
}

/// Recognises a `--shape` file by its extension (anything else is read as HDF5).
fn shape_file(path: &std::path::Path) -> ShapeFile {
    if path.is_dir() {
        return ShapeFile::Volume;
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "stl" | "ply" | "obj" => ShapeFile::Surface,
        "nrrd" | "nhdr" | "dcm" => ShapeFile::Volume,
        _ => ShapeFile::Hdf5,
    }
}

/// `/nodes`, `/elements` and, if present, `/displacement` of a `--shape` file that is
/// not a surface (a volume's are those of its voxel hex mesh, with no displacement);
/// an HDF5 file is opened once, each dataset's declared size checked against the memory
/// budget first.
#[allow(clippy::type_complexity)]
fn read_shape(
    path: &std::path::Path,
    kind: ShapeFile,
) -> Result<(Vec<[f64; 3]>, Vec<[usize; 8]>, Option<Vec<[f64; 3]>>)> {
    let volume = match kind {
        ShapeFile::Hdf5 => match deform::mesh_io::read_shape_hdf5(path).with_context(|| {
            format!(
                "--shape {}: expected a hex mesh or volume in HDF5, NRRD, DICOM, a slice folder, \
                 or a surface (STL, PLY, OBJ)",
                path.display()
            )
        })? {
            deform::mesh_io::ShapeHdf5::Mesh(m) => {
                return Ok((m.nodes, m.elements, m.displacement))
            }
            deform::mesh_io::ShapeHdf5::Volume(v) => v,
        },
        _ => crate::pipeline::inputs::read_volume(path)?,
    };
    let m = deform::mesh::HexMesh::from_volume(&volume)
        .with_context(|| format!("{}: building the hex mesh", path.display()))?;
    Ok((m.nodes, m.elements, None))
}

/// Refuses a surface whose size says its unit is wrong (an ear or a head is 1 mm–0.5 m).
fn check_surface_extent(tris: &[[[f64; 3]; 3]], path: &std::path::Path, unit: &str) -> Result<()> {
    if tris.is_empty() {
        bail!("{}: the STL holds no triangles", path.display());
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in tris.iter().flatten() {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let size = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
    if !(size.is_finite() && (1e-3..=0.5).contains(&size)) {
        bail!(
            "{}: the surface is {size:.3e} m across with --surface-unit {unit}; expected 1 mm to 0.5 m \
             (is the unit wrong? the other choice would make it {:.3e} m)",
            path.display(),
            if unit == "mm" { size * 1e3 } else { size * 1e-3 }
        );
    }
    Ok(())
}

/// The nodes per wavelength and spacing cap (m) of `--ppw` and `--max-grid-mm`: neither
/// given, the validated default rule; `--ppw` alone, λ_f/ppw without a cap.
fn grid_rule(ppw: Option<f64>, max_grid_mm: Option<f64>) -> Result<(f64, Option<f64>)> {
    use crate::pipeline::acoustic::{VALIDATED_MAX_SPACING_M, VALIDATED_PPW};
    let p = ppw.unwrap_or(VALIDATED_PPW);
    if !(p >= 4.0) {
        bail!("--ppw {p}: expected at least 4 nodes per wavelength");
    }
    let cap = match (ppw, max_grid_mm) {
        (None, None) => Some(VALIDATED_MAX_SPACING_M),
        (Some(_), None) => None,
        (_, Some(m)) if m > 0.0 && m < 0.01 => {
            bail!(
                "--max-grid-mm {m}: that looks like metres; the spacing is in mm (write {})",
                m * 1e3
            )
        }
        (_, Some(m)) if m > 0.0 && m <= 10.0 => Some(m * 1e-3),
        (_, Some(m)) => bail!("--max-grid-mm {m}: expected a spacing in (0, 10] mm"),
    };
    Ok((p, cap))
}

/// Runs the subcommand.
pub fn run(a: Args) -> Result<()> {
    // 1. parse and validate
    let freqs = parse_freqs(&a.freqs)?;
    let (excitation, reference_m) = parse_excitation(&a)?;
    let (ppw, max_spacing_m) = grid_rule(a.ppw, a.max_grid_mm)?;
    let (ppw_min, spacing_max) =
        crate::pipeline::acoustic::sweep_resolution(&freqs, ppw, max_spacing_m);
    a.grid.validate()?;
    let is_sofa = a
        .out
        .extension()
        .map(|e| e.eq_ignore_ascii_case("sofa"))
        .unwrap_or(false);
    if a.keep_farfield && is_sofa {
        bail!(
            "--keep-farfield stores the far-field data in a plain HDF5 file, but --out {} is SOFA: \
             give --out FILE.h5, then `pinna farfield --solution FILE.h5 --out FILE.sofa` writes the SOFA",
            a.out.display()
        );
    }
    let boundary_name = match (a.boundary.as_str(), excitation) {
        ("auto", Excitation::Monopole) => "cut",
        ("auto", _) => "staircase",
        (b, _) => b,
    };
    let cut = boundary_name == "cut";
    let resolution =
        crate::pipeline::acoustic::resolution_check(ppw_min, spacing_max, &freqs, boundary_name);
    eprintln!(
        "{}",
        crate::pipeline::acoustic::resolution_warning(&resolution)
    );
    if excitation != Excitation::Monopole && cut {
        bail!("--boundary cut takes a monopole (--source); a velocity patch needs --boundary staircase");
    }
    if a.surface.is_some() && !cut {
        bail!("--surface gives a triangle surface, which only --boundary cut uses");
    }
    if !(2..=8).contains(&a.subdivisions) || !a.subdivisions.is_multiple_of(2) {
        bail!(
            "--subdivisions {}: expected an even number from 2 to 8",
            a.subdivisions
        );
    }
    crate::output::check_writable_target("--out", &a.out)?;
    // 2. read the geometry
    let shape_kind = a.shape.as_deref().map(shape_file);
    let read_surface = |path: &PathBuf| -> Result<Vec<[[f64; 3]; 3]>> {
        let scale = if a.surface_unit == "mm" { 1e-3 } else { 1.0 };
        let tris = crate::pipeline::inputs::read_surface(path, scale)?;
        check_surface_extent(&tris, path, &a.surface_unit)?;
        Ok(tris)
    };
    if shape_kind == Some(ShapeFile::Surface) && !cut {
        bail!("--shape {}: a triangle surface, which only --boundary cut uses (a staircase needs a hex mesh or a volume)", a.shape.as_ref().unwrap().display());
    }
    let (nodes, elements, surface, geometry) = match (&a.shape, &a.surface) {
        (Some(path), _) if shape_kind == Some(ShapeFile::Surface) => {
            (Vec::new(), Vec::new(), read_surface(path)?, path.clone())
        }
        (Some(path), _) => {
            let (nodes, elements, displacement) = read_shape(path, shape_kind.unwrap())?;
            let surface = if cut {
                crate::pipeline::acoustic::shape_triangles(
                    &nodes,
                    &elements,
                    displacement.as_deref(),
                    &path.display().to_string(),
                )
                .with_context(|| format!("{}: smooth surface of the shape", path.display()))?
            } else {
                Vec::new()
            };
            (nodes, elements, surface, path.clone())
        }
        (None, Some(path)) => (Vec::new(), Vec::new(), read_surface(path)?, path.clone()),
        (None, None) => bail!("expected --shape or --surface"),
    };
    let flag = if a.source.is_some() {
        "--source"
    } else {
        "--patch-centre"
    };
    crate::pipeline::acoustic::check_source_near(flag, reference_m, &nodes, &surface)?;
    if let Some(p) = &a.write_surface {
        if !cut {
            bail!("--write-surface: only --boundary cut has a surface");
        }
        acoustics::voxelize::write_binary_stl(p, &surface, 1e-3)
            .with_context(|| format!("--write-surface {}", p.display()))?;
    }
    let boundary = if cut {
        Boundary::CutCell {
            surface: &surface,
            params: CutParams {
                subdivisions: a.subdivisions,
                ..CutParams::default()
            },
        }
    } else {
        Boundary::Staircase
    };
    // 3. grid (memory estimated and refused before allocation), voxelisation, sweep
    let f_max = freqs.iter().cloned().fold(0.0, f64::max);
    let margin =
        acoustics::grid::DEFAULT_MARGIN_WAVELENGTHS * acoustics::grid::SPEED_OF_SOUND / f_max;
    let limit = (a.max_memory_gib * (1u64 << 30) as f64) as u64;
    let report = a.quiet.progress();
    let (dirs, grid_json) = a.grid.directions(10.0)?;
    let mut params = SolverParams {
        memory_limit_bytes: limit,
        ..Default::default()
    };
    params.krylov.method = a.krylov;
    // One bar over the frequencies; its message follows the Krylov iteration. Each
    // frequency has its own grid (λ_f / ppw), announced when it is built.
    let bar = std::cell::RefCell::new(report.bar("frequency", freqs.len()));
    let mut current = 0usize;
    let mut on_grid = |g: &GridReport| {
        let patch = g.patch.map_or(String::new(), |p| {
            format!("; patch of {} faces, flux {:.3e} m² × V", p.faces, p.flux)
        });
        bar.borrow_mut().line(format!(
            "{:.0} Hz: grid {:?} cells, h = {:.3e} m, estimated {:.2} GiB, voxelised in {:.1} s{patch}",
            g.frequency_hz,
            g.cells,
            g.h_m,
            g.memory_estimate_bytes as f64 / (1u64 << 30) as f64,
            g.voxelise_seconds
        ));
    };
    let mut progress = |fi: usize, it: usize, r: f64| {
        let mut bar = bar.borrow_mut();
        if fi != current {
            bar.finish_item(format!("{:.0} Hz solved", freqs[current]));
            current = fi;
        }
        if it.is_multiple_of(10) || it == 1 {
            bar.status(format!(
                "{:.0} Hz: iteration {it}, residual {r:.2e}",
                freqs[fi]
            ));
        }
    };
    let shape = HexShape {
        nodes: &nodes,
        elements: &elements,
        source_m: reference_m,
        excitation,
        boundary,
    };
    let grids = SweepGrids {
        ppw,
        max_spacing_m,
        margin_m: margin,
        memory_limit_bytes: limit,
    };
    let mut kept = Vec::new();
    let (bp, infos, grid_reports) = sweep_hex_mesh(
        shape,
        &freqs,
        grids,
        &dirs,
        &params,
        &mut on_grid,
        &mut progress,
        a.keep_farfield.then_some(&mut kept),
    )
    .with_context(|| {
        format!(
            "{}: acoustic grid or Helmholtz solve (no output written)",
            geometry.display()
        )
    })?;
    let mut bar = bar.into_inner();
    bar.finish_item(format!("{:.0} Hz solved", freqs[current]));
    drop(bar);
    for (f, i) in freqs.iter().zip(&infos) {
        report.line(format!(
            "{:.0} Hz: {} unknowns, {} iterations, residual {:.2e}, setup {:.1} s, solve {:.1} s, far field {:.1} s",
            f, i.unknowns, i.iterations, i.residual, i.setup_seconds, i.solve_seconds, i.farfield_seconds
        ));
    }
    // 4. write (atomically, by the writer)
    if a.keep_farfield {
        let meta = acoustics::sofa::SofaMetadata::for_excitation(&excitation);
        acoustics::solution::write_solution(&a.out, &bp, &kept, &meta.source_type)
            .with_context(|| format!("writing {}", a.out.display()))?;
    } else if is_sofa {
        let meta = acoustics::sofa::SofaMetadata::for_excitation(&excitation);
        acoustics::sofa::write_sofa(&a.out, &bp, &meta)
            .with_context(|| format!("writing {}", a.out.display()))?;
    } else {
        acoustics::sofa::write_hdf5(&a.out, &bp)
            .with_context(|| format!("writing {}", a.out.display()))?;
    }
    let gain_maps = match &a.exr_dir {
        Some(dir) => {
            let stem = a
                .out
                .file_stem()
                .map_or("beampattern".into(), |s| s.to_string_lossy().into_owned());
            acoustics::gain_map::write_gain_maps(dir, &stem, &bp)
                .with_context(|| format!("writing gain maps into {}", dir.display()))?
        }
        None => Vec::new(),
    };
    if a.json {
        let solves: Vec<serde_json::Value> = infos
            .iter()
            .zip(&grid_reports)
            .map(|(i, g)| {
                let mut s = serde_json::json!({"frequency_hz": g.frequency_hz, "grid_cells": g.cells,
                    "h_m": g.h_m, "grid_origin_m": g.origin_m,
                    "memory_estimate_bytes": g.memory_estimate_bytes, "unknowns": i.unknowns,
                    "iterations": i.iterations, "residual": i.residual,
                    "voxelise_seconds": g.voxelise_seconds, "setup_seconds": i.setup_seconds,
                    "solve_seconds": i.solve_seconds, "farfield_seconds": i.farfield_seconds});
                if cut {
                    s["cut_cells"] = g.cut_cells.into();
                    s["extra_unknowns"] = g.extra_unknowns.into();
                }
                if let Some(p) = g.patch {
                    s["patch_faces"] = p.faces.into();
                    s["patch_flux"] = p.flux.into();
                }
                s
            })
            .collect();
        let mut solves = solves;
        for (s, ff) in solves.iter_mut().zip(&kept) {
            s["farfield_points"] = ff.len().into();
        }
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({"out": a.out, "source": excitation_json(&excitation, reference_m),
                    "krylov": method_name(a.krylov), "boundary": boundary_name,
                    "resolution": resolution,
                    "subdivisions": cut.then_some(a.subdivisions),
                    "surface_triangles": surface.len(), "gain_maps": gain_maps, "grid": grid_json,
                    "keep_farfield": a.keep_farfield, "solves": solves})
            )?
        );
    } else {
        report.line(format!("wrote {}", a.out.display()));
        for p in &gain_maps {
            report.line(format!("wrote {}", p.display()));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::grid_rule;
    use crate::pipeline::acoustic::{VALIDATED_MAX_SPACING_M, VALIDATED_PPW};

    /// Neither flag: the validated rule; `--ppw` alone: no cap; `--max-grid-mm` alone:
    /// 18 nodes/λ with that cap; out-of-range values are refused naming the flag.
    #[test]
    fn grid_rule_reads_the_two_flags() {
        assert_eq!(
            grid_rule(None, None).unwrap(),
            (VALIDATED_PPW, Some(VALIDATED_MAX_SPACING_M))
        );
        assert_eq!(grid_rule(Some(21.0), None).unwrap(), (21.0, None));
        assert_eq!(
            grid_rule(None, Some(0.3)).unwrap(),
            (VALIDATED_PPW, Some(0.3e-3))
        );
        assert_eq!(
            grid_rule(Some(12.0), Some(1.0)).unwrap(),
            (12.0, Some(1e-3))
        );
        for bad in [-1.0, 0.0, 11.0, f64::NAN] {
            let msg = format!("{:#}", grid_rule(None, Some(bad)).unwrap_err());
            assert!(msg.contains("--max-grid-mm"), "{msg}");
        }
        assert!(format!("{:#}", grid_rule(Some(3.0), None).unwrap_err()).contains("--ppw"));
    }
}
