//! The reproduction study of the published 3D-printed agglomerate work: compression runs of
//! both agglomerates, loading-rate sensitivity, bond-strain ranges, bond-stress totals,
//! doublet calibration and a breakage run, as data series (plots in [`crate::plot`]).
//!
//! Owns: run protocols and the statistics taken from them. Uses the library's [`World`]
//! directly (the per-bond data it needs are not FMU outputs).

use std::ops::ControlFlow;
use std::path::Path;

use agglomerate_fmu::calibration::{self, DoubletSupport};
use agglomerate_fmu::model::{ModelError, Observables, Params, PlatenPath, World};
use agglomerate_fmu::structure::StructureKind;

/// Five-number summary of a set of values.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Range {
    /// Smallest value.
    pub min: f64,
    /// First quartile.
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// Third quartile.
    pub q3: f64,
    /// Largest value.
    pub max: f64,
}

impl Range {
    /// Summary of `values` (linear interpolation between order statistics); `None` if empty.
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let x = p * (v.len() - 1) as f64;
            let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
            v[lo] + (v[hi] - v[lo]) * (x - lo as f64)
        };
        Some(Self {
            min: v[0],
            q1: q(0.25),
            median: q(0.5),
            q3: q(0.75),
            max: v[v.len() - 1],
        })
    }
}

/// A compression run: observables at every sample and bond-strain ranges at checkpoints.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CompressionRun {
    /// Structure name.
    pub structure: String,
    /// Platen speed (m/s).
    pub speed_m_s: f64,
    /// Observables at each sample.
    pub samples: Vec<Observables>,
    /// (displacement in m, range of bond strain over the intact bonds) at the checkpoints.
    pub strain_ranges: Vec<(f64, Range)>,
    /// Number of bonds at the start.
    pub bonds: usize,
    /// Number of particles.
    pub particles: usize,
    /// Displacement (m) at which the force first fell below the fraction of its peak of a
    /// [`Stop::ForceDrop`] run (with bonds broken); `None` if it never did.
    pub force_drop_m: Option<f64>,
}

/// When a compression run stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// At this displacement (m).
    Displacement(f64),
    /// A further `after_m` of displacement once the force has dropped below `fraction` of
    /// its peak, or at `max_displacement_m`, whichever comes first.
    ForceDrop {
        /// Fraction of the peak force (1).
        fraction: f64,
        /// Displacement run on after the drop, to show the post-failure response (m).
        after_m: f64,
        /// Largest displacement (m).
        max_displacement_m: f64,
    },
}

/// Compresses `kind` at `speed_m_s`, sampling every `sample_m` of displacement, recording
/// the bond-strain range at each displacement of `checkpoints_m`.
pub fn compress(
    params: &Params,
    kind: &StructureKind,
    speed_m_s: f64,
    sample_m: f64,
    stop: Stop,
    checkpoints_m: &[f64],
) -> Result<CompressionRun, ModelError> {
    let structure = kind.build(params)?;
    let mut world = World::new(params, &structure)?;
    let u_max = match stop {
        Stop::Displacement(u) => u,
        Stop::ForceDrop {
            max_displacement_m, ..
        } => max_displacement_m,
    };
    let mut run = CompressionRun {
        structure: structure.name.clone(),
        speed_m_s,
        bonds: world.bonds().len(),
        particles: world.particles().len(),
        ..CompressionRun::default()
    };
    let mut peak: f64 = 0.0;
    let mut next_checkpoint = 0;
    ramp(&mut world, u_max, sample_m, speed_m_s, |world, u| {
        let o = world.observables();
        run.samples.push(o);
        while next_checkpoint < checkpoints_m.len() && u >= checkpoints_m[next_checkpoint] - 1e-12 {
            let strains: Vec<f64> = world
                .bond_reports()
                .iter()
                .filter(|b| b.intact)
                .map(|b| b.strain)
                .collect();
            if let Some(r) = Range::of(&strains) {
                run.strain_ranges.push((u, r));
            }
            next_checkpoint += 1;
        }
        peak = peak.max(o.reaction_force_n);
        if let Stop::ForceDrop {
            fraction, after_m, ..
        } = stop
        {
            if run.force_drop_m.is_none()
                && o.broken_bonds > 0
                && o.reaction_force_n < fraction * peak
            {
                run.force_drop_m = Some(u);
            }
            if run.force_drop_m.is_some_and(|d| u >= d + after_m - 1e-12) {
                return ControlFlow::Break(());
            }
        }
        ControlFlow::Continue(())
    })?;
    Ok(run)
}

/// Drives the top platen from 0 to `u_max_m` at `speed_m_s` in equal samples of about
/// `sample_m` (m), calling `each(world, u)` after every sample until it breaks.
fn ramp(
    world: &mut World,
    u_max_m: f64,
    sample_m: f64,
    speed_m_s: f64,
    mut each: impl FnMut(&World, f64) -> ControlFlow<()>,
) -> Result<(), ModelError> {
    let n = (u_max_m / sample_m).round() as usize;
    for k in 1..=n {
        let u = u_max_m * k as f64 / n as f64;
        world.advance(
            sample_m / speed_m_s,
            &PlatenPath::LinearTo { displacement_m: u },
        )?;
        if each(world, u).is_break() {
            break;
        }
    }
    Ok(())
}

/// One doublet of the calibration study.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationCase {
    /// Surface gap l (m).
    pub gap_m: f64,
    /// Input (published calibrated) modulus (Pa).
    pub input_modulus_pa: f64,
    /// Curve with the outer ends held by the platens.
    pub held: calibration::Curve,
    /// Modulus recovered from the held curve (Pa).
    pub held_modulus_pa: f64,
    /// Curve of the same doublet resting on the platens through Hertz contacts.
    pub resting: calibration::Curve,
    /// Modulus a calibration ignoring the contact compliance would infer (Pa).
    pub resting_modulus_pa: f64,
}

/// The published calibration: gaps 0.25, 0.5, 1 mm with 136, 91, 54 MPa (2.6 mm bonds,
/// perpendicular printing direction, SPEC.md section 5).
pub const PUBLISHED_CALIBRATION: [(f64, f64); 3] =
    [(0.25e-3, 136e6), (0.5e-3, 91e6), (1.0e-3, 54e6)];

