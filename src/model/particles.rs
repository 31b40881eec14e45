//! Particle state in structure-of-arrays layout, and the velocity Verlet half-steps.
//!
//! Owns: positions, velocities, orientations, angular velocities, mass properties, force and
//! torque accumulators, constraints. Does not compute forces.

use multiversion::multiversion;
use multiversion::target::target_cfg_f;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::bond_kernel::{detected_path, KernelPath};
use super::bond_kernel_lane::{F64x, Lane};
use super::neighbor::Moves;

/// How a particle moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Constraint {
    /// Free: 6 degrees of freedom integrated from forces and torques.
    #[default]
    Free,
    /// Fixed in place, no rotation; its reaction is not counted on a platen.
    Fixed,
    /// Held by the bottom platen (fixed); the force it takes counts on the bottom platen.
    BottomPlaten,
    /// Held by the top platen (translates with it, no rotation); the force it takes counts
    /// on the top platen.
    TopPlaten,
}

/// Particle state, one entry per particle in each array.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Particles {
    /// Centre positions (m).
    pub position_m: Vec<Vector3<f64>>,
    /// Initial centre positions (m), for displacement output and constrained motion.
    pub initial_position_m: Vec<Vector3<f64>>,
    /// Velocities (m/s).
    pub velocity_m_s: Vec<Vector3<f64>>,
    /// Orientations (body to world).
    pub orientation: Vec<UnitQuaternion<f64>>,
    /// Angular velocities in the world frame (rad/s).
    pub angular_velocity_rad_s: Vec<Vector3<f64>>,
    /// Radii (m).
    pub radius_m: Vec<f64>,
    /// Masses (kg).
    pub mass_kg: Vec<f64>,
    /// Moments of inertia 2/5 m r^2 of the isotropic spheres (kg m^2).
    pub inertia_kg_m2: Vec<f64>,
    /// Force accumulators (N).
    pub force_n: Vec<Vector3<f64>>,
    /// Torque accumulators (N m).
    pub torque_n_m: Vec<Vector3<f64>>,
    /// Constant external forces (N), e.g. static test loads.
    pub external_force_n: Vec<Vector3<f64>>,
    /// Constant external torques (N m).
    pub external_torque_n_m: Vec<Vector3<f64>>,
    /// Constraints.
    pub constraint: Vec<Constraint>,
    /// 1/m for free particles, 0 for held ones (1/kg); derived, see
    /// [`Self::refresh_motion_factors`].
    #[serde(skip)]
    inv_mass_per_kg: Vec<f64>,
    /// 1/I for free particles, 0 for held ones (1/(kg m^2)); derived.
    #[serde(skip)]
    inv_inertia_per_kg_m2: Vec<f64>,
    /// 1 for free particles, 0 for held ones: the factor of the drift; derived.
    #[serde(skip)]
    mobility: Vec<f64>,
    /// The particles held by a platen, in increasing order (the step visits only these to
    /// move them with the platens and to sum the reactions); derived.
    #[serde(skip)]
    pub(super) held: Vec<u32>,
    /// Every external force and torque is +0.0 in every component (the force reset then
    /// skips them); derived, see [`Self::refresh_motion_factors`].
    #[serde(skip)]
    pub(super) no_external_loads: bool,
}

/// Particles per parallel work item of the integrator; below twice this it runs on one
/// thread.
pub const PARTICLE_CHUNK: usize = 2048;

/// Something a parallel pass over particles can cut in two ([`for_each_chunk`]): views of
/// the arrays of a range of consecutive particles.
pub(super) trait Split: Sized + Send {
    /// Number of particles.
    fn len(&self) -> usize;
    /// The first `mid` particles and the rest.
    fn split_at(self, mid: usize) -> (Self, Self);
}

/// Runs `f` on pieces of `c` of [`PARTICLE_CHUNK`] to twice that many particles, in
/// parallel (rayon's join), or on all of `c` at once below twice [`PARTICLE_CHUNK`]; returns
/// whether `f` returned true for any piece. Each particle is in exactly one piece, so a
/// pass whose particles do not depend on one another gives the same bits for any number
/// of threads.
pub(super) fn for_each_chunk<C: Split>(c: C, f: &(impl Fn(C) -> bool + Sync)) -> bool {
    let n = c.len();
    if n < 2 * PARTICLE_CHUNK {
        return f(c);
    }
    let mid = n / PARTICLE_CHUNK / 2 * PARTICLE_CHUNK;
    let (a, b) = c.split_at(mid);
    let (a, b) = rayon::join(|| for_each_chunk(a, f), || for_each_chunk(b, f));
    a || b
}

/// The arrays of the velocity Verlet passes for the particles `start..start + len`
/// ([`Particles::motion_mut`]).
pub(super) struct MotionChunk<'a> {
    /// Index of the first particle.
    pub start: usize,
    /// Positions (m).
    pub position_m: &'a mut [Vector3<f64>],
    /// Velocities (m/s).
    pub velocity_m_s: &'a mut [Vector3<f64>],
    /// Angular velocities (rad/s).
    pub angular_velocity_rad_s: &'a mut [Vector3<f64>],
    /// Orientations.
    pub orientation: &'a mut [UnitQuaternion<f64>],
    /// Force accumulators (N).
    pub force_n: &'a mut [Vector3<f64>],
    /// Torque accumulators (N m).
    pub torque_n_m: &'a mut [Vector3<f64>],
    /// 1/m, 0 for held particles (1/kg).
    pub inv_mass_per_kg: &'a [f64],
    /// 1/I, 0 for held particles (1/(kg m^2)).
    pub inv_inertia_per_kg_m2: &'a [f64],
    /// 1 for free particles, 0 for held ones.
    pub mobility: &'a [f64],
}

