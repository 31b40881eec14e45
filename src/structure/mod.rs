//! Agglomerate structures: the built-in generators (`doublet`, `cubic_tetrahedral`,
//! `spherical_random`, `diamond_block_N`) and the CSV structure file loader (SPEC.md
//! section 7).
//!
//! Owns: particle centres and radii before the simulation starts, and an optional explicit
//! bond list. Does not create bonds' mechanical state (that is [`crate::model::World`]'s job).

mod cubic;
mod file;
mod spherical;

use std::collections::HashMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

pub use cubic::{cubic_tetrahedral, diamond_block, CUBIC_NEAREST_NEIGHBOUR_M};
pub use file::{parse_structure_csv, write_structure_csv};
pub use spherical::spherical_random;

/// Default bonding contact radius of the cubic structure (m), SPEC.md section 2.
pub const CUBIC_CONTACT_RADIUS_M: f64 = 2.15e-3;
/// Default bonding contact radius of the spherical structure (m), SPEC.md section 2.
pub const SPHERICAL_CONTACT_RADIUS_M: f64 = 2.28e-3;

/// Why a structure could not be built or loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StructureError {
    /// Not a built-in name and not a readable file.
    #[error("unknown structure `{0}`: expected cubic_tetrahedral, spherical_random, doublet, diamond_block_N (N = 1 ... {MAX_DIAMOND_BLOCK_CELLS}) or a path to a .csv file")]
    UnknownName(String),
    /// `diamond_block_N` with an N that is not a whole number in 1 ..= [`MAX_DIAMOND_BLOCK_CELLS`].
    #[error("structure `{name}`: the number of lattice cells per edge must be a whole number from 1 to {MAX_DIAMOND_BLOCK_CELLS} ({MAX_DIAMOND_BLOCK_CELLS} gives about 10^6 particles, 1 kB each), not `{cells}`")]
    BadBlockSize {
        /// The name as given.
        name: String,
        /// What follows `diamond_block_`.
        cells: String,
    },
    /// The structure file could not be read.
    #[error("cannot read structure file {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's message.
        message: String,
    },
    /// A line of the structure file is malformed.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file (or `<input>`).
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong with the line.
        message: String,
    },
    /// The structure has no particles.
    #[error("structure `{0}` has no particles")]
    Empty(String),
    /// Two particles overlap.
    #[error("structure `{name}`: particles {i} and {j} overlap (centre distance {distance_m:e} m < sum of radii {sum_radii_m:e} m)")]
    Overlap {
        /// Structure name.
        name: String,
        /// First particle (0-based).
        i: usize,
        /// Second particle (0-based).
        j: usize,
        /// Their centre distance (m).
        distance_m: f64,
        /// The sum of their radii (m).
        sum_radii_m: f64,
    },
    /// An explicit bond names a particle that does not exist or bonds a particle to itself.
    #[error(
        "structure `{name}`: bond {bond} joins particles {i} and {j}, which is invalid ({reason})"
    )]
    BadBond {
        /// Structure name.
        name: String,
        /// Bond index (0-based).
        bond: usize,
        /// First particle.
        i: usize,
        /// Second particle.
        j: usize,
        /// Why.
        reason: &'static str,
    },
    /// The generator could not satisfy its constraints.
    #[error("structure `{name}`: {message}")]
    Generation {
        /// Structure name.
        name: String,
        /// What failed.
        message: String,
    },
}

/// Particle centres and radii of an agglomerate, plus an optional explicit bond list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Structure {
    /// Name (built-in name or file path) for messages and state checks.
    pub name: String,
    /// Particle centres (m).
    pub centres_m: Vec<Vector3<f64>>,
    /// Particle radii (m).
    pub radii_m: Vec<f64>,
    /// Explicit bonds (0-based particle index pairs); `None` = bond by the contact-radius rule.
    pub bonds: Option<Vec<(usize, usize)>>,
    /// Contact radius (m) used when the parameter `bond_contact_radius` is 0.
    pub default_contact_radius_m: f64,
}

/// The parameters the structure generators need (a subset of the model's parameters, which
/// convert into it), so that this module does not depend on the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StructureParams {
    /// Primary particle radius r_p (m); also the radius of file rows without one.
    pub particle_radius_m: f64,
    /// Surface gap of the `doublet` structure (m).
    pub doublet_gap_m: f64,
    /// Seed of the random generators (spherical packing).
    pub seed: u64,
}