/// Simulates the calibration doublets, held and resting, to `max_displacement_m`.
pub fn calibration_study(
    params: &Params,
    max_displacement_m: f64,
) -> Result<Vec<CalibrationCase>, ModelError> {
    PUBLISHED_CALIBRATION
        .iter()
        .map(|&(gap_m, modulus)| {
            let p = Params {
                bond_youngs_modulus_pa: modulus,
                ..params.clone()
            };
            let curve = |support| {
                calibration::simulate_doublet(&p, gap_m, support, max_displacement_m, 2e-3, 20)
            };
            let held = curve(DoubletSupport::HeldByPlatens)?;
            let resting = curve(DoubletSupport::Resting)?;
            let recovered = |c: &calibration::Curve| {
                calibration::stiffness_from_curve(c).map_or(f64::NAN, |k| {
                    calibration::bond_modulus_from_stiffness(
                        k,
                        calibration::doublet_bond_length_m(p.particle_radius_m, gap_m),
                        p.bond_radius_multiplier * p.particle_radius_m,
                    )
                })
            };
            Ok(CalibrationCase {
                gap_m,
                input_modulus_pa: modulus,
                held_modulus_pa: recovered(&held),
                resting_modulus_pa: recovered(&resting),
                held,
                resting,
            })
        })
        .collect()
}

/// Displacement (m) up to which the force stays within `tolerance` (relative) of the secant
/// line through the origin and the sample at `reference_m`, scanning upward from
/// `reference_m` (below it the Hertz platen contacts settle): the range of linear response.
pub fn linear_range_m(run: &CompressionRun, reference_m: f64, tolerance: f64) -> f64 {
    let Some(reference) = run
        .samples
        .iter()
        .find(|o| o.applied_displacement_m >= reference_m - 1e-12)
    else {
        return 0.0;
    };
    let k = reference.reaction_force_n / reference.applied_displacement_m;
    let mut last = 0.0;
    for o in run
        .samples
        .iter()
        .filter(|o| o.applied_displacement_m >= reference_m - 1e-12)
    {
        let linear = k * o.applied_displacement_m;
        if (o.reaction_force_n - linear).abs() > tolerance * linear.abs() {
            break;
        }
        last = o.applied_displacement_m;
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_of_values() {
        let r = Range::of(&[5.0, 1.0, 3.0, 2.0, 4.0]).unwrap();
        assert_eq!(
            (r.min, r.q1, r.median, r.q3, r.max),
            (1.0, 2.0, 3.0, 4.0, 5.0)
        );
        assert!(Range::of(&[]).is_none());
    }
}

/// Which part of the study to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// Force-displacement of both agglomerates, bond-strain ranges, bond-stress totals.
    Compression,
    /// Loading-rate sensitivity of the cubic agglomerate (0.2, 2, 20 mm/s).
    Rate,
    /// Doublet calibration round trip, held and resting.
    Calibration,
    /// Cubic agglomerate compressed to failure.
    Breakage,
    /// The spherical agglomerate over many seeds ([`ENSEMBLE_SEEDS`]).
    Ensemble,
    /// Friction, restitution and time-step sensitivity (cube, and spheres of seeds 1-3).
    Sensitivity,
}

/// Seeds of the sphere ensemble of `harness study ensemble` (50 agglomerates).
pub const ENSEMBLE_SEEDS: std::ops::RangeInclusive<u64> = 1..=50;
/// Platen travel of the ensemble runs (m): beyond the 1 mm of the published comparison, to
/// see first failures.
pub const ENSEMBLE_TRAVEL_M: f64 = 1.5e-3;
/// Platen speed of the ensemble runs (m/s): ten times the reference 2 mm/s, to keep 50 runs
/// affordable on a shared 2-core machine; docs/study.md gives the difference to 2 mm/s for
/// seeds 1 and 2 (the cube's force changes by 0.3-0.5 % at this speed, see the rate part).
pub const ENSEMBLE_SPEED_M_S: f64 = 20e-3;

impl Part {
    /// Every part, in the order `all` runs them.
    pub const ALL: [Part; 6] = [
        Part::Compression,
        Part::Rate,
        Part::Calibration,
        Part::Breakage,
        Part::Ensemble,
        Part::Sensitivity,
    ];

    /// Parses a part name (`compression`, `rate`, `calibration`, `breakage`).
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "compression" => Some(Self::Compression),
            "rate" => Some(Self::Rate),
            "calibration" => Some(Self::Calibration),
            "breakage" => Some(Self::Breakage),
            "ensemble" => Some(Self::Ensemble),
            "sensitivity" => Some(Self::Sensitivity),
            _ => None,
        }
    }
}

/// A study failure: the simulation or a figure.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The simulation refused its input or became unstable.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// A structure was given to a part that runs fixed structures (calibration doublets,
    /// the sphere ensemble, the sensitivity set).
    #[error("the {0:?} part does not take --structure: it runs its own structures (only compression, rate and breakage do)")]
    StructureNotTaken(Part),
    /// A file could not be written.
    #[error("cannot write {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's message.
        message: String,
    },
}

fn mm(u_m: f64) -> f64 {
    u_m * 1e3
}

fn series<'a>(
    name: &'a str,
    run: &CompressionRun,
    y: fn(&Observables) -> f64,
) -> crate::plot::Series<'a> {
    (
        name,
        run.samples
            .iter()
            .map(|o| (mm(o.applied_displacement_m), y(o)))
            .collect(),
    )
}

fn force_at(run: &CompressionRun, u_m: f64) -> f64 {
    run.samples
        .iter()
        .find(|o| o.applied_displacement_m >= u_m - 1e-12)
        .map_or(f64::NAN, |o| o.reaction_force_n)
}

