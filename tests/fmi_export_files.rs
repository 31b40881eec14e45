//! The FMU's file exports (issue 5, items 1 and 2), through the exported C functions:
//! the VTK time series switched on by `vtk_output_dir` at `vtk_interval`, the per-bond
//! tables of `bond_csv_displacements`, their agreement with the outputs (the stress totals
//! and the mean strain are the sums / means over the intact bonds of the table), the export
//! progress as part of the FMU state, I/O errors naming the path, and relative folders
//! taken relative to the working directory.

mod fmi_common;

use std::path::Path;

use fmi_common::*;

const H_S: f64 = 1e-3;
const SPEED_M_S: f64 = 10e-3;

/// (time, file) of every agglomerate frame of the `.pvd` index.
fn pvd_frames(dir: &Path) -> Vec<(f64, String)> {
    let text = std::fs::read_to_string(dir.join("agglomerate.pvd")).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    doc.descendants()
        .filter(|n| n.has_tag_name("DataSet") && n.attribute("part") == Some("0"))
        .map(|n| {
            (
                n.attribute("timestep").unwrap().parse().unwrap(),
                n.attribute("file").unwrap().to_string(),
            )
        })
        .collect()
}

/// (NumberOfPoints, NumberOfLines) of a `.vtp` frame (its XML head, before the binary
/// appended data).
fn vtp_counts(path: &Path) -> (usize, usize) {
    let bytes = std::fs::read(path).unwrap();
    let marker = b"<AppendedData";
    let at = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .unwrap();
    let text = String::from_utf8(bytes[..at].to_vec()).unwrap() + "</VTKFile>";
    let doc = roxmltree::Document::parse(&text).unwrap();
    let piece = doc.descendants().find(|n| n.has_tag_name("Piece")).unwrap();
    let get = |a| piece.attribute(a).unwrap().parse().unwrap();
    (get("NumberOfPoints"), get("NumberOfLines"))
}

/// Rows of a bond table as name -> column.
fn read_bond_csv(path: &Path) -> Vec<std::collections::HashMap<String, f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(|v| v.parse::<f64>().unwrap()))
                .collect()
        })
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-300)
}