impl Split for MotionChunk<'_> {
    fn len(&self) -> usize {
        self.position_m.len()
    }

    fn split_at(self, mid: usize) -> (Self, Self) {
        let (x0, x1) = self.position_m.split_at_mut(mid);
        let (v0, v1) = self.velocity_m_s.split_at_mut(mid);
        let (w0, w1) = self.angular_velocity_rad_s.split_at_mut(mid);
        let (q0, q1) = self.orientation.split_at_mut(mid);
        let (f0, f1) = self.force_n.split_at_mut(mid);
        let (t0, t1) = self.torque_n_m.split_at_mut(mid);
        let (im0, im1) = self.inv_mass_per_kg.split_at(mid);
        let (ii0, ii1) = self.inv_inertia_per_kg_m2.split_at(mid);
        let (m0, m1) = self.mobility.split_at(mid);
        (
            MotionChunk {
                start: self.start,
                position_m: x0,
                velocity_m_s: v0,
                angular_velocity_rad_s: w0,
                orientation: q0,
                force_n: f0,
                torque_n_m: t0,
                inv_mass_per_kg: im0,
                inv_inertia_per_kg_m2: ii0,
                mobility: m0,
            },
            MotionChunk {
                start: self.start + mid,
                position_m: x1,
                velocity_m_s: v1,
                angular_velocity_rad_s: w1,
                orientation: q1,
                force_n: f1,
                torque_n_m: t1,
                inv_mass_per_kg: im1,
                inv_inertia_per_kg_m2: ii1,
                mobility: m1,
            },
        )
    }
}

impl MotionChunk<'_> {
    /// The particles of the chunk in order, each as its [`Motion`] (zipped iterators: no
    /// bounds checks).
    #[inline(always)]
    pub fn iter_mut(&mut self) -> impl Iterator<Item = Motion<'_>> {
        self.position_m
            .iter_mut()
            .zip(self.velocity_m_s.iter_mut())
            .zip(self.angular_velocity_rad_s.iter_mut())
            .zip(self.orientation.iter_mut())
            .zip(self.force_n.iter_mut().zip(self.torque_n_m.iter_mut()))
            .zip(
                (self.inv_mass_per_kg.iter())
                    .zip(self.inv_inertia_per_kg_m2)
                    .zip(self.mobility),
            )
            .map(|(((((x, v), w), q), (f, t)), ((im, ii), mob))| Motion {
                position_m: x,
                velocity_m_s: v,
                angular_velocity_rad_s: w,
                orientation: q,
                force_n: f,
                torque_n_m: t,
                inv_mass_per_kg: *im,
                inv_inertia_per_kg_m2: *ii,
                mobility: *mob,
            })
    }
}

/// One particle's entries of a [`MotionChunk`].
pub(super) struct Motion<'a> {
    /// Position (m).
    pub position_m: &'a mut Vector3<f64>,
    /// Velocity (m/s).
    pub velocity_m_s: &'a mut Vector3<f64>,
    /// Angular velocity (rad/s).
    pub angular_velocity_rad_s: &'a mut Vector3<f64>,
    /// Orientation.
    pub orientation: &'a mut UnitQuaternion<f64>,
    /// Force accumulator (N).
    pub force_n: &'a mut Vector3<f64>,
    /// Torque accumulator (N m).
    pub torque_n_m: &'a mut Vector3<f64>,
    /// 1/m, 0 if held (1/kg).
    pub inv_mass_per_kg: f64,
    /// 1/I, 0 if held (1/(kg m^2)).
    pub inv_inertia_per_kg_m2: f64,
    /// 1 free, 0 held.
    pub mobility: f64,
}

/// The per-particle constants beside a [`MotionChunk`] ([`Particles::motion_mut`]), all
/// particles.
pub(super) struct ParticleConstants<'a> {
    /// Radii (m).
    pub radius_m: &'a [f64],
    /// Masses (kg).
    pub mass_kg: &'a [f64],
    /// Moments of inertia (kg m^2).
    pub inertia_kg_m2: &'a [f64],
    /// Constraints.
    pub constraint: &'a [Constraint],
}

/// Which velocity Verlet passes a pass over the particles makes over a step `dt_s`
/// ([`VerletStep::apply`]): the closing half kick of the step that computed the current
/// forces (`close`), then the opening half kick and the drift of the next step (`open`).
#[derive(Debug, Clone, Copy)]
pub(super) struct VerletStep {
    dt_s: f64,
    half_s: f64,
    close: bool,
    open: bool,
}

impl VerletStep {
    /// The passes over a step `dt_s`.
    pub fn new(dt_s: f64, close: bool, open: bool) -> Self {
        Self {
            dt_s,
            half_s: 0.5 * dt_s,
            close,
            open,
        }
    }

    /// Whether the pass moves the particles (the drift).
    pub fn drifts(&self) -> bool {
        self.open
    }

    /// The step (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The passes for the particle `m` with force `f` (N) and torque `t` (N m), each half
    /// kick written v += F (1/m dt/2), w += T (1/I dt/2) with the precomputed 1/m and 1/I.
    /// Held particles keep their state without a branch in the kicks and the drift:
    /// 1/m = 1/I = mobility = 0. The rotation is the exponential map of
    /// [`rotation_quaternion`].
    #[inline(always)]
    pub fn apply(&self, m: &mut Motion, f: &Vector3<f64>, t: &Vector3<f64>) {
        let (v, w) = (&mut *m.velocity_m_s, &mut *m.angular_velocity_rad_s);
        // Velocity Verlet half kick (SPEC.md section 4), once or twice.
        let (dv, dw) = (
            f * (m.inv_mass_per_kg * self.half_s),
            t * (m.inv_inertia_per_kg_m2 * self.half_s),
        );
        if self.close {
            *v += dv;
            *w += dw;
        }
        if self.open {
            *v += dv;
            *w += dw;
            let h = self.dt_s * m.mobility;
            *m.position_m += *v * h;
            // Held particles (h = 0) and exact rest skip the rotation: their
            // orientation keeps its bits instead of being renormalised.
            let theta = *w * h;
            if theta != Vector3::zeros() {
                *m.orientation = rotate(&theta, m.orientation);
            }
        }
    }
}

