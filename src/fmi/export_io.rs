//! Export I/O of an instance: the VTK time series (`vtk_output_dir`, `vtk_interval`) and the
//! per-bond tables (`bond_csv_displacements`), started by `fmi2ExitInitializationMode` and
//! continued after each `fmi2DoStep`. What has been written is part of the FMU state
//! ([`ExportProgress`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::export::{bonds_csv, VtkSeries};
use crate::model::World;

use super::instance::Instance;
use super::logging::Status;
use super::paths;

/// One requested per-bond table (`bond_csv_displacements`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CsvTarget {
    /// The displacement as written by the user (names the file `bonds_u<text>.csv`).
    pub text: String,
    /// The displacement (m).
    pub displacement_m: f64,
    /// Whether the table has been written.
    pub written: bool,
}

/// What the exports have written so far; created by `fmi2ExitInitializationMode`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ExportProgress {
    /// The VTK time series (absolute folder and frames written), if `vtk_output_dir` is set.
    pub vtk: Option<VtkSeries>,
    /// Absolute folder of the bond tables (if any are requested).
    pub csv_dir: Option<PathBuf>,
    /// The requested bond tables.
    pub csv_targets: Vec<CsvTarget>,
}

/// Writes the series' next frame; an error names the frame's files and the folder.
fn write_next_frame(series: &mut VtkSeries, world: &World) -> Result<(), String> {
    let k = series.frames.len();
    series.write_frame(world).map_err(|e| {
        format!(
            "cannot write VTK frame {k} (agglomerate_{k:06}.vtp, platens_{k:06}.vtp, \
             agglomerate.pvd) into {}: {e}",
            series.dir.display()
        )
    })
}

/// Parses `bond_csv_displacements`: comma-separated finite displacements >= 0 (m).
pub fn parse_displacements(text: &str) -> Result<Vec<CsvTarget>, String> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    text.split(',')
        .map(str::trim)
        .map(|item| match item.parse::<f64>() {
            Ok(u) if u.is_finite() && u >= 0.0 => Ok(CsvTarget {
                text: item.to_string(),
                displacement_m: u,
                written: false,
            }),
            _ => Err(format!(
                "bond_csv_displacements = \"{text}\" is invalid: entry `{item}` is not a finite \
                 displacement >= 0 in m (expected e.g. \"2e-4,5e-4,1e-3\")"
            )),
        })
        .collect()
}

impl Instance {
    /// Resolves the export folders ([`paths`]: working directory, then resources), creates the VTK folder
    /// and writes frame 0.
    pub(super) fn start_export(&mut self) -> Result<ExportProgress, String> {
        let cwd = || paths::current_dir("vtk_output_dir");
        let vtk_dir = if self.model.settings.vtk_output_dir.is_empty() {
            None
        } else {
            let r = paths::resolve(
                "vtk_output_dir",
                &self.model.settings.vtk_output_dir,
                &cwd()?,
                self.resource_dir.as_deref(),
            );
            if let Some(w) = r.warning {
                self.log(Status::Warning, w);
            }
            self.log(Status::Ok, format!("vtk_output_dir: {}", r.path.display()));
            Some(r.path)
        };
        let settings = &self.model.settings;
        let world = self
            .model
            .world
            .as_ref()
            .ok_or("no world (internal error)")?;
        let vtk = match &vtk_dir {
            None => None,
            Some(dir) => {
                let mut series = VtkSeries::create(dir).map_err(|e| {
                    format!(
                        "vtk_output_dir: cannot create the folder {}: {e}",
                        dir.display()
                    )
                })?;
                write_next_frame(&mut series, world)?;
                Some(series)
            }
        };
        let csv_targets = parse_displacements(&settings.bond_csv_displacements)?;
        let csv_dir = match (csv_targets.is_empty(), vtk_dir) {
            (true, _) => None,
            (false, Some(dir)) => Some(dir),
            (false, None) => Some(cwd()?),
        };
        Ok(ExportProgress {
            vtk,
            csv_dir,
            csv_targets,
        })
    }

    /// After a step: a VTK frame if one is due, the bond tables of displacements reached.
    pub(super) fn write_exports(&mut self) -> Result<(), String> {
        let model = &mut self.model;
        let world = model.world.as_ref().ok_or("no world (internal error)")?;
        let interval = model.settings.vtk_interval_s;
        if let Some(series) = &mut model.export.vtk {
            let due = match series.frames.last() {
                Some(&(t_last, _)) => {
                    interval == 0.0 || world.time_s() - t_last >= interval * (1.0 - 1e-9)
                }
                None => true,
            };
            if due {
                write_next_frame(series, world)?;
            }
        }
        let u = world.platen_displacement_m();
        let export = &mut model.export;
        for target in export.csv_targets.iter_mut().filter(|t| !t.written) {
            // A relative tolerance, so that a ramp computed as speed x time reaches the value.
            if u >= target.displacement_m * (1.0 - 1e-9) {
                let dir = export.csv_dir.as_deref().unwrap_or(Path::new("."));
                let path = dir.join(format!("bonds_u{}.csv", target.text));
                std::fs::write(&path, bonds_csv(world))
                    .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
                target.written = true;
            }
        }
        Ok(())
    }

    /// At the end of a run: the final VTK frame (a run whose end is not a multiple of
    /// `vtk_interval` keeps its last state) and a warning naming each requested
    /// `bond_csv_displacements` value the platen never reached.
    pub(super) fn finish_exports(&mut self) -> Result<(), String> {
        let model = &mut self.model;
        let Some(world) = model.world.as_ref() else {
            return Ok(());
        };
        if let Some(series) = &mut model.export.vtk {
            if series
                .frames
                .last()
                .is_some_and(|&(t_last, _)| t_last < world.time_s())
            {
                write_next_frame(series, world)?;
            }
        }
        let u = world.platen_displacement_m();
        let unreached: Vec<String> = model
            .export
            .csv_targets
            .iter()
            .filter(|t| !t.written)
            .map(|t| t.text.clone())
            .collect();
        if !unreached.is_empty() {
            self.log(
                Status::Warning,
                format!(
                    "bond_csv_displacements: the platen never reached {} (applied_displacement \
                     ended at {u:e} m); no table was written for it",
                    unreached.join(", ")
                ),
            );
        }
        Ok(())
    }
}
