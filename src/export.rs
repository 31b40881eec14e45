//! Export of the simulation state for visualisation and post-processing: a ParaView-readable
//! VTK XML time series (binary `.vtp` frames, raw appended data, indexed by a `.pvd` file
//! with named parts) and per-bond CSV tables.
//!
//! Owns: file formats and file writing. Reads the [`World`] only through its public reports.

use std::fmt::Write as _;
use std::io;
use std::path::{Path, PathBuf};

use crate::model::{BondReport, ContactPartner, World};
use crate::structure::cluster_labels;

/// A VTK XML PolyData file being built: the XML head and its appended binary block (raw
/// encoding, little-endian, each array preceded by its byte count as a UInt64).
struct Vtp {
    xml: String,
    data: Vec<u8>,
}

impl Vtp {
    fn new() -> Self {
        Self {
            xml: String::from(
                "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" \
                 byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<PolyData>\n",
            ),
            data: Vec::new(),
        }
    }

    /// Appends a Float64 array of `components` values per tuple.
    fn array(&mut self, name: &str, components: usize, values: &[f64]) {
        self.appended(
            "Float64",
            name,
            components,
            values.iter().map(|v| v.to_le_bytes()),
        );
    }

    fn int_array(&mut self, name: &str, values: &[i64]) {
        self.appended("Int64", name, 1, values.iter().map(|v| v.to_le_bytes()));
    }

    /// The DataArray element of an appended array of 8-byte values, and its block (a UInt64
    /// byte count, then the little-endian values) in the appended data.
    fn appended(
        &mut self,
        vtk_type: &str,
        name: &str,
        components: usize,
        values: impl ExactSizeIterator<Item = [u8; 8]>,
    ) {
        let _ = writeln!(
            self.xml,
            "<DataArray type=\"{vtk_type}\" Name=\"{name}\" NumberOfComponents=\"{components}\" \
             format=\"appended\" offset=\"{}\"/>",
            self.data.len()
        );
        self.data
            .extend_from_slice(&(8 * values.len() as u64).to_le_bytes());
        for v in values {
            self.data.extend_from_slice(&v);
        }
    }

    fn finish(mut self) -> Vec<u8> {
        self.xml
            .push_str("</Piece>\n</PolyData>\n<AppendedData encoding=\"raw\">\n_");
        let mut out = self.xml.into_bytes();
        out.extend_from_slice(&self.data);
        out.extend_from_slice(b"\n</AppendedData>\n</VTKFile>\n");
        out
    }
}

/// Writes one VTK XML PolyData frame of the agglomerate (binary, raw appended): particles as
/// points (particle id, fragment id, radius, displacement, velocity, angular velocity) and
/// the intact bonds as line cells (bond id, sigma_Cmax, sigma_Tmax, tau_max, the
/// quadratic-mean stress, bond strain, gap strain, bond radius), all SI. Broken bonds are
/// left out: they carry no load, and their "strain" is only the distance of two fragments.
pub fn agglomerate_vtp(world: &World) -> Vec<u8> {
    let particles = world.particle_reports();
    let all_bonds = world.bond_reports();
    let bonds: Vec<(usize, &BondReport)> = all_bonds
        .iter()
        .enumerate()
        .filter(|(_, b)| b.intact)
        .collect();
    let (_, labels) = cluster_labels(particles.len(), bonds.iter().map(|(_, b)| (b.i, b.j)));
    // Fragment ids 0, 1, ... in order of each fragment's first particle.
    let mut ids = vec![usize::MAX; particles.len()];
    let mut next = 0;
    let fragment: Vec<f64> = labels
        .iter()
        .map(|&root| {
            if ids[root] == usize::MAX {
                ids[root] = next;
                next += 1;
            }
            ids[root] as f64
        })
        .collect();
    let mut v = Vtp::new();
    let _ = writeln!(
        v.xml,
        "<Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">",
        particles.len(),
        bonds.len()
    );
    let flat3 = |f: &dyn Fn(&crate::model::ParticleReport) -> [f64; 3]| -> Vec<f64> {
        particles.iter().flat_map(f).collect()
    };
    v.xml.push_str("<Points>\n");
    v.array("position_m", 3, &flat3(&|p| p.position_m.into()));
    v.xml
        .push_str("</Points>\n<PointData Scalars=\"radius_m\">\n");
    v.int_array(
        "particle_id",
        &(0..particles.len() as i64).collect::<Vec<_>>(),
    );
    v.array("fragment_id", 1, &fragment);
    v.array(
        "radius_m",
        1,
        &particles.iter().map(|p| p.radius_m).collect::<Vec<_>>(),
    );
    v.array("displacement_m", 3, &flat3(&|p| p.displacement_m.into()));
    v.array("velocity_m_s", 3, &flat3(&|p| p.velocity_m_s.into()));
    v.array(
        "angular_velocity_rad_s",
        3,
        &flat3(&|p| p.angular_velocity_rad_s.into()),
    );
    v.xml
        .push_str("</PointData>\n<CellData Scalars=\"quadratic_mean_stress_pa\">\n");
    let cell =
        |f: fn(&BondReport) -> f64| -> Vec<f64> { bonds.iter().map(|(_, b)| f(b)).collect() };
    v.int_array(
        "bond_id",
        &bonds.iter().map(|(k, _)| *k as i64).collect::<Vec<_>>(),
    );
    v.array(
        "compressive_stress_pa",
        1,
        &cell(|b| b.compressive_stress_pa),
    );
    v.array("tensile_stress_pa", 1, &cell(|b| b.tensile_stress_pa));
    v.array("shear_stress_pa", 1, &cell(|b| b.shear_stress_pa));
    v.array(
        "quadratic_mean_stress_pa",
        1,
        &cell(|b| b.quadratic_mean_stress_pa),
    );
    v.array("bond_strain", 1, &cell(|b| b.strain));
    v.array("gap_strain", 1, &cell(|b| b.gap_strain.unwrap_or(f64::NAN)));
    v.array("bond_radius_m", 1, &cell(|b| b.radius_m));
    v.array("intact", 1, &cell(|b| f64::from(u8::from(b.intact))));
    v.xml.push_str("</CellData>\n<Lines>\n");
    v.int_array(
        "connectivity",
        &bonds
            .iter()
            .flat_map(|(_, b)| [b.i as i64, b.j as i64])
            .collect::<Vec<_>>(),
    );
    v.int_array(
        "offsets",
        &(1..=bonds.len() as i64).map(|k| 2 * k).collect::<Vec<_>>(),
    );
    v.xml.push_str("</Lines>\n");
    v.finish()
}