/// Which structure to build.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum StructureKind {
    /// Two particles on the z axis with a surface gap `doublet_gap`.
    Doublet,
    /// The 91-particle diamond-lattice cube.
    CubicTetrahedral,
    /// 120 particles, random dense packing spread to a 0.25 mm mean gap.
    SphericalRandom,
    /// `diamond_block_N`: the cube's diamond lattice with N cells per edge (N = 2 is
    /// `cubic_tetrahedral`), about 8 N^3 particles.
    DiamondBlock(usize),
    /// A CSV structure file.
    File(PathBuf),
}

impl StructureKind {
    /// Parses a structure name: a built-in name, or else a file path. Relative paths are
    /// resolved against `base_dir` when given (the FMU's resources folder).
    pub fn parse(name: &str, base_dir: Option<&Path>) -> Result<Self, StructureError> {
        match name.trim() {
            "doublet" => Ok(Self::Doublet),
            "cubic_tetrahedral" | "" => Ok(Self::CubicTetrahedral),
            "spherical_random" => Ok(Self::SphericalRandom),
            other if other.starts_with(DIAMOND_BLOCK_PREFIX) => {
                let cells = &other[DIAMOND_BLOCK_PREFIX.len()..];
                match cells.parse::<usize>() {
                    // Only the canonical decimal form (no sign, no leading zeros).
                    Ok(n)
                        if (1..=MAX_DIAMOND_BLOCK_CELLS).contains(&n) && cells == n.to_string() =>
                    {
                        Ok(Self::DiamondBlock(n))
                    }
                    _ => Err(StructureError::BadBlockSize {
                        name: other.to_string(),
                        cells: cells.to_string(),
                    }),
                }
            }
            other => {
                let path = PathBuf::from(other);
                let looks_like_path =
                    other.contains('/') || other.contains('\\') || path.extension().is_some();
                if !looks_like_path {
                    return Err(StructureError::UnknownName(other.to_string()));
                }
                let resolved = match base_dir {
                    Some(dir) if path.is_relative() => dir.join(path),
                    _ => path,
                };
                Ok(Self::File(resolved))
            }
        }
    }

    /// Builds the structure with the geometric parameters of `params` (a
    /// [`StructureParams`], or the model's `&Params`).
    pub fn build(&self, params: impl Into<StructureParams>) -> Result<Structure, StructureError> {
        let params: StructureParams = params.into();
        let s = match self {
            Self::Doublet => doublet(params.particle_radius_m, params.doublet_gap_m),
            Self::CubicTetrahedral => cubic_tetrahedral(params.particle_radius_m),
            Self::SphericalRandom => spherical_random(params.particle_radius_m, params.seed)?,
            Self::DiamondBlock(cells) => {
                diamond_block(*cells, CUBIC_NEAREST_NEIGHBOUR_M, params.particle_radius_m)
            }
            Self::File(path) => {
                let text = std::fs::read(path).map_err(|e| StructureError::Io {
                    path: path.display().to_string(),
                    message: e.to_string(),
                })?;
                let text = String::from_utf8(text).map_err(|e| StructureError::Parse {
                    path: path.display().to_string(),
                    line: 1 + e.as_bytes()[..e.utf8_error().valid_up_to()]
                        .iter()
                        .filter(|&&b| b == b'\n')
                        .count(),
                    message: "not UTF-8 text".to_string(),
                })?;
                let name = path.display().to_string();
                let (s, lines) = file::parse_with_lines(&text, &name, params.particle_radius_m)?;
                // An overlap in a file is reported at the lines of the two particle rows.
                return match s.check_no_overlap() {
                    Err(StructureError::Overlap {
                        i,
                        j,
                        distance_m,
                        sum_radii_m,
                        ..
                    }) => Err(StructureError::Parse {
                        path: name,
                        line: lines[j],
                        message: format!(
                            "this particle (row {j}) overlaps the particle on line {} (row {i}): \
                             centre distance {distance_m:e} m < sum of radii {sum_radii_m:e} m",
                            lines[i]
                        ),
                    }),
                    other => other.map(|()| s),
                };
            }
        };
        s.check_no_overlap()?;
        Ok(s)
    }
}