/// The velocity Verlet passes `step` over the particles of `c` ([`VerletStep::apply`]), in
/// lanes of particles compiled for `path` (4 on baseline x86-64, 8 with AVX2 or AVX-512; the
/// bond kernel's dispatch) and one by one for the remainder; then, with `moves`,
/// the neighbour list's staleness test of each drifted particle. Returns whether one of them
/// moved beyond it. Every lane makes the scalar pass's IEEE operations in its order (no
/// fused multiply-add), so every path and width gives the same bits.
pub(super) fn verlet_pass(
    path: KernelPath,
    step: &VerletStep,
    c: MotionChunk,
    moves: Option<&Moves>,
) -> bool {
    match path {
        KernelPath::Baseline => verlet_baseline(step, c, moves),
        KernelPath::Avx2 => verlet_avx2(step, c, moves),
        KernelPath::Avx512 => verlet_avx512(step, c, moves),
    }
}

/// [`verlet_lanes`] compiled for baseline x86-64, lanes of 4: the `Baseline` path, and what
/// the AVX2 and AVX-512 functions below call where the CPU lacks their instructions (every
/// path gives the same bits). Not inlined: one baseline copy, not three (build time).
#[inline(never)]
fn verlet_baseline(step: &VerletStep, c: MotionChunk, moves: Option<&Moves>) -> bool {
    verlet_lanes::<4>(step, c, moves)
}

/// [`verlet_lanes`] compiled for AVX2 (the baseline one where the CPU lacks it), lanes of 8.
#[multiversion(targets("x86_64+avx2+avx"))]
fn verlet_avx2(step: &VerletStep, c: MotionChunk, moves: Option<&Moves>) -> bool {
    if target_cfg_f!(target_feature = "avx2") {
        verlet_lanes::<8>(step, c, moves)
    } else {
        verlet_baseline(step, c, moves)
    }
}

/// [`verlet_lanes`] compiled for AVX-512 (the baseline one where the CPU lacks it).
#[multiversion(targets("x86_64+avx512f+avx512dq+avx512vl+avx2+avx"))]
fn verlet_avx512(step: &VerletStep, c: MotionChunk, moves: Option<&Moves>) -> bool {
    if target_cfg_f!(target_feature = "avx512f") {
        verlet_lanes::<8>(step, c, moves)
    } else {
        verlet_baseline(step, c, moves)
    }
}

/// [`verlet_pass`] in lanes of `N` particles.
#[inline(always)]
fn verlet_lanes<const N: usize>(step: &VerletStep, c: MotionChunk, moves: Option<&Moves>) -> bool {
    let n = c.len();
    let (mut head, mut tail) = c.split_at(n - n % N);
    let mut moved = false;
    let mut g = 0;
    while g + N <= head.len() {
        step.apply_lanes::<N>(&mut head, g);
        if let Some(mv) = moves {
            for k in g..g + N {
                moved |= mv.moved(head.start + k, &head.position_m[k]);
            }
        }
        g += N;
    }
    let start = tail.start;
    for (k, mut m) in tail.iter_mut().enumerate() {
        let (f, t) = (*m.force_n, *m.torque_n_m);
        step.apply(&mut m, &f, &t);
        if let Some(mv) = moves {
            moved |= mv.moved(start + k, m.position_m);
        }
    }
    moved
}

/// The `N` entries of `s` from `g` on.
#[inline(always)]
fn group<const N: usize, T>(s: &[T], g: usize) -> &[T; N] {
    s[g..g + N].try_into().expect("N entries")
}

/// The `N` entries of `s` from `g` on, mutable.
#[inline(always)]
fn group_mut<const N: usize, T>(s: &mut [T], g: usize) -> &mut [T; N] {
    (&mut s[g..g + N]).try_into().expect("N entries")
}

/// The components of `N` vectors as three lanes.
// Index loops over the lanes on purpose: the form LLVM turns into vector operations.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn load3<const N: usize>(a: &[Vector3<f64>; N]) -> [F64x<N>; 3] {
    let mut out = [F64x([0.0; N]); 3];
    for k in 0..N {
        for d in 0..3 {
            out[d].0[k] = a[k][d];
        }
    }
    out
}

/// Three lanes written back as `N` vectors.
// Index loops over the lanes on purpose: the form LLVM turns into vector operations.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn store3<const N: usize>(a: &mut [Vector3<f64>; N], v: &[F64x<N>; 3]) {
    for k in 0..N {
        for d in 0..3 {
            a[k][d] = v[d].0[k];
        }
    }
}

