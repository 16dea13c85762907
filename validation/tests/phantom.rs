//! The phantom meets its specification (issue 2, "Must show").

// Index loops over instants and nodes read closer to the formulas here.
#![allow(clippy::needless_range_loop)]

use deform::volume::Volume;
use std::sync::OnceLock;
use validation::phantom::{self, Phantom, PhantomParams};

fn phantom_at(h_mm: f64) -> Phantom {
    phantom::generate(&PhantomParams {
        voxel_size_m: h_mm * 1e-3,
        ..Default::default()
    })
    .expect("phantom")
}

fn coarse() -> &'static Phantom {
    static P: OnceLock<Phantom> = OnceLock::new();
    P.get_or_init(|| phantom_at(0.25))
}

fn fine() -> &'static Phantom {
    static P: OnceLock<Phantom> = OnceLock::new();
    P.get_or_init(|| phantom_at(0.1))
}

/// Number of 26-connected components of solid voxels (flood fill, independent of the
/// generator).
fn solid_components(v: &Volume) -> usize {
    let [nx, ny, nz] = v.dims;
    let mut seen = vec![false; v.len()];
    let mut count = 0;
    let mut stack = Vec::new();
    for s in 0..v.len() {
        if seen[s] || v.labels[s] == 0 {
            continue;
        }
        count += 1;
        seen[s] = true;
        stack.push(s);
        while let Some(c) = stack.pop() {
            let [i, j, k] = v.ijk(c);
            for dk in -1i64..=1 {
                for dj in -1i64..=1 {
                    for di in -1i64..=1 {
                        let (a, b, cc) = (i as i64 + di, j as i64 + dj, k as i64 + dk);
                        if a < 0
                            || b < 0
                            || cc < 0
                            || a >= nx as i64
                            || b >= ny as i64
                            || cc >= nz as i64
                        {
                            continue;
                        }
                        let w = v.index(a as usize, b as usize, cc as usize);
                        if !seen[w] && v.labels[w] != 0 {
                            seen[w] = true;
                            stack.push(w);
                        }
                    }
                }
            }
        }
    }
    count
}

fn is_solid_at(v: &Volume, p: [f64; 3]) -> bool {
    let h = v.voxel_size_m;
    let mut c = [0usize; 3];
    for d in 0..3 {
        let f = ((p[d] - v.origin_m[d]) / h).floor();
        if f < 0.0 || f >= v.dims[d] as f64 {
            return false;
        }
        c[d] = f as usize;
    }
    v.label(c[0], c[1], c[2]) != 0
}

#[test]
fn tissue_is_one_26_connected_component() {
    assert_eq!(solid_components(&coarse().volume), 1);
    assert_eq!(solid_components(&fine().volume), 1);
}

#[test]
fn default_size_and_voxel_count_match_the_spec() {
    let p = fine();
    let c = p.volume.label_counts();
    let solid = c[1] + c[2];
    // "≈ a quarter-million tissue voxels" at 0.1 mm; ear length 21–26 mm.
    assert!((180_000..330_000).contains(&solid), "{solid} voxels");
    let mut zmax = f64::NEG_INFINITY;
    let mut zmin = f64::INFINITY;
    for idx in 0..p.volume.len() {
        if p.volume.labels[idx] != 0 {
            let z = p.volume.voxel_centre(p.volume.ijk(idx))[2];
            zmax = zmax.max(z);
            zmin = zmin.min(z);
        }
    }
    let length = zmax; // base of the ear at z = 0
    assert!(
        (21e-3..26e-3).contains(&(length + 0.05e-3)),
        "ear length {length}"
    );
    assert!(zmin < 0.0, "the base plate lies below z = 0");
}

