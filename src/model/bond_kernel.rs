//! The bond kernel: TBBM bond forces of all bonds per time step, in lanes of 4 or 8 bonds.
//!
//! Owns: a derived cache of the bonds ([`BondKernel`]): the hot per-bond constants in blocks
//! of [`BLOCK`] bonds (structure of arrays inside a block; 80 bytes per bond), the constants
//! that bonds share bit for bit stored once (the attached frame at j where it is the frame
//! at i, the failure constants where all bonds have the same), the ownership partition of
//! the parallel force sums and a fixed bond adjacency per particle (CSR) for their buffered
//! fallback. The canonical bond data stay in
//! [`Bonds`]; the cache is not state (not serialised) and is rebuilt from them when the bond
//! or particle count differs (a new or deserialised world).
//!
//! The force law is [`bond::deformation_l`], [`bond::local_loads_l`] and [`bond::action_l`],
//! the same generic code as the public scalar functions of [`bond`]; the failure test is the
//! SPEC.md section 2 criterion of [`bond::fails`] in squared form (no square roots): a
//! bond fails when sigma_T, sigma_C or tau exceeds its strength. No loads or stresses are
//! stored: the formulation is total, so reports recompute them from the particle state.
//!
//! Instruction sets: the kernel is compiled three times, for baseline x86-64 (SSE2, lanes of
//! 4), AVX2 (lanes of 4, one `ymm` register per value: lanes of 8 spilled more and ran 7 %
//! more instructions, docs/bond_kernel.md) and AVX-512 (lanes of 8), and the best one the CPU
//! has is chosen at
//! run time ([`KernelPath::detect`], with the `multiversion` crate: the library runs on any
//! x86-64). Every lane does the same IEEE operations in the same order and nothing is fused
//! (no FMA), so the three give the same bits (test `kernel_paths_give_the_same_bits`).
//!
//! Force sums: single-threaded (below [`PARALLEL_MIN_BONDS`] bonds or in a pool of one
//! thread), each bond's loads are added to its two particles in bond order as they are
//! computed. In parallel, the particles are split into segments owned by one task each
//! ([`Partition`]): a task evaluates, in bond order, the blocks with a bond that ends in its
//! segments and adds the loads to those ends (a block shared by two tasks is evaluated by
//! both). Where the numbering makes that duplicate too much, the bonds are evaluated into a
//! per-bond buffer instead and each particle gathers its bonds in bond order over the CSR
//! adjacency. Either way every particle sees the same sequence of additions as in the
//! serial loop, so the bits do not depend on the number of threads (nor on the threshold).

use multiversion::multiversion;
use multiversion::target::target_cfg_f;
use nalgebra::{UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::bond::{
    self, action_l, deformation_l, local_loads_l, BondInputL, Bonds, CoefficientsL, LoadsL, QuatL,
    V3,
};
use super::bond_kernel_lane::{F64x, Lane, MaskX};

/// Bonds per block of the cache (the widest lane).
pub const BLOCK: usize = 8;

/// From this many bonds on, bonds and force sums run in parallel (in a pool of more than
/// one thread).
pub const PARALLEL_MIN_BONDS: usize = 2048;

/// Bonds per parallel work item (a multiple of [`BLOCK`]).
const CHUNK_BONDS: usize = 1024;

/// Which compiled version of the kernel runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelPath {
    /// Baseline x86-64 (SSE2), lanes of 4 bonds.
    Baseline,
    /// AVX2, lanes of 4 bonds (one 4-wide register per value).
    Avx2,
    /// AVX-512 (F, DQ, VL), lanes of 8 bonds.
    Avx512,
}

impl KernelPath {
    /// The fastest path this CPU runs.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512dq")
                && std::arch::is_x86_feature_detected!("avx512vl")
            {
                return KernelPath::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return KernelPath::Avx2;
            }
        }
        KernelPath::Baseline
    }

    /// The paths this CPU runs, slowest first.
    pub fn supported() -> Vec<Self> {
        let best = Self::detect();
        [KernelPath::Baseline, KernelPath::Avx2, KernelPath::Avx512]
            .into_iter()
            .filter(|p| *p as u8 <= best as u8)
            .collect()
    }
}

/// Where the force sums start: each particle's force and torque before the bonds add theirs
/// (`World`'s force reset: the external loads and gravity).
#[derive(Debug, Clone, Copy)]
pub struct ForceBase<'a> {
    /// External force per particle (N); with `external_torque_n_m`, both empty when every
    /// external load is +0.0 in every component (the reset then reads only the masses).
    pub external_force_n: &'a [Vector3<f64>],
    /// External torque per particle (N m); empty with `external_force_n`.
    pub external_torque_n_m: &'a [Vector3<f64>],
    /// Mass per particle (kg).
    pub mass_kg: &'a [f64],
    /// Gravitational acceleration along -z (m/s^2).
    pub gravity_m_s2: f64,
}

impl ForceBase<'_> {
    /// Sets the accumulators of particles `from..from + force_n.len()`: F = F_ext - g m e_z,
    /// T = T_ext (SPEC.md section 4, gravity along -z).
    #[inline]
    pub(crate) fn reset(
        &self,
        from: usize,
        force_n: &mut [Vector3<f64>],
        torque_n_m: &mut [Vector3<f64>],
    ) {
        let g = self.gravity_m_s2;
        let to = from + force_n.len();
        let m = &self.mass_kg[from..to];
        if self.external_force_n.is_empty() && self.external_torque_n_m.is_empty() {
            // No external loads: the same operations on the loads' +0.0 (the same bits),
            // without streaming the two arrays of zeros.
            let accumulators = force_n.iter_mut().zip(torque_n_m.iter_mut());
            for ((f, t), m) in accumulators.zip(m) {
                *f = Vector3::zeros() - Vector3::z() * (g * m);
                *t = Vector3::zeros();
            }
            return;
        }
        let fe = &self.external_force_n[from..to];
        let te = &self.external_torque_n_m[from..to];
        for k in 0..force_n.len() {
            force_n[k] = fe[k] - Vector3::z() * (g * m[k]);
            torque_n_m[k] = te[k];
        }
    }

    /// [`Self::reset`] of all particles, in parallel chunks of [`RESET_CHUNK`] from twice
    /// that many particles on.
    fn reset_all(&self, force_n: &mut [Vector3<f64>], torque_n_m: &mut [Vector3<f64>]) {
        if force_n.len() >= 2 * RESET_CHUNK {
            force_n
                .par_chunks_mut(RESET_CHUNK)
                .zip(torque_n_m.par_chunks_mut(RESET_CHUNK))
                .enumerate()
                .for_each(|(c, (f, t))| self.reset(c * RESET_CHUNK, f, t));
        } else {
            self.reset(0, force_n, torque_n_m);
        }
    }
}

/// Particles per parallel work item of the force reset outside the partitioned path.
const RESET_CHUNK: usize = 8192;

/// Hot constants of [`BLOCK`] bonds; lanes past the last bond repeat it (never used).
/// What many bonds share bit for bit is kept apart ([`BondKernel`]'s `attach_j` and
/// `failure`), so that the step streams 80 bytes per bond, not 168.
#[derive(Debug, Clone, Copy, Default)]
struct BondBlock {
    i: [u32; BLOCK],
    j: [u32; BLOCK],
    /// Attached frame at i (and at j where the kernel keeps no `attach_j`): w, i, j, k.
    attach_i: [[f64; BLOCK]; 4],
    /// Undeformed length L (m).
    length_m: [f64; BLOCK],
    /// E A / L (N/m).
    axial_n_m: [f64; BLOCK],
    /// G J / L (N m/rad).
    torsion_n_m_rad: [f64; BLOCK],
    /// (4 + Phi) E I / ((1 + Phi) L) (N m/rad).
    bending_diag_n_m_rad: [f64; BLOCK],
    /// (2 - Phi) E I / ((1 + Phi) L) (N m/rad).
    bending_off_n_m_rad: [f64; BLOCK],
}

/// The constants of the failure test of [`BLOCK`] bonds (lanes as in [`BondBlock`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct FailureBlock {
    /// 1 / A (1/m^2): axial stress per axial force.
    inv_area_m2: [f64; BLOCK],
    /// (r_b / I)^2 (1/m^6): squared bending stress per squared bending moment.
    bending_stress_sq: [f64; BLOCK],
    /// r_b / (2 I) (1/m^3): shear stress per torsional moment.
    torsion_stress_m3: [f64; BLOCK],
    /// (4 / (3 A))^2 (1/m^4): squared shear stress per squared shear force.
    shear_stress_sq: [f64; BLOCK],
    /// Strengths sigma_C, sigma_T, tau (Pa).
    compressive_pa: [f64; BLOCK],
    tensile_pa: [f64; BLOCK],
    shear_pa: [f64; BLOCK],
}