/// Name prefix of the built-in diamond lattice blocks, `diamond_block_N`.
pub const DIAMOND_BLOCK_PREFIX: &str = "diamond_block_";

/// Largest N of `diamond_block_N`: 8 N^3 + 6 N^2 + ... = 1,015,... particles at N = 50
/// (about 1 kB of state each, so 1 GB), the upper end of the sizes the model is meant for.
pub const MAX_DIAMOND_BLOCK_CELLS: usize = 50;

/// Two particles of radius `radius_m` on the z axis with surface gap `gap_m`, centred on 0.
pub fn doublet(radius_m: f64, gap_m: f64) -> Structure {
    let half = radius_m + 0.5 * gap_m;
    Structure {
        name: "doublet".to_string(),
        centres_m: vec![Vector3::new(0.0, 0.0, -half), Vector3::new(0.0, 0.0, half)],
        radii_m: vec![radius_m; 2],
        bonds: None,
        default_contact_radius_m: half,
    }
}

/// Cell index of coordinate `x` on a grid of cell size `cell`, clamped to +-2^52 so that a
/// neighbouring index never overflows (far-away or absurdly scaled coordinates share the
/// outermost cells, which stays correct: a cell is never smaller than the cutoff).
fn cell_index(x: f64, cell: f64) -> i64 {
    const LIMIT: f64 = (1u64 << 52) as f64;
    let c = (x / cell).floor();
    if c.is_nan() {
        0
    } else {
        c.clamp(-LIMIT, LIMIT) as i64
    }
}

/// Visits every pair (i < j) of centres closer than or at `cutoff` on a cell grid, in a fixed
/// order, with their distance; stops at the first `Break` and returns its value.
pub(crate) fn visit_pairs_within<B>(
    centres: &[Vector3<f64>],
    cutoff: f64,
    mut visit: impl FnMut(usize, usize, f64) -> ControlFlow<B>,
) -> Option<B> {
    let cell = |p: &Vector3<f64>| {
        (
            cell_index(p.x, cutoff),
            cell_index(p.y, cutoff),
            cell_index(p.z, cutoff),
        )
    };
    let mut grid: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in centres.iter().enumerate() {
        grid.entry(cell(p)).or_default().push(i);
    }
    for (i, p) in centres.iter().enumerate() {
        let (cx, cy, cz) = cell(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = grid.get(&(cx + dx, cy + dy, cz + dz)) else {
                        continue;
                    };
                    for &j in list {
                        if j <= i {
                            continue;
                        }
                        let d = (centres[j] - p).norm();
                        if d <= cutoff {
                            if let ControlFlow::Break(b) = visit(i, j, d) {
                                return Some(b);
                            }
                        }
                    }
                }
            }
        }
    }
    None
}

/// Every pair (i < j) of centres within `cutoff`, sorted; `Err(limit)` once there would be
/// more than `limit` (so that an absurd cutoff cannot exhaust memory).
pub(crate) fn pairs_within_limited(
    centres: &[Vector3<f64>],
    cutoff: f64,
    limit: usize,
) -> Result<Vec<(usize, usize)>, usize> {
    let mut out = Vec::new();
    let overflow = visit_pairs_within(centres, cutoff, |i, j, _| {
        if out.len() == limit {
            return ControlFlow::Break(limit);
        }
        out.push((i, j));
        ControlFlow::Continue(())
    });
    if let Some(limit) = overflow {
        return Err(limit);
    }
    out.sort_unstable();
    Ok(out)
}

/// Every pair (i < j) of centres within `cutoff`, sorted (for generated structures, whose
/// pair count is bounded by construction).
pub(crate) fn pairs_within(centres: &[Vector3<f64>], cutoff: f64) -> Vec<(usize, usize)> {
    pairs_within_limited(centres, cutoff, usize::MAX).unwrap_or_default()
}

/// Most bonds the contact-radius rule may create per particle (a dense packing has about
/// 12 neighbours; far more means the contact radius is absurd for the structure).
pub const MAX_BONDS_PER_PARTICLE: usize = 64;

