//! The VTK export: binary (raw appended) PolyData frames whose XML head parses, one point per
//! particle and one line cell per intact bond, arrays of the declared lengths, per-bond values
//! equal to the per-bond CSV, broken bonds left out, and platens of a fixed size.

use agglomerate_fmu::export::{agglomerate_vtp, bonds_csv, contacts_vtp, platens_vtp, VtkSeries};
use agglomerate_fmu::model::{Params, PlatenPath, World};
use agglomerate_fmu::structure::{cubic_tetrahedral, doublet};
use nalgebra::Vector3;

/// A decoded frame: the XML head and the arrays (name -> (type, components, values as f64)).
struct Frame {
    head: String,
    arrays: Vec<(String, String, String, usize, Vec<f64>)>,
}

/// Decodes a raw-appended VTK file written with header_type UInt64 (the layout of the VTK
/// XML format: after `_`, each array is its byte count as a little-endian u64, then the data).
fn decode(bytes: &[u8]) -> Frame {
    let marker = b"<AppendedData encoding=\"raw\">\n_";
    let at = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .expect("raw appended block");
    let head = String::from_utf8(bytes[..at].to_vec()).unwrap() + "</VTKFile>\n";
    let data = &bytes[at + marker.len()..];
    assert!(bytes.ends_with(b"\n</AppendedData>\n</VTKFile>\n"));
    let doc = roxmltree::Document::parse(&head).unwrap();
    let root = doc.root_element();
    assert_eq!(root.attribute("header_type"), Some("UInt64"));
    assert_eq!(root.attribute("byte_order"), Some("LittleEndian"));
    let mut arrays = Vec::new();
    for a in doc.descendants().filter(|n| n.has_tag_name("DataArray")) {
        assert_eq!(a.attribute("format"), Some("appended"));
        let offset: usize = a.attribute("offset").unwrap().parse().unwrap();
        let n = u64::from_le_bytes(data[offset..offset + 8].try_into().unwrap()) as usize;
        let raw = &data[offset + 8..offset + 8 + n];
        let ty = a.attribute("type").unwrap().to_string();
        let values: Vec<f64> = raw
            .chunks_exact(8)
            .map(|c| {
                let b: [u8; 8] = c.try_into().unwrap();
                match ty.as_str() {
                    "Float64" => f64::from_le_bytes(b),
                    "Int64" => i64::from_le_bytes(b) as f64,
                    other => panic!("type {other}"),
                }
            })
            .collect();
        let comps = a
            .attribute("NumberOfComponents")
            .map_or(1, |c| c.parse().unwrap());
        arrays.push((
            a.parent().unwrap().tag_name().name().to_string(),
            a.attribute("Name").unwrap_or("").to_string(),
            ty,
            comps,
            values,
        ));
    }
    Frame { head, arrays }
}

impl Frame {
    fn get(&self, name: &str) -> &[f64] {
        &self.arrays.iter().find(|a| a.1 == name).unwrap().4
    }
}