/// Runs one part of the study, writes its figures (SVG) into `out_dir`, and returns a
/// Markdown summary of the numbers. `progress` receives a line per finished run.
pub fn run_part(
    part: Part,
    params: &Params,
    out_dir: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<String, StudyError> {
    run_part_on(part, params, None, out_dir, progress)
}

/// Whether `part` can run a user's structure instead of its built-in ones (compression,
/// rate, breakage).
pub fn takes_structure(part: Part) -> bool {
    matches!(part, Part::Compression | Part::Rate | Part::Breakage)
}

/// A structure's name for legends and titles: a file's stem (`my_agglomerate` for
/// `/some/dir/my_agglomerate.csv`), a built-in name with spaces (`cubic tetrahedral`).
fn label(structure: &str) -> String {
    let path = Path::new(structure);
    let name = if path.extension().is_some() || structure.contains('/') {
        path.file_stem()
            .map_or(structure.into(), |s| s.to_string_lossy())
    } else {
        structure.into()
    };
    name.replace('_', " ")
}

/// Secant stiffness F/u (N/m) of each sample with u > 0, against u in mm.
fn secant_series<'a>(name: &'a str, run: &CompressionRun) -> crate::plot::Series<'a> {
    (
        name,
        run.samples
            .iter()
            .filter(|o| o.applied_displacement_m > 0.0)
            .map(|o| {
                (
                    mm(o.applied_displacement_m),
                    o.reaction_force_n / o.applied_displacement_m,
                )
            })
            .collect(),
    )
}