/// The bond kernel with its derived cache of the bonds (not state; see the module docs).
#[derive(Debug, Clone, Default)]
pub struct BondKernel {
    n_bonds: usize,
    n_particles: usize,
    blocks: Vec<BondBlock>,
    /// Attached frames at j, one entry per block; empty when every bond's frame at j is its
    /// frame at i bit for bit (as [`super::World::new`] makes them: the particles start
    /// unrotated), and the kernel reads `attach_i` for both ends.
    attach_j: Vec<[[f64; BLOCK]; 4]>,
    /// Failure constants, one entry per block; a single entry used by every block when all
    /// bonds share them bit for bit (one section and no strength scatter,
    /// `bond_strength_cov` = 0): it then stays in L1 instead of streaming 56 bytes per bond.
    failure: Vec<FailureBlock>,
    /// CSR adjacency: the entries of particle p are `entries[offsets[p]..offsets[p + 1]]`,
    /// each `2 k + end` (bond k, end 0 = i, 1 = j), in increasing bond order.
    offsets: Vec<u32>,
    entries: Vec<u32>,
    /// Per-bond loads of the buffered parallel path: force on j, moment on i, moment on j
    /// (N, N m).
    actions: Vec<[f64; 9]>,
    /// The ownership partition of the parallel path without a buffer, for the thread count
    /// it was built for.
    partition: Option<Partition>,
    /// A path forced by [`BondKernel::set_path`] (benchmarks, tests); `None`: detected.
    forced: Option<KernelPath>,
}

impl BondKernel {
    /// Forces a kernel path (`None`: the detected one).
    pub fn set_path(&mut self, path: Option<KernelPath>) {
        self.forced = path;
    }

    /// The path the kernel runs.
    pub fn path(&self) -> KernelPath {
        self.forced.unwrap_or_else(detected_path)
    }

    /// Rebuilds the cache if it does not belong to `bonds` and `n_particles` particles.
    fn ensure(&mut self, bonds: &Bonds, n_particles: usize) {
        if self.fits(bonds, n_particles) {
            return;
        }
        let forced = self.forced;
        *self = Self::build(bonds, n_particles);
        self.forced = forced;
    }

    /// Whether the cache belongs to `bonds` and `n_particles` particles.
    fn fits(&self, bonds: &Bonds, n_particles: usize) -> bool {
        let n = bonds.len();
        self.n_bonds == n
            && self.n_particles == n_particles
            && self.blocks.len() == n.div_ceil(BLOCK)
    }

    fn build(b: &Bonds, n_particles: usize) -> Self {
        let n = b.len();
        let n_blocks = n.div_ceil(BLOCK);
        let mut blocks = vec![BondBlock::default(); n_blocks];
        let mut attach_j = vec![[[0.0; BLOCK]; 4]; n_blocks];
        let mut failure = vec![FailureBlock::default(); n_blocks];
        let rows = |dst: &mut [[f64; BLOCK]; 4], lane: usize, q: &UnitQuaternion<f64>| {
            let q = q.quaternion();
            dst[0][lane] = q.w;
            dst[1][lane] = q.i;
            dst[2][lane] = q.j;
            dst[3][lane] = q.k;
        };
        for (bi, (blk, (aj, fb))) in blocks
            .iter_mut()
            .zip(attach_j.iter_mut().zip(failure.iter_mut()))
            .enumerate()
        {
            for lane in 0..BLOCK {
                // Lanes past the end repeat the last bond.
                let k = (bi * BLOCK + lane).min(n - 1);
                let s = &b.section[k];
                let c = &b.coefficients[k];
                blk.i[lane] = b.ends[k].0;
                blk.j[lane] = b.ends[k].1;
                rows(&mut blk.attach_i, lane, &b.attach_i[k]);
                rows(aj, lane, &b.attach_j[k]);
                blk.length_m[lane] = s.length_m;
                blk.axial_n_m[lane] = c.axial_n_m;
                blk.torsion_n_m_rad[lane] = c.torsion_n_m_rad;
                blk.bending_diag_n_m_rad[lane] = c.bending_diag_n_m_rad;
                blk.bending_off_n_m_rad[lane] = c.bending_off_n_m_rad;
                // SPEC.md section 2 stresses: F_x/A, r_b |M_b| / I, |M_x| r_b / (2 I),
                // 4 |F_s| / (3 A).
                let (r, a, i) = (s.radius_m, s.area_m2(), s.inertia_m4());
                fb.inv_area_m2[lane] = 1.0 / a;
                fb.bending_stress_sq[lane] = (r / i) * (r / i);
                fb.torsion_stress_m3[lane] = r / (2.0 * i);
                fb.shear_stress_sq[lane] = (4.0 / (3.0 * a)) * (4.0 / (3.0 * a));
                fb.compressive_pa[lane] = b.compressive_strength_pa[k];
                fb.tensile_pa[lane] = b.tensile_strength_pa[k];
                fb.shear_pa[lane] = b.shear_strength_pa[k];
            }
        }
        // Shared bit for bit (compared as bits: -0.0 is not 0.0, NaN is itself): keep one.
        let same = |x: &[[f64; BLOCK]], y: &[[f64; BLOCK]]| {
            x.iter()
                .flatten()
                .zip(y.iter().flatten())
                .all(|(a, b)| a.to_bits() == b.to_bits())
        };
        if blocks
            .iter()
            .zip(&attach_j)
            .all(|(blk, aj)| same(&blk.attach_i, aj))
        {
            attach_j = Vec::new();
        }
        let rows_of = |f: &FailureBlock| {
            [
                f.inv_area_m2,
                f.bending_stress_sq,
                f.torsion_stress_m3,
                f.shear_stress_sq,
                f.compressive_pa,
                f.tensile_pa,
                f.shear_pa,
            ]
        };
        // (A world without bonds has no block at all.)
        if let Some(first) = failure.first().map(rows_of) {
            if failure.iter().all(|f| same(&rows_of(f), &first)) {
                failure.truncate(1);
            }
        }
        // CSR by counting sort over the bonds in order: each particle's list is in bond order.
        let mut offsets = vec![0u32; n_particles + 1];
        for &(i, j) in &b.ends {
            offsets[i as usize + 1] += 1;
            offsets[j as usize + 1] += 1;
        }
        for p in 0..n_particles {
            offsets[p + 1] += offsets[p];
        }
        let mut fill: Vec<u32> = offsets[..n_particles].to_vec();
        let mut entries = vec![0u32; 2 * n];
        for (k, &(i, j)) in b.ends.iter().enumerate() {
            for (end, p) in [(0u32, i), (1u32, j)] {
                let slot = &mut fill[p as usize];
                entries[*slot as usize] = 2 * k as u32 + end;
                *slot += 1;
            }
        }
        Self {
            n_bonds: n,
            n_particles,
            blocks,
            attach_j,
            failure,
            offsets,
            entries,
            actions: Vec::new(),
            partition: None,
            forced: None,
        }
    }

    /// Adds the bond forces and moments of all intact bonds to `force_n` and `torque_n_m`
    /// and breaks the bonds that fail (SPEC.md section 2: first exceedance, for good).
    pub fn accumulate(
        &mut self,
        bonds: &mut Bonds,
        position_m: &[Vector3<f64>],
        orientation: &[UnitQuaternion<f64>],
        force_n: &mut [Vector3<f64>],
        torque_n_m: &mut [Vector3<f64>],
    ) {
        self.sums(bonds, position_m, orientation, None, force_n, torque_n_m);
    }

    /// Sets `force_n` and `torque_n_m` to `base` ([`ForceBase::reset`]) plus the bond
    /// forces and moments of all intact bonds, and breaks the bonds that fail: the force
    /// reset and [`Self::accumulate`] in one call, so that the parallel path resets each
    /// segment in the task that owns it (no pass of its own).
    pub fn reset_and_accumulate(
        &mut self,
        bonds: &mut Bonds,
        position_m: &[Vector3<f64>],
        orientation: &[UnitQuaternion<f64>],
        base: &ForceBase,
        force_n: &mut [Vector3<f64>],
        torque_n_m: &mut [Vector3<f64>],
    ) {
        self.sums(
            bonds,
            position_m,
            orientation,
            Some(base),
            force_n,
            torque_n_m,
        );
    }