impl Structure {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.centres_m.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.centres_m.is_empty()
    }

    /// Refuses overlapping particles (centre distance below the sum of the radii). Stops at
    /// the first overlapping pair, so that many coincident particles cost no more than one.
    pub fn check_no_overlap(&self) -> Result<(), StructureError> {
        if self.is_empty() {
            return Err(StructureError::Empty(self.name.clone()));
        }
        let r_max = self.radii_m.iter().cloned().fold(0.0, f64::max);
        let overlap = visit_pairs_within(&self.centres_m, 2.0 * r_max, |i, j, d| {
            let s = self.radii_m[i] + self.radii_m[j];
            // A relative tolerance keeps exactly touching particles (gap 0) legal.
            if d < s * (1.0 - 1e-9) {
                ControlFlow::Break(StructureError::Overlap {
                    name: self.name.clone(),
                    i,
                    j,
                    distance_m: d,
                    sum_radii_m: s,
                })
            } else {
                ControlFlow::Continue(())
            }
        });
        overlap.map_or(Ok(()), Err)
    }

    /// The bond list: the explicit one, or every pair with centre distance at most twice the
    /// contact radius (SPEC.md section 2). `contact_radius_m` = 0 selects the default. An
    /// empty list is valid (unbonded particles interact by contact only);
    /// [`Self::connectivity_warnings`] says so to the user.
    pub fn bond_pairs(&self, contact_radius_m: f64) -> Result<Vec<(usize, usize)>, StructureError> {
        let bonds = match &self.bonds {
            Some(list) => {
                let mut seen = std::collections::HashSet::new();
                for (b, &(i, j)) in list.iter().enumerate() {
                    let bad = |reason| StructureError::BadBond {
                        name: self.name.clone(),
                        bond: b,
                        i,
                        j,
                        reason,
                    };
                    if i >= self.len() || j >= self.len() {
                        return Err(bad("no such particle"));
                    }
                    if i == j {
                        return Err(bad("a particle bonded to itself"));
                    }
                    if !seen.insert((i.min(j), i.max(j))) {
                        return Err(bad("duplicate bond"));
                    }
                }
                list.clone()
            }
            None => {
                let rc = if contact_radius_m > 0.0 {
                    contact_radius_m
                } else {
                    self.default_contact_radius_m
                };
                // A tiny relative tolerance so that lattice distances equal to 2 rc bond.
                let limit = MAX_BONDS_PER_PARTICLE * self.len();
                pairs_within_limited(&self.centres_m, 2.0 * rc * (1.0 + 1e-9), limit).map_err(
                    |limit| StructureError::Generation {
                        name: self.name.clone(),
                        message: format!(
                            "the contact radius {rc:e} m would create more than {limit} bonds \
                             ({MAX_BONDS_PER_PARTICLE} per particle): check bond_contact_radius"
                        ),
                    },
                )?
            }
        };
        Ok(bonds)
    }

    /// Warnings about how the particles are connected by `bonds` (the list from
    /// [`Self::bond_pairs`]): no bond at all, particles without any bond (how many, and which,
    /// 0-based), and more than one cluster (how many). Empty for one connected agglomerate.
    pub fn connectivity_warnings(&self, bonds: &[(usize, usize)]) -> Vec<String> {
        /// Most particle indices named in the loose-particle warning.
        const MAX_NAMED: usize = 20;
        let n = self.len();
        if bonds.is_empty() {
            return vec![format!(
                "structure `{}` has no bonds (check the bond contact radius): its {n} particles \
                 interact by contact only",
                self.name
            )];
        }
        let mut warnings = Vec::new();
        let mut bonded = vec![false; n];
        for &(i, j) in bonds {
            bonded[i] = true;
            bonded[j] = true;
        }
        let loose: Vec<usize> = (0..n).filter(|&i| !bonded[i]).collect();
        if !loose.is_empty() {
            let mut names: Vec<String> = loose
                .iter()
                .take(MAX_NAMED)
                .map(|i| i.to_string())
                .collect();
            if loose.len() > MAX_NAMED {
                names.push(format!("and {} more", loose.len() - MAX_NAMED));
            }
            warnings.push(format!(
                "structure `{}`: {} of {n} particles have no bond (0-based particle {}: {})",
                self.name,
                loose.len(),
                if loose.len() == 1 { "index" } else { "indices" },
                names.join(", ")
            ));
        }
        let clusters = count_clusters(n, bonds.iter().copied());
        if clusters > 1 {
            warnings.push(format!(
                "structure `{}` consists of {clusters} separate clusters (groups of particles \
                 not bonded to each other), not one agglomerate",
                self.name
            ));
        }
        warnings
    }
}