/// [`run_part`] with an optional user structure: compression, rate and breakage run it
/// instead of their built-in structures; the other parts refuse it
/// ([`StudyError::StructureNotTaken`]).
pub fn run_part_on(
    part: Part,
    params: &Params,
    structure: Option<&StructureKind>,
    out_dir: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<String, StudyError> {
    use std::fmt::Write as _;
    if structure.is_some() && !takes_structure(part) {
        return Err(StudyError::StructureNotTaken(part));
    }
    create_dir(out_dir)?;
    let mut md = String::new();
    let checkpoints = [0.2e-3, 0.4e-3, 0.6e-3, 0.8e-3, 1.0e-3];
    match part {
        Part::Ensemble => {
            let seeds: Vec<u64> = ENSEMBLE_SEEDS.collect();
            md = run_ensemble(params, &seeds, out_dir, progress)?;
        }
        Part::Sensitivity => {
            md = run_sensitivity(params, out_dir, progress)?;
        }
        Part::Compression => {
            let kinds: Vec<StructureKind> = match structure {
                Some(kind) => vec![kind.clone()],
                None => vec![
                    StructureKind::CubicTetrahedral,
                    StructureKind::SphericalRandom,
                ],
            };
            let mut runs = Vec::new();
            for kind in &kinds {
                let run = compress(
                    params,
                    kind,
                    2e-3,
                    0.01e-3,
                    Stop::Displacement(1e-3),
                    &checkpoints,
                )?;
                progress(&format!("compression: {} done", run.structure));
                runs.push(run);
            }
            let names: Vec<String> = runs.iter().map(|r| label(&r.structure)).collect();
            let forces: Vec<_> = runs
                .iter()
                .zip(&names)
                .map(|(r, n)| series(n, r, |o| o.reaction_force_n))
                .collect();
            let secants: Vec<_> = runs
                .iter()
                .zip(&names)
                .map(|(r, n)| secant_series(n, r))
                .collect();
            crate::plot::stacked_chart(
                &out_dir.join("force_displacement.svg"),
                "Force-displacement at 2 mm/s",
                "platen displacement (mm)",
                ("reaction force (N)", &forces),
                ("secant stiffness F/u (N/m)", &secants),
            )?;
            let ranges: Vec<(&str, Vec<(f64, Range)>)> = runs
                .iter()
                .zip(&names)
                .map(|(run, n)| {
                    (
                        n.as_str(),
                        run.strain_ranges
                            .iter()
                            .map(|(u, r)| (mm(*u), *r))
                            .collect::<Vec<_>>(),
                    )
                })
                .collect();
            crate::plot::range_panels(
                &out_dir.join("bond_strain_range.svg"),
                "Bond strain over all bonds (min, quartiles, max), one panel per structure",
                "platen displacement (mm)",
                "bond strain |L - L_now| / L (1)",
                &ranges,
            )?;
            let mpa = |run: &CompressionRun, f: fn(&Observables) -> f64| -> Vec<(f64, f64)> {
                run.samples
                    .iter()
                    .map(|o| (mm(o.applied_displacement_m), f(o) / 1e6))
                    .collect()
            };
            let labels: Vec<[String; 3]> = names
                .iter()
                .map(|n| ["compressive", "tensile", "shear"].map(|c| format!("{n}: {c}")))
                .collect();
            let mut totals = Vec::new();
            for (run, l) in runs.iter().zip(&labels) {
                totals.push((
                    l[0].as_str(),
                    mpa(run, |o| o.total_compressive_bond_stress_pa),
                ));
                totals.push((l[1].as_str(), mpa(run, |o| o.total_tensile_bond_stress_pa)));
                totals.push((l[2].as_str(), mpa(run, |o| o.total_shear_bond_stress_pa)));
            }
            crate::plot::line_chart(
                &out_dir.join("bond_stress_totals.svg"),
                "Total bond stress components (sum over intact bonds)",
                "platen displacement (mm)",
                "total stress (MPa)",
                &totals,
            )?;
            let _ = writeln!(md, "| structure | particles | bonds | F(0.5 mm) (N) | F(1 mm) (N) | secant F/u within 5 % of F/u at 0.1 mm up to (mm) | max bond strain at 1 mm | median bond strain at 1 mm | peak bond stress at 1 mm (MPa) | max gap strain at 1 mm | first gap strain above 0.2 at (mm) | max quadratic-mean stress at 1 mm (MPa) |");
            let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|");
            for run in &runs {
                let last = run.samples.last().copied().unwrap_or_default();
                let median = run.strain_ranges.last().map_or(f64::NAN, |(_, r)| r.median);
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.4} | {:.4} | {:.2} | {:.4} | {} | {:.2} |",
                    run.structure,
                    run.particles,
                    run.bonds,
                    force_at(run, 0.5e-3),
                    last.reaction_force_n,
                    mm(linear_range_m(run, 0.1e-3, 0.05)),
                    last.max_bond_strain,
                    median,
                    last.peak_bond_stress_pa / 1e6,
                    last.max_bond_gap_strain,
                    run.samples
                        .iter()
                        .find(|o| o.max_bond_gap_strain > 0.2)
                        .map_or("never".to_string(), |o| format!(
                            "{:.2}",
                            mm(o.applied_displacement_m)
                        )),
                    last.max_quadratic_mean_bond_stress_pa / 1e6
                );
            }
        }
        Part::Rate => {
            let kind = structure
                .cloned()
                .unwrap_or(StructureKind::CubicTetrahedral);
            let mut runs = Vec::new();
            for speed in [0.2e-3, 2e-3, 20e-3] {
                runs.push(compress(
                    params,
                    &kind,
                    speed,
                    0.01e-3,
                    Stop::Displacement(1e-3),
                    &[],
                )?);
                progress(&format!("rate: {} mm/s done", speed * 1e3));
            }
            let names = ["0.2 mm/s", "2 mm/s", "20 mm/s"];
            let s: Vec<_> = runs
                .iter()
                .zip(names)
                .map(|(r, n)| series(n, r, |o| o.reaction_force_n))
                .collect();
            // F(u) at each rate minus F(u) at 2 mm/s, sample by sample (all runs sample the
            // same displacements: every 0.01 mm to 1 mm).
            let diff: Vec<_> = runs
                .iter()
                .zip(names)
                .map(|(r, n)| {
                    (
                        n,
                        r.samples
                            .iter()
                            .zip(&runs[1].samples)
                            .map(|(o, o_ref)| {
                                (
                                    mm(o.applied_displacement_m),
                                    o.reaction_force_n - o_ref.reaction_force_n,
                                )
                            })
                            .collect(),
                    )
                })
                .collect();
            crate::plot::stacked_chart(
                &out_dir.join("rate_sensitivity.svg"),
                &format!("{}: loading-rate sensitivity", label(&runs[1].structure)),
                "platen displacement (mm)",
                ("reaction force (N)", &s),
                ("F(u) - F(u) at 2 mm/s (N)", &diff),
            )?;
            let _ = writeln!(
                md,
                "| platen speed | F(0.5 mm) (N) | F(1 mm) (N) | difference to 2 mm/s at 0.5 mm |"
            );
            let _ = writeln!(md, "|---|---|---|---|");
            let reference = force_at(&runs[1], 0.5e-3);
            for (r, n) in runs.iter().zip(names) {
                let f = force_at(r, 0.5e-3);
                let _ = writeln!(
                    md,
                    "| {n} | {f:.3} | {:.3} | {:+.2} % |",
                    force_at(r, 1e-3),
                    (f - reference) / reference * 100.0
                );
            }
        }
        Part::Calibration => {
            let cases = calibration_study(params, 0.1e-3)?;
            progress("calibration: doublets done");
            let mut s: Vec<crate::plot::StyledSeries> = Vec::new();
            let names: Vec<String> = cases
                .iter()
                .flat_map(|c| {
                    [
                        format!("l = {} mm, ends held", mm(c.gap_m)),
                        format!("l = {} mm, resting (Hertz)", mm(c.gap_m)),
                    ]
                })
                .collect();
            for (k, c) in cases.iter().enumerate() {
                let pts = |cv: &agglomerate_fmu::calibration::Curve| {
                    cv.displacement_m
                        .iter()
                        .zip(&cv.force_n)
                        .map(|(u, f)| (mm(*u), *f))
                        .collect::<Vec<_>>()
                };
                // One colour per gap; solid: ends held, dashed: resting.
                s.push((names[2 * k].as_str(), k, false, pts(&c.held)));
                s.push((names[2 * k + 1].as_str(), k, true, pts(&c.resting)));
            }
            crate::plot::styled_chart(
                &out_dir.join("calibration.svg"),
                "Calibration doublets: ends held vs resting on Hertz contacts",
                "platen displacement (mm)",
                "reaction force (N)",
                &s,
            )?;
            let _ = writeln!(md, "| gap l (mm) | L_b (mm) | input E_b,c (MPa) | recovered, ends held (MPa) | error | inferred, resting on platens (MPa) | bias |");
            let _ = writeln!(md, "|---|---|---|---|---|---|---|");
            for c in &cases {
                let _ = writeln!(
                    md,
                    "| {} | {} | {:.1} | {:.3} | {:.1e} | {:.2} | {:+.1} % |",
                    mm(c.gap_m),
                    mm(c.gap_m) + 2.0 * mm(params.particle_radius_m),
                    c.input_modulus_pa / 1e6,
                    c.held_modulus_pa / 1e6,
                    (c.held_modulus_pa - c.input_modulus_pa).abs() / c.input_modulus_pa,
                    c.resting_modulus_pa / 1e6,
                    (c.resting_modulus_pa - c.input_modulus_pa) / c.input_modulus_pa * 100.0
                );
            }
        }
        Part::Breakage => {
            let kind = structure
                .cloned()
                .unwrap_or(StructureKind::CubicTetrahedral);
            let run = compress(
                params,
                &kind,
                2e-3,
                0.01e-3,
                Stop::ForceDrop {
                    fraction: 0.5,
                    after_m: 0.5e-3,
                    max_displacement_m: 5e-3,
                },
                &[],
            )?;
            progress("breakage: done");
            let counts = |f: fn(&Observables) -> f64| -> Vec<(f64, f64)> {
                run.samples
                    .iter()
                    .map(|o| (mm(o.applied_displacement_m), f(o)))
                    .collect()
            };
            crate::plot::stacked_chart(
                &out_dir.join("breakage.svg"),
                &format!("{} compressed to failure (2 mm/s)", label(&run.structure)),
                "platen displacement (mm)",
                (
                    "reaction force (N)",
                    &[("reaction force", counts(|o| o.reaction_force_n))],
                ),
                (
                    "count",
                    &[
                        ("broken bonds", counts(|o| o.broken_bonds as f64)),
                        ("fragments", counts(|o| o.fragments as f64)),
                    ],
                ),
            )?;
            let peak = run.samples.iter().fold(Observables::default(), |m, o| {
                if o.reaction_force_n > m.reaction_force_n {
                    *o
                } else {
                    m
                }
            });
            let first_break = run.samples.iter().find(|o| o.broken_bonds > 0);
            // The sample at which `compress` saw the force drop below half its peak.
            let drop = run.force_drop_m.and_then(|u| {
                run.samples
                    .iter()
                    .find(|o| o.applied_displacement_m >= u - 1e-12)
            });
            let last = run.samples.last().copied().unwrap_or_default();
            let _ = writeln!(md, "| quantity | value |");
            let _ = writeln!(md, "|---|---|");
            let _ = writeln!(
                md,
                "| first broken bonds (samples every 0.01 mm) | {} |",
                first_break.map_or("none".to_string(), |o| format!(
                    "at {:.2} mm: {} broken, F = {:.2} N",
                    mm(o.applied_displacement_m),
                    o.broken_bonds,
                    o.reaction_force_n
                ))
            );
            let _ = writeln!(
                md,
                "| force below half the peak | {} |",
                drop.map_or("never (stopped at 5 mm)".to_string(), |o| format!(
                    "at {:.2} mm: {} broken bonds, {} fragments",
                    mm(o.applied_displacement_m),
                    o.broken_bonds,
                    o.fragments
                ))
            );
            let _ = writeln!(
                md,
                "| peak force | {:.2} N at {:.2} mm |",
                peak.reaction_force_n,
                mm(peak.applied_displacement_m)
            );
            let _ = writeln!(md, "| end of run | {:.2} mm, F = {:.2} N, {} broken bonds, {} fragments, largest fragment {:.1} % of the mass |", mm(last.applied_displacement_m), last.reaction_force_n, last.broken_bonds, last.fragments, last.largest_fragment_mass_fraction * 100.0);
        }
    }
    Ok(md)
}