#[test]
fn vtk_series_decodes_and_counts_match() {
    let mut w = World::new(&Params::default(), &cubic_tetrahedral(2e-3)).unwrap();
    let dir = std::env::temp_dir().join(format!("agg-vtk-test-{}", std::process::id()));
    let mut series = VtkSeries::create(&dir).unwrap();
    series.write_frame(&w).unwrap();
    w.advance(
        0.02,
        &PlatenPath::LinearTo {
            displacement_m: 0.04e-3,
        },
    )
    .unwrap();
    series.write_frame(&w).unwrap();
    let f = decode(&std::fs::read(dir.join("agglomerate_000001.vtp")).unwrap());
    assert!(f.head.contains("NumberOfPoints=\"91\""));
    assert!(f.head.contains("NumberOfLines=\"128\""));
    for (parent, name, _, comps, values) in &f.arrays {
        let expected = match (parent.as_str(), name.as_str()) {
            ("Points", _) | ("PointData", _) => 91 * comps,
            ("CellData", _) => 128,
            ("Lines", "connectivity") => 256,
            ("Lines", "offsets") => 128,
            other => panic!("unexpected array {other:?}"),
        };
        assert_eq!(values.len(), expected, "{parent} {name}");
    }
    // Cell values equal the per-bond CSV (compressive stress column 7, gap strain column 12).
    let csv = bonds_csv(&w);
    let column = |c: usize| -> Vec<f64> {
        csv.lines()
            .skip(1)
            .map(|l| l.split(',').nth(c).unwrap().parse().unwrap())
            .collect()
    };
    assert_eq!(f.get("compressive_stress_pa"), column(7).as_slice());
    assert_eq!(f.get("gap_strain"), column(12).as_slice());
    assert_eq!(f.get("quadratic_mean_stress_pa"), column(13).as_slice());
    assert!(f.get("compressive_stress_pa").iter().any(|v| *v != 0.0));
    // Ids: particles 0..91, one fragment, bond radius r_b = 0.65 x 2 mm (SPEC.md).
    assert_eq!(f.get("particle_id")[90], 90.0);
    assert!(f.get("fragment_id").iter().all(|&id| id == 0.0));
    assert!(f
        .get("bond_radius_m")
        .iter()
        .all(|&r| (r - 1.3e-3).abs() < 1e-15));
    let pvd = std::fs::read_to_string(dir.join("agglomerate.pvd")).unwrap();
    let doc = roxmltree::Document::parse(&pvd).unwrap();
    let names: Vec<_> = doc
        .descendants()
        .filter(|n| n.has_tag_name("DataSet"))
        .map(|n| n.attribute("name").unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "agglomerate",
            "platens",
            "contacts",
            "agglomerate",
            "platens",
            "contacts"
        ]
    );
    decode(&std::fs::read(dir.join("platens_000001.vtp")).unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A broken bond is not drawn; the two halves of a broken doublet are two fragments; the
/// platens keep the size of the initial footprint (2 x 2 mm wide doublet, margin a quarter
/// of it on each side: x from -3 to 3 mm) after a particle has flown 0.1 m sideways.
#[test]
fn broken_bonds_are_dropped_and_platens_keep_their_size() {
    let p = Params::default();
    let mut w = World::new(&p, &doublet(2e-3, 0.25e-3)).unwrap();
    w.set_platens_enabled(false);
    w.particles_mut().position_m[1] += Vector3::new(0.1, 0.0, 0.0);
    w.evaluate_forces();
    assert_eq!(w.observables().broken_bonds, 1);
    let f = decode(&agglomerate_vtp(&w));
    assert!(f.head.contains("NumberOfLines=\"0\""));
    assert_eq!(f.get("fragment_id"), &[0.0, 1.0]);
    let pl = decode(&platens_vtp(&w));
    let xs: Vec<f64> = pl.get("position_m").iter().step_by(3).copied().collect();
    let (lo, hi) = xs
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &x| (lo.min(x), hi.max(x)));
    assert!(
        (lo + 3e-3).abs() < 1e-12 && (hi - 3e-3).abs() < 1e-12,
        "{lo} {hi}"
    );
}

/// The contact-force network of a doublet pressed between the platens (0.05 mm at 2 mm/s):
/// two contacts, one per platen, drawn from each particle centre to a point on its platen,
/// whose normal forces are the platen reactions (each platen touches one particle only, so
/// its reaction is that contact's normal force; rtol 1e-9: the export re-evaluates the
/// dashpot with the end-of-step velocities, which for this slow, symmetric doublet differ
/// from those of the step's force evaluation far less), and no tangential force.
#[test]
fn contact_network_of_a_doublet_between_platens() {
    let p = Params::default();
    let mut w = World::new(&p, &doublet(2e-3, 0.25e-3)).unwrap();
    w.advance(
        0.025,
        &PlatenPath::LinearTo {
            displacement_m: 0.05e-3,
        },
    )
    .unwrap();
    let o = w.observables();
    let f = decode(&contacts_vtp(&w));
    assert!(f.head.contains("NumberOfPoints=\"4\""), "{}", f.head);
    assert!(f.head.contains("NumberOfLines=\"2\""));
    let kinds = f.get("kind");
    let normal = f.get("normal_force_n");
    let tangential = f.get("tangential_force_n");
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
    for (k, n) in kinds.iter().zip(normal) {
        let reaction = if *k == 1.0 {
            o.bottom_reaction_force_n
        } else {
            assert_eq!(*k, 2.0);
            o.reaction_force_n
        };
        assert!(close(*n, reaction), "{n} vs {reaction}");
    }
    assert!(o.reaction_force_n > 1.0);
    assert!(tangential
        .iter()
        .all(|t| t.abs() < 1e-9 * o.reaction_force_n));
    // Each line ends on its platen: the added points lie at the platens' heights.
    let z: Vec<f64> = f
        .get("position_m")
        .iter()
        .skip(2)
        .step_by(3)
        .copied()
        .collect();
    let pl = w.platens();
    assert!((z[2] - pl.bottom_z_m).abs() < 1e-15 || (z[2] - pl.top_z_m()).abs() < 1e-15);
    assert!((z[2] - z[3]).abs() > 4e-3);
}