    /// [`Self::accumulate`], after the reset to `base` where given.
    fn sums(
        &mut self,
        bonds: &mut Bonds,
        position_m: &[Vector3<f64>],
        orientation: &[UnitQuaternion<f64>],
        base: Option<&ForceBase>,
        force_n: &mut [Vector3<f64>],
        torque_n_m: &mut [Vector3<f64>],
    ) {
        self.ensure(bonds, position_m.len());
        let threads = rayon::current_num_threads();
        let partitioned =
            !bonds.is_empty() && self.n_bonds >= PARALLEL_MIN_BONDS && threads > 1 && {
                if self.partition.as_ref().is_none_or(|p| p.tasks != threads) {
                    self.partition = Some(Partition::build(
                        &self.blocks,
                        self.n_bonds,
                        self.n_particles,
                        threads,
                    ));
                }
                let p = self.partition.as_ref().expect("just built");
                p.evaluated <= MAX_DUPLICATION * self.blocks.len() as f64
            };
        // The partitioned path resets in its tasks; the others first.
        if let (Some(base), false) = (base, partitioned) {
            base.reset_all(force_n, torque_n_m);
        }
        if bonds.is_empty() {
            return;
        }
        let path = self.path();
        let state = State::new(
            self.n_bonds,
            &self.attach_j,
            &self.failure,
            (position_m, orientation),
        );
        let intact = &mut bonds.intact;
        // One thread: the serial sums (the same bits as the parallel paths, without their
        // duplicated bonds or buffer).
        if self.n_bonds < PARALLEL_MIN_BONDS || threads == 1 {
            let mut sink = Accumulate {
                intact,
                force_n,
                torque_n_m,
            };
            let all = Blocks::Range(0, self.blocks.len());
            run_path(path, &self.blocks, all, &state, &mut sink);
            return;
        }
        let tasks = threads;
        if partitioned {
            let partition = self.partition.as_ref().expect("built above");
            // Each task owns whole segments of particles and evaluates, in bond order, the
            // blocks with a bond that ends in them: every particle sees the additions of the
            // serial loop in its order.
            let mut tables: Vec<Vec<Option<Segment>>> = (0..tasks)
                .map(|_| (0..partition.owner.len()).map(|_| None).collect())
                .collect();
            let segments = force_n
                .chunks_mut(SEGMENT)
                .zip(torque_n_m.chunks_mut(SEGMENT));
            for (s, seg) in segments.enumerate() {
                tables[partition.owner[s] as usize][s] = Some(seg);
            }
            let shared: &[bool] = intact;
            let broken: Vec<Vec<u32>> = tables
                .into_par_iter()
                .zip(partition.blocks.par_iter())
                .map(|(mut segments, list)| {
                    if let Some(base) = base {
                        for (s, seg) in segments.iter_mut().enumerate() {
                            if let Some((f, t)) = seg {
                                base.reset(s * SEGMENT, f, t);
                            }
                        }
                    }
                    let mut sink = Owned {
                        intact: shared,
                        segments,
                        broken: Vec::new(),
                    };
                    run_path(path, &self.blocks, Blocks::List(list), &state, &mut sink);
                    sink.broken
                })
                .collect();
            for k in broken.into_iter().flatten() {
                intact[k as usize] = false;
            }
            return;
        }
        self.actions.resize(self.n_bonds, [0.0; 9]);
        let per_chunk = CHUNK_BONDS / BLOCK;
        let n_blocks = self.blocks.len();
        let blocks = &self.blocks;
        intact
            .par_chunks_mut(CHUNK_BONDS)
            .zip(self.actions.par_chunks_mut(CHUNK_BONDS))
            .enumerate()
            .for_each(|(c, (intact, actions))| {
                let mut sink = Store {
                    first: c * CHUNK_BONDS,
                    intact,
                    actions,
                };
                let from = c * per_chunk;
                let which = Blocks::Range(from, (from + per_chunk).min(n_blocks));
                run_path(path, blocks, which, &state, &mut sink);
            });
        let intact = &bonds.intact;
        let (offsets, entries, actions) = (&self.offsets, &self.entries, &self.actions);
        force_n
            .par_iter_mut()
            .zip(torque_n_m.par_iter_mut())
            .enumerate()
            .with_min_len(512)
            .for_each(|(p, (f, t))| {
                let (from, to) = (offsets[p] as usize, offsets[p + 1] as usize);
                for &e in &entries[from..to] {
                    let k = (e >> 1) as usize;
                    if !intact[k] {
                        continue;
                    }
                    let a = &actions[k];
                    let fj = Vector3::new(a[0], a[1], a[2]);
                    // The serial loop's additions: f_i -= F_j, t_i += M_i; f_j += F_j,
                    // t_j += M_j.
                    if e & 1 == 0 {
                        *f -= fj;
                        *t += Vector3::new(a[3], a[4], a[5]);
                    } else {
                        *f += fj;
                        *t += Vector3::new(a[6], a[7], a[8]);
                    }
                }
            });
    }
}

impl BondKernel {
    /// The loads of every intact bond at the given particle state, breaking none (the
    /// quasi-static residual, which sums them in bond order itself): per bond the force on
    /// j, the moment on i and the moment on j (N, N m) into `actions` (entries of broken
    /// bonds untouched), and into `failing` whether it is past its strength (the failure
    /// test of [`Self::accumulate`]). Both are resized to the bond count; `failing` is
    /// reset. Into `loads` the local end loads of every intact bond (the same bits as
    /// [`Self::each_local_loads`]; entries of broken bonds untouched). Single-threaded; the
    /// same bits as the scalar law (module docs).
    pub(crate) fn trial_loads(
        &mut self,
        bonds: &Bonds,
        position_m: &[Vector3<f64>],
        orientation: &[UnitQuaternion<f64>],
        actions: &mut Vec<[f64; 9]>,
        loads: &mut Vec<bond::LocalLoads>,
        failing: &mut Vec<bool>,
    ) {
        self.ensure(bonds, position_m.len());
        let n = bonds.len();
        actions.resize(n, [0.0; 9]);
        loads.resize(n, bond::LocalLoads::default());
        failing.clear();
        failing.resize(n, false);
        if n == 0 {
            return;
        }
        let state = State::new(
            self.n_bonds,
            &self.attach_j,
            &self.failure,
            (position_m, orientation),
        );
        let mut sink = Trial {
            intact: &bonds.intact,
            actions,
            loads,
            failing,
        };
        let all = Blocks::Range(0, self.blocks.len());
        run_path(self.path(), &self.blocks, all, &state, &mut sink);
    }

    /// Calls `f(k, loads)` with the local end loads of every intact bond k at the given
    /// particle state, in bond order (the reports; the same bits as the scalar
    /// [`bond::BeamCoefficients::local_loads`] of [`bond::deformation`], module docs).
    /// Returns `false`, calling nothing, when the cache does not belong to `bonds` and this
    /// particle count (before the first step of a new or deserialised world): the caller
    /// then uses the scalar law.
    pub(crate) fn each_local_loads(
        &self,
        bonds: &Bonds,
        position_m: &[Vector3<f64>],
        orientation: &[UnitQuaternion<f64>],
        f: impl FnMut(usize, bond::LocalLoads),
    ) -> bool {
        if !self.fits(bonds, position_m.len()) {
            return false;
        }
        if bonds.is_empty() {
            return true;
        }
        let state = State::new(
            self.n_bonds,
            &self.attach_j,
            &self.failure,
            (position_m, orientation),
        );
        let mut sink = Loads {
            intact: &bonds.intact,
            f,
        };
        let all = Blocks::Range(0, self.blocks.len());
        run_path(self.path(), &self.blocks, all, &state, &mut sink);
        true
    }
}

/// Particles per segment of the ownership partition (the parallel path without a buffer).
const SEGMENT: usize = 128;

/// Largest total of blocks evaluated by the tasks of a [`Partition`], as a multiple of the
/// block count, for which the parallel path takes the partition (beyond it, the buffer and
/// the gather: the particle numbering scatters the bonds of a segment over the bond list).
const MAX_DUPLICATION: f64 = 1.25;

/// The parallel path without a buffer: the particles split into segments of [`SEGMENT`]
/// consecutive indices, each owned by one of `tasks` tasks, and for each task the blocks
/// it evaluates (those with a bond that ends in one of its segments). A block whose bonds
/// end in the segments of two tasks is evaluated by both, each adding the loads of its ends.
#[derive(Debug, Clone, Default)]
struct Partition {
    tasks: usize,
    /// Owner task of each segment.
    owner: Vec<u32>,
    /// Per task, the numbers of the blocks it evaluates, ascending.
    blocks: Vec<Vec<u32>>,
    /// Total number of blocks the tasks evaluate (the block count and the duplicates).
    evaluated: f64,
}

impl Partition {
    /// Splits the blocks into `tasks` runs of equal length and gives each segment to the
    /// task whose run holds most of its particles' bond ends (the lowest on a tie).
    fn build(blocks: &[BondBlock], n_bonds: usize, n_particles: usize, tasks: usize) -> Self {
        let n_blocks = blocks.len();
        let n_segments = n_particles.div_ceil(SEGMENT);
        let home = |bi: usize| (bi * tasks / n_blocks.max(1)) as u32;
        let mut ends = vec![0u32; n_segments * tasks];
        fn bonds_of(
            n_bonds: usize,
            bi: usize,
            blk: &BondBlock,
        ) -> impl Iterator<Item = (usize, usize)> + '_ {
            let lanes = BLOCK.min(n_bonds - bi * BLOCK);
            (0..lanes).map(move |l| (blk.i[l] as usize, blk.j[l] as usize))
        }
        for (bi, blk) in blocks.iter().enumerate() {
            for (i, j) in bonds_of(n_bonds, bi, blk) {
                for p in [i, j] {
                    ends[p / SEGMENT * tasks + home(bi) as usize] += 1;
                }
            }
        }
        let owner: Vec<u32> = ends
            .chunks(tasks)
            .map(|c| {
                let best = c.iter().copied().max().unwrap_or(0);
                c.iter().position(|&e| e == best).unwrap_or(0) as u32
            })
            .collect();
        let mut lists = vec![Vec::new(); tasks];
        for (bi, blk) in blocks.iter().enumerate() {
            let mut mine = vec![false; tasks];
            for (i, j) in bonds_of(n_bonds, bi, blk) {
                mine[owner[i / SEGMENT] as usize] = true;
                mine[owner[j / SEGMENT] as usize] = true;
            }
            for (t, list) in lists.iter_mut().enumerate() {
                if mine[t] {
                    list.push(bi as u32);
                }
            }
        }
        let evaluated = lists.iter().map(Vec::len).sum::<usize>() as f64;
        Self {
            tasks,
            owner,
            blocks: lists,
            evaluated,
        }
    }
}