/// One VTK XML PolyData frame of the two platens (binary, raw appended) as squares centred
/// on the agglomerate's initial footprint, half as wide again as it on each side (the size
/// is fixed by the initial particle positions, so scattered fragments do not grow it), with
/// a cell value `reaction_force_n`.
pub fn platens_vtp(world: &World) -> Vec<u8> {
    let particles = world.particle_reports();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &particles {
        let initial = p.position_m - p.displacement_m;
        for k in 0..2 {
            lo[k] = lo[k].min(initial[k] - p.radius_m);
            hi[k] = hi[k].max(initial[k] + p.radius_m);
        }
    }
    let margin = 0.25 * (hi[0] - lo[0]).max(hi[1] - lo[1]);
    let (x0, x1, y0, y1) = (
        lo[0] - margin,
        hi[0] + margin,
        lo[1] - margin,
        hi[1] + margin,
    );
    let pl = world.platens();
    let o = world.observables();
    let mut v = Vtp::new();
    v.xml.push_str("<Piece NumberOfPoints=\"8\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"2\">\n<Points>\n");
    let mut points = Vec::with_capacity(24);
    for z in [pl.bottom_z_m, pl.top_z_m()] {
        for (x, y) in [(x0, y0), (x1, y0), (x1, y1), (x0, y1)] {
            points.extend_from_slice(&[x, y, z]);
        }
    }
    v.array("position_m", 3, &points);
    v.xml
        .push_str("</Points>\n<CellData Scalars=\"reaction_force_n\">\n");
    v.array(
        "reaction_force_n",
        1,
        &[o.bottom_reaction_force_n, o.reaction_force_n],
    );
    v.xml.push_str("</CellData>\n<Polys>\n");
    v.int_array("connectivity", &[0, 1, 2, 3, 4, 5, 6, 7]);
    v.int_array("offsets", &[4, 8]);
    v.xml.push_str("</Polys>\n");
    v.finish()
}