impl VerletStep {
    /// [`Self::apply`] for the `N` particles of `c` from `g` on, with their forces and
    /// torques of `c`, in lanes. The rotation exp(theta/2) q takes the series and the Newton
    /// renormalisation in every lane; a lane beyond either ([`EXP_SERIES_MAX_ANGLE_RAD`],
    /// the square-root renormalisation) is turned again by the scalar [`rotate`] from its
    /// old orientation, a lane with theta = 0 keeps its orientation (a select).
    #[inline(always)]
    fn apply_lanes<const N: usize>(&self, c: &mut MotionChunk, g: usize) {
        let half = F64x::splat(self.half_s);
        let h = F64x::splat(self.dt_s) * F64x(*group::<N, _>(c.mobility, g));
        // Velocity Verlet half kick (SPEC.md section 4) and drift, as in `apply`: the
        // translation, then the rotation (fewer values live at a time).
        let sm = F64x(*group::<N, _>(c.inv_mass_per_kg, g)) * half;
        let f = load3(group::<N, _>(c.force_n, g));
        let vs = group_mut::<N, _>(c.velocity_m_s, g);
        let mut v = load3(vs);
        if let Some(dx) = self.kick_lanes(&f, sm, &mut v, h) {
            let xs = group_mut::<N, _>(c.position_m, g);
            let mut x = load3(xs);
            for d in 0..3 {
                x[d] = x[d] + dx[d];
            }
            store3(xs, &x);
        }
        store3(vs, &v);
        let si = F64x(*group::<N, _>(c.inv_inertia_per_kg_m2, g)) * half;
        let t = load3(group::<N, _>(c.torque_n_m, g));
        let ws = group_mut::<N, _>(c.angular_velocity_rad_s, g);
        let mut w = load3(ws);
        if let Some(theta) = self.kick_lanes(&t, si, &mut w, h) {
            rotate_lanes(&theta, group_mut::<N, _>(c.orientation, g));
        }
        store3(ws, &w);
    }

    /// The half kicks of [`Self::apply`] on one lane of velocities `u` (m/s or rad/s) by the
    /// loads `f` (N or N m) times `s` (the inverse mass or inertia times dt/2): once to close
    /// the step, once more to open it; then, opening, the drift `u h` (the displacement in m
    /// or the rotation vector in rad, `h` the time step times the mobility), else `None`.
    #[inline(always)]
    fn kick_lanes<const N: usize>(
        &self,
        f: &[F64x<N>; 3],
        s: F64x<N>,
        u: &mut [F64x<N>; 3],
        h: F64x<N>,
    ) -> Option<[F64x<N>; 3]> {
        let mut du = *f;
        for d in 0..3 {
            du[d] = f[d] * s;
        }
        if self.close {
            for d in 0..3 {
                u[d] = u[d] + du[d];
            }
        }
        if !self.open {
            return None;
        }
        let mut drift = du;
        for d in 0..3 {
            u[d] = u[d] + du[d];
            drift[d] = u[d] * h;
        }
        Some(drift)
    }
}

/// [`rotate`] of `N` orientations `q` by the rotation vectors `theta` (rad) in lanes, with
/// the same operations as the scalar form (nalgebra's quaternion product and squared norms,
/// written out in its order), `q` kept where theta = 0 as in [`VerletStep::apply`].
// Index loops over the lanes on purpose: the form LLVM turns into vector operations.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn rotate_lanes<const N: usize>(theta: &[F64x<N>; 3], q: &mut [UnitQuaternion<f64>; N]) {
    let [tx, ty, tz] = *theta;
    let zero = F64x::splat(0.0);
    let rest = tx.equal(zero) & ty.equal(zero) & tz.equal(zero);
    // |theta|^2 as Vector3::norm_squared: (x^2 + y^2) + z^2.
    let t2 = tx * tx + ty * ty + tz * tz;
    let (rw, s) = half_angle_series(t2);
    let (ri, rj, rk) = (tx * s, ty * s, tz * s);
    let mut qc = [F64x([0.0; N]); 4];
    for k in 0..N {
        let c = &q[k].as_ref().coords;
        for d in 0..4 {
            qc[d].0[k] = c[d];
        }
    }
    let [qi, qj, qk, qw] = qc;
    // The Hamilton product r q (nalgebra's order of terms).
    let pw = rw * qw - ri * qi - rj * qj - rk * qk;
    let pi = rw * qi + ri * qw + rj * qk - rk * qj;
    let pj = rw * qj - ri * qk + rj * qw + rk * qi;
    let pk = rw * qk + ri * qj - rj * qi + rk * qw;
    // |p|^2 as nalgebra's 4-vector dot product of the coordinates (i, j, k, w):
    // (i^2 + k^2) + (j^2 + w^2).
    let n2 = (pi * pi + pk * pk) + (pj * pj + pw * pw);
    // One Newton step of 1/sqrt from 1, as in `rotate`.
    let newton = F64x::splat(0.5) * (F64x::splat(3.0) - n2);
    let p = [pi, pj, pk, pw];
    let mut out = qc;
    for d in 0..4 {
        out[d] = F64x::select(rest, qc[d], p[d] * newton);
    }
    let series = t2.lt(F64x::splat(
        EXP_SERIES_MAX_ANGLE_RAD * EXP_SERIES_MAX_ANGLE_RAD,
    ));
    let near = (n2 - F64x::splat(1.0))
        .abs()
        .lt(F64x::splat(NEWTON_NORMALISE_MAX_DEVIATION));
    let scalar = !rest & !(series & near);
    let lane = |c: &[F64x<N>; 4], k: usize| {
        UnitQuaternion::new_unchecked(Quaternion::new(c[3].0[k], c[0].0[k], c[1].0[k], c[2].0[k]))
    };
    for k in 0..N {
        q[k] = lane(&out, k);
    }
    if F64x::any(scalar) {
        for k in 0..N {
            if F64x::mask_lane(scalar, k) {
                let theta_k = Vector3::new(tx.0[k], ty.0[k], tz.0[k]);
                q[k] = rotate(&theta_k, &lane(&qc, k));
            }
        }
    }
}