#[test]
fn vtk_series_and_bond_tables() {
    let dir = temp_dir("export");
    let fmu = Fmu::initialized(&[
        ("structure", "cubic_tetrahedral"),
        ("vtk_output_dir", path_str(&dir)),
        ("vtk_interval", "2.5e-3"),
        ("bond_csv_displacements", "2e-5, 5e-5,1e-3"),
    ]);
    let bonds = (fmu.get_integer(&[vr("intact_bonds")]).1[0]) as usize;
    assert_eq!(
        pvd_frames(&dir).len(),
        1,
        "frame 0 at the end of initialization"
    );
    let mut at_table = Vec::new();
    for k in 1..=10 {
        fmu.ramp(1, H_S, SPEED_M_S);
        // The table of 2e-5 m is written by step 2, that of 5e-5 m by step 5.
        if k == 2 || k == 5 {
            let (_, reals) = fmu.get_real(&[
                vr("applied_displacement"),
                vr("total_compressive_bond_stress"),
                vr("total_tensile_bond_stress"),
                vr("total_shear_bond_stress"),
                vr("mean_bond_strain"),
                vr("max_bond_strain"),
            ]);
            at_table.push(reals);
        }
        let expected = [1usize, 1, 2, 2, 2, 3, 3, 3, 4, 4][k - 1];
        assert_eq!(pvd_frames(&dir).len(), expected, "after step {k}");
    }
    // Frames at 0, 3, 6, 9 ms (at least 2.5 ms apart), in the index with their times.
    let frames = pvd_frames(&dir);
    let times: Vec<f64> = frames.iter().map(|f| f.0).collect();
    for (t, expected) in times.iter().zip([0.0, 3e-3, 6e-3, 9e-3]) {
        assert!((t - expected).abs() < 1e-12, "{times:?}");
    }
    for (k, (_, file)) in frames.iter().enumerate() {
        assert_eq!(file, &format!("agglomerate_{k:06}.vtp"));
        assert_eq!(vtp_counts(&dir.join(file)), (91, bonds), "{file}");
        assert!(dir.join(format!("platens_{k:06}.vtp")).is_file());
    }
    // Bond tables: the two displacements reached, named as written; not the third.
    assert!(!dir.join("bonds_u1e-3.csv").exists());
    for (name, outputs) in ["bonds_u2e-5.csv", "bonds_u5e-5.csv"].iter().zip(&at_table) {
        let rows = read_bond_csv(&dir.join(name));
        assert_eq!(rows.len(), bonds, "{name}");
        let intact: Vec<_> = rows.iter().filter(|r| r["intact"] == 1.0).collect();
        let sum = |c: &str| intact.iter().map(|r| r[c]).sum::<f64>();
        let max = |c: &str| intact.iter().map(|r| r[c]).fold(f64::MIN, f64::max);
        assert!(outputs[0] >= [2e-5, 5e-5][(name == &"bonds_u5e-5.csv") as usize]);
        assert!(close(outputs[1], sum("compressive_stress_pa")), "{name}");
        assert!(close(outputs[2], sum("tensile_stress_pa")), "{name}");
        assert!(close(outputs[3], sum("shear_stress_pa")), "{name}");
        assert!(
            close(outputs[4], sum("bond_strain") / intact.len() as f64),
            "{name}"
        );
        assert!(close(outputs[5], max("bond_strain")), "{name}");
        assert!(outputs[1] > 0.0 && outputs[4] > 0.0, "{outputs:?}");
    }
    // fmi2Terminate: the final state (10 ms, not a frame time of the 2.5 ms interval) is
    // written as frame 4, and the table never reached (1e-3 m) is named in a warning.
    assert_eq!(fmu.terminate(), OK);
    let frames = pvd_frames(&dir);
    assert_eq!(frames.len(), 5);
    assert!((frames[4].0 - 10e-3).abs() < 1e-12, "{frames:?}");
    assert_eq!(vtp_counts(&dir.join(&frames[4].1)), (91, bonds));
    let warning = fmu
        .logs()
        .into_iter()
        .find(|l| l.2.contains("bond_csv_displacements"))
        .expect("a warning about the table never written");
    assert_eq!(warning.0, WARNING);
    assert!(warning.2.contains("1e-3"), "{}", warning.2);
    assert!(!dir.join("bonds_u1e-3.csv").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn interval_zero_writes_a_frame_every_step() {
    let dir = temp_dir("export0");
    let fmu = Fmu::initialized(&[("structure", "doublet"), ("vtk_output_dir", path_str(&dir))]);
    fmu.ramp(3, H_S, SPEED_M_S);
    assert_eq!(pvd_frames(&dir).len(), 4);
    assert_eq!(vtp_counts(&dir.join("agglomerate_000003.vtp")), (2, 1));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_series_is_part_of_the_fmu_state() {
    let dir = temp_dir("export_state");
    let fmu = Fmu::initialized(&[
        ("structure", "doublet"),
        ("vtk_output_dir", path_str(&dir)),
        ("bond_csv_displacements", "4e-5"),
    ]);
    fmu.ramp(2, H_S, SPEED_M_S);
    let (s, state) = fmu.get_state();
    assert_eq!(s, OK);
    fmu.ramp(3, H_S, SPEED_M_S);
    let pvd = std::fs::read_to_string(dir.join("agglomerate.pvd")).unwrap();
    let last = std::fs::read(dir.join("agglomerate_000005.vtp")).unwrap();
    let table = std::fs::read_to_string(dir.join("bonds_u4e-5.csv")).unwrap();
    std::fs::remove_file(dir.join("bonds_u4e-5.csv")).unwrap();
    // Restore (frames 0..=2 written, table not yet): the series continues at frame 3 and
    // the table is written again, identical.
    assert_eq!(fmu.set_state(state), OK);
    assert_eq!(pvd_frames(&dir).len(), 6, "restoring writes nothing");
    fmu.ramp(1, H_S, SPEED_M_S);
    assert_eq!(
        pvd_frames(&dir).len(),
        4,
        "frame 3 rewritten, the index shortened"
    );
    fmu.ramp(2, H_S, SPEED_M_S);
    assert_eq!(
        std::fs::read_to_string(dir.join("agglomerate.pvd")).unwrap(),
        pvd
    );
    assert_eq!(
        std::fs::read(dir.join("agglomerate_000005.vtp")).unwrap(),
        last
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("bonds_u4e-5.csv")).unwrap(),
        table
    );
    // Through the serialized form into a new instance as well.
    let (s, bytes) = fmu.serialize(state);
    assert_eq!(s, OK);
    let other = Fmu::new(false);
    other.set_params(&[("structure", "doublet")]);
    let (s, restored) = other.deserialize(&bytes);
    assert_eq!(s, OK);
    assert_eq!(other.set_state(restored), OK, "{}", other.last_message());
    other.ramp(3, H_S, SPEED_M_S);
    assert_eq!(
        std::fs::read_to_string(dir.join("agglomerate.pvd")).unwrap(),
        pvd
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn export_errors_name_the_path() {
    let dir = temp_dir("export_err");
    let blocker = dir.join("a_file");
    std::fs::write(&blocker, "x").unwrap();
    // An output folder below a regular file: refused at initialization, naming the folder;
    // the instance stays in initialization mode and accepts a usable folder.
    let target = blocker.join("vtk");
    let fmu = Fmu::new(false);
    fmu.set_params(&[
        ("structure", "doublet"),
        ("vtk_output_dir", path_str(&target)),
    ]);
    assert_eq!(fmu.enter_init(), OK);
    assert_eq!(fmu.exit_init(), ERROR);
    let msg = fmu.last_message();
    assert!(
        msg.contains(path_str(&target)) && msg.contains("vtk_output_dir"),
        "{msg}"
    );
    let good = dir.join("vtk");
    fmu.set_params(&[
        ("vtk_output_dir", path_str(&good)),
        ("bond_csv_displacements", "1e-5"),
    ]);
    assert_eq!(fmu.exit_init(), OK, "{}", fmu.last_message());
    // A bond table that cannot be written (a folder of that name): fmi2Error naming the
    // file after the computed step; the instance is in the Error state.
    std::fs::create_dir(good.join("bonds_u1e-5.csv")).unwrap();
    assert_eq!(fmu.set_real(&[vr("platen_displacement")], &[1e-5]), OK);
    assert_eq!(fmu.do_step(0.0, H_S), ERROR);
    let msg = fmu.last_message();
    assert!(
        msg.contains(path_str(&good.join("bonds_u1e-5.csv"))) && msg.contains("Error state"),
        "{msg}"
    );
    assert_eq!(fmu.do_step(H_S, H_S), ERROR);
    assert!(fmu.last_message().contains("illegal call sequence"));
    // The step itself was computed: the outputs are there.
    assert_eq!(fmu.real("applied_displacement"), 1e-5);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_export_settings_are_refused_when_set() {
    let fmu = Fmu::new(false);
    for bad in ["abc", "1e-3,,2e-3", "nan", "-1e-3", "inf", "1e-3;2e-3"] {
        assert_eq!(
            fmu.set_string(&[vr("bond_csv_displacements")], &[bad]),
            ERROR
        );
        let msg = fmu.last_message();
        assert!(
            msg.contains("bond_csv_displacements") && msg.contains(bad),
            "{msg}"
        );
    }
    for bad in [f64::NAN, -1.0, f64::INFINITY] {
        assert_eq!(fmu.set_real(&[vr("vtk_interval")], &[bad]), ERROR);
        assert!(fmu.last_message().contains("vtk_interval"));
    }
    for bad in [-1, 5000, i32::MIN] {
        assert_eq!(fmu.set_integer(&[vr("threads")], &[bad]), ERROR);
        let msg = fmu.last_message();
        assert!(
            msg.contains("threads") && msg.contains(&bad.to_string()),
            "{msg}"
        );
    }
    assert_eq!(fmu.enter_init(), OK);
    let (_, s) = fmu.get_string(&[vr("bond_csv_displacements"), vr("vtk_output_dir")]);
    assert_eq!(s, ["", ""], "refused values change nothing");
    assert_eq!(fmu.get_integer(&[vr("threads")]).1, [0]);
}

/// The only test of this binary that changes the working directory; the others use
/// absolute paths only.
#[test]
fn relative_folders_are_relative_to_the_working_directory() {
    let dir = temp_dir("export_rel");
    let old = std::env::current_dir().unwrap();
    std::env::set_current_dir(&dir).unwrap();
    let fmu = Fmu::new(false);
    fmu.set_params(&[
        ("structure", "doublet"),
        ("vtk_output_dir", "rel/out"),
        ("bond_csv_displacements", "1e-5"),
    ]);
    assert_eq!(fmu.enter_init(), OK);
    let status = fmu.exit_init();
    // Resolved once: later changes of the working directory do not move the output.
    std::env::set_current_dir(&old).unwrap();
    assert_eq!(status, OK, "{}", fmu.last_message());
    fmu.ramp(2, H_S, SPEED_M_S);
    let out = dir.join("rel/out");
    assert_eq!(pvd_frames(&out).len(), 3);
    assert!(out.join("bonds_u1e-5.csv").is_file());
    // The defaults write nothing: only `rel` is in the folder after a default run there.
    std::env::set_current_dir(&dir).unwrap();
    let fmu = Fmu::initialized(&[("structure", "doublet")]);
    fmu.ramp(3, H_S, SPEED_M_S);
    std::env::set_current_dir(&old).unwrap();
    let entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(entries, ["rel"]);
    std::fs::remove_dir_all(&dir).ok();
}