/// One VTK XML PolyData frame of the contact-force network (binary, raw appended): points
/// are the particle centres followed by one point per platen contact (on the platen), each
/// active contact a line cell (particle to particle, or particle to its platen point) with
/// the cell arrays `normal_force_n`, `tangential_force_n` and `kind` (0 particle-particle,
/// 1 bottom platen, 2 top platen).
pub fn contacts_vtp(world: &World) -> Vec<u8> {
    let particles = world.particle_reports();
    let contacts = world.contact_reports();
    let mut points: Vec<f64> = particles
        .iter()
        .flat_map(|p| <[f64; 3]>::from(p.position_m))
        .collect();
    let mut connectivity = Vec::with_capacity(2 * contacts.len());
    let mut kind = Vec::with_capacity(contacts.len());
    for c in &contacts {
        connectivity.push(c.i as i64);
        match c.partner {
            ContactPartner::Particle(j) => {
                connectivity.push(j as i64);
                kind.push(0.0);
            }
            platen => {
                connectivity.push((points.len() / 3) as i64);
                points.extend_from_slice(&<[f64; 3]>::from(c.point_m));
                kind.push(if platen == ContactPartner::BottomPlaten {
                    1.0
                } else {
                    2.0
                });
            }
        }
    }
    let mut v = Vtp::new();
    let _ = writeln!(
        v.xml,
        "<Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n<Points>",
        points.len() / 3,
        contacts.len()
    );
    v.array("position_m", 3, &points);
    v.xml
        .push_str("</Points>\n<CellData Scalars=\"normal_force_n\">\n");
    let cell = |f: fn(&crate::model::ContactReport) -> f64| -> Vec<f64> {
        contacts.iter().map(f).collect()
    };
    v.array("normal_force_n", 1, &cell(|c| c.normal_force_n));
    v.array("tangential_force_n", 1, &cell(|c| c.tangential_force_n));
    v.array("kind", 1, &kind);
    v.xml.push_str("</CellData>\n<Lines>\n");
    v.int_array("connectivity", &connectivity);
    v.int_array(
        "offsets",
        &(1..=contacts.len() as i64)
            .map(|k| 2 * k)
            .collect::<Vec<_>>(),
    );
    v.xml.push_str("</Lines>\n");
    v.finish()
}

/// A VTK time series in a folder: frames `agglomerate_NNNNNN.vtp`, `platens_NNNNNN.vtp` and
/// `contacts_NNNNNN.vtp` indexed by `agglomerate.pvd` (parts 0 `agglomerate`, 1 `platens`,
/// 2 `contacts`).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct VtkSeries {
    /// Output folder.
    pub dir: PathBuf,
    /// (time in s, frame number) of the frames written so far.
    pub frames: Vec<(f64, usize)>,
}

impl VtkSeries {
    /// A series writing into `dir` (created if needed).
    pub fn create(dir: &Path) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            frames: Vec::new(),
        })
    }

    /// Writes a frame of the current state and rewrites the `.pvd` index.
    pub fn write_frame(&mut self, world: &World) -> io::Result<()> {
        let k = self.frames.len();
        std::fs::write(
            self.dir.join(format!("agglomerate_{k:06}.vtp")),
            agglomerate_vtp(world),
        )?;
        std::fs::write(
            self.dir.join(format!("platens_{k:06}.vtp")),
            platens_vtp(world),
        )?;
        std::fs::write(
            self.dir.join(format!("contacts_{k:06}.vtp")),
            contacts_vtp(world),
        )?;
        self.frames.push((world.time_s(), k));
        let mut pvd = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\">\n<Collection>\n");
        for &(t, k) in &self.frames {
            let _ = writeln!(
                pvd,
                "<DataSet timestep=\"{t:e}\" part=\"0\" name=\"agglomerate\" file=\"agglomerate_{k:06}.vtp\"/>"
            );
            let _ = writeln!(
                pvd,
                "<DataSet timestep=\"{t:e}\" part=\"1\" name=\"platens\" file=\"platens_{k:06}.vtp\"/>"
            );
            let _ = writeln!(
                pvd,
                "<DataSet timestep=\"{t:e}\" part=\"2\" name=\"contacts\" file=\"contacts_{k:06}.vtp\"/>"
            );
        }
        pvd.push_str("</Collection>\n</VTKFile>\n");
        std::fs::write(self.dir.join("agglomerate.pvd"), pvd)
    }
}

/// Per-bond CSV table of the current state (one row per bond, SI units in the header).
pub fn bonds_csv(world: &World) -> String {
    let mut s = String::from(
        "bond,i,j,intact,length_m,current_length_m,bond_strain,compressive_stress_pa,tensile_stress_pa,shear_stress_pa,axial_force_n,gap_m,gap_strain,quadratic_mean_stress_pa\n",
    );
    for (k, b) in world.bond_reports().iter().enumerate() {
        let _ = writeln!(
            s,
            "{k},{},{},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{:e}",
            b.i,
            b.j,
            u8::from(b.intact),
            b.length_m,
            b.current_length_m,
            b.strain,
            b.compressive_stress_pa,
            b.tensile_stress_pa,
            b.shear_stress_pa,
            b.loads.axial_n,
            b.gap_m,
            b.gap_strain.map_or(String::new(), |e| format!("{e:e}")),
            b.quadratic_mean_stress_pa
        );
    }
    s
}