impl Particles {
    /// Spheres at rest with the given centres and radii and density (kg/m^3).
    pub fn new(centres_m: &[Vector3<f64>], radii_m: &[f64], density_kg_m3: f64) -> Self {
        let n = centres_m.len();
        let mass_kg: Vec<f64> = radii_m
            .iter()
            .map(|r| density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
            .collect();
        // Solid sphere moment of inertia 2/5 m r^2.
        let inertia_kg_m2 = mass_kg
            .iter()
            .zip(radii_m)
            .map(|(m, r)| 0.4 * m * r * r)
            .collect();
        let mut particles = Self {
            position_m: centres_m.to_vec(),
            initial_position_m: centres_m.to_vec(),
            velocity_m_s: vec![Vector3::zeros(); n],
            orientation: vec![UnitQuaternion::identity(); n],
            angular_velocity_rad_s: vec![Vector3::zeros(); n],
            radius_m: radii_m.to_vec(),
            mass_kg,
            inertia_kg_m2,
            force_n: vec![Vector3::zeros(); n],
            torque_n_m: vec![Vector3::zeros(); n],
            external_force_n: vec![Vector3::zeros(); n],
            external_torque_n_m: vec![Vector3::zeros(); n],
            constraint: vec![Constraint::Free; n],
            inv_mass_per_kg: Vec::new(),
            inv_inertia_per_kg_m2: Vec::new(),
            mobility: Vec::new(),
            held: Vec::new(),
            no_external_loads: false,
        };
        particles.refresh_motion_factors();
        particles
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position_m.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.position_m.is_empty()
    }

    /// Recomputes the integrator's per-particle factors from the masses, inertias and
    /// constraints: 1/m, 1/I, the mobility (1 free, 0 held) and the list of held particles,
    /// and whether there are external loads. Call after changing any of them;
    /// [`super::World`] does so at the start of every `advance` and before every force
    /// evaluation outside it.
    pub fn refresh_motion_factors(&mut self) {
        let zero = |v: &Vector3<f64>| v.iter().all(|c| c.to_bits() == 0);
        self.no_external_loads =
            self.external_force_n.iter().all(zero) && self.external_torque_n_m.iter().all(zero);
        let free = |c: &Constraint| *c == Constraint::Free;
        self.inv_mass_per_kg = (self.mass_kg.iter().zip(&self.constraint))
            .map(|(m, c)| if free(c) { 1.0 / m } else { 0.0 })
            .collect();
        self.inv_inertia_per_kg_m2 = (self.inertia_kg_m2.iter().zip(&self.constraint))
            .map(|(i, c)| if free(c) { 1.0 / i } else { 0.0 })
            .collect();
        self.mobility = self
            .constraint
            .iter()
            .map(|c| if free(c) { 1.0 } else { 0.0 })
            .collect();
        self.held = (0..self.len() as u32)
            .filter(|&i| !free(&self.constraint[i as usize]))
            .collect();
    }

    /// First half kick and drift of velocity Verlet for the free particles:
    /// v += F/m dt/2, w += T/I dt/2, x += v dt, q = exp(w dt) q.
    pub fn kick_drift(&mut self, dt_s: f64) {
        self.integrate(dt_s, false, true);
    }

    /// The second half kick of one step and the first half kick and drift of the next
    /// (same `dt_s`) in one pass: v += F/m dt/2 twice, w += T/I dt/2 twice, x += v dt,
    /// q = exp(w dt) q. The same operations in the same order as [`Self::kick`] then
    /// [`Self::kick_drift`] (the same bits), without storing the velocities in between.
    pub fn full_kick_drift(&mut self, dt_s: f64) {
        self.integrate(dt_s, true, true);
    }

    /// Second half kick of velocity Verlet for the free particles: v += F/m dt/2,
    /// w += T/I dt/2.
    pub fn kick(&mut self, dt_s: f64) {
        self.integrate(dt_s, true, false);
    }

    /// The velocity Verlet passes over a step `dt_s` ([`VerletStep`]). In parallel above
    /// [`PARTICLE_CHUNK`] particles (each particle on its own: the same bits for any thread
    /// count).
    fn integrate(&mut self, dt_s: f64, close: bool, open: bool) {
        let step = VerletStep::new(dt_s, close, open);
        let (motion, _) = self.motion_mut();
        let path = detected_path();
        for_each_chunk(motion, &|c: MotionChunk| verlet_pass(path, &step, c, None));
    }

    /// The arrays of the velocity Verlet passes as one [`MotionChunk`] of all particles
    /// (the motion factors refreshed if missing), and the per-particle constants.
    pub(super) fn motion_mut(&mut self) -> (MotionChunk<'_>, ParticleConstants<'_>) {
        self.ensure_motion_factors();
        (
            MotionChunk {
                start: 0,
                position_m: &mut self.position_m,
                velocity_m_s: &mut self.velocity_m_s,
                angular_velocity_rad_s: &mut self.angular_velocity_rad_s,
                orientation: &mut self.orientation,
                force_n: &mut self.force_n,
                torque_n_m: &mut self.torque_n_m,
                inv_mass_per_kg: &self.inv_mass_per_kg,
                inv_inertia_per_kg_m2: &self.inv_inertia_per_kg_m2,
                mobility: &self.mobility,
            },
            ParticleConstants {
                radius_m: &self.radius_m,
                mass_kg: &self.mass_kg,
                inertia_kg_m2: &self.inertia_kg_m2,
                constraint: &self.constraint,
            },
        )
    }

    /// Refreshes the motion factors if they do not match the particle count (a state
    /// restored from a snapshot, which does not carry them).
    fn ensure_motion_factors(&mut self) {
        let n = self.len();
        if self.inv_mass_per_kg.len() != n
            || self.inv_inertia_per_kg_m2.len() != n
            || self.mobility.len() != n
        {
            self.refresh_motion_factors();
        }
    }

    /// Translational plus rotational kinetic energy (J) of all particles.
    pub fn kinetic_energy_j(&self) -> f64 {
        (0..self.len())
            .map(|i| {
                0.5 * self.mass_kg[i] * self.velocity_m_s[i].norm_squared()
                    + 0.5 * self.inertia_kg_m2[i] * self.angular_velocity_rad_s[i].norm_squared()
            })
            .sum()
    }
}

/// Rotation angles |theta| (rad) below which [`rotation_quaternion`] takes the series:
/// there the first dropped terms, |theta|^6 / 46080 of the cosine and |theta|^6 / 645120 of
/// the sine factor, are below 2.2e-17, a fifth of the half ulp of 1 (1.1e-16).
pub const EXP_SERIES_MAX_ANGLE_RAD: f64 = 1e-2;

/// The unit quaternion exp(theta / 2) of the rotation by the rotation vector `theta` (rad):
/// (cos(|theta|/2), sin(|theta|/2) / |theta| theta). Below [`EXP_SERIES_MAX_ANGLE_RAD`] by
/// the Taylor series of both factors in |theta|^2 through the |theta|^4 terms (no square
/// root, no sine or cosine), beyond it by the closed form.
#[inline(always)]
pub fn rotation_quaternion(theta: &Vector3<f64>) -> Quaternion<f64> {
    let t2 = theta.norm_squared();
    let (c, s) = if t2 < EXP_SERIES_MAX_ANGLE_RAD * EXP_SERIES_MAX_ANGLE_RAD {
        half_angle_series(t2)
    } else {
        let a = t2.sqrt();
        let (sin, cos) = (0.5 * a).sin_cos();
        (cos, sin / a)
    };
    Quaternion::new(c, theta.x * s, theta.y * s, theta.z * s)
}

/// The series of cos(a/2) and sin(a/2)/a in `t2` = a^2 through the a^4 terms, per lane
/// (one definition for the scalar and the lane passes).
#[inline(always)]
fn half_angle_series<L: Lane>(t2: L) -> (L, L) {
    // cos(a/2) = 1 - a^2/8 + a^4/384 - ..., sin(a/2)/a = 1/2 - a^2/48 + a^4/3840 - ...
    let k = L::splat;
    (
        k(1.0) - t2 * (k(1.0 / 8.0) - t2 * k(1.0 / 384.0)),
        k(0.5) - t2 * (k(1.0 / 48.0) - t2 * k(1.0 / 3840.0)),
    )
}

/// Deviations |q|^2 - 1 below which [`rotate`] renormalises by one Newton step of
/// 1/sqrt: its error 3/8 (|q|^2 - 1)^2 is then below 4e-17.
const NEWTON_NORMALISE_MAX_DEVIATION: f64 = 1e-8;

/// The orientation `q` turned by the rotation vector `theta` (rad, world frame),
/// exp(theta/2) q, renormalised: by the factor (3 - |p|^2) / 2 (one Newton step of
/// 1/sqrt(|p|^2) from 1; the product of unit quaternions is unit to round-off), by the
/// square root where |p|^2 is further from 1 (an orientation set from outside).
#[inline(always)]
pub fn rotate(theta: &Vector3<f64>, q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let p = rotation_quaternion(theta) * q.as_ref();
    let n2 = p.norm_squared();
    if (n2 - 1.0).abs() < NEWTON_NORMALISE_MAX_DEVIATION {
        UnitQuaternion::new_unchecked(p * (0.5 * (3.0 - n2)))
    } else {
        UnitQuaternion::new_normalize(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four particles, one free and one of each held kind, with forces, torques, velocities
    /// and a tilted orientation; `n` copies of them (n = 1: the serial path; n large: the
    /// parallel one).
    fn particles(n: usize) -> Particles {
        let mut centres = Vec::new();
        for k in 0..4 * n {
            centres.push(Vector3::new(k as f64 * 1e-2, 0.0, 0.0));
        }
        let mut p = Particles::new(&centres, &vec![2e-3; 4 * n], 1200.0);
        let held = [
            Constraint::Free,
            Constraint::Fixed,
            Constraint::BottomPlaten,
            Constraint::TopPlaten,
        ];
        for k in 0..4 * n {
            let s = 1.0 + k as f64 * 1e-3;
            p.constraint[k] = held[k % 4];
            p.force_n[k] = Vector3::new(1e-3, -2e-3, 3e-3) * s;
            p.torque_n_m[k] = Vector3::new(-4e-6, 5e-6, 6e-6) * s;
            p.velocity_m_s[k] = Vector3::new(1e-3, 2e-3, -3e-3) * s;
            p.angular_velocity_rad_s[k] = Vector3::new(2.0, -1.0, 0.5) * s;
            p.orientation[k] = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, 0.2, -0.1) * s);
        }
        p.refresh_motion_factors();
        p
    }

    /// `len` and `is_empty` of no particles and of four (the tenth mutation survey's
    /// `is_empty` -> true and -> false: nothing else in the crate asks an empty set).
    #[test]
    fn len_and_is_empty_count_the_particles() {
        let none = Particles::new(&[], &[], 1200.0);
        assert_eq!(none.len(), 0);
        assert!(none.is_empty());
        let four = particles(1);
        assert_eq!(four.len(), 4);
        assert!(!four.is_empty());
    }

    /// The fused pass is the closing half kick followed by the opening half kick and drift,
    /// bit for bit, on the serial and the parallel path; catches a fused pass with a full
    /// kick of another form (F dt/m: a different rounding) or a missing half.
    #[test]
    fn fused_pass_equals_kick_then_kick_drift() {
        for n in [1, PARTICLE_CHUNK] {
            let dt = 2.29e-6;
            let mut separate = particles(n);
            separate.kick(dt);
            separate.kick_drift(dt);
            let mut fused = particles(n);
            fused.full_kick_drift(dt);
            assert_eq!(fused, separate, "{} particles", 4 * n);
        }
    }

    /// The bits of every particle's position, velocity, angular velocity and orientation.
    fn motion_bits(p: &Particles) -> Vec<u64> {
        let mut bits = Vec::new();
        for k in 0..p.len() {
            for v in [
                &p.position_m[k],
                &p.velocity_m_s[k],
                &p.angular_velocity_rad_s[k],
            ] {
                bits.extend(v.iter().map(|c| c.to_bits()));
            }
            bits.extend(p.orientation[k].as_ref().coords.iter().map(|c| c.to_bits()));
        }
        bits
    }

    /// The lane passes of every compiled path the CPU has (lanes of 4 and 8) give the bits
    /// of the scalar [`VerletStep::apply`] particle by particle, for each combination of
    /// half kicks and drift, on particles that take every branch of the scalar rotation:
    /// the series, the closed form (|w dt| above 1e-2 rad), the square-root
    /// renormalisation (an orientation 1e-6 off unit), no rotation (held particles and a
    /// free one at rest, with a -0.0 spin component), and a remainder of particles after
    /// the last full lane. Meant to catch a lane operation in another order than
    /// nalgebra's (the squared norm summed (i^2 + j^2) + (k^2 + w^2), a product term
    /// moved), a lane that misses its scalar fallback, or a fused multiply-add on one path
    /// (seen failing, Baseline path, with the squared norm summed (i^2 + j^2) + (k^2 + w^2);
    /// reverted. Summing |theta|^2 in another order did not fail it: at these angles the
    /// series' 1 - t2/8 and 1/2 - t2/48 absorb a one-ulp change of t2).
    #[test]
    fn lane_passes_give_the_scalar_bits() {
        let dt = 2.29e-4;
        let mut p = particles(13);
        let n = 51;
        for v in [
            &mut p.position_m,
            &mut p.initial_position_m,
            &mut p.velocity_m_s,
            &mut p.angular_velocity_rad_s,
            &mut p.torque_n_m,
            &mut p.external_force_n,
            &mut p.external_torque_n_m,
        ] {
            v.truncate(n);
        }
        p.force_n.truncate(n);
        p.orientation.truncate(n);
        p.radius_m.truncate(n);
        p.mass_kg.truncate(n);
        p.inertia_kg_m2.truncate(n);
        p.constraint.truncate(n);
        for k in 0..n {
            // Angular velocities from 1e-7 to about 1e3 rad/s, and the torques with them (a
            // half kick adds about 16 rad/s times the same scale): |w dt| from about 3e-10
            // to 9 rad after the kicks. The small angles are where a wrong term in the
            // lanes' series or quaternion product still gives a quaternion within the
            // Newton bound of unit length, so the scalar fallback does not hide it
            // (unscaled torques added 16 rad/s to every spin: no angle below 3e-3 rad).
            let scale = 10f64.powf((k % 11) as f64 - 7.0) * (1.0 + 0.01 * k as f64);
            p.angular_velocity_rad_s[k] *= scale;
            p.torque_n_m[k] *= scale;
        }
        p.angular_velocity_rad_s[4] = Vector3::new(0.0, -0.0, 0.0);
        p.torque_n_m[4] = Vector3::zeros();
        // A spin about one axis (two components of theta zero): it turns, not at rest.
        p.angular_velocity_rad_s[12] = Vector3::new(0.0, 2e-2, 0.0);
        p.torque_n_m[12] = Vector3::new(0.0, 5e-8, 0.0);
        p.orientation[8] = UnitQuaternion::new_unchecked(p.orientation[8].as_ref() * (1.0 + 1e-6));
        p.refresh_motion_factors();
        for (close, open) in [(true, true), (true, false), (false, true)] {
            let step = VerletStep::new(dt, close, open);
            let mut scalar = p.clone();
            for mut m in scalar.motion_mut().0.iter_mut() {
                let (f, t) = (*m.force_n, *m.torque_n_m);
                step.apply(&mut m, &f, &t);
            }
            assert_ne!(motion_bits(&scalar), motion_bits(&p));
            for path in KernelPath::supported() {
                let mut lanes = p.clone();
                verlet_pass(path, &step, lanes.motion_mut().0, None);
                assert_eq!(
                    motion_bits(&lanes),
                    motion_bits(&scalar),
                    "{path:?}, close {close}, open {open}"
                );
            }
        }
    }

    /// Held particles keep their position, velocity and orientation through every pass,
    /// whatever their force and velocity (the top platen sets its particles' motion
    /// itself); the free one moves by the velocity Verlet formulas written out here.
    #[test]
    fn held_particles_keep_their_state_and_free_ones_follow_verlet() {
        let dt = 1e-3;
        let before = particles(1);
        let mut p = before.clone();
        p.kick_drift(dt);
        p.full_kick_drift(dt);
        p.kick(dt);
        for k in 1..4 {
            assert_eq!(
                p.position_m[k], before.position_m[k],
                "{:?}",
                p.constraint[k]
            );
            assert_eq!(p.velocity_m_s[k], before.velocity_m_s[k]);
            assert_eq!(
                p.angular_velocity_rad_s[k],
                before.angular_velocity_rad_s[k]
            );
            assert_eq!(p.orientation[k], before.orientation[k]);
        }
        // Free particle, constant force over two steps: v = v0 + 2 dt F/m,
        // x = x0 + 2 dt v0 + (dt^2 / 2 + 3 dt^2 / 2) F/m = x0 + 2 dt v0 + 2 dt^2 F/m.
        let m = 1200.0 * 4.0 / 3.0 * std::f64::consts::PI * 8e-9;
        let a = before.force_n[0] / m;
        let v = before.velocity_m_s[0] + a * (2.0 * dt);
        let x = before.position_m[0] + before.velocity_m_s[0] * (2.0 * dt) + a * (2.0 * dt * dt);
        assert!(
            (p.velocity_m_s[0] - v).norm() < 1e-15,
            "{}",
            p.velocity_m_s[0]
        );
        assert!((p.position_m[0] - x).norm() < 1e-15, "{}", p.position_m[0]);
    }

    /// The exponential map against the closed form written here, cos(a/2) and
    /// sin(a/2)/a theta, for angles from 1e-9 rad to 1 rad on both sides of the series
    /// threshold and three axes: within 3e-16 per component (a few ulps of 1; the series'
    /// truncation is below 2.2e-17). Catches a wrong series coefficient (1/386 for 1/384
    /// moves the cosine by 1.3e-13 at 1e-2 rad), a threshold too large for the truncation
    /// (at 0.1 rad the dropped term is 2e-11) or a half-angle slip.
    #[test]
    fn rotation_quaternion_matches_the_closed_form() {
        let t = EXP_SERIES_MAX_ANGLE_RAD;
        let angles = [
            1e-9,
            1e-6,
            1e-4,
            1e-3,
            0.5 * t,
            0.999 * t,
            t,
            1.001 * t,
            0.05,
            0.1,
            1.0,
        ];
        let axes = [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 0.6, -0.8),
            Vector3::new(1.0, 2.0, 3.0).normalize(),
        ];
        for a in angles {
            for axis in &axes {
                let theta = axis * a;
                let got = rotation_quaternion(&theta);
                let (sin, cos) = (0.5 * a).sin_cos();
                let want = [cos, sin * axis.x, sin * axis.y, sin * axis.z];
                let have = [got.w, got.i, got.j, got.k];
                for (h, w) in have.iter().zip(&want) {
                    assert!(
                        (h - w).abs() <= 3e-16,
                        "angle {a}: {have:?} against {want:?}"
                    );
                }
            }
        }
    }