/// The detected path, once per process.
pub(super) fn detected_path() -> KernelPath {
    static PATH: std::sync::OnceLock<KernelPath> = std::sync::OnceLock::new();
    *PATH.get_or_init(KernelPath::detect)
}

/// What the bonds read besides their blocks: the particle state and the kernel's shared
/// constants.
struct State<'a> {
    /// Number of bonds.
    n_bonds: usize,
    position_m: &'a [Vector3<f64>],
    orientation: &'a [UnitQuaternion<f64>],
    /// [`BondKernel`]'s `attach_j` (empty: the frames at i serve both ends).
    attach_j: &'a [[[f64; BLOCK]; 4]],
    /// [`BondKernel`]'s `failure` (one entry: shared by all blocks).
    failure: &'a [FailureBlock],
}

impl<'a> State<'a> {
    /// The particle state (positions in m, orientations) with a kernel's bond count and
    /// shared constants (its fields, borrowed one by one).
    fn new(
        n_bonds: usize,
        attach_j: &'a [[[f64; BLOCK]; 4]],
        failure: &'a [FailureBlock],
        (position_m, orientation): (&'a [Vector3<f64>], &'a [UnitQuaternion<f64>]),
    ) -> Self {
        State {
            n_bonds,
            position_m,
            orientation,
            attach_j,
            failure,
        }
    }
}

/// Where a bond's loads go, and where its intact flag lives.
trait Sink {
    /// Whether a failing bond breaks (the explicit step) or only is reported through
    /// [`Sink::failing`] and carries its loads (the quasi-static residual).
    const BREAKS: bool = true;
    /// The intact flags at the start of the step of the bonds `first..first + len` (indices
    /// in the whole bond list), and `first`: a slice, so that a lane group reads its flags
    /// behind one bounds check.
    fn flags(&self) -> (&[bool], usize);
    /// Bond `k` fails in this step (breakage is permanent; it carries nothing from now on).
    /// Only called when [`Sink::BREAKS`].
    fn fail(&mut self, k: usize);
    /// Bond `k` (index in the whole bond list) between particles `i` and `j` carries `a`:
    /// force on j, moment on i, moment on j.
    fn put(&mut self, k: usize, i: usize, j: usize, a: [f64; 9]);
    /// Bond `k` is past its strength (only called when not [`Sink::BREAKS`]).
    fn failing(&mut self, _k: usize) {}
    /// Whether the sink takes each intact bond's local loads through [`Sink::put_loads`]
    /// instead (no failure test, no global loads).
    const LOADS: bool = false;
    /// Bond `k` carries the local end loads `l` (only called when [`Sink::LOADS`] or
    /// [`Sink::KEEPS_LOADS`]).
    fn put_loads(&mut self, _k: usize, _l: bond::LocalLoads) {}
    /// Whether the sink takes each intact bond's local loads through [`Sink::put_loads`]
    /// as well as its global ones through [`Sink::put`] (the quasi-static residual, whose
    /// converged evaluation gives the observables their bond loads).
    const KEEPS_LOADS: bool = false;
}

/// Serial: straight into the particles' accumulators.
struct Accumulate<'a> {
    intact: &'a mut [bool],
    force_n: &'a mut [Vector3<f64>],
    torque_n_m: &'a mut [Vector3<f64>],
}

impl Sink for Accumulate<'_> {
    #[inline(always)]
    fn flags(&self) -> (&[bool], usize) {
        (self.intact, 0)
    }
    #[inline(always)]
    fn fail(&mut self, k: usize) {
        self.intact[k] = false;
    }
    #[inline(always)]
    fn put(&mut self, _k: usize, i: usize, j: usize, a: [f64; 9]) {
        // Both arrays cut to their common length: one bounds check per end covers both.
        let n = self.force_n.len().min(self.torque_n_m.len());
        let (force_n, torque_n_m) = (&mut self.force_n[..n], &mut self.torque_n_m[..n]);
        let fj = Vector3::new(a[0], a[1], a[2]);
        force_n[i] -= fj;
        force_n[j] += fj;
        torque_n_m[i] += Vector3::new(a[3], a[4], a[5]);
        torque_n_m[j] += Vector3::new(a[6], a[7], a[8]);
    }
}

/// Parallel with a buffer: the bonds `first..` of a chunk into the per-bond buffer,
/// gathered per particle afterwards.
struct Store<'a> {
    first: usize,
    intact: &'a mut [bool],
    actions: &'a mut [[f64; 9]],
}

impl Sink for Store<'_> {
    #[inline(always)]
    fn flags(&self) -> (&[bool], usize) {
        (self.intact, self.first)
    }
    #[inline(always)]
    fn fail(&mut self, k: usize) {
        self.intact[k - self.first] = false;
    }
    #[inline(always)]
    fn put(&mut self, k: usize, _i: usize, _j: usize, a: [f64; 9]) {
        self.actions[k - self.first] = a;
    }
}

/// The quasi-static residual's sink: every intact bond's loads into the per-bond buffer,
/// failing bonds flagged, none broken.
struct Trial<'a> {
    intact: &'a [bool],
    actions: &'a mut [[f64; 9]],
    loads: &'a mut [bond::LocalLoads],
    failing: &'a mut [bool],
}

impl Sink for Trial<'_> {
    const BREAKS: bool = false;
    const KEEPS_LOADS: bool = true;
    #[inline(always)]
    fn flags(&self) -> (&[bool], usize) {
        (self.intact, 0)
    }
    #[inline(always)]
    fn fail(&mut self, k: usize) {
        // Not called (this sink does not break bonds); flag it like a failing bond.
        self.failing[k] = true;
    }
    #[inline(always)]
    fn put(&mut self, k: usize, _i: usize, _j: usize, a: [f64; 9]) {
        self.actions[k] = a;
    }
    #[inline(always)]
    fn failing(&mut self, k: usize) {
        self.failing[k] = true;
    }
    #[inline(always)]
    fn put_loads(&mut self, k: usize, l: bond::LocalLoads) {
        self.loads[k] = l;
    }
}

/// The reports' sink: every intact bond's local loads to a function, in bond order.
struct Loads<'a, F> {
    intact: &'a [bool],
    f: F,
}

impl<F: FnMut(usize, bond::LocalLoads)> Sink for Loads<'_, F> {
    const LOADS: bool = true;
    #[inline(always)]
    fn flags(&self) -> (&[bool], usize) {
        (self.intact, 0)
    }
    #[inline(always)]
    fn fail(&mut self, _k: usize) {}
    #[inline(always)]
    fn put(&mut self, _k: usize, _i: usize, _j: usize, _a: [f64; 9]) {}
    #[inline(always)]
    fn put_loads(&mut self, k: usize, l: bond::LocalLoads) {
        (self.f)(k, l);
    }
}

/// The force and torque accumulators of one segment of [`SEGMENT`] particles.
type Segment<'a> = (&'a mut [Vector3<f64>], &'a mut [Vector3<f64>]);

/// Parallel without a buffer: one task of a [`Partition`], adding each bond's loads to the
/// ends in the segments it owns (the other ends belong to other tasks, which evaluate the
/// same bond for theirs). The flags are shared and read only; failures are collected and
/// applied after the tasks.
struct Owned<'a, 'b> {
    intact: &'b [bool],
    /// Per segment of particles: its accumulators if this task owns it.
    segments: Vec<Option<Segment<'a>>>,
    broken: Vec<u32>,
}

impl Sink for Owned<'_, '_> {
    #[inline(always)]
    fn flags(&self) -> (&[bool], usize) {
        (self.intact, 0)
    }
    #[inline(always)]
    fn fail(&mut self, k: usize) {
        self.broken.push(k as u32);
    }
    #[inline(always)]
    fn put(&mut self, _k: usize, i: usize, j: usize, a: [f64; 9]) {
        let fj = Vector3::new(a[0], a[1], a[2]);
        // The serial loop's additions, each at the end's owner.
        if let Some((f, t)) = &mut self.segments[i / SEGMENT] {
            f[i % SEGMENT] -= fj;
            t[i % SEGMENT] += Vector3::new(a[3], a[4], a[5]);
        }
        if let Some((f, t)) = &mut self.segments[j / SEGMENT] {
            f[j % SEGMENT] += fj;
            t[j % SEGMENT] += Vector3::new(a[6], a[7], a[8]);
        }
    }
}