/// Connected clusters of `n` nodes joined by `edges` (union-find): the number of clusters
/// and, for every node, a cluster label in `0..n` (the index of the cluster's root node).
pub fn cluster_labels(
    n: usize,
    edges: impl IntoIterator<Item = (usize, usize)>,
) -> (usize, Vec<usize>) {
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    let mut clusters = n;
    for (a, b) in edges {
        let ra = find(&mut parent, a);
        let rb = find(&mut parent, b);
        if ra != rb {
            parent[ra] = rb;
            clusters -= 1;
        }
    }
    let labels = (0..n).map(|x| find(&mut parent, x)).collect();
    (clusters, labels)
}

/// Number of connected clusters of `n` nodes joined by `edges`.
pub fn count_clusters(n: usize, edges: impl IntoIterator<Item = (usize, usize)>) -> usize {
    cluster_labels(n, edges).0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doublet_geometry() {
        let s = doublet(2e-3, 0.25e-3);
        let d = (s.centres_m[1] - s.centres_m[0]).norm();
        assert!((d - 4.25e-3).abs() < 1e-15);
        assert_eq!(s.bond_pairs(0.0).unwrap(), vec![(0, 1)]);
    }

    #[test]
    fn parse_names() {
        assert_eq!(
            StructureKind::parse("doublet", None).unwrap(),
            StructureKind::Doublet
        );
        assert!(matches!(
            StructureKind::parse("cube", None),
            Err(StructureError::UnknownName(_))
        ));
        assert_eq!(
            StructureKind::parse("a.csv", Some(Path::new("/r"))).unwrap(),
            StructureKind::File(PathBuf::from("/r/a.csv"))
        );
    }

    /// `diamond_block_2` is `cubic_tetrahedral` itself: the same particles (bit for bit),
    /// radii and bonds, 91 and 128 (SPEC.md section 7).
    #[test]
    fn diamond_block_2_is_the_cube() {
        let p = StructureParams {
            particle_radius_m: 2e-3,
            doublet_gap_m: 0.25e-3,
            seed: 1,
        };
        let kind = StructureKind::parse("diamond_block_2", None).unwrap();
        assert_eq!(kind, StructureKind::DiamondBlock(2));
        let block = kind.build(p).unwrap();
        let cube = StructureKind::CubicTetrahedral.build(p).unwrap();
        assert_eq!(block, cube);
        let bonds = block.bond_pairs(0.0).unwrap();
        assert_eq!(bonds, cube.bond_pairs(0.0).unwrap());
        assert_eq!((block.len(), bonds.len()), (91, 128));
    }

    /// Counts by hand from the lattice rule, for N cells per edge (coordinates in units of
    /// a/2): FCC sites (i, j, k) in 0..=2N with an even sum, ((2N+1)^3 + 1) / 2 of them; the
    /// shifted sites (i, j, k) + 1/2 with (i, j, k) in 0..2N and an even sum, 4 N^3; minus
    /// the 4 corners (2N, 0, 0), (0, 2N, 0), (0, 0, 2N) and (2N, 2N, 2N), which have no shifted
    /// neighbour. Every shifted site has its 4 FCC neighbours inside the block and bonds join
    /// only shifted and FCC sites: 16 N^3 bonds, each 4.25 mm long. N = 2: 91 and 128;
    /// N = 16: 34,349 and 65,536.
    #[test]
    fn diamond_block_counts_follow_the_lattice_rule() {
        for n in [1usize, 3, 5] {
            let s = StructureKind::parse(&format!("diamond_block_{n}"), None)
                .unwrap()
                .build(StructureParams {
                    particle_radius_m: 2e-3,
                    doublet_gap_m: 0.25e-3,
                    seed: 1,
                })
                .unwrap();
            // ((2N+1)^3 + 1) / 2, (2N+1)^3 being odd.
            let fcc = (2 * n + 1).pow(3).div_ceil(2);
            assert_eq!(s.len(), fcc + 4 * n.pow(3) - 4, "N = {n}");
            assert_eq!(s.name, format!("diamond_block_{n}"));
            let bonds = s.bond_pairs(0.0).unwrap();
            assert_eq!(bonds.len(), 16 * n.pow(3), "N = {n}");
            for (i, j) in bonds {
                let d = (s.centres_m[j] - s.centres_m[i]).norm();
                assert!((d - 4.25e-3).abs() < 1e-12, "N = {n}: bond length {d}");
            }
        }
    }

    /// N outside 1 ..= 50 or not a plain whole number is refused with the size error.
    #[test]
    fn diamond_block_size_is_validated() {
        assert_eq!(
            StructureKind::parse("diamond_block_50", None).unwrap(),
            StructureKind::DiamondBlock(50)
        );
        for bad in ["0", "51", "1000000", "x", "", "-3", "+3", "03", "2.5"] {
            let name = format!("diamond_block_{bad}");
            match StructureKind::parse(&name, None) {
                Err(e @ StructureError::BadBlockSize { .. }) => {
                    let msg = e.to_string();
                    assert!(msg.contains("from 1 to 50") && msg.contains(&name), "{msg}");
                }
                other => panic!("{name}: {other:?}"),
            }
        }
    }

    fn block(centres: &[[f64; 3]], bonds: Option<Vec<(usize, usize)>>) -> Structure {
        Structure {
            name: "t".into(),
            centres_m: centres
                .iter()
                .map(|c| Vector3::new(c[0], c[1], c[2]))
                .collect(),
            radii_m: vec![1.0; centres.len()],
            bonds,
            default_contact_radius_m: 1.25,
        }
    }

    /// Bonding rule: distance <= 2 x 1.25 = 2.5 bonds. Four particles on a line at x = 0, 2.25,
    /// 4.5 (a chain of two bonds) and a loose one at x = 10.
    #[test]
    fn connectivity_warnings_name_counts_and_particles() {
        let s = block(
            &[
                [0.0, 0.0, 0.0],
                [2.25, 0.0, 0.0],
                [4.5, 0.0, 0.0],
                [10.0, 0.0, 0.0],
            ],
            None,
        );
        let bonds = s.bond_pairs(0.0).unwrap();
        assert_eq!(bonds, vec![(0, 1), (1, 2)]);
        let w = s.connectivity_warnings(&bonds);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(
            w[0].contains("1 of 4 particles have no bond") && w[0].contains("index: 3"),
            "{w:?}"
        );
        assert!(w[1].contains("2 separate clusters"), "{w:?}");
        // Two bonded pairs, nobody loose: only the cluster warning.
        let s = block(
            &[
                [0.0, 0.0, 0.0],
                [2.25, 0.0, 0.0],
                [10.0, 0.0, 0.0],
                [12.25, 0.0, 0.0],
            ],
            None,
        );
        let w = s.connectivity_warnings(&s.bond_pairs(0.0).unwrap());
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].contains("2 separate clusters"), "{w:?}");
        // No bond at all: one warning, not one per particle.
        let s = block(&[[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [6.0, 0.0, 0.0]], None);
        let bonds = s.bond_pairs(0.0).unwrap();
        assert!(bonds.is_empty());
        let w = s.connectivity_warnings(&bonds);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains("no bonds") && w[0].contains("3 particles"),
            "{w:?}"
        );
        // One connected chain: silent.
        let s = block(&[[0.0, 0.0, 0.0], [2.25, 0.0, 0.0], [4.5, 0.0, 0.0]], None);
        assert!(s
            .connectivity_warnings(&s.bond_pairs(0.0).unwrap())
            .is_empty());
        // Many loose particles: the first 20 are named, then a count.
        let mut c: Vec<[f64; 3]> = vec![[0.0, 0.0, 0.0], [2.25, 0.0, 0.0]];
        c.extend((0..25).map(|k| [100.0 + 10.0 * k as f64, 0.0, 0.0]));
        let s = block(&c, None);
        let w = s.connectivity_warnings(&s.bond_pairs(0.0).unwrap());
        assert!(
            w[0].contains("25 of 27") && w[0].contains("21, and 5 more"),
            "{w:?}"
        );
        assert!(w[1].contains("26 separate clusters"), "{w:?}");
    }

    #[test]
    fn clusters() {
        assert_eq!(count_clusters(4, [(0, 1), (2, 3)]), 2);
        assert_eq!(count_clusters(4, [(0, 1), (1, 2), (2, 3)]), 1);
    }
}