    /// Particles restored from a snapshot (postcard, as the FMU's state) carry no motion
    /// factors; the first pass recomputes them: a free sphere's half kick is F/m dt/2 with
    /// m = rho 4/3 pi r^3 written here, a held one keeps its velocity. Catches a restored
    /// state that is not moved at all (no factors, so no particle in the pass).
    #[test]
    fn restored_particles_are_kicked_with_fresh_motion_factors() {
        let mut p = Particles::new(&[Vector3::zeros(), Vector3::x()], &[2e-3, 2e-3], 1200.0);
        p.constraint[1] = Constraint::Fixed;
        p.force_n = vec![Vector3::new(1e-3, 0.0, -2e-3); 2];
        p.refresh_motion_factors();
        let bytes = postcard::to_allocvec(&p).unwrap();
        let mut restored: Particles = postcard::from_bytes(&bytes).unwrap();
        assert!(restored.inv_mass_per_kg.is_empty());
        let dt = 1e-3;
        restored.kick(dt);
        let m = 1200.0 * 4.0 / 3.0 * std::f64::consts::PI * 8e-9;
        let want = Vector3::new(1e-3, 0.0, -2e-3) * (0.5 * dt / m);
        let got = restored.velocity_m_s[0];
        assert!((got - want).norm() < 1e-12 * want.norm(), "{got} vs {want}");
        assert_eq!(restored.velocity_m_s[1], Vector3::zeros());
    }