/// Runs the kernel's blocks numbered `which` (ascending) on `path`.
fn run_path<S: Sink>(
    path: KernelPath,
    blocks: &[BondBlock],
    which: Blocks,
    state: &State,
    sink: &mut S,
) {
    match path {
        KernelPath::Baseline => run_baseline(blocks, which, state, sink),
        KernelPath::Avx2 => run_avx2(blocks, which, state, sink),
        KernelPath::Avx512 => run_avx512(blocks, which, state, sink),
    }
}

/// The kernel compiled for baseline x86-64 (SSE2), in lanes of 4: the `Baseline` path, and
/// what the AVX2 and AVX-512 functions below call where the CPU lacks their instructions
/// (a path forced with [`KernelPath`] that the CPU cannot run; every path gives the same
/// bits). Not inlined: one baseline copy of the kernel per sink, not three (the crate's
/// build time, docs/testing.md).
#[inline(never)]
fn run_baseline<S: Sink>(blocks: &[BondBlock], which: Blocks, state: &State, sink: &mut S) {
    run::<4, S>(blocks, which, state, sink)
}

/// Which blocks a run evaluates: a range of block numbers or a list of them, ascending.
#[derive(Clone, Copy)]
enum Blocks<'a> {
    Range(usize, usize),
    List(&'a [u32]),
}

/// The kernel compiled for AVX2 (the baseline one where the CPU lacks it), in lanes of 4:
/// one `ymm` register per value. Lanes of 8 (two registers per value) ran 7 % more
/// instructions on the cube and moved about 40 % more values per bond through the stack
/// (docs/bond_kernel.md); lanes of 4 with the atan2 fallback inside the vector code, before
/// `exact_lane`, had left half the law in `xmm` pairs.
#[multiversion(targets("x86_64+avx2+avx"))]
fn run_avx2<S: Sink>(blocks: &[BondBlock], which: Blocks, state: &State, sink: &mut S) {
    if target_cfg_f!(target_feature = "avx2") {
        run::<4, S>(blocks, which, state, sink)
    } else {
        run_baseline(blocks, which, state, sink)
    }
}

/// The kernel compiled for AVX-512 (the baseline one where the CPU lacks it).
#[multiversion(targets("x86_64+avx512f+avx512dq+avx512vl+avx2+avx"))]
fn run_avx512<S: Sink>(blocks: &[BondBlock], which: Blocks, state: &State, sink: &mut S) {
    if target_cfg_f!(target_feature = "avx512f") {
        run::<8, S>(blocks, which, state, sink)
    } else {
        run_baseline(blocks, which, state, sink)
    }
}

/// Lane `off..off + N` of a block row.
#[inline(always)]
fn ld<const N: usize>(row: &[f64; BLOCK], off: usize) -> F64x<N> {
    let mut out = [0.0; N];
    out.copy_from_slice(&row[off..off + N]);
    F64x(out)
}

#[inline(always)]
fn ldq<const N: usize>(rows: &[[f64; BLOCK]; 4], off: usize) -> QuatL<F64x<N>> {
    QuatL {
        w: ld(&rows[0], off),
        i: ld(&rows[1], off),
        j: ld(&rows[2], off),
        k: ld(&rows[3], off),
    }
}

/// The bonds of the blocks `which` in lanes of `N`, in bond order.
#[inline(always)]
fn run<const N: usize, S: Sink>(blocks: &[BondBlock], which: Blocks, state: &State, sink: &mut S) {
    match which {
        Blocks::Range(from, to) => {
            for (bi, blk) in blocks.iter().enumerate().take(to).skip(from) {
                run_block::<N, S>(bi, blk, state, sink);
            }
        }
        Blocks::List(list) => {
            for &bi in list {
                let bi = bi as usize;
                run_block::<N, S>(bi, &blocks[bi], state, sink);
            }
        }
    }
}

/// The bonds of block number `bi` in lanes of `N`, in bond order.
#[inline(always)]
fn run_block<const N: usize, S: Sink>(bi: usize, blk: &BondBlock, state: &State, sink: &mut S) {
    let n = state.n_bonds;
    let last_failure = state.failure.len() - 1;
    // The block's shared constants: its own entries, or the one entry all blocks use.
    let attach_j = state.attach_j.get(bi).unwrap_or(&blk.attach_i);
    let failure = &state.failure[bi.min(last_failure)];
    for off in (0..BLOCK).step_by(N) {
        let base = bi * BLOCK + off;
        if base >= n {
            return;
        }
        // The lane group's intact flags, behind one bounds check where the group is full.
        let (flags, first) = sink.flags();
        let mut active = [0u64; N];
        if base + N <= n {
            let group: &[bool; N] = flags[base - first..base - first + N]
                .try_into()
                .expect("N flags");
            for (a, &f) in active.iter_mut().zip(group) {
                *a = if f { u64::MAX } else { 0 };
            }
        } else {
            for (k, a) in active.iter_mut().enumerate().take(n - base) {
                if flags[base + k - first] {
                    *a = u64::MAX;
                }
            }
        }
        let active = MaskX(active);
        if !F64x::<N>::any(active) {
            continue;
        }
        if S::LOADS {
            // Exact rotation vectors in every active lane (the atan2 fallback inline: the
            // reports are not the time step's hot loop).
            let (_, l, _) = lane_loads::<N>(blk, attach_j, off, state, active);
            // Through memory, lane-major, as the loads below.
            let mut out = load_rows(&l);
            std::hint::black_box(&mut out);
            for k in 0..N {
                if MaskX::lane_set(active, k) {
                    sink.put_loads(base + k, local_loads_of(&out, k));
                }
            }
            continue;
        }
        // The lane outputs go through memory, lane-major: stores of whole lanes are what
        // makes LLVM's SLP vectoriser build the law in vector registers (extracting the
        // lanes one by one for the sums instead makes it pack across components). The law
        // runs with the series rotation vectors in every lane (no branch inside the vector
        // code); the rare intact bonds beyond the series range are recomputed one by one.
        let (a, l, fails, inexact) = lanes::<N>(blk, attach_j, failure, off, state, MaskX([0; N]));
        let mut out = LaneOut {
            a: action_rows(&a),
            fails: fails.0,
        };
        std::hint::black_box(&mut out);
        // The local loads only where the sink keeps them (compiled out elsewhere).
        let mut loads = [[0.0; N]; 8];
        if S::KEEPS_LOADS {
            loads = load_rows(&l);
            std::hint::black_box(&mut loads);
        }
        let redo = inexact & active;
        if F64x::<N>::any(redo) {
            for k in 0..N {
                if MaskX::lane_set(redo, k) {
                    let (a, l, fails) = exact_lane(blk, attach_j, failure, off + k, state);
                    for (row, v) in out.a.iter_mut().zip(a) {
                        row[k] = v;
                    }
                    for (row, v) in loads.iter_mut().zip(l) {
                        row[k] = v;
                    }
                    out.fails[k] = if fails { u64::MAX } else { 0 };
                }
            }
        }
        for k in 0..N {
            if !MaskX::lane_set(active, k) {
                continue;
            }
            if out.fails[k] != 0 {
                if S::BREAKS {
                    // Breakage is permanent; a broken bond carries nothing from now on.
                    sink.fail(base + k);
                    continue;
                }
                sink.failing(base + k);
            }
            sink.put(
                base + k,
                blk.i[off + k] as usize,
                blk.j[off + k] as usize,
                std::array::from_fn(|c| out.a[c][k]),
            );
            if S::KEEPS_LOADS {
                sink.put_loads(base + k, local_loads_of(&loads, k));
            }
        }
    }
}

/// The lane rows of a lane group's local loads, in the order of [`local_loads_of`].
#[inline(always)]
fn load_rows<const N: usize>(l: &LoadsL<F64x<N>>) -> [[f64; N]; 8] {
    [
        l.axial_n.0,
        l.shear_n[0].0,
        l.shear_n[1].0,
        l.torsion_n_m.0,
        l.bending_i_n_m[0].0,
        l.bending_i_n_m[1].0,
        l.bending_j_n_m[0].0,
        l.bending_j_n_m[1].0,
    ]
}

/// Lane `k` of the rows of [`load_rows`].
#[inline(always)]
fn local_loads_of<const N: usize>(rows: &[[f64; N]; 8], k: usize) -> bond::LocalLoads {
    bond::LocalLoads {
        axial_n: rows[0][k],
        shear_n: [rows[1][k], rows[2][k]],
        torsion_n_m: rows[3][k],
        bending_i_n_m: [rows[4][k], rows[5][k]],
        bending_j_n_m: [rows[6][k], rows[7][k]],
    }
}