/// Wall thickness measured on the voxels: along the wall normal through points of the
/// mid-surface (away from ridges, edges and the base), the length of the solid run,
/// sampled at h/20.
#[test]
fn wall_thickness_is_within_spec() {
    let p = fine();
    let s = &p.params.shape;
    let v = &p.volume;
    let h = v.voxel_size_m;
    let mut thickness = Vec::new();
    let slope = s.cone_slope;
    let nrm = (1.0 + slope * slope).sqrt();
    for iz in 0..40 {
        let z = 3e-3 + iz as f64 * 0.4e-3;
        if s.ridge(z) > 1e-3 * s.ridge_amplitude_m {
            continue;
        }
        for ip in 0..36 {
            let phi = ip as f64 * 10f64.to_radians();
            if z > s.edge_height(phi) - 1e-3 {
                continue;
            }
            let r = s.mid_radius(z);
            let c = [r * phi.cos(), r * phi.sin(), z];
            let n = [phi.cos() / nrm, phi.sin() / nrm, -slope / nrm];
            let step = h / 20.0;
            let inside =
                |t: f64| is_solid_at(v, [c[0] + t * n[0], c[1] + t * n[1], c[2] + t * n[2]]);
            if !inside(0.0) {
                continue;
            }
            let mut a = 0.0;
            while inside(a - step) && a > -2e-3 {
                a -= step;
            }
            let mut b = 0.0;
            while inside(b + step) && b < 2e-3 {
                b += step;
            }
            thickness.push(b - a + step);
        }
    }
    thickness.sort_by(f64::total_cmp);
    let n = thickness.len();
    assert!(n > 300, "only {n} samples");
    let median = thickness[n / 2];
    let (p05, p95) = (thickness[n / 20], thickness[n - 1 - n / 20]);
    eprintln!(
        "wall thickness at 0.1 mm voxels: median {:.3} mm, 5–95 % {:.3}–{:.3} mm, {n} samples",
        median * 1e3,
        p05 * 1e3,
        p95 * 1e3
    );
    assert!((0.4e-3..=0.6e-3).contains(&median), "median {median}");
    // Staircase sampling changes a run by at most one voxel either way.
    assert!(p05 >= 0.4e-3 - h && p95 <= 0.6e-3 + h, "{p05} {p95}");
}

/// Number of 8-connected components of solid pixels in slice k.
fn slice_components(v: &Volume, k: usize) -> usize {
    let [nx, ny, _] = v.dims;
    let mut seen = vec![false; nx * ny];
    let mut count = 0;
    for s in 0..nx * ny {
        if seen[s] || v.label(s % nx, s / nx, k) == 0 {
            continue;
        }
        count += 1;
        let mut stack = vec![s];
        seen[s] = true;
        while let Some(c) = stack.pop() {
            let (i, j) = ((c % nx) as i64, (c / nx) as i64);
            for dj in -1..=1 {
                for di in -1..=1 {
                    let (a, b) = (i + di, j + dj);
                    if a < 0 || b < 0 || a >= nx as i64 || b >= ny as i64 {
                        continue;
                    }
                    let w = a as usize + nx * b as usize;
                    if !seen[w] && v.label(a as usize, b as usize, k) != 0 {
                        seen[w] = true;
                        stack.push(w);
                    }
                }
            }
        }
    }
    count
}

#[test]
fn plane_sweep_from_the_tip_meets_two_pieces_at_the_antitragus_height() {
    for p in [coarse(), fine()] {
        let v = &p.volume;
        let h = v.voxel_size_m;
        let top = (0..v.dims[2])
            .rev()
            .find(|&k| slice_components(v, k) > 0)
            .unwrap();
        let first_two = (0..=top)
            .rev()
            .find(|&k| slice_components(v, k) >= 2)
            .expect("two pieces somewhere");
        let z = v.voxel_centre([0, 0, first_two])[2];
        let expected = p.params.shape.antitragus_top_m;
        eprintln!(
            "h = {:.2} mm: first two-piece slice at z = {:.3} mm (antitragus top {:.3} mm)",
            h * 1e3,
            z * 1e3,
            expected * 1e3
        );
        assert!(
            z <= expected && z > expected - 2.0 * h,
            "z = {z}, expected just below {expected}"
        );
        // Above it, every slice is one piece (the sweep really meets two pieces first there).
        for k in first_two + 1..=top {
            assert_eq!(slice_components(v, k), 1, "slice {k}");
        }
    }
}