/// One spherical agglomerate of the ensemble: what drives its response and the response.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EnsembleMember {
    /// Seed of `spherical_random`.
    pub seed: u64,
    /// Number of bonds.
    pub bonds: usize,
    /// Mean printed gap l = L - r_i - r_j over the bonds (m).
    pub mean_gap_m: f64,
    /// Height between the platens at first touch (m).
    pub height_m: f64,
    /// Particles whose surface is within [`NEAR_PLATEN_M`] of the top platen at first touch.
    pub top_contacts: usize,
    /// The same for the bottom platen.
    pub bottom_contacts: usize,
    /// Particles overlapping the top platen at the end of the run.
    pub top_contacts_end: usize,
    /// (displacement in m, reaction force in N) at every sample.
    pub curve: Vec<(f64, f64)>,
    /// Displacement (m) of the first sample with a broken bond; `None` if none broke.
    pub first_failure_m: Option<f64>,
    /// Displacement (m) of the first sample at which some bond's gap strain exceeds 0.2 (the
    /// bond polymer's linear limit in compression); `None` if never.
    pub gap_strain_limit_m: Option<f64>,
    /// Largest gap strain |L - L_now| / l over intact bonds at 1 mm (1).
    pub max_gap_strain_1mm: f64,
    /// Largest eq. 12 strain |L - L_now| / L over intact bonds at 1 mm (1).
    pub max_strain_1mm: f64,
    /// Largest gap strain |L - L_now| / l over intact bonds at the end (1).
    pub max_gap_strain_end: f64,
    /// Largest eq. 12 strain |L - L_now| / L over intact bonds at the end (1).
    pub max_strain_end: f64,
}

/// Distance (m) from a platen within which a particle surface counts as touching it at
/// first touch (0.05 mm: a twentieth of the 1 mm platen travel).
pub const NEAR_PLATEN_M: f64 = 0.05e-3;

impl EnsembleMember {
    /// Force (N) at the first sample at or beyond `u_m`; NaN beyond the run.
    pub fn force_at(&self, u_m: f64) -> f64 {
        self.curve
            .iter()
            .find(|(u, _)| *u >= u_m - 1e-12)
            .map_or(f64::NAN, |(_, f)| *f)
    }
}

/// Compresses `spherical_random` for every seed of `seeds` (in parallel, rayon) to
/// `u_max_m` at `speed_m_s`, sampling every `sample_m`.
pub fn sphere_ensemble(
    params: &Params,
    seeds: &[u64],
    speed_m_s: f64,
    sample_m: f64,
    u_max_m: f64,
) -> Result<Vec<EnsembleMember>, ModelError> {
    use rayon::prelude::*;
    seeds
        .par_iter()
        .map(|&seed| {
            let p = Params {
                seed,
                ..params.clone()
            };
            let structure = StructureKind::SphericalRandom.build(&p)?;
            let mut world = World::new(&p, &structure)?;
            let reports = world.bond_reports();
            let (top, bottom) = (world.platens().top_z0_m, world.platens().bottom_z_m);
            let parts = world.particles();
            let near = |f: &dyn Fn(usize) -> f64| {
                (0..parts.len()).filter(|&i| f(i) <= NEAR_PLATEN_M).count()
            };
            let mut m = EnsembleMember {
                seed,
                bonds: reports.len(),
                mean_gap_m: reports.iter().map(|b| b.gap_m).sum::<f64>() / reports.len() as f64,
                height_m: top - bottom,
                top_contacts: near(&|i| top - parts.position_m[i].z - parts.radius_m[i]),
                bottom_contacts: near(&|i| parts.position_m[i].z - parts.radius_m[i] - bottom),
                ..EnsembleMember::default()
            };
            ramp(&mut world, u_max_m, sample_m, speed_m_s, |world, _| {
                let o = world.observables();
                m.curve.push((o.applied_displacement_m, o.reaction_force_n));
                if m.first_failure_m.is_none() && o.broken_bonds > 0 {
                    m.first_failure_m = Some(o.applied_displacement_m);
                }
                if m.gap_strain_limit_m.is_none() && o.max_bond_gap_strain > 0.2 {
                    m.gap_strain_limit_m = Some(o.applied_displacement_m);
                }
                if (o.applied_displacement_m - 1e-3).abs() < 0.5 * sample_m {
                    m.max_gap_strain_1mm = o.max_bond_gap_strain;
                    m.max_strain_1mm = o.max_bond_strain;
                }
                m.max_gap_strain_end = o.max_bond_gap_strain;
                m.max_strain_end = o.max_bond_strain;
                ControlFlow::Continue(())
            })?;
            let top_now = world.platens().top_z0_m - world.platens().displacement_m;
            let parts = world.particles();
            m.top_contacts_end = (0..parts.len())
                .filter(|&i| parts.position_m[i].z + parts.radius_m[i] > top_now)
                .count();
            Ok(m)
        })
        .collect()
}