/// The outputs of a lane group in memory, lane-major.
#[repr(C, align(64))]
struct LaneOut<const N: usize> {
    /// Force on j, moment on i, moment on j (N, N m), each component a lane row.
    a: [[f64; N]; 9],
    /// Failure mask.
    fails: [u64; N],
}

impl<const N: usize> MaskX<N> {
    #[inline(always)]
    fn lane_set(m: Self, k: usize) -> bool {
        m.0[k] != 0
    }
}

/// The lane rows of a lane group's loads: force on j, moment on i, moment on j.
#[inline(always)]
fn action_rows<const N: usize>(a: &bond::ActionL<F64x<N>>) -> [[f64; N]; 9] {
    [
        a.force_on_j_n.x.0,
        a.force_on_j_n.y.0,
        a.force_on_j_n.z.0,
        a.moment_on_i_n_m.x.0,
        a.moment_on_i_n_m.y.0,
        a.moment_on_i_n_m.z.0,
        a.moment_on_j_n_m.x.0,
        a.moment_on_j_n_m.y.0,
        a.moment_on_j_n_m.z.0,
    ]
}

/// Loads (the rows of [`action_rows`]), local loads (the rows of [`load_rows`]) and failure
/// flag of bond `off` of a block with exact rotation vectors: one lane of the same law, out
/// of line (rare: bonds turned by more than about 0.1 rad).
#[cold]
#[inline(never)]
fn exact_lane(
    blk: &BondBlock,
    attach_j: &[[f64; BLOCK]; 4],
    failure: &FailureBlock,
    off: usize,
    state: &State,
) -> ([f64; 9], [f64; 8], bool) {
    let (a, l, fails, _) = lanes::<1>(blk, attach_j, failure, off, state, MaskX([u64::MAX]));
    (
        action_rows(&a).map(|r| r[0]),
        load_rows(&l).map(|r| r[0]),
        MaskX::lane_set(fails, 0),
    )
}

/// Loads, local loads and failure mask of the `N` bonds `off..off + N` of a block, and the
/// lanes whose rotation vectors are beyond the series range and not `exact` (their loads
/// are not exact).
#[inline(always)]
fn lanes<const N: usize>(
    blk: &BondBlock,
    attach_j: &[[f64; BLOCK]; 4],
    failure: &FailureBlock,
    off: usize,
    state: &State,
    exact: MaskX<N>,
) -> (bond::ActionL<F64x<N>>, LoadsL<F64x<N>>, MaskX<N>, MaskX<N>) {
    let (d, loads, inexact) = lane_loads::<N>(blk, attach_j, off, state, exact);
    let fails = fails_l(&loads, failure, off);
    (action_l(&loads, &d.frame), loads, fails, inexact)
}

/// Deformation and local loads of the `N` bonds `off..off + N` of a block, and the lanes
/// whose rotation vectors are beyond the series range and not `exact` (their loads are not
/// exact).
#[inline(always)]
fn lane_loads<const N: usize>(
    blk: &BondBlock,
    attach_j: &[[f64; BLOCK]; 4],
    off: usize,
    state: &State,
    exact: MaskX<N>,
) -> (bond::DeformationL<F64x<N>>, LoadsL<F64x<N>>, MaskX<N>) {
    // Gather the particle states of both ends. Both arrays cut to their common length:
    // one bounds check per end then covers both loads.
    let n = state.position_m.len().min(state.orientation.len());
    let (position_m, orientation) = (&state.position_m[..n], &state.orientation[..n]);
    let mut x = [[[0.0; N]; 3]; 2];
    let mut q = [[[0.0; N]; 4]; 2];
    for k in 0..N {
        for (end, idx) in [blk.i[off + k], blk.j[off + k]].into_iter().enumerate() {
            let p = &position_m[idx as usize];
            let o = orientation[idx as usize].quaternion();
            x[end][0][k] = p.x;
            x[end][1][k] = p.y;
            x[end][2][k] = p.z;
            q[end][0][k] = o.w;
            q[end][1][k] = o.i;
            q[end][2][k] = o.j;
            q[end][3][k] = o.k;
        }
    }
    let v3 = |a: &[[f64; N]; 3]| V3 {
        x: F64x(a[0]),
        y: F64x(a[1]),
        z: F64x(a[2]),
    };
    let quat = |a: &[[f64; N]; 4]| QuatL {
        w: F64x(a[0]),
        i: F64x(a[1]),
        j: F64x(a[2]),
        k: F64x(a[3]),
    };
    let input = BondInputL {
        x_i: v3(&x[0]),
        x_j: v3(&x[1]),
        q_i: quat(&q[0]),
        q_j: quat(&q[1]),
        attach_i: ldq(&blk.attach_i, off),
        attach_j: ldq(attach_j, off),
        length_m: ld(&blk.length_m, off),
    };
    let (d, inexact) = deformation_l(&input, exact);
    let c = CoefficientsL {
        axial_n_m: ld(&blk.axial_n_m, off),
        torsion_n_m_rad: ld(&blk.torsion_n_m_rad, off),
        bending_diag_n_m_rad: ld(&blk.bending_diag_n_m_rad, off),
        bending_off_n_m_rad: ld(&blk.bending_off_n_m_rad, off),
    };
    let loads = local_loads_l(&c, &d);
    (d, loads, inexact)
}