#[test]
fn landmarks_are_found_again_within_one_voxel() {
    let p04 = phantom_at(0.4);
    for p in [coarse(), &p04, fine()] {
        let h = p.volume.voxel_size_m;
        assert!(
            p.ct_landmarks.len() >= 55,
            "{} landmarks",
            p.ct_landmarks.len()
        );
        let mut worst: f64 = 0.0;
        for dot in &p.dots {
            let lm = &p.ct_landmarks[dot.ct_id];
            let d = (0..3)
                .map(|k| (lm.centroid_m[k] - dot.position_m[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            worst = worst.max(d);
            assert!(
                d <= h,
                "dot at {:?}: CT landmark {} is {:.3} voxels away",
                dot.position_m,
                lm.id,
                d / h
            );
            assert!((0.3e-3..=1.0e-3).contains(&dot.diameter_m));
        }
        eprintln!(
            "h = {:.2} mm: worst landmark position error {:.2} voxels",
            h * 1e3,
            worst / h
        );
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn ground_truth_cycle_is_smooth_nearly_isometric_and_large() {
    let p = coarse();
    let m = &p.mesh;
    let nodes = &p.truth.nodes_m;
    let t_count = nodes.len();
    assert_eq!(t_count, 9);
    // Upright at both ends; symmetric in time.
    for i in 0..m.node_count() {
        assert!(dist(nodes[0][i], m.nodes[i]) < 1e-15);
        assert!(dist(nodes[8][i], m.nodes[i]) < 1e-15);
        assert!(dist(nodes[3][i], nodes[5][i]) < 1e-12);
    }
    // Edge lengths recomputed here from the stored positions: < 5 % change.
    let edges = [
        (0, 1),
        (1, 2),
        (2, 3),
        (3, 0),
        (4, 5),
        (5, 6),
        (6, 7),
        (7, 4),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
    ];
    let mut worst: f64 = 0.0;
    for t in 0..t_count {
        for e in &m.elements {
            for &(a, b) in &edges {
                let l0 = dist(m.nodes[e[a]], m.nodes[e[b]]);
                let l1 = dist(nodes[t][e[a]], nodes[t][e[b]]);
                worst = worst.max((l1 / l0 - 1.0).abs());
            }
        }
    }
    eprintln!(
        "largest edge-length change over the cycle: {:.2} %",
        worst * 100.0
    );
    assert!(worst < 0.05, "{worst}");
    // The tip moves by more than a wavelength at 80 kHz (4.3 mm): ≥ 5 mm.
    let max_disp = (0..m.node_count())
        .map(|i| dist(nodes[4][i], m.nodes[i]))
        .fold(0.0, f64::max);
    assert!(max_disp >= 5e-3, "{max_disp}");
    // Smooth in time: no step between instants exceeds half the total motion, and
    // the discrete acceleration stays below the speed (no kinks).
    let mut max_step: f64 = 0.0;
    let mut max_accel: f64 = 0.0;
    for i in 0..m.node_count() {
        for t in 1..t_count {
            max_step = max_step.max(dist(nodes[t][i], nodes[t - 1][i]));
        }
        for t in 1..t_count - 1 {
            let a = (0..3)
                .map(|k| (nodes[t + 1][i][k] - 2.0 * nodes[t][i][k] + nodes[t - 1][i][k]).powi(2))
                .sum::<f64>()
                .sqrt();
            max_accel = max_accel.max(a);
        }
    }
    assert!(max_step < 0.5 * max_disp, "{max_step} vs {max_disp}");
    assert!(max_accel < max_step, "{max_accel} vs {max_step}");
}

#[test]
fn observations_reproject_the_truth_with_the_stated_noise() {
    // Noise-free: each observation is exactly the projection of the true landmark
    // through the head motion and the rig.
    let params = PhantomParams {
        voxel_size_m: 0.3e-3,
        noise_px: 0.0,
        ..Default::default()
    };
    let clean = phantom::generate(&params).unwrap();
    let noisy = phantom::generate(&PhantomParams {
        noise_px: 1.0,
        ..params.clone()
    })
    .unwrap();
    let target = [0.0, 0.0, 0.5 * params.shape.length_m];
    let ct_of_observed: std::collections::HashMap<usize, usize> = clean
        .observed_id
        .iter()
        .enumerate()
        .map(|(ct, &o)| (o, ct))
        .collect();
    let project = |ph: &Phantom, o: &phantom::Observation| {
        let ct = ct_of_observed[&o.observed_id];
        let p = ph.truth.landmarks_m[o.frame][ct];
        let r = &ph.truth.head_rotation[o.frame];
        let t = ph.truth.head_translation_m[o.frame];
        let q: [f64; 3] = [0, 1, 2]
            .map(|i| (0..3).map(|j| r[i][j] * (p[j] - target[j])).sum::<f64>() + target[i] + t[i]);
        ph.rig.project(q).unwrap()
    };
    for o in &clean.observations {
        let (l, r) = project(&clean, o);
        for k in 0..2 {
            assert!((l[k] - o.left_px[k]).abs() < 1e-9 && (r[k] - o.right_px[k]).abs() < 1e-9);
        }
    }
    // Same seed: same visibility; the noise has σ ≈ 1 px.
    assert_eq!(clean.observations.len(), noisy.observations.len());
    let mut sq = 0.0;
    for o in &noisy.observations {
        let (l, r) = project(&noisy, o);
        sq += (l[0] - o.left_px[0]).powi(2)
            + (l[1] - o.left_px[1]).powi(2)
            + (r[0] - o.right_px[0]).powi(2)
            + (r[1] - o.right_px[1]).powi(2);
    }
    let sigma = (sq / (4 * noisy.observations.len()) as f64).sqrt();
    assert!(
        (sigma - 1.0).abs() < 0.1,
        "σ = {sigma} px from {} observations",
        noisy.observations.len()
    );
    // Every frame sees enough landmarks for a fit, and some are hidden.
    for f in 0..params.instants {
        let n = clean.observations.iter().filter(|o| o.frame == f).count();
        assert!(
            n >= 20 && n < clean.ct_landmarks.len(),
            "frame {f}: {n} observations"
        );
    }
}

#[test]
fn generation_is_deterministic_in_the_seed() {
    let a = phantom_at(0.4);
    let b = phantom_at(0.4);
    assert_eq!(a.volume, b.volume);
    assert_eq!(a.observations, b.observations);
    let c = phantom::generate(&PhantomParams {
        voxel_size_m: 0.4e-3,
        seed: 2,
        ..Default::default()
    })
    .unwrap();
    assert_ne!(a.observations, c.observations);
}

#[test]
fn files_round_trip() {
    let p = phantom_at(0.4);
    let dir_tmp = tempfile::Builder::new()
        .prefix("pinna-phantom-files-")
        .tempdir()
        .unwrap();
    let dir = dir_tmp.path().join("phantom-files");
    let files = phantom::output::write(&p, &dir).unwrap();
    let v = deform::volume_io::hdf5_volume::read(&files.ct, None).unwrap();
    assert_eq!(v, p.volume);
    let nodes = phantom::output::read_truth_nodes(&files.truth, 4).unwrap();
    assert_eq!(nodes, p.truth.nodes_m[4]);
    let cal = deform::stereo::Calibration::read(&files.calibration).unwrap();
    assert_eq!(cal, p.rig.calibration);
    let obs = std::fs::read_to_string(&files.observations).unwrap();
    assert_eq!(obs.lines().next(), Some("frame,id,xl,yl,xr,yr"));
    assert_eq!(obs.lines().count(), p.observations.len() + 1);
    // No staging folder left behind.
    assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .starts_with(".staging")));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 15: dots that would merge are moved, so every seed gives one landmark
/// component per dot. The painting routine alone (no mesh, no cycle) over 50 seeds at
/// each voxel size; the components are counted by `deform::landmarks` (independent of
/// the painter's own check).
#[test]
fn every_seed_paints_one_landmark_component_per_dot() {
    use rand::SeedableRng;
    for h_mm in [0.25, 0.3, 0.4] {
        let params = PhantomParams {
            voxel_size_m: h_mm * 1e-3,
            ..Default::default()
        };
        let base = phantom::voxelise_shape(&params.shape, params.voxel_size_m).unwrap();
        let mut moved_total = 0;
        for seed in 1..=50u64 {
            let p = PhantomParams {
                seed,
                ..params.clone()
            };
            let mut volume = base.clone();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let (dots, moved) = phantom::paint_dots(&p, &mut volume, &mut rng).unwrap();
            moved_total += moved;
            assert_eq!(dots.len(), p.landmark_count);
            let found = deform::landmarks::extract_landmarks(&volume).unwrap();
            assert_eq!(
                found.len(),
                dots.len(),
                "h = {h_mm} mm, seed {seed}: {} components for {} dots",
                found.len(),
                dots.len()
            );
            let painted: usize = dots.iter().map(|d| d.voxels).sum();
            let counted: usize = found.iter().map(|l| l.voxel_count).sum();
            assert_eq!(painted, counted, "h = {h_mm} mm, seed {seed}");
        }
        eprintln!("h = {h_mm} mm: {moved_total} dots moved over 50 seeds");
    }
}

/// Issue 15: the seeds that failed at 0.25 mm ("60 dots painted but 59 landmark
/// components found") build, with a CT landmark for every dot.
#[test]
fn seeds_that_merged_dots_build() {
    for seed in [5, 9, 10] {
        let p = phantom::generate(&PhantomParams {
            voxel_size_m: 0.25e-3,
            seed,
            ..Default::default()
        })
        .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert_eq!(p.ct_landmarks.len(), p.params.landmark_count);
        assert!(p.dots.iter().all(|d| d.ct_id < p.ct_landmarks.len()));
    }
}

/// Issue 15: the plane sweep of thesis A.3.3 on the voxel faces of the mesh finds the
/// antitragus on the coarse phantoms, where the marching-cubes surface of the 0.5 mm
/// wall falls into fragments. Upright in the CT frame, the first plane that meets two
/// pieces lies just below the antitragus top; after the PCA alignment the sweep still
/// finds two pieces (what `pinna fit --antitragus-top-mm auto` uses).
#[test]
fn plane_sweep_on_voxel_faces_finds_the_antitragus_at_coarse_voxels() {
    use deform::surface::{
        align_principal, boundary_triangles, plane_sweep, AlignParams, SweepParams, TriSurface,
    };
    for h_mm in [0.25, 0.3, 0.4] {
        let p = phantom::generate(&PhantomParams {
            voxel_size_m: h_mm * 1e-3,
            instants: 2,
            ..Default::default()
        })
        .unwrap();
        let faces = boundary_triangles(&p.mesh, |_| true).surface;
        let h = h_mm * 1e-3;
        let top = p.params.shape.antitragus_top_m;
        let ct = plane_sweep(&faces, &SweepParams::default()).unwrap();
        eprintln!(
            "h = {h_mm} mm: CT-frame sweep on voxel faces: two pieces at z = {:.3} mm (antitragus top {:.3} mm)",
            ct.z_two_pieces_m * 1e3,
            top * 1e3
        );
        assert!(
            ct.z_two_pieces_m < top + h && ct.z_two_pieces_m > top - 3.0 * h,
            "h = {h_mm} mm: {ct:?}"
        );
        let al = align_principal(&faces.vertices, &AlignParams::default()).unwrap();
        let aligned = TriSurface {
            vertices: faces.vertices.iter().map(|q| al.apply(*q)).collect(),
            triangles: faces.triangles.clone(),
        };
        let sw = plane_sweep(&aligned, &SweepParams::default())
            .unwrap_or_else(|e| panic!("h = {h_mm} mm, aligned: {e}"));
        eprintln!(
            "  aligned: cut {:.2} mm below the top",
            (sw.z_top_m - sw.z_cut_m) * 1e3
        );
    }
}