    /// A million turns of 1e-6 rad about one axis from a tilted start: the orientation stays
    /// unit to 1e-14 and equals the closed form, the start turned by 1 rad, to 1e-9 (a
    /// million roundings of a few ulps at most, 1e-10 if they added up). Catches a
    /// renormalisation of the wrong form (without the 1/2, one turn doubles the norm) or a
    /// lost one (the norm drifts), and a rotation about the wrong side (q exp instead of
    /// exp q: the start is not about the same axis, so the result differs at order 1).
    /// A start 1e-6 off unit norm is brought back to unit by the square-root branch.
    #[test]
    fn repeated_small_rotations_stay_unit_and_add_up() {
        let axis = Vector3::new(0.0, 0.6, 0.8);
        let start = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 0.1));
        // One turn of a unit start: unit by the Newton step, to round-off.
        let once = rotate(&(axis * 1e-6), &start);
        assert!((once.as_ref().norm() - 1.0).abs() < 1e-15);
        let mut q = start;
        for _ in 0..1_000_000 {
            q = rotate(&(axis * 1e-6), &q);
        }
        assert!((q.as_ref().norm() - 1.0).abs() < 1e-14);
        let (sin, cos) = 0.5f64.sin_cos();
        let turn = Quaternion::new(cos, sin * axis.x, sin * axis.y, sin * axis.z);
        let want = turn * start.as_ref();
        assert!((q.as_ref() - want).norm() < 1e-9, "{q:?} against {want:?}");
        let off = UnitQuaternion::new_unchecked(start.as_ref() * (1.0 + 1e-6));
        let turned = rotate(&(axis * 1e-6), &off);
        assert!((turned.as_ref().norm() - 1.0).abs() < 1e-15);
    }
}