/// The SPEC.md section 2 failure test of [`bond::fails`] in squared form, per lane:
/// sigma_T = F_x/A + r_b |M_b|/I > S_T  <=>  d_T = S_T - F_x/A < 0 or (r_b/I)^2 |M_b|^2 > d_T^2
/// (|M_b| the larger end moment), alike for sigma_C = r_b |M_b|/I - F_x/A > S_C and
/// tau = |M_x| r_b/(2 I) + 4 |F_s|/(3 A) > S_tau.
#[inline(always)]
fn fails_l<const N: usize>(l: &LoadsL<F64x<N>>, blk: &FailureBlock, off: usize) -> MaskX<N> {
    let zero = F64x::<N>::splat(0.0);
    let axial = l.axial_n * ld(&blk.inv_area_m2, off);
    let sq = |v: [F64x<N>; 2]| v[0] * v[0] + v[1] * v[1];
    let (m_i, m_j) = (sq(l.bending_i_n_m), sq(l.bending_j_n_m));
    let bend = ld(&blk.bending_stress_sq, off) * F64x::select(m_i.gt(m_j), m_i, m_j);
    let d_t = ld(&blk.tensile_pa, off) - axial;
    let d_c = ld(&blk.compressive_pa, off) + axial;
    let d_s = ld(&blk.shear_pa, off) - l.torsion_n_m.abs() * ld(&blk.torsion_stress_m3, off);
    let shear = ld(&blk.shear_stress_sq, off) * sq(l.shear_n);
    d_t.lt(zero)
        | bend.gt(d_t * d_t)
        | d_c.lt(zero)
        | bend.gt(d_c * d_c)
        | d_s.lt(zero)
        | shear.gt(d_s * d_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::bond::{deformation, fails, BeamSection, LocalLoads};
    use crate::model::particles::Particles;
    use crate::model::{Params, World};
    use crate::structure::{diamond_block, spherical_random};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Uniform};

    /// The bonds and a randomly disturbed particle state of a world: centres moved by up to
    /// 10 um, every particle turned by up to 0.02 rad and every 7th by up to 0.4 rad (rotation
    /// vectors beyond the series range: the exact atan2 lanes; stresses beyond the strengths:
    /// failing bonds), and the two ends of bond 3 swapped (a chord opposite to the bond's
    /// frame: the half-turn alignment).
    fn disturbed(world: &World, seed: u64) -> (Bonds, Particles) {
        disturbed_by(world, seed, 1.0)
    }

    /// [`disturbed`] with all amplitudes scaled by `scale` (and bond 3 swapped only at 1).
    fn disturbed_by(world: &World, seed: u64, scale: f64) -> (Bonds, Particles) {
        let bonds = world.bonds().clone();
        let mut p = world.particles().clone();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let u = Uniform::new(-1.0, 1.0).unwrap();
        for k in 0..p.len() {
            let amp = scale * if k % 7 == 0 { 0.4 } else { 0.02 };
            let rot = Vector3::new(u.sample(&mut rng), u.sample(&mut rng), u.sample(&mut rng));
            p.orientation[k] = UnitQuaternion::from_scaled_axis(rot * amp);
            for c in 0..3 {
                p.position_m[k][c] += scale * 1e-5 * u.sample(&mut rng);
            }
        }
        if scale == 1.0 {
            let (i, j) = bonds.ends[3];
            p.position_m.swap(i as usize, j as usize);
        }
        (bonds, p)
    }

    /// The bond forces by the public scalar functions, bond by bond as the step did before
    /// the kernel: deformation, local loads, stresses, failure test, global action, summed in
    /// bond order. Returns forces, torques, intact flags.
    #[allow(clippy::needless_range_loop)]
    fn scalar_reference(
        bonds: &Bonds,
        p: &Particles,
    ) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Vec<bool>) {
        let zeros = vec![Vector3::zeros(); p.len()];
        scalar_reference_from(bonds, p, zeros.clone(), zeros)
    }

    /// [`scalar_reference`] with the sums starting from `f` and `t` instead of zero.
    #[allow(clippy::needless_range_loop)]
    fn scalar_reference_from(
        bonds: &Bonds,
        p: &Particles,
        mut f: Vec<Vector3<f64>>,
        mut t: Vec<Vector3<f64>>,
    ) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Vec<bool>) {
        let mut intact = bonds.intact.clone();
        for k in 0..bonds.len() {
            if !intact[k] {
                continue;
            }
            let (i, j) = (bonds.ends[k].0 as usize, bonds.ends[k].1 as usize);
            let d = deformation(&bonds.geometry(k, &p.position_m, &p.orientation));
            let l = bonds.coefficients[k].local_loads(&d);
            let s = l.stresses(bonds.section[k].radius_m);
            if fails(
                &s,
                bonds.compressive_strength_pa[k],
                bonds.tensile_strength_pa[k],
                bonds.shear_strength_pa[k],
            ) {
                intact[k] = false;
                continue;
            }
            let a = l.action(&d.frame);
            f[i] -= a.force_on_j_n;
            f[j] += a.force_on_j_n;
            t[i] += a.moment_on_i_n_m;
            t[j] += a.moment_on_j_n_m;
        }
        (f, t, intact)
    }

    fn bits(v: &[Vector3<f64>]) -> Vec<u64> {
        v.iter()
            .flat_map(|x| x.iter().map(|c| c.to_bits()))
            .collect()
    }

    /// Runs the kernel on `path` and compares forces, torques and intact flags bit for bit
    /// with the scalar reference. Returns the number of failed and of intact bonds. The
    /// kernel first evaluates `warm_up` (a state where no bond fails), as in a run, so
    /// that a bond breaking now has a stale non-zero entry in the parallel path's buffer.
    fn compare(
        bonds: &Bonds,
        warm_up: &Particles,
        p: &Particles,
        path: KernelPath,
    ) -> (usize, usize) {
        let (f_ref, t_ref, intact_ref) = scalar_reference(bonds, p);
        let mut b = bonds.clone();
        let mut f = vec![Vector3::zeros(); p.len()];
        let mut t = vec![Vector3::zeros(); p.len()];
        let mut kernel = BondKernel::default();
        kernel.set_path(Some(path));
        kernel.accumulate(
            &mut b,
            &warm_up.position_m,
            &warm_up.orientation,
            &mut f,
            &mut t,
        );
        assert_eq!(b.intact, bonds.intact, "no bond fails in the warm-up state");
        f.fill(Vector3::zeros());
        t.fill(Vector3::zeros());
        kernel.accumulate(&mut b, &p.position_m, &p.orientation, &mut f, &mut t);
        assert_eq!(b.intact, intact_ref, "{path:?}: intact flags");
        assert_eq!(bits(&f), bits(&f_ref), "{path:?}: forces");
        assert_eq!(bits(&t), bits(&t_ref), "{path:?}: torques");
        let failed = bonds.intact_count() - b.intact_count();
        (failed, b.intact_count())
    }

    /// Every kernel path this CPU runs gives the bits of the scalar law on the same inputs,
    /// with lanes past the last bond (425 bonds = 53 blocks + 1), atan2 lanes, a half-turn
    /// alignment and failing bonds. Catches: an instruction set path or lane width that
    /// computes differently (e.g. a contracted multiply-add, a lane mixed up in a select or
    /// a gather), a padding lane that leaks into the sums, a wrong failure mask.
    #[test]
    fn kernel_paths_give_the_same_bits() {
        let params = Params::default();
        let s = spherical_random(params.particle_radius_m, 1).unwrap();
        let world = World::new(&params, &s).unwrap();
        assert_eq!(world.bonds().len() % BLOCK, 1);
        let (bonds, p) = disturbed(&world, 7);
        // The inputs reach the rare branches.
        let theta_max = (0..bonds.len())
            .map(|k| {
                let d = deformation(&bonds.geometry(k, &p.position_m, &p.orientation));
                d.theta_i.norm().max(d.theta_j.norm())
            })
            .fold(0.0, f64::max);
        // atan(x)/x series up to x = tan(theta/2) < 0.05, theta < 0.1 rad.
        assert!(theta_max > 0.2, "largest bond rotation {theta_max} rad");
        let paths = KernelPath::supported();
        println!("kernel paths run on this CPU: {paths:?}");
        let (_, mild) = disturbed_by(&world, 7, 0.01);
        for path in paths {
            let (failed, intact) = compare(&bonds, &mild, &p, path);
            assert!(
                failed > 0 && intact > 100,
                "{failed} failed, {intact} intact"
            );
        }
    }

    /// `World::observables` with the bond loads by the kernel (every path) equals the one
    /// by the scalar law bit for bit, on the disturbed state of spherical_random (large
    /// rotations, bonds past their strength, a padding lane in the last block) with every
    /// fifth bond broken. Catches a lane's loads given to another bond (seen failing with
    /// the axial force of the next lane) or a component mixed up that the stresses see (not
    /// the two shear components: only their norm enters), a broken bond or a padding lane
    /// counted, intact bonds visited out of bond order (the sums' bits), a bond left out.
    #[test]
    fn observables_by_the_kernel_are_the_scalar_law_s() {
        let params = Params::default();
        let s = spherical_random(params.particle_radius_m, 1).unwrap();
        let mut world = World::new(&params, &s).unwrap();
        let (mut bonds, p) = disturbed(&world, 7);
        for k in (0..bonds.len()).step_by(5) {
            bonds.intact[k] = false;
        }
        world.bonds = bonds;
        world.particles = p;
        let n = world.particles.len();
        world.bond_kernel.ensure(&world.bonds, n);
        let scalar = world.observables_by(false);
        assert!(scalar.broken_bonds > 80 && scalar.intact_bonds > 300);
        assert!(scalar.peak_bond_stress_pa > 0.0 && scalar.total_shear_bond_stress_pa > 0.0);
        for path in KernelPath::supported() {
            world.bond_kernel.set_path(Some(path));
            let lanes = world.observables_by(true);
            assert_eq!(lanes, scalar, "{path:?}");
            // Also -0.0 against 0.0 (the shortest round-trip representation of each value).
            assert_eq!(format!("{lanes:?}"), format!("{scalar:?}"), "{path:?}");
        }
    }

    /// The parallel paths (above PARALLEL_MIN_BONDS) on 2 and 3 threads give the bits of
    /// the serial scalar sum: the ownership partition on the lattice's own numbering (its
    /// bonds of a segment are close in the bond list) and the buffer with the gather per
    /// particle on the same block with its particles numbered at random (the partition
    /// would evaluate most blocks twice). Catches, partition: a task that adds a foreign
    /// end, skips an own end of a block it shares, or evaluates its blocks out of order; a
    /// failure lost or applied during the step. Buffer: a gather out of bond order, a wrong
    /// end in the CSR entry, a bond broken in this step still gathered (its buffer entry is
    /// the last step's), a chunk offset error.
    #[test]
    fn parallel_paths_give_the_serial_bits() {
        let params = Params::default();
        let lattice = diamond_block(6, 4.25e-3, params.particle_radius_m);
        let mut shuffled = lattice.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for k in (1..shuffled.centres_m.len()).rev() {
            let other = Uniform::new_inclusive(0, k).unwrap().sample(&mut rng);
            shuffled.centres_m.swap(k, other);
        }
        for (s, partitioned) in [(lattice, true), (shuffled, false)] {
            let world = World::new(&params, &s).unwrap();
            assert!(world.bonds().len() >= PARALLEL_MIN_BONDS + CHUNK_BONDS);
            let (bonds, p) = disturbed(&world, 11);
            let (_, mild) = disturbed_by(&world, 11, 0.01);
            for threads in [2, 3] {
                let kernel = BondKernel::build(&bonds, p.len());
                let part = Partition::build(&kernel.blocks, bonds.len(), p.len(), threads);
                let ratio = part.evaluated / kernel.blocks.len() as f64;
                assert_eq!(ratio <= MAX_DUPLICATION, partitioned, "{threads}: {ratio}");
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| {
                    let (failed, intact) = compare(&bonds, &mild, &p, KernelPath::detect());
                    assert!(
                        failed > 0 && intact > 1000,
                        "{failed} failed, {intact} intact"
                    );
                });
            }
        }
    }

    /// The force reset fused into the sums (`reset_and_accumulate`, as the time step calls
    /// it) with external loads and gravity gives the bits of the reset F = F_ext - g m e_z,
    /// T = T_ext (typed here) followed by the scalar sums in bond order, from accumulators
    /// holding stale values, on 1 thread and on 2 (each task resets the segments it owns).
    /// Catches: a segment left unreset (a stale force kept), the reset after or between the
    /// bonds, another particle's base, gravity with the wrong sign.
    #[test]
    fn fused_reset_gives_the_reset_then_the_sums() {
        let params = Params::default();
        let s = diamond_block(6, 4.25e-3, params.particle_radius_m);
        let world = World::new(&params, &s).unwrap();
        let (bonds, mut p) = disturbed(&world, 13);
        let (_, mild) = disturbed_by(&world, 13, 0.01);
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let u = Uniform::new(-1.0, 1.0).unwrap();
        let mut v = |scale: f64| {
            Vector3::new(u.sample(&mut rng), u.sample(&mut rng), u.sample(&mut rng)) * scale
        };
        for k in 0..p.len() {
            p.external_force_n[k] = v(1e-2);
            p.external_torque_n_m[k] = v(1e-5);
        }
        let g = 9.81;
        let f0: Vec<_> = (0..p.len())
            .map(|k| p.external_force_n[k] - Vector3::new(0.0, 0.0, g * p.mass_kg[k]))
            .collect();
        let (f_ref, t_ref, intact_ref) =
            scalar_reference_from(&bonds, &p, f0, p.external_torque_n_m.clone());
        let base = ForceBase {
            external_force_n: &p.external_force_n,
            external_torque_n_m: &p.external_torque_n_m,
            mass_kg: &p.mass_kg,
            gravity_m_s2: g,
        };
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut b = bonds.clone();
                let mut kernel = BondKernel::default();
                let mut f = vec![Vector3::repeat(1e3); p.len()];
                let mut t = vec![Vector3::repeat(-1e3); p.len()];
                let (x, q) = (&mild.position_m, &mild.orientation);
                kernel.reset_and_accumulate(&mut b, x, q, &base, &mut f, &mut t);
                assert_eq!(b.intact, bonds.intact, "no bond fails in the warm-up state");
                f.fill(Vector3::repeat(7.0));
                t.fill(Vector3::repeat(-7.0));
                let (x, q) = (&p.position_m, &p.orientation);
                kernel.reset_and_accumulate(&mut b, x, q, &base, &mut f, &mut t);
                assert_eq!(b.intact, intact_ref, "{threads} thread(s): intact flags");
                assert_eq!(bits(&f), bits(&f_ref), "{threads} thread(s): forces");
                assert_eq!(bits(&t), bits(&t_ref), "{threads} thread(s): torques");
            });
        }
        assert!(bonds.intact_count() > intact_ref.iter().filter(|&&i| i).count());
    }

    /// Bonds whose attached frames at i and j differ and whose strengths differ from bond
    /// to bond (the kernel then keeps the frames at j and the failure constants per block
    /// instead of once) give the bits of the scalar law, serially (the sphere) and in the
    /// parallel chunks (the 6-cell block on 2 threads). Catches: the frame at i used for
    /// both ends, a block's shared constants taken from another block (e.g. a chunk's
    /// local block number instead of the kernel's).
    #[test]
    fn unshared_frames_and_strengths_give_the_scalar_bits() {
        let params = Params::default();
        let sphere = spherical_random(params.particle_radius_m, 1).unwrap();
        let block = diamond_block(6, 4.25e-3, params.particle_radius_m);
        for (s, threads) in [(sphere, 1), (block, 2)] {
            let world = World::new(&params, &s).unwrap();
            let (mut bonds, p) = disturbed(&world, 5);
            let (_, mild) = disturbed_by(&world, 5, 0.01);
            for k in 0..bonds.len() {
                if k % 3 == 1 {
                    let turn = UnitQuaternion::from_scaled_axis(Vector3::new(1e-3, -2e-3, 5e-4));
                    bonds.attach_j[k] = bonds.attach_i[k] * turn;
                }
                if k % 5 == 2 {
                    bonds.tensile_strength_pa[k] *= 0.5;
                    bonds.shear_strength_pa[k] *= 2.0;
                }
            }
            let kernel = BondKernel::build(&bonds, p.len());
            assert_eq!(kernel.attach_j.len(), kernel.blocks.len());
            assert_eq!(kernel.failure.len(), kernel.blocks.len());
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let paths = if threads == 1 {
                    KernelPath::supported()
                } else {
                    vec![KernelPath::detect()]
                };
                for path in paths {
                    let (failed, intact) = compare(&bonds, &mild, &p, path);
                    assert!(
                        failed > 0 && intact > 100,
                        "{failed} failed, {intact} intact"
                    );
                }
            });
        }
    }

    /// The built worlds' bonds share their frames at j and their failure constants: the
    /// kernel keeps them once (80 bytes per bond streamed, not 168).
    #[test]
    fn built_worlds_share_frames_and_failure_constants() {
        let params = Params::default();
        let s = diamond_block(6, 4.25e-3, params.particle_radius_m);
        let world = World::new(&params, &s).unwrap();
        let kernel = BondKernel::build(world.bonds(), world.particles().len());
        assert!(kernel.attach_j.is_empty());
        assert_eq!(kernel.failure.len(), 1);
        assert_eq!(std::mem::size_of::<BondBlock>(), 80 * BLOCK);
    }

    /// The squared failure test of the kernel decides as [`fails`] on the stresses of
    /// [`LocalLoads::stresses`], for random loads around the strengths (each criterion alone
    /// and all together), except within 1e-9 of a strength (where the two roundings may
    /// differ). Catches a wrong sign of the axial term, a lost case d < 0, the smaller end
    /// moment instead of the larger one, a wrong stress constant.
    #[test]
    fn squared_failure_test_matches_the_stresses() {
        let section = BeamSection {
            length_m: 4.25e-3,
            radius_m: 1.3e-3,
            youngs_modulus_pa: 136e6,
            shear_modulus_pa: 136e6 / 2.8,
            shear_coefficient: 0.9,
        };
        let (sc, st, ss) = (50e6, 10e6, 12e6);
        let n = BLOCK;
        let bonds = Bonds {
            ends: vec![(0, 1); n],
            section: vec![section; n],
            coefficients: vec![section.coefficients(); n],
            attach_i: vec![UnitQuaternion::identity(); n],
            attach_j: vec![UnitQuaternion::identity(); n],
            compressive_strength_pa: vec![sc; n],
            tensile_strength_pa: vec![st; n],
            shear_strength_pa: vec![ss; n],
            intact: vec![true; n],
        };
        let kernel = BondKernel::build(&bonds, 2);
        let blk = &kernel.failure[0];
        let (a, i) = (section.area_m2(), section.inertia_m4());
        let r = section.radius_m;
        // Load scales at which each stress reaches its strength alone.
        let f_axial = st * a;
        let m_bend = st * i / r;
        let m_tors = ss * 2.0 * i / r;
        let f_shear = ss * 3.0 * a / 4.0;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let u = Uniform::new(-1.6, 1.6).unwrap();
        let (mut agree, mut failed, mut skipped) = (0, 0, 0);
        for case in 0..4000 {
            let on = |c: usize| {
                if case % 5 == 4 || case % 5 == c {
                    1.0
                } else {
                    0.05
                }
            };
            let mut lanes: [LocalLoads; BLOCK] = [LocalLoads::default(); BLOCK];
            for l in lanes.iter_mut() {
                let mut g = || u.sample(&mut rng);
                *l = LocalLoads {
                    axial_n: on(0) * f_axial * g() * 3.0,
                    shear_n: [on(1) * f_shear * g(), on(1) * f_shear * g()],
                    torsion_n_m: on(2) * m_tors * g(),
                    bending_i_n_m: [on(3) * m_bend * g(), on(3) * m_bend * g()],
                    bending_j_n_m: [on(3) * m_bend * g(), on(3) * m_bend * g()],
                };
            }
            let pick = |f: &dyn Fn(&LocalLoads) -> f64| F64x::<BLOCK>(lanes.map(|l| f(&l)));
            let ll = LoadsL {
                axial_n: pick(&|l| l.axial_n),
                shear_n: [pick(&|l| l.shear_n[0]), pick(&|l| l.shear_n[1])],
                torsion_n_m: pick(&|l| l.torsion_n_m),
                bending_i_n_m: [pick(&|l| l.bending_i_n_m[0]), pick(&|l| l.bending_i_n_m[1])],
                bending_j_n_m: [pick(&|l| l.bending_j_n_m[0]), pick(&|l| l.bending_j_n_m[1])],
            };
            let mask = fails_l(&ll, blk, 0);
            for (k, l) in lanes.iter().enumerate() {
                let s = l.stresses(r);
                let margin = [(s.compressive_pa, sc), (s.tensile_pa, st), (s.shear_pa, ss)]
                    .iter()
                    .map(|(v, lim)| ((v - lim) / lim).abs())
                    .fold(f64::INFINITY, f64::min);
                if margin < 1e-9 {
                    skipped += 1;
                    continue;
                }
                let want = fails(&s, sc, st, ss);
                assert_eq!(
                    MaskX::lane_set(mask, k),
                    want,
                    "case {case} lane {k}: {l:?} {s:?}"
                );
                agree += 1;
                failed += want as usize;
            }
        }
        assert!(
            failed > 3000 && agree - failed > 3000,
            "{failed} of {agree}"
        );
        assert!(skipped < 10, "{skipped} cases at the threshold");
    }
}