/// Quantile `p` in [0, 1] of `values` (linear interpolation between order statistics, as
/// [`Range::of`]); NaN values are left out; NaN if none is left.
pub fn quantile(values: &[f64], p: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let x = p * (v.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    v[lo] + (v[hi] - v[lo]) * (x - lo as f64)
}

/// Pearson correlation coefficient of `x` and `y` (1); NaN if either is constant.
pub fn correlation(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len()) as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    sxy / (sxx * syy).sqrt()
}

fn create_dir(dir: &Path) -> Result<(), StudyError> {
    std::fs::create_dir_all(dir).map_err(|e| StudyError::Io {
        path: dir.display().to_string(),
        message: e.to_string(),
    })
}

fn write_file(path: &Path, text: &str) -> Result<(), StudyError> {
    std::fs::write(path, text).map_err(|e| StudyError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// The sphere ensemble over `seeds` to [`ENSEMBLE_TRAVEL_M`] at [`ENSEMBLE_SPEED_M_S`]: figures
/// `ensemble_force.svg` (median and 10-90 % band of F(u)) and `ensemble_drivers.svg`
/// (F(1 mm) against what may drive the scatter), their data `ensemble_force.csv` and
/// `ensemble.csv` (one row per seed), and a Markdown summary.
pub fn run_ensemble(
    params: &Params,
    seeds: &[u64],
    out_dir: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<String, StudyError> {
    use std::fmt::Write as _;
    create_dir(out_dir)?;
    let members = sphere_ensemble(
        params,
        seeds,
        ENSEMBLE_SPEED_M_S,
        0.01e-3,
        ENSEMBLE_TRAVEL_M,
    )?;
    progress(&format!("ensemble: {} agglomerates done", members.len()));
    let mut md = String::new();
    if members.is_empty() {
        return Ok("no seeds\n".into());
    }
    // Band of F(u) over the members, sample by sample (all share the sample displacements).
    let samples = members[0].curve.len();
    let mut band = Vec::with_capacity(samples);
    let mut csv = String::from("displacement_m,force_p10_n,force_median_n,force_p90_n\n");
    for k in 0..samples {
        let u = members[0].curve[k].0;
        let f: Vec<f64> = members.iter().map(|m| m.curve[k].1).collect();
        let (lo, med, hi) = (quantile(&f, 0.1), quantile(&f, 0.5), quantile(&f, 0.9));
        band.push((mm(u), lo, med, hi));
        let _ = writeln!(csv, "{u:e},{lo},{med},{hi}");
    }
    write_file(&out_dir.join("ensemble_force.csv"), &csv)?;
    let mut lines: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for m in members.iter().filter(|m| m.seed == 1) {
        lines.push((
            format!("seed {}", m.seed),
            m.curve.iter().map(|&(u, f)| (mm(u), f)).collect(),
        ));
    }
    let line_refs: Vec<crate::plot::Series> =
        lines.iter().map(|(n, p)| (n.as_str(), p.clone())).collect();
    crate::plot::band_chart(
        &out_dir.join("ensemble_force.svg"),
        &format!(
            "Spherical agglomerate, {} seeds: force-displacement at {} mm/s",
            members.len(),
            ENSEMBLE_SPEED_M_S * 1e3
        ),
        "platen displacement (mm)",
        "reaction force (N)",
        (&format!("{} seeds", members.len()), &band),
        &line_refs,
    )?;
    // Per-seed table.
    let mut csv = String::from(
        "seed,bonds,mean_gap_m,height_m,top_contacts,bottom_contacts,top_contacts_end,\
         force_0_4mm_n,force_1mm_n,first_failure_m,gap_strain_limit_m,max_gap_strain_1mm,max_strain_1mm,\
         max_gap_strain_end,max_strain_end\n",
    );
    let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:e}"));
    for m in &members {
        let _ = writeln!(
            csv,
            "{},{},{:e},{:e},{},{},{},{},{},{},{},{},{},{},{}",
            m.seed,
            m.bonds,
            m.mean_gap_m,
            m.height_m,
            m.top_contacts,
            m.bottom_contacts,
            m.top_contacts_end,
            m.force_at(0.4e-3),
            m.force_at(1e-3),
            opt(m.first_failure_m),
            opt(m.gap_strain_limit_m),
            m.max_gap_strain_1mm,
            m.max_strain_1mm,
            m.max_gap_strain_end,
            m.max_strain_end
        );
    }
    write_file(&out_dir.join("ensemble.csv"), &csv)?;
    let f1: Vec<f64> = members.iter().map(|m| m.force_at(1e-3)).collect();
    let f04: Vec<f64> = members.iter().map(|m| m.force_at(0.4e-3)).collect();
    let drivers: [(&str, Vec<f64>); 5] = [
        (
            "particles within 0.05 mm of the top platen at first touch",
            members.iter().map(|m| m.top_contacts as f64).collect(),
        ),
        (
            "particles within 0.05 mm of the bottom platen at first touch",
            members.iter().map(|m| m.bottom_contacts as f64).collect(),
        ),
        (
            "height at first touch (mm)",
            members.iter().map(|m| mm(m.height_m)).collect(),
        ),
        (
            "bond count",
            members.iter().map(|m| m.bonds as f64).collect(),
        ),
        (
            "particles touching the top platen at the end",
            members.iter().map(|m| m.top_contacts_end as f64).collect(),
        ),
    ];
    let labels: Vec<String> = drivers
        .iter()
        .map(|(_, x)| format!("r = {:+.2}", correlation(x, &f1)))
        .collect();
    let panels: Vec<crate::plot::ScatterPanel> = drivers
        .iter()
        .zip(&labels)
        .map(|((name, x), label)| {
            (
                *name,
                label.as_str(),
                x.iter().copied().zip(f1.iter().copied()).collect(),
            )
        })
        .collect();
    crate::plot::scatter_grid(
        &out_dir.join("ensemble_drivers.svg"),
        "What drives the scatter of F(1 mm) (one point per seed)",
        "F(1 mm) (N)",
        &panels,
    )?;
    let failures: Vec<f64> = members
        .iter()
        .filter_map(|m| m.first_failure_m.map(mm))
        .collect();
    let limit: Vec<f64> = members
        .iter()
        .filter_map(|m| m.gap_strain_limit_m.map(mm))
        .collect();
    let gap_1: Vec<f64> = members.iter().map(|m| m.max_gap_strain_1mm).collect();
    let strain_1: Vec<f64> = members.iter().map(|m| m.max_strain_1mm).collect();
    let gap_end: Vec<f64> = members.iter().map(|m| m.max_gap_strain_end).collect();
    let strain_end: Vec<f64> = members.iter().map(|m| m.max_strain_end).collect();
    let q = |v: &[f64], f: &dyn Fn(f64) -> String| {
        format!(
            "{} | {} | {} | {} | {}",
            f(quantile(v, 0.1)),
            f(quantile(v, 0.5)),
            f(quantile(v, 0.9)),
            f(quantile(v, 0.0)),
            f(quantile(v, 1.0))
        )
    };
    let _ = writeln!(
        md,
        "{} seeds ({}-{}), compressed to {} mm at {} mm/s, samples every 0.01 mm.\n",
        members.len(),
        seeds.iter().min().unwrap_or(&0),
        seeds.iter().max().unwrap_or(&0),
        mm(ENSEMBLE_TRAVEL_M),
        ENSEMBLE_SPEED_M_S * 1e3
    );
    let _ = writeln!(md, "| quantity | 10 % | median | 90 % | min | max |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    let n2 = |x: f64| format!("{x:.2}");
    let n3 = |x: f64| format!("{x:.3}");
    let _ = writeln!(md, "| F(0.4 mm) (N) | {} |", q(&f04, &n2));
    let _ = writeln!(md, "| F(1 mm) (N) | {} |", q(&f1, &n2));
    let _ = writeln!(
        md,
        "| first broken bond (mm), {} of {} seeds within {} mm | {} |",
        failures.len(),
        members.len(),
        mm(ENSEMBLE_TRAVEL_M),
        q(&failures, &n2)
    );
    let _ = writeln!(
        md,
        "| first bond gap strain above 0.2 (mm), {} of {} seeds | {} |",
        limit.len(),
        members.len(),
        q(&limit, &n3)
    );
    let _ = writeln!(md, "| max gap strain at 1 mm (1) | {} |", q(&gap_1, &n3));
    let _ = writeln!(
        md,
        "| max eq. 12 strain at 1 mm (1) | {} |",
        q(&strain_1, &n3)
    );
    let _ = writeln!(
        md,
        "| max gap strain at {} mm (1) | {} |",
        mm(ENSEMBLE_TRAVEL_M),
        q(&gap_end, &n3)
    );
    let _ = writeln!(
        md,
        "| max eq. 12 strain at {} mm (1) | {} |",
        mm(ENSEMBLE_TRAVEL_M),
        q(&strain_end, &n3)
    );
    let bonds: Vec<f64> = members.iter().map(|m| m.bonds as f64).collect();
    let gaps: Vec<f64> = members.iter().map(|m| mm(m.mean_gap_m)).collect();
    let _ = writeln!(md, "| bond count | {} |", q(&bonds, &n2));
    let _ = writeln!(
        md,
        "| mean gap (mm) | {} |",
        q(&gaps, &|x| format!("{x:.4}"))
    );
    let _ = writeln!(
        md,
        "\n| driver | correlation with F(1 mm) | correlation with F(0.4 mm) |"
    );
    let _ = writeln!(md, "|---|---|---|");
    for (name, x) in &drivers {
        let _ = writeln!(
            md,
            "| {name} | {:+.2} | {:+.2} |",
            correlation(x, &f1),
            correlation(x, &f04)
        );
    }
    Ok(md)
}

/// Seeds of the spheres of the sensitivity part.
pub const SENSITIVITY_SPHERE_SEEDS: std::ops::RangeInclusive<u64> = 1..=3;

/// The result of one sensitivity run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensitivityRun {
    /// Reaction force at 0.5 mm (N); NaN if the run is shorter.
    pub force_half_mm_n: f64,
    /// Reaction force at the end of the run (N).
    pub force_end_n: f64,
    /// Mean horizontal displacement (m) of the particles touching either platen at the end
    /// (overlapping it): how far the contact layers spread sideways.
    pub contact_layer_spread_m: f64,
    /// Number of those particles.
    pub contact_particles: usize,
}

/// Compresses `kind` with `params` to `u_max_m` at `speed_m_s` (samples every 0.01 mm).
pub fn sensitivity_run(
    params: &Params,
    kind: &StructureKind,
    u_max_m: f64,
    speed_m_s: f64,
) -> Result<SensitivityRun, ModelError> {
    let structure = kind.build(params)?;
    let mut world = World::new(params, &structure)?;
    let sample_m = 0.01e-3;
    let mut r = SensitivityRun {
        force_half_mm_n: f64::NAN,
        ..SensitivityRun::default()
    };
    ramp(&mut world, u_max_m, sample_m, speed_m_s, |world, u| {
        let o = world.observables();
        if r.force_half_mm_n.is_nan() && u >= 0.5e-3 - 1e-12 {
            r.force_half_mm_n = o.reaction_force_n;
        }
        r.force_end_n = o.reaction_force_n;
        ControlFlow::Continue(())
    })?;
    let pl = world.platens();
    let top = pl.top_z0_m - pl.displacement_m;
    let bottom = pl.bottom_z_m;
    let p = world.particles();
    let spread: Vec<f64> = (0..p.len())
        .filter(|&i| {
            p.position_m[i].z + p.radius_m[i] > top || p.position_m[i].z - p.radius_m[i] < bottom
        })
        .map(|i| (p.position_m[i] - p.initial_position_m[i]).xy().norm())
        .collect();
    r.contact_particles = spread.len();
    r.contact_layer_spread_m = spread.iter().sum::<f64>() / spread.len().max(1) as f64;
    Ok(r)
}

/// Friction, restitution and time-step sensitivity: the cube (2 mm/s) and the spheres of
/// seeds [`SENSITIVITY_SPHERE_SEEDS`] (at [`ENSEMBLE_SPEED_M_S`], as the ensemble) to 1 mm for
/// each variant against the reference (the parameters given: by default the published
/// friction 0.3 and restitution 0.9, automatic step); the time step 1e-7 s of the published
/// study on a 0.1 mm run of the cube.
/// Writes `sensitivity.csv` and returns a Markdown summary.
pub fn run_sensitivity(
    params: &Params,
    out_dir: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<String, StudyError> {
    use rayon::prelude::*;
    use std::fmt::Write as _;
    create_dir(out_dir)?;
    let variants: Vec<(String, Params)> = vec![
        ("reference".into(), params.clone()),
        (
            "particle friction 0.1".into(),
            Params {
                particle_friction: 0.1,
                ..params.clone()
            },
        ),
        (
            "particle friction 0.5".into(),
            Params {
                particle_friction: 0.5,
                ..params.clone()
            },
        ),
        (
            "platen friction 0.1".into(),
            Params {
                platen_friction: 0.1,
                ..params.clone()
            },
        ),
        (
            "platen friction 0.5".into(),
            Params {
                platen_friction: 0.5,
                ..params.clone()
            },
        ),
        (
            "restitution 0.1 (both)".into(),
            Params {
                particle_restitution: 0.1,
                platen_restitution: 0.1,
                ..params.clone()
            },
        ),
        (
            "restitution 0.9 (both)".into(),
            Params {
                particle_restitution: 0.9,
                platen_restitution: 0.9,
                ..params.clone()
            },
        ),
    ];
    let mut jobs: Vec<(usize, StructureKind, u64)> = Vec::new();
    for k in 0..variants.len() {
        jobs.push((k, StructureKind::CubicTetrahedral, params.seed));
        for seed in SENSITIVITY_SPHERE_SEEDS {
            jobs.push((k, StructureKind::SphericalRandom, seed));
        }
    }
    let results: Vec<SensitivityRun> = jobs
        .par_iter()
        .map(|(k, kind, seed)| {
            let p = Params {
                seed: *seed,
                ..variants[*k].1.clone()
            };
            let speed = if *kind == StructureKind::CubicTetrahedral {
                2e-3
            } else {
                ENSEMBLE_SPEED_M_S
            };
            sensitivity_run(&p, kind, 1e-3, speed)
        })
        .collect::<Result<_, _>>()?;
    progress("sensitivity: friction and restitution done");
    let mut csv = String::from(
        "variant,structure,seed,force_0_5mm_n,force_1mm_n,contact_layer_spread_m,contact_particles\n",
    );
    for ((k, kind, seed), r) in jobs.iter().zip(&results) {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{:e},{}",
            variants[*k].0,
            if *kind == StructureKind::CubicTetrahedral {
                "cubic_tetrahedral"
            } else {
                "spherical_random"
            },
            seed,
            r.force_half_mm_n,
            r.force_end_n,
            r.contact_layer_spread_m,
            r.contact_particles
        );
    }
    write_file(&out_dir.join("sensitivity.csv"), &csv)?;
    let row = |k: usize, cube: bool| -> Vec<&SensitivityRun> {
        jobs.iter()
            .zip(&results)
            .filter(|((j, kind, _), _)| {
                *j == k && (*kind == StructureKind::CubicTetrahedral) == cube
            })
            .map(|(_, r)| r)
            .collect()
    };
    let mut md = String::new();
    let _ = writeln!(md, "| variant | cube F(1 mm) (N) | change | cube contact-layer spread at 1 mm (um) | spheres 1-3 (20 mm/s): mean change of F(1 mm) | spheres: min, max change |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    let cube_ref = row(0, true)[0].force_end_n;
    let sphere_ref: Vec<f64> = row(0, false).iter().map(|r| r.force_end_n).collect();
    for (k, (name, _)) in variants.iter().enumerate() {
        let c = row(k, true)[0];
        let changes: Vec<f64> = row(k, false)
            .iter()
            .zip(&sphere_ref)
            .map(|(r, f0)| (r.force_end_n - f0) / f0 * 100.0)
            .collect();
        let mean = changes.iter().sum::<f64>() / changes.len() as f64;
        let (lo, hi) = changes
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), &x| (lo.min(x), hi.max(x)));
        let _ = writeln!(
            md,
            "| {name} | {:.2} | {:+.2} % | {:.1} ({} particles) | {:+.2} % | {:+.2} %, {:+.2} % |",
            c.force_end_n,
            (c.force_end_n - cube_ref) / cube_ref * 100.0,
            c.contact_layer_spread_m * 1e6,
            c.contact_particles,
            mean,
            lo,
            hi
        );
    }
    // Time step: automatic against the published 1e-7 s, cube to 0.1 mm.
    let cube = StructureKind::CubicTetrahedral
        .build(params)
        .map_err(ModelError::from)?;
    let auto = World::new(params, &cube)?.time_step_s();
    let fixed = Params {
        time_step_s: 1e-7,
        ..params.clone()
    };
    let steps: Vec<SensitivityRun> = [params.clone(), fixed]
        .par_iter()
        .map(|p| sensitivity_run(p, &StructureKind::CubicTetrahedral, 0.1e-3, 2e-3))
        .collect::<Result<_, _>>()?;
    progress("sensitivity: time step done");
    let _ = writeln!(
        md,
        "\nTime step (cube to 0.1 mm): automatic {auto:.3e} s gives F(0.1 mm) = {:.5} N, the \
         published 1e-7 s gives {:.5} N ({:+.3} %).",
        steps[0].force_end_n,
        steps[1].force_end_n,
        (steps[1].force_end_n - steps[0].force_end_n) / steps[0].force_end_n * 100.0
    );
    Ok(md)
}
