//! The quasi-static solver: the static equilibrium of every free particle for a commanded
//! top platen position, with the very force laws of the explicit solver (issue 11).
//!
//! Owns: the Newton-Raphson iteration over the 6 degrees of freedom of every free particle,
//! its consistent tangent, its factorisation (up to `block_lu::MAX_BLOCKS` free particles a
//! block LU in the 6x6 blocks of the particles, module `block_lu`; beyond that, or when the
//! block LU's pivot guard fails, faer's sparse LU, module `sparse`) with its reusable
//! symbolic part,
//! automatic sub-increments, and the bisection to the onset of the first bond failure.
//! Does not integrate in time and never breaks a bond.
//!
//! # Unknowns
//! Per free particle the increment from the committed state: the translation dx (m) and
//! the rotation vector theta (rad) of the orientation update q = exp(theta) q_c (large
//! rotations: the orientation is updated multiplicatively by the exponential map; across
//! calls the committed orientation carries any finite rotation). Particles held by the top
//! platen (`Constraint::TopPlaten`) move with it, `Fixed` and `BottomPlaten` ones stay.
//!
//! # Residual (one implementation of each law)
//! The residual is the sum of forces and torques on each free particle, from the model's own
//! laws: `bond::deformation`, `BeamCoefficients::local_loads`, `LocalLoads::action` for the
//! bonds (evaluated by the explicit solver's bond kernel, `BondKernel::trial_loads`: the
//! same generic code in lanes, the same bits, no bond broken; its failure test is the
//! squared form of `bond::fails`), and `ContactPair::evaluate` through the world's
//! `particle_contact` and `platen_contact_pair` for the contacts, with the dashpots off
//! (`beta = 0`), the particle velocities set to (trial increment) / h, `dt_s = h` (h the
//! increment's duration, or 1 s for a zero duration), and the committed tangential
//! histories: `evaluate` then gives the trial history and the Coulomb return mapping
//! exactly as in the explicit solver. Gravity, external loads and the rolling friction
//! option as in the explicit force loop; no global damping. Histories are committed only
//! when an increment has converged; a neighbour list rebuilt at a trial state takes every
//! pair's history from the committed list (by pair), so a trial that moved a pair out of
//! reach and was rejected loses no history, and a failed attempt restores the committed
//! list.
//!
//! # Tangent
//! The exact derivative of that residual, by forward-mode dual numbers (module `dual`) over
//! a transcription of the bond kinematics and of the Mindlin spring (module `linearize`),
//! which tests check against the model's laws to round-off and against central finite
//! differences of the real residual. Bond rotations are differentiated with respect to
//! spatial rotation increments and mapped to the unknowns theta by the left Jacobian of
//! SO(3).
//!
//! # Convergence criterion
//! With the residual norm ||r|| (2-norm over the free degrees of freedom, torques divided by
//! the particle radius to give newtons) and the force scale F (the largest bond, contact,
//! external or platen reaction force magnitude of the evaluation), an increment has
//! converged when ||r|| <= [`TOL_RESIDUAL`] F and the energy of the last Newton correction
//! du, |du . r| <= [`TOL_ENERGY`] F r_p (r_p the largest particle radius). With
//! `TOL_RESIDUAL = 1e-8` the out-of-balance force on any particle is at most 1e-8 of the
//! largest force, so the reaction and the bond loads are in error by about that fraction:
//! far below the 0.05 % the comparison with the explicit solver asks for.
//!
//! The residual cannot be resolved below the round-off of the forces: a position of
//! magnitude x_max (m) carries a rounding error of eps x_max, which a stiffness k gives as
//! a force error eps x_max k on each of the n unknowns. The residual tolerance is therefore
//! max(TOL_RESIDUAL F, eps x_max k sqrt(n)), with k the mean translational diagonal
//! stiffness of the last factorised tangent (N/m), and the energy tolerance is at least
//! that floor squared over k. The floor matters only where every force vanishes (the
//! unloaded agglomerate back at u = 0: on the cube F falls to ~1e-13 N while the residual's
//! round-off is ~2e-12 N; the floor there is ~1e-11 N).
//!
//! # Newton strategy
//! The last factorisation is kept (also across calls) and reused while the residual
//! contracts by at least [`REUSE_RATE`] per iteration (modified Newton; with the
//! large-block iterative method the kept tangent and its preconditioner, while it contracts
//! by `sparse::KEPT_TANGENT_RATE`, module `sparse`, "Kept tangent"); otherwise, while
//! the residual is above [`REFACTOR_MARGIN`] times its tolerance, the tangent is assembled
//! and factorised at the current iterate (closer to the tolerance another step with the
//! kept factorisation and the new secant pair is cheaper than a factorisation: 500 calls
//! to 1 mm on spherical_random with the predictor below, 28 -> 11 factorisations, 933 ->
//! 915 residual evaluations; on the cube 10 -> 9 and 753 -> 825). The symbolic LU is reused
//! while the sparsity pattern (free particle blocks coupled by intact bonds and by the
//! neighbour list's candidate pairs) does not change. A step with a fresh tangent that
//! increases the residual is halved (at most [`LINE_SEARCH_HALVINGS`] times). Between
//! factorisations the step is taken with the kept LU corrected by the secant pairs of the
//! last accepted iterations (module `secant`, at most `secant::MEMORY` = 8 pairs, kept across
//! calls, dropped at every new factorisation and after a cut): exact on the span of those
//! pairs, so the drift of the tangent since its factorisation (mostly the Hertz stiffness
//! of the contacts growing with their overlap) costs fewer iterations and fewer
//! factorisations; a corrected step that does not reduce the residual is retried without
//! the pairs before the tangent is refactorised. The predictor extrapolates the last
//! [`PREDICTOR_POINTS`] (5) converged increments by the least-squares polynomial of degree
//! [`PREDICTOR_DEGREE`] (3) in the platen displacement through them and the committed
//! state (the interpolating one while fewer are kept). The interpolating quadratic through
//! the last two increments, used before, multiplied the errors of the three states it
//! goes through by its weights (3, -3, 1): at its prediction the residual was 1.8 times
//! the tolerance in the median of the cube's 500 calls to 1 mm (a quarter below 0.7, a
//! quarter above 11), and 288 calls needed a second evaluation. A least-squares fit over
//! more states than its degree needs averages those errors (counted over 500 calls to
//! 1 mm, with [`REFACTOR_MARGIN`]: residual evaluations 932 -> 825 on the cube and 1107 ->
//! 915 on spherical_random, factorisations 8 -> 9 and 10 -> 11; degree 4 over 7 states:
//! 773 and 934 evaluations, 9 and 12 factorisations, more instructions on the sphere;
//! the interpolating cubic through 3 increments: 862 and 999, with 9 and 20). It
//! extrapolates estimates of the
//! equilibria, not the committed states themselves: an increment that converges at its
//! first evaluation has had its correction solved for the energy check (with the kept
//! factorisation and the secant pairs, then not applied: the criterion holds without it),
//! and the committed state plus that correction is its estimate (`Cache::correction`; with
//! the block LU only, whose solve is exact). Extrapolating the committed states carried
//! their residuals, up to the tolerance, with the Lagrange weights (3, -3, 1) into the
//! prediction: on the cube the residual at the predictor stayed at 0.2 to 3 times the
//! tolerance late in the ramp, in a cycle of five calls, and about half of the calls needed
//! a second evaluation (500 calls to 1 mm: residual evaluations 1026 -> 932 on the cube,
//! 1113 -> 1107 on spherical_random, factorisations 9 -> 8 and 15 -> 10; a cubic
//! predictor with the corrections: 862 and 999 evaluations, but 20 factorisations on the
//! sphere, more instructions in all). The increments it extrapolates carry
//! no part along a free rotation (see "Singular cases"): such a part is not driven by any
//! load, Newton does not remove it (no stiffness), so an extrapolation would repeat it in
//! every increment and let it grow along the run.
//! An attempt ends early (fail fast) when the residual is not finite, or when it has not
//! dropped below [`STAGNATION_RATE`] of its value [`STAGNATION_ITERATIONS`] iterations
//! earlier.
//! When an increment does not converge in [`MAX_ITERATIONS`] iterations it is halved and
//! retried from the committed state (at most [`MAX_CUTS`] halvings in a row), and grows
//! back by doubling after each converged sub-increment.
//!
//! # Singular cases
//! - A floating component: at every trial state the particles are grouped into connected
//!   components through intact bonds and active particle contacts; a component is anchored
//!   when one of its particles touches a platen or is held (`Fixed`, `BottomPlaten`,
//!   `TopPlaten`). In a component that is not anchored, the lowest-index particle is pinned:
//!   it keeps its current position and orientation, its degrees of freedom are removed from
//!   the system (unit diagonal, zero residual). That removes the component's six rigid-body
//!   modes, which nothing holds, and the internal equilibrium of the rest is still found
//!   (e.g. a bonded cluster pulled apart by balanced external forces stretches its bonds
//!   about the pinned particle). A net load on a floating component (which has no static
//!   equilibrium) is carried by the pinned particle and does not reach the platen
//!   reactions. A single free particle held by nothing is the one-particle case: it keeps
//!   its place, as a particle at rest does in the explicit solver.
//! - A free spin about a single contact normal (Hertz-Mindlin gives no torsional stiffness)
//!   and any other zero-stiffness mode: the *tangent only* gets a regularisation
//!   [`REGULARISATION`] times the mean diagonal stiffness on every translational and
//!   rotational degree of freedom. The residual is untouched, so the equilibrium found is
//!   the model's own; along a zero-stiffness mode the residual has no component (no load
//!   drives the mode). For loaded modes the regularisation changes
//!   the tangent by 1e-8 of its diagonal, which only slows Newton's quadratic convergence
//!   imperceptibly. Along a zero-stiffness mode the equilibrium is not unique, and a
//!   Newton step with the regularised (and possibly earlier) tangent can move along it by
//!   a residual component over 1e-8 of the stiffness.
//! - A free rotation: a component (through intact bonds and active contacts) that holds no
//!   held particle and touches the platens only at points on one line (two contact points,
//!   or more within [`FREE_ROTATION_LINE_TOLERANCE`] times the largest particle radius of
//!   that line)
//!   can rotate about that line with no stiffness: no contact has a torsional or rolling
//!   stiffness (without the rolling friction option), and the contact points stay where
//!   they are. A single contact point leaves the three rotations about it. So
//!   spherical_random (seed 1) between the platens, touched by each at one particle, up to
//!   1 mm: the smallest singular value of its tangent at 0.2 mm is 1.9e-7 N/m against
//!   1.3e6 N/m, its singular vector the rotation about the line through the two contact
//!   points to 4e-4. Rule: after every converged increment, the increment the predictor
//!   keeps has its part along these rotations removed, in the metric of the particles'
//!   masses and moments of inertia (the explicit solver, starting at rest with no load
//!   about the free axis, gains no angular momentum about it), and so is every Newton
//!   correction, with the free rotations of the iterate it is taken from (found at each
//!   iteration: in the first call the second platen contact appears during the solve).
//!   So the increment from the committed state carries no part along a free rotation
//!   whether Newton starts from the predictor or from the committed state (the first
//!   call, after a cut). A regularised tangent turns any residual component along such a
//!   rotation into a step ~1e8 times larger along it; without the projection of the
//!   corrections, spherical_random to 1 mm in 500 calls each started from the committed
//!   state was 9.0e-5 off the explicit reference in the peak stress (with the kept
//!   factorisation; 3.9e-6 with a fresh one at every call), with it 1.0e-6, as with the
//!   predictor (tests/quasi_static.rs,
//!   `sphere_answer_does_not_depend_on_the_newton_start`). Without the rule the
//!   predictor extrapolated the rotation that Newton had left, the rotation grew
//!   (spherical_random to 1 mm in 500 calls with a cubic predictor: 3.1 rad about the
//!   line, measured on a particle's orientation), the two end particles rolled on the
//!   platens, and the
//!   answer depended on the predictor and the increments: peak bond stress at 1 mm
//!   -3.2e-2 from the explicit reference with the cubic predictor, +1.1e-4, +4.4e-5 and
//!   -2.1e-5 with the quadratic one in 500, 1000 and 2000 calls. With the rule the cubic
//!   and quartic predictors and 250 to 2000 calls agree within 1e-8 in the force and
//!   1e-7 in the peak stress, and all are within 1e-6 of the reference at 1 mm
//!   (tests/quasi_static.rs, `sphere_answer_does_not_depend_on_the_number_of_calls`).
//!   Its cost there (500 calls, callgrind): 643 -> 702 Newton iterations, 1107 -> 1215
//!   residual evaluations, 13 -> 23 factorisations, 2.29 -> 2.66 G instructions (+16 %):
//!   the predictor no longer anticipates the rotation that Newton leaves in each increment.
//!   The cube has no free rotation (many platen contacts) and is unchanged.
//!   The search reads the platen contact points that the residual evaluation recorded
//!   (the same overlap test and the same points, in the same order), so it costs a pass
//!   over the platen contacts, not over the particles: on the cube 11.8 k -> 6.6 k
//!   instructions per search (callgrind, 500 calls to 1 mm), the same free rotations.
//!
//! # Limitations
//! - The rolling friction option (constant directional torque -mu_r R* F_n w/|w|) is
//!   rigid-plastic: at zero relative rolling its torque is set-valued. The residual uses it
//!   exactly as the explicit law (w = theta_rel / h) and the tangent differentiates it, but
//!   an equilibrium that needs only part of the rolling resistance is out of Newton's reach;
//!   the call then fails with [`ModelError::QuasiStaticNotConverged`].
//! - A mechanism that a load drives (e.g. two unbonded spheres stacked between the platens
//!   under a net lateral load: they roll like a ball bearing) has no static equilibrium:
//!   same error.
//! - External forces and gravity are applied in full in every sub-increment (only the
//!   platen displacement is cut).
//! - The free-rotation rule (see "Singular cases") covers the rigid rotations of a
//!   component only: zero-stiffness modes that are not (e.g. the spin of a
//!   particle held only by contacts about their common normal) are not covered, nor are
//!   components touching a held particle.
//! - The work buffers and the kept factorisation are not state: a cloned or deserialised
//!   world starts with an empty cache (its first call factorises anew; results agree within
//!   the tolerance).
//!
//! # Bond failure
//! When the equilibrium at the end of an increment has a bond past its strength (the
//! explicit solver's `fails` test), the increment is bisected from the call's start state
//! to a fraction tolerance [`ONSET_FRACTION_TOLERANCE`]: the world is left at the
//! equilibrium of the smallest fraction found with a failing bond (past its strength by
//! at most that tolerance of the increment), and the caller continues explicitly.

#![allow(clippy::needless_range_loop)] // index loops over parallel arrays read clearer

mod block_lu;
mod dual;
mod gmres;
mod linearize;
mod ordering;
mod secant;
mod sparse;

use std::time::Instant;

use nalgebra::{UnitQuaternion, Vector3};

use super::bond::LocalLoads;
use super::bond_kernel::ForceBase;
use super::neighbor::NeighborList;
use super::particles::Constraint;
use super::{ModelError, World};
use linearize::left_jacobian;
use sparse::BlockLu;

// `World::equilibrate_is_sequential` relies on this.
const _: () = assert!(block_lu::MAX_BLOCKS < super::neighbor::PARALLEL_PARTICLES);

/// Relative residual tolerance: ||r|| <= TOL_RESIDUAL * force scale.
pub const TOL_RESIDUAL: f64 = 1e-8;
/// Energy tolerance: |du . r| <= TOL_ENERGY * force scale * particle radius.
pub const TOL_ENERGY: f64 = 1e-14;
/// Newton iterations per (sub-)increment before it is halved.
pub const MAX_ITERATIONS: u32 = 30;
/// Iterations over which a residual that has not dropped below [`STAGNATION_RATE`] of its
/// value ends the attempt (the increment is then halved).
pub const STAGNATION_ITERATIONS: u32 = 5;
/// See [`STAGNATION_ITERATIONS`].
pub const STAGNATION_RATE: f64 = 0.9;
/// Halvings of an increment in a row before giving up.
pub const MAX_CUTS: u32 = 12;
/// A kept factorisation is reused while ||r_new|| <= REUSE_RATE ||r_old||.
pub const REUSE_RATE: f64 = 0.5;
/// Halvings of a Newton step that increases the residual.
pub const LINE_SEARCH_HALVINGS: u32 = 6;
/// Tangent-only regularisation relative to the mean diagonal stiffness.
pub const REGULARISATION: f64 = 1e-8;
/// Distance from the line through the outermost platen contact points of a component,
/// relative to the largest particle radius, within which a further contact point counts as
/// on that line (module docs, "Singular cases").
pub const FREE_ROTATION_LINE_TOLERANCE: f64 = 1e-9;
/// Bisection tolerance of the bond failure onset, as a fraction of the increment.
pub const ONSET_FRACTION_TOLERANCE: f64 = 1e-3;

/// Work counters of one quasi-static call (for logs and the benchmark).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QuasiStaticReport {
    /// Newton iterations, total over all sub-increments (and bisection solves).
    pub newton_iterations: u32,
    /// Converged sub-increments.
    pub sub_increments: u32,
    /// Numeric LU factorisations.
    pub factorizations: u32,
    /// Wall time spent in numeric factorisations (s).
    pub factorization_time_s: f64,
    /// Final residual norm (N) the solver converged to.
    pub residual_n: f64,
    /// Residual evaluations (each a full pass over bonds and contacts).
    pub residual_evaluations: u32,
    /// Symbolic factorisations (a new sparsity pattern).
    pub symbolic_factorizations: u32,
    /// Wall time spent in the triangular solves with the factorisation (s).
    pub solve_time_s: f64,
    /// Wall time spent assembling tangents (s).
    pub tangent_time_s: f64,
    /// Krylov (GMRES) solves of the large-block method and their iterations in total
    /// (module `sparse`; 0 for the direct solvers).
    pub krylov_solves: u32,
    /// See `krylov_solves`.
    pub krylov_iterations: u32,
    /// Wall time of the preconditioner applications in those solves (s; part of
    /// `solve_time_s`).
    pub preconditioner_time_s: f64,
    /// GMRES solves that stopped short of their tolerance (module `sparse`: then the
    /// fallbacks), and the largest relative residual ||K x - r|| / ||r|| one of them
    /// stopped at (0 when none did).
    pub krylov_failures: u32,
    /// See `krylov_failures`.
    pub worst_krylov_residual: f64,
    /// LU factorisations of K that the large-block method fell back to (module `sparse`)
    /// because the LDL^T of the symmetric part failed (a zero or non-finite pivot).
    pub lu_fallbacks_ldlt: u32,
    /// LU factorisations of K that the large-block method fell back to because GMRES did
    /// not reach its tolerance with a fresh LDL^T.
    pub lu_fallbacks_krylov: u32,
    /// LDL^T factorisations in double precision after GMRES did not reach its tolerance
    /// with the single-precision one of the current tangent.
    pub double_ldlt_retries: u32,
    /// GMRES solves short of the tolerance whose best iterate was taken as an inexact
    /// Newton step (above `sparse::LU_FALLBACK_MAX_BLOCKS` free particles, where there is
    /// no LU fallback).
    pub krylov_inexact_steps: u32,
}

/// How a quasi-static call ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum QuasiStaticOutcome {
    /// Static equilibrium at the commanded platen displacement.
    Converged(QuasiStaticReport),
    /// A bond reaches its strength at `fraction` (0, 1] of this increment (bisection); the
    /// world is left in the equilibrium of that onset, velocities zero, time advanced by
    /// `fraction * duration_s`, platen at the onset displacement. The caller continues with
    /// the explicit solver from there.
    BondFailureOnset {
        /// Fraction of the increment at the onset.
        fraction: f64,
        /// Work counters.
        report: QuasiStaticReport,
    },
}

/// The residual and the consistent tangent at a trial state, for diagnostics and tests.
#[derive(Debug, Clone, PartialEq)]
pub struct QuasiStaticLinearization {
    /// The free particles, in the order of the unknowns (6 per particle: dx, theta).
    pub free_particles: Vec<usize>,
    /// Residual: force (N) and torque (N m) sums on each free particle (also on the pinned
    /// ones, whose rows the solver leaves out).
    pub residual: Vec<f64>,
    /// Tangent -d(residual)/d(unknowns), dense row-major, without regularisation.
    pub tangent: Vec<f64>,
}

/// Work buffers and the kept factorisation (not state: cloning gives an empty cache).
#[derive(Default)]
pub struct Cache {
    lu: BlockLu,
    /// The small-system solver (module `block_lu`) and whether it holds the kept
    /// factorisation (else `lu` does).
    small: block_lu::BlockLu,
    small_active: bool,
    /// The last converged increments, the latest first: per free particle (dx, theta), and
    /// the platen increment (m) of each (for the predictor, at most [`PREDICTOR_POINTS`]).
    increments: std::collections::VecDeque<(Vec<f64>, f64)>,
    /// The Newton correction computed at the committed state and not applied (empty when
    /// there is none): the solve of the energy check when the last increment converged at
    /// its first evaluation. The committed state plus it is the predictor's estimate of
    /// that equilibrium, and `increments` are of those estimates (module docs, "Newton
    /// strategy").
    correction: Vec<f64>,
    last_free: Vec<usize>,
    /// Secant pairs correcting the kept factorisation (module `secant`).
    secant: secant::Secant,
    /// Newton's work buffers.
    work: Work,
    /// The degrees-of-freedom layout of the last call, reused while the constraints, the
    /// radii of the free particles and the intact flags are the same ([`Layout::fits`]).
    layout: Option<Layout>,
    /// The evaluation buffers of [`World::solve_to`], the call's start state and the
    /// committed state of each sub-increment, kept for their allocations only (every
    /// use overwrites them in full).
    eval: Eval,
    start: Option<Snapshot>,
    committed: Option<Committed>,
    /// The bond loads of the equilibrium the last call ended in ([`World::observed_bond_loads`]).
    observed: Observed,
}

/// The local end loads of every bond at the equilibrium a call ended in (those of its last
/// residual evaluation, by the bond kernel's `trial_loads`: the same bits as
/// `BondKernel::each_local_loads` at that state), with the particle state and the intact
/// flags they belong to: `World::observables` takes them while the world still holds that
/// state, instead of a second pass of the bond law over every bond.
#[derive(Default)]
struct Observed {
    valid: bool,
    x: Vec<Vector3<f64>>,
    q: Vec<UnitQuaternion<f64>>,
    intact: Vec<bool>,
    loads: Vec<LocalLoads>,
}

impl Cache {
    /// Forgets the path the predictor extrapolates and the secant pairs (the kept
    /// factorisation stays).
    fn forget_path(&mut self) {
        self.increments.clear();
        self.correction.clear();
        self.secant.clear();
    }

    /// Whether a factorisation of `n` unknowns is kept.
    fn is_factored(&self, n: usize) -> bool {
        if self.small_active {
            self.small.is_factored(n)
        } else {
            self.lu.is_factored(n)
        }
    }

    /// Mean translational diagonal stiffness of the kept factorisation (N/m, 0 before).
    fn translational_stiffness_n_m(&self) -> f64 {
        if self.small_active {
            self.small.translational_stiffness_n_m()
        } else {
            self.lu.translational_stiffness_n_m()
        }
    }

    /// The contraction per Newton iteration below which the kept factorisation (the
    /// block LU, the LU) or the kept tangent (the large-block iterative method of `lu`,
    /// [`BlockLu::kept_tangent_rate`]) is used for the next step.
    fn reuse_rate(&self) -> f64 {
        match self.lu.kept_tangent_rate() {
            Some(rate) if !self.small_active => rate,
            _ => REUSE_RATE,
        }
    }

    /// Factorises the tangent assembled in `lu`: up to `block_lu::MAX_BLOCKS` free
    /// particles by the block LU, else (or when its guard fails) by `lu` itself; each
    /// factorisation and its time count in `report` (`lu` counts its own).
    fn factor(&mut self, report: &mut QuasiStaticReport) -> bool {
        let a = self.lu.assembled();
        if a.n_blocks <= block_lu::MAX_BLOCKS {
            let mut symbolic = false;
            let t0 = Instant::now();
            let ok = self.small.factor(&a, &mut symbolic);
            report.factorization_time_s += t0.elapsed().as_secs_f64();
            report.factorizations += 1;
            report.symbolic_factorizations += u32::from(symbolic);
            if ok {
                self.small_active = true;
                return true;
            }
        }
        self.small.invalidate();
        self.small_active = false;
        self.lu.factor(report)
    }

    /// Solves K x = rhs in place with the kept factorisation (factorisations that `lu`'s
    /// solve does as fallbacks count in `report`); false when there is no usable solution.
    fn solve(&mut self, rhs: &mut [f64], report: &mut QuasiStaticReport) -> bool {
        if self.small_active {
            self.small.solve(rhs);
            true
        } else {
            self.lu.solve(rhs, report)
        }
    }
}

impl Clone for Cache {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl std::fmt::Debug for Cache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("quasi_static::Cache")
    }
}

/// Newton's work buffers (not state), kept in the [`Cache`] across calls: the increment,
/// the step, the trial increment, the last residual (6 per free particle), the weights of
/// the residual norm and their inverses (for the radii `weights_for`), the residual norms
/// of the iterations, and the evaluation that assembles a tangent.
#[derive(Default)]
struct Work {
    du: Vec<f64>,
    step: Vec<f64>,
    trial: Vec<f64>,
    r_old: Vec<f64>,
    w: Vec<f64>,
    inv_w: Vec<f64>,
    weights_for: Vec<f64>,
    history: Vec<f64>,
    tangent: Eval,
}

/// The committed state an increment starts from.
#[derive(Clone)]
struct Committed {
    x: Vec<Vector3<f64>>,
    q: Vec<UnitQuaternion<f64>>,
    u_m: f64,
    /// The neighbour list with the committed tangential histories: restored after a failed
    /// attempt, and the source of the histories after a rebuild at a trial state
    /// ([`World::update_neighbors`]).
    neighbors: NeighborList,
}

/// The result of one residual evaluation.
#[derive(Default)]
struct Eval {
    /// Residual per free DOF (N, N m).
    r: Vec<f64>,
    /// ||r|| with torques over the particle radius (N).
    norm_n: f64,
    /// Force scale (N).
    scale_n: f64,
    /// A bond past its strength.
    failing: bool,
    forces: Vec<Vector3<f64>>,
    torques: Vec<Vector3<f64>>,
    pp_history: Vec<Vector3<f64>>,
    bottom_history: Vec<Vector3<f64>>,
    top_history: Vec<Vector3<f64>>,
    top_n: f64,
    bottom_n: f64,
    /// Free particles held by nothing (by free index).
    pinned: Vec<bool>,
    /// Work buffers of the connected components.
    groups: Components,
    /// Per bond: force on j, moment on i, moment on j (N, N m), and whether it is past its
    /// strength (the bond kernel's output).
    bond_actions: Vec<[f64; 9]>,
    bond_failing: Vec<bool>,
    /// Per bond its local end loads (the bond kernel's output; entries of broken bonds
    /// stale).
    bond_loads: Vec<LocalLoads>,
    /// The free rotations at this evaluation's state and whether they have been found
    /// ([`World::find_free_rotations`]; every evaluation resets the flag).
    free_rotations: Vec<FreeRotation>,
    free_rotations_found: bool,
    /// Work buffers of [`World::free_rotations`] (kept for their allocations): per
    /// particle whether its component holds a held particle, per component root its slot,
    /// and per slot the component's platen contact points.
    free_rotation_held: Vec<bool>,
    free_rotation_slot: Vec<u32>,
    free_rotation_points: Vec<Vec<Vector3<f64>>>,
    /// The platen contact points of the free particles at this evaluation's state, in
    /// particle order and the bottom platen's first: per contact the particle and its
    /// point centre - n r (m; n from the platen to the particle), where the contact law
    /// measures the tangential displacement ([`World::free_rotations`] reads them).
    platen_points: Vec<(u32, Vector3<f64>)>,
}

/// Degrees-of-freedom layout of one call.
struct Layout {
    free: Vec<usize>,
    /// Free index per particle, `u32::MAX` for a held one.
    index: Vec<u32>,
    radius_m: Vec<f64>,
    /// The connected components through intact bonds (fixed within a call: the
    /// quasi-static solver breaks no bond), as a union-find forest of depth one: per
    /// particle the root of its component, and per root the component's size. Every
    /// evaluation starts its components from these and joins only the contacts.
    bond_root: Vec<u32>,
    bond_size: Vec<u32>,
    /// What the layout was built from: every particle's constraint and every bond's intact
    /// flag (the free particles' radii are `radius_m`).
    constraint: Vec<Constraint>,
    intact: Vec<bool>,
}

impl Layout {
    /// Whether this layout is the one [`World::layout`] would build for `w` now.
    fn fits(&self, w: &World) -> bool {
        let p = &w.particles;
        self.constraint == p.constraint
            && self.intact == w.bonds.intact
            && self
                .free
                .iter()
                .zip(&self.radius_m)
                .all(|(&i, &r)| p.radius_m[i] == r)
    }

    fn dof(&self, p: usize) -> Option<usize> {
        let k = self.index[p];
        (k != u32::MAX).then_some(k as usize)
    }
}

/// Ways one attempt at an increment can fail (then it is halved).
enum Attempt {
    Converged,
    NotConverged { residual_n: f64, tolerance_n: f64 },
}

impl World {
    /// Moves the top platen to `displacement_m` and finds the static equilibrium of every
    /// free particle; advances the clock by `duration_s` (no dynamics: velocities zero).
    /// See the module documentation for the method, the convergence criterion and the
    /// rules for singular cases.
    pub fn equilibrate(
        &mut self,
        displacement_m: f64,
        duration_s: f64,
    ) -> Result<QuasiStaticOutcome, ModelError> {
        if !displacement_m.is_finite() || displacement_m < 0.0 {
            return Err(ModelError::InvalidInput {
                name: "platen_displacement",
                value: displacement_m,
                reason: "must be finite and >= 0 (the platen cannot rise above its \
                         first-touch position)",
            });
        }
        if !(duration_s.is_finite() && duration_s >= 0.0) {
            return Err(ModelError::InvalidInput {
                name: "step size",
                value: duration_s,
                reason: "must be finite and >= 0",
            });
        }
        let mut cache = std::mem::take(&mut self.quasi_static);
        let result = self.equilibrate_with(&mut cache, displacement_m, duration_s);
        cache.observed.valid = false;
        if result.is_ok() {
            // The world holds the state of the last evaluation (the converged one of the
            // last increment solved: `solve_to`, also at the end of a bisection).
            let o = &mut cache.observed;
            std::mem::swap(&mut o.loads, &mut cache.eval.bond_loads);
            copy_into(&mut o.x, &self.particles.position_m);
            copy_into(&mut o.q, &self.particles.orientation);
            copy_into(&mut o.intact, &self.bonds.intact);
            o.valid = o.loads.len() == self.bonds.len();
        }
        self.quasi_static = cache;
        result
    }

    /// The local end loads of every bond (entries of broken bonds meaningless) at the
    /// equilibrium the last quasi-static call ended in, while the world still holds that
    /// state (the same positions and orientations to the bit and the same intact bonds):
    /// the loads `BondKernel::each_local_loads` gives there, bit for bit (the same lanes of
    /// the same law). `None` otherwise (e.g. after an explicit step or a particle moved by
    /// hand).
    pub(super) fn observed_bond_loads(&self) -> Option<&[LocalLoads]> {
        let o = &self.quasi_static.observed;
        let p = &self.particles;
        let same_x = |a: &Vector3<f64>, b: &Vector3<f64>| {
            a.iter()
                .zip(b.iter())
                .all(|(u, v)| u.to_bits() == v.to_bits())
        };
        let same_q = |a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>| {
            a.coords
                .iter()
                .zip(b.coords.iter())
                .all(|(u, v)| u.to_bits() == v.to_bits())
        };
        let fits = o.valid
            && o.x.len() == p.len()
            && o.q.len() == p.len()
            && o.intact == self.bonds.intact
            && o.x.iter().zip(&p.position_m).all(|(a, b)| same_x(a, b))
            && o.q.iter().zip(&p.orientation).all(|(a, b)| same_q(a, b));
        fits.then_some(&o.loads[..])
    }

    /// The fragments (count, largest mass fraction) by the components through intact bonds
    /// of the last quasi-static call's layout, while it fits the world (the same
    /// constraints and intact bonds): the values of `World::fragments` bit for bit (the
    /// same components; each component's mass summed in particle order). `None` without
    /// such a layout.
    pub(super) fn fragments_by_layout(&self) -> Option<(usize, f64)> {
        let l = self.quasi_static.layout.as_ref()?;
        if !l.fits(self) {
            return None;
        }
        let roots = l.bond_root.iter().map(|&r| r as usize);
        let count = roots.clone().enumerate().filter(|&(i, r)| r == i).count();
        let largest = super::world::largest_fragment_mass_fraction(roots, &self.particles.mass_kg);
        Some((count, largest))
    }

    /// Whether [`Self::equilibrate`] runs no parallel (rayon) code on this world, so that a
    /// host's thread may call it directly: up to `block_lu::MAX_BLOCKS` particles the
    /// neighbour list is rebuilt serially (below `neighbor::PARALLEL_PARTICLES`), the bond
    /// kernel's `trial_loads` is serial, the factorisation is the block LU's or faer's
    /// sequential one (`Par::Seq`), and the rest is serial code.
    pub fn equilibrate_is_sequential(&self) -> bool {
        self.particles.len() <= block_lu::MAX_BLOCKS
    }

    fn equilibrate_with(
        &mut self,
        cache: &mut Cache,
        displacement_m: f64,
        duration_s: f64,
    ) -> Result<QuasiStaticOutcome, ModelError> {
        let layout = self.layout_reusing(cache.layout.take());
        let start = self.snapshot_reusing(cache.start.take());
        let result = self.equilibrate_from(cache, &layout, &start, displacement_m, duration_s);
        cache.layout = Some(layout);
        cache.start = Some(start);
        result
    }

    /// [`Self::equilibrate_with`] from the call's start state `start` with its `layout`.
    fn equilibrate_from(
        &mut self,
        cache: &mut Cache,
        layout: &Layout,
        start: &Snapshot,
        displacement_m: f64,
        duration_s: f64,
    ) -> Result<QuasiStaticOutcome, ModelError> {
        let mut report = QuasiStaticReport::default();
        let u0 = self.platens.displacement_m;
        let t0 = self.time_s;
        let failing = self.solve_to(cache, layout, u0, displacement_m, duration_s, &mut report)?;
        if !failing {
            self.time_s = t0 + duration_s;
            return Ok(QuasiStaticOutcome::Converged(report));
        }
        // Bisection on the increment for the onset of the first failure.
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        let mut at_hi = true;
        while hi - lo > ONSET_FRACTION_TOLERANCE {
            let mid = 0.5 * (lo + hi);
            self.restore(start);
            // The solves of the bisection all start from the call's state: the last one,
            // scaled, is the predictor (not a path of several increments).
            cache.increments.truncate(1);
            cache.correction.clear();
            let u = u0 + mid * (displacement_m - u0);
            if self.solve_to(cache, layout, u0, u, mid * duration_s, &mut report)? {
                hi = mid;
                at_hi = true;
            } else {
                lo = mid;
                at_hi = false;
            }
        }
        if !at_hi {
            self.restore(start);
            let u = u0 + hi * (displacement_m - u0);
            self.solve_to(cache, layout, u0, u, hi * duration_s, &mut report)?;
        }
        self.time_s = t0 + hi * duration_s;
        Ok(QuasiStaticOutcome::BondFailureOnset {
            fraction: hi,
            report,
        })
    }

    /// Forgets the converged increments the predictor extrapolates and the secant pairs
    /// (as after a cut; the kept factorisation stays): the next call starts Newton from
    /// the committed state. For tests and diagnostics.
    pub fn forget_quasi_static_path(&mut self) {
        self.quasi_static.forget_path();
    }

    /// The residual and consistent tangent at the committed state plus the trial
    /// `increment` (6 per free particle: dx (m), theta (rad), in the order of
    /// `free_particles`) with the top platen at `displacement_m`, over a duration
    /// `duration_s`. The world is left unchanged. For tests and diagnostics.
    pub fn quasi_static_linearization(
        &mut self,
        displacement_m: f64,
        duration_s: f64,
        increment: &[f64],
    ) -> QuasiStaticLinearization {
        let layout = self.layout();
        let n = 6 * layout.free.len();
        assert_eq!(increment.len(), n, "6 unknowns per free particle");
        let start = self.snapshot();
        let c = self.committed();
        let h_s = if duration_s > 0.0 { duration_s } else { 1.0 };
        let mut cache = std::mem::take(&mut self.quasi_static);
        self.set_trial(&layout, &c, increment, displacement_m, h_s);
        let mut e = Eval::default();
        self.evaluate(&layout, &c, increment, h_s, &mut e, None);
        let mut dense = vec![0.0; n * n];
        self.evaluate(&layout, &c, increment, h_s, &mut e, Some(&mut cache.lu));
        cache.lu.to_dense(&mut dense, n);
        self.restore(&start);
        self.quasi_static = cache;
        // The force and torque sums on every free particle, the pinned ones included (the
        // solver excludes those rows: module docs, "Singular cases").
        let residual = layout
            .free
            .iter()
            .flat_map(|&i| {
                let (f, t) = (e.forces[i], e.torques[i]);
                [f.x, f.y, f.z, t.x, t.y, t.z]
            })
            .collect();
        QuasiStaticLinearization {
            free_particles: layout.free,
            residual,
            tangent: dense,
        }
    }

    fn layout(&self) -> Layout {
        let p = &self.particles;
        let mut index = vec![u32::MAX; p.len()];
        let mut free = Vec::new();
        for i in 0..p.len() {
            if p.constraint[i] == Constraint::Free {
                index[i] = free.len() as u32;
                free.push(i);
            }
        }
        let b = &self.bonds;
        let mut groups = Components::default();
        groups.reset(p.len());
        for k in 0..b.len() {
            if b.intact[k] {
                groups.join(b.ends[k].0 as usize, b.ends[k].1 as usize);
            }
        }
        let bond_root = (0..p.len()).map(|i| groups.root(i) as u32).collect();
        Layout {
            radius_m: free.iter().map(|&i| p.radius_m[i]).collect(),
            free,
            index,
            bond_root,
            bond_size: groups.size,
            constraint: p.constraint.clone(),
            intact: b.intact.clone(),
        }
    }

    /// [`Self::layout`], reusing `kept` when it still fits.
    fn layout_reusing(&self, kept: Option<Layout>) -> Layout {
        match kept {
            Some(l) if l.fits(self) => l,
            _ => self.layout(),
        }
    }

    fn committed(&self) -> Committed {
        Committed {
            x: self.particles.position_m.clone(),
            q: self.particles.orientation.clone(),
            u_m: self.platens.displacement_m,
            neighbors: self.neighbors.clone(),
        }
    }

    /// [`Self::committed`] into the buffers of `kept` (the same values).
    fn committed_reusing(&self, kept: Option<Committed>) -> Committed {
        let Some(mut c) = kept else {
            return self.committed();
        };
        copy_into(&mut c.x, &self.particles.position_m);
        copy_into(&mut c.q, &self.particles.orientation);
        c.u_m = self.platens.displacement_m;
        c.neighbors.clone_from(&self.neighbors);
        c
    }

    /// [`Self::snapshot`] into the buffers of `kept` (the same values).
    fn snapshot_reusing(&self, kept: Option<Snapshot>) -> Snapshot {
        let Some(mut s) = kept else {
            return self.snapshot();
        };
        s.committed = self.committed_reusing(Some(s.committed));
        copy_into(&mut s.bottom_history, &self.platens.bottom_history_m);
        copy_into(&mut s.top_history, &self.platens.top_history_m);
        copy_into(&mut s.forces, &self.particles.force_n);
        copy_into(&mut s.torques, &self.particles.torque_n_m);
        s.reactions = (self.platens.top_reaction_n, self.platens.bottom_reaction_n);
        s
    }

    /// The whole mutable state a failed attempt or a bisection restores.
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            committed: self.committed(),
            bottom_history: self.platens.bottom_history_m.clone(),
            top_history: self.platens.top_history_m.clone(),
            forces: self.particles.force_n.clone(),
            torques: self.particles.torque_n_m.clone(),
            reactions: (self.platens.top_reaction_n, self.platens.bottom_reaction_n),
        }
    }

    fn restore(&mut self, s: &Snapshot) {
        self.particles.position_m.clone_from(&s.committed.x);
        self.particles.orientation.clone_from(&s.committed.q);
        self.platens.displacement_m = s.committed.u_m;
        self.neighbors.clone_from(&s.committed.neighbors);
        self.platens.bottom_history_m.clone_from(&s.bottom_history);
        self.platens.top_history_m.clone_from(&s.top_history);
        self.particles.force_n.clone_from(&s.forces);
        self.particles.torque_n_m.clone_from(&s.torques);
        (self.platens.top_reaction_n, self.platens.bottom_reaction_n) = s.reactions;
        self.zero_velocities();
    }

    fn zero_velocities(&mut self) {
        let p = &mut self.particles;
        for i in 0..p.len() {
            p.velocity_m_s[i] = Vector3::zeros();
            p.angular_velocity_rad_s[i] = Vector3::zeros();
        }
        self.platens.velocity_m_s = 0.0;
    }

    /// Equilibrium path from the committed state at `u_from` to `u_to` with automatic
    /// sub-increments; returns whether the end state has a bond past its strength. Its
    /// evaluation and committed-state buffers are the cache's, kept across calls for their
    /// allocations (every use overwrites them in full).
    fn solve_to(
        &mut self,
        cache: &mut Cache,
        layout: &Layout,
        u_from: f64,
        u_to: f64,
        duration_s: f64,
        report: &mut QuasiStaticReport,
    ) -> Result<bool, ModelError> {
        let mut eval = std::mem::take(&mut cache.eval);
        let mut kept = cache.committed.take();
        let total = u_to - u_from;
        let mut done = 0.0f64; // fraction of the increment reached
        let mut step = 1.0f64; // fraction of the increment tried next
        let mut cuts = 0u32;
        let result = loop {
            let target = (done + step).min(1.0);
            let u_target = if target >= 1.0 {
                u_to
            } else {
                u_from + target * total
            };
            let frac = target - done;
            let h_s = if duration_s > 0.0 {
                duration_s * frac
            } else {
                1.0
            };
            let c = self.committed_reusing(kept.take());
            let attempt = self.newton(cache, layout, &c, u_target, h_s, &mut eval, report);
            let c = kept.insert(c);
            match attempt {
                Attempt::Converged => {
                    self.strip_free_rotations(cache, layout, &mut eval, u_target - c.u_m);
                    self.commit(layout, &eval, u_target);
                    report.sub_increments += 1;
                    report.residual_n = eval.norm_n;
                    done = target;
                    if done >= 1.0 {
                        break Ok(eval.failing);
                    }
                    cuts = 0;
                    step = (2.0 * step).min(1.0 - done);
                }
                Attempt::NotConverged {
                    residual_n,
                    tolerance_n,
                } => {
                    self.particles.position_m.clone_from(&c.x);
                    self.particles.orientation.clone_from(&c.q);
                    self.platens.displacement_m = c.u_m;
                    self.neighbors.clone_from(&c.neighbors);
                    self.zero_velocities();
                    cuts += 1;
                    if cuts > MAX_CUTS {
                        break Err(ModelError::QuasiStaticNotConverged {
                            from_m: u_from,
                            displacement_m: u_to,
                            reached_m: c.u_m,
                            cuts: cuts - 1,
                            residual_n,
                            tolerance_n,
                        });
                    }
                    step *= 0.5;
                    // The extrapolation may be what failed: predict nothing after a cut.
                    cache.forget_path();
                }
            }
        };
        cache.eval = eval;
        cache.committed = kept;
        result
    }

    /// The rotations that no stiffness resists at the equilibrium just found (module docs,
    /// "Singular cases"): per component (through intact bonds and active contacts, `e`'s)
    /// that holds no held particle and touches the platens only at points on one line, the
    /// rotation about that line; with a single contact point, the three rotations about it.
    /// Empty without platens or with the rolling friction option (whose torque resists the
    /// rolling part of such a rotation).
    fn free_rotations(&self, layout: &Layout, e: &mut Eval) -> Vec<FreeRotation> {
        let p = &self.particles;
        if !self.platens.enabled || self.params.rolling_friction > 0.0 {
            return Vec::new();
        }
        let n_p = p.len();
        let groups = &mut e.groups;
        // (Buffers of `e`, kept for their allocations: every use clears them first.)
        let held = &mut e.free_rotation_held;
        held.clear();
        held.resize(n_p, false);
        for i in 0..n_p {
            if p.constraint[i] != Constraint::Free {
                let r = groups.root(i);
                held[r] = true;
            }
        }
        // Per component (numbered in the order of its first platen contact): its platen
        // contact points, those `evaluate` recorded (the free particles' points, in
        // particle order and the bottom one first: the order of a pass over the free
        // particles).
        let slot = &mut e.free_rotation_slot;
        slot.clear();
        slot.resize(n_p, u32::MAX);
        // The first `n_found` entries of `found` are this evaluation's (their allocations
        // are kept across evaluations).
        let found = &mut e.free_rotation_points;
        let mut n_found = 0usize;
        for &(i, point) in &e.platen_points {
            let i = i as usize;
            let r = groups.root(i);
            let Some(k) = layout.dof(i) else {
                continue;
            };
            if e.pinned[k] || held[r] {
                continue;
            }
            if slot[r] == u32::MAX {
                slot[r] = n_found as u32;
                if n_found == found.len() {
                    found.push(Vec::new());
                } else {
                    found[n_found].clear();
                }
                n_found += 1;
            }
            found[slot[r] as usize].push(point);
        }
        let found = &found[..n_found];
        let r_max = layout.radius_m.iter().cloned().fold(0.0, f64::max);
        let tolerance_m = FREE_ROTATION_LINE_TOLERANCE * r_max;
        let mut modes: Vec<Option<FreeRotation>> = Vec::with_capacity(found.len());
        for anchors in found {
            // (A component without contact points is floating, its lowest particle pinned:
            // it has no slot.)
            let p0 = anchors[0];
            let (far, d) = anchors
                .iter()
                .map(|q| (*q, (q - p0).norm()))
                .fold((p0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
            let axes = if d <= tolerance_m {
                vec![Vector3::x(), Vector3::y(), Vector3::z()]
            } else {
                let a = (far - p0) / d;
                let on_line = anchors.iter().all(|q| {
                    let v = q - p0;
                    (v - a * a.dot(&v)).norm() <= tolerance_m
                });
                if !on_line {
                    modes.push(None);
                    continue;
                }
                vec![a]
            };
            modes.push(Some(FreeRotation {
                members: Vec::new(),
                point: p0,
                axes,
            }));
        }
        // The members, only of the components that have a free rotation.
        if modes.iter().all(Option::is_none) {
            return Vec::new();
        }
        for (k, &i) in layout.free.iter().enumerate() {
            let r = groups.root(i);
            if e.pinned[k] || held[r] {
                continue;
            }
            if slot[r] == u32::MAX {
                continue;
            }
            if let Some(mode) = &mut modes[slot[r] as usize] {
                mode.members.push(k);
            }
        }
        modes.into_iter().flatten().collect()
    }

    /// [`Self::free_rotations`] at the state of the evaluation `e` (the world holds it),
    /// into `e.free_rotations`; found once per evaluation.
    fn find_free_rotations(&self, layout: &Layout, e: &mut Eval) {
        if !e.free_rotations_found {
            e.free_rotations = self.free_rotations(layout, e);
            e.free_rotations_found = true;
        }
    }

    /// Removes from the predictor's latest converged increment (the one `converged_at` has
    /// just recorded for a platen increment `du_platen`) its part along the free rotations
    /// of the equilibrium the world holds ([`Self::free_rotations`]), in the metric of the
    /// particles' masses and moments of inertia: the increment the predictor extrapolates
    /// has no angular momentum about a free axis, as the explicit solver's motion from rest
    /// has none (no load drives that rotation). The committed state is not changed (module
    /// docs, "Singular cases").
    fn strip_free_rotations(
        &self,
        cache: &mut Cache,
        layout: &Layout,
        e: &mut Eval,
        du_platen: f64,
    ) {
        if du_platen == 0.0 || cache.last_free != layout.free {
            return;
        }
        self.find_free_rotations(layout, e);
        let Some((du, _)) = cache.increments.front_mut() else {
            return;
        };
        self.remove_free_rotations(&e.free_rotations, layout, du);
    }

    /// Removes from `du` (6 per free particle: dx (m), theta (rad)) its part along the rigid
    /// rotations `modes` ([`Self::free_rotations`], about the axes through each mode's point,
    /// arms from the particles' current positions), in the metric of the particles' masses
    /// and moments of inertia (module docs, "Singular cases"): the predictor's increments
    /// and Newton's corrections.
    fn remove_free_rotations(&self, modes: &[FreeRotation], layout: &Layout, du: &mut [f64]) {
        let p = &self.particles;
        for m in modes {
            // Amplitudes alpha of the rigid rotations phi_a (dx_i = a x (x_i - point),
            // theta_i = a) that minimise |du - sum alpha_a phi_a| in the mass metric:
            // G alpha = b, G_ab = phi_a . M phi_b, b_a = phi_a . M du.
            let na = m.axes.len();
            let mut g = nalgebra::Matrix3::<f64>::zeros();
            let mut b = Vector3::<f64>::zeros();
            for &k in &m.members {
                let i = layout.free[k];
                let (mass, inertia) = (p.mass_kg[i], p.inertia_kg_m2[i]);
                let arm = p.position_m[i] - m.point;
                let dx = Vector3::from_column_slice(&du[6 * k..6 * k + 3]);
                let th = Vector3::from_column_slice(&du[6 * k + 3..6 * k + 6]);
                for a in 0..na {
                    let va = m.axes[a].cross(&arm);
                    b[a] += mass * va.dot(&dx) + inertia * m.axes[a].dot(&th);
                    for c in 0..na {
                        let vc = m.axes[c].cross(&arm);
                        g[(a, c)] += mass * va.dot(&vc) + inertia * m.axes[a].dot(&m.axes[c]);
                    }
                }
            }
            for a in na..3 {
                g[(a, a)] = 1.0;
            }
            let Some(alpha) = g.cholesky().map(|ch| ch.solve(&b)) else {
                continue;
            };
            let w = (0..na).fold(Vector3::zeros(), |w, a| w + m.axes[a] * alpha[a]);
            for &k in &m.members {
                let dx = w.cross(&(p.position_m[layout.free[k]] - m.point));
                for a in 0..3 {
                    du[6 * k + a] -= dx[a];
                    du[6 * k + 3 + a] -= w[a];
                }
            }
        }
    }

    /// Newton iteration for one (sub-)increment from `c` to platen displacement `u_m`.
    #[allow(clippy::too_many_arguments)]
    fn newton(
        &mut self,
        cache: &mut Cache,
        layout: &Layout,
        c: &Committed,
        u_m: f64,
        h_s: f64,
        e: &mut Eval,
        report: &mut QuasiStaticReport,
    ) -> Attempt {
        let mut work = std::mem::take(&mut cache.work);
        let attempt = self.newton_with(cache, &mut work, layout, c, u_m, h_s, e, report);
        cache.work = work;
        attempt
    }

    /// [`Self::newton`] with its work buffers `work` (kept in the cache across calls).
    #[allow(clippy::too_many_arguments)]
    fn newton_with(
        &mut self,
        cache: &mut Cache,
        work: &mut Work,
        layout: &Layout,
        c: &Committed,
        u_m: f64,
        h_s: f64,
        e: &mut Eval,
        report: &mut QuasiStaticReport,
    ) -> Attempt {
        let Work {
            du,
            step,
            trial,
            r_old,
            w,
            inv_w,
            weights_for,
            history,
            tangent,
        } = work;
        let n = 6 * layout.free.len();
        let du_platen = u_m - c.u_m;
        // Predictor: the path through the committed state and the last converged increments
        // extrapolated to this platen increment, by the Lagrange polynomial in the platen
        // displacement through those points (module docs, "Newton strategy").
        du.resize(n, 0.0);
        if cache.last_free == layout.free {
            predicted_increment(cache, n, du_platen, du);
        } else {
            du.fill(0.0);
            cache.secant.clear();
        }
        let r_p = layout.radius_m.iter().cloned().fold(0.0, f64::max);
        // Round-off floor of the residual (module docs, "Convergence criterion").
        let x_max = c.x.iter().map(|x| x.amax()).fold(0.0, f64::max);
        let floor_n = |k_n_m: f64| f64::EPSILON * x_max * k_n_m * (n as f64).sqrt();
        let evals = std::cell::Cell::new(0u32);
        let eval_at = |w: &mut World, du: &[f64], e: &mut Eval, lu: Option<&mut BlockLu>| {
            w.set_trial(layout, c, du, u_m, h_s);
            w.evaluate(layout, c, du, h_s, e, lu);
            evals.set(evals.get() + 1);
        };
        // Pinned particles keep their committed state. A predictor that moved one (it was not
        // pinned in the increments it extrapolates) is corrected and evaluated again, until
        // none is moved: the world must hold the iterate `du` also when Newton converges at
        // the predictor (the rounds end: a corrected particle stays corrected).
        loop {
            eval_at(self, du, e, None);
            let mut moved_pinned = false;
            for (k, &pinned) in e.pinned.iter().enumerate() {
                let d = &mut du[6 * k..6 * k + 6];
                if pinned {
                    moved_pinned |= d.iter().any(|&v| v != 0.0);
                    d.fill(0.0);
                }
            }
            if !moved_pinned {
                break;
            }
        }
        // (Each is written in full before it is read.)
        for v in [&mut *step, &mut *trial, &mut *r_old] {
            v.resize(n, 0.0);
        }
        // Weights of the residual norm (torques over the particle radius), kept while the
        // free particles' radii are the same.
        if *weights_for != layout.radius_m {
            weights_for.clone_from(&layout.radius_m);
            w.clear();
            w.extend((0..n).map(|k| {
                if k % 6 < 3 {
                    1.0
                } else {
                    1.0 / layout.radius_m[k / 6]
                }
            }));
            inv_w.clear();
            inv_w.extend(w.iter().map(|v| 1.0 / v));
        }
        let (w, inv_w) = (&w[..], &inv_w[..]);
        let mut fresh = false;
        let mut need_refactor = !cache.is_factored(n);
        let mut last_energy = f64::INFINITY;
        history.clear();
        for it in 0..=MAX_ITERATIONS {
            history.push(e.norm_n);
            let k_n_m = cache.translational_stiffness_n_m();
            let floor = floor_n(k_n_m);
            let tol_r = (TOL_RESIDUAL * e.scale_n.max(1e-12)).max(floor);
            let floor_e = if k_n_m > 0.0 {
                floor * floor / k_n_m
            } else {
                0.0
            };
            let tol_e = (TOL_ENERGY * e.scale_n.max(1e-12) * r_p).max(floor_e);
            let small = e.norm_n <= tol_r;
            if small && (last_energy <= tol_e || e.norm_n <= 1e-3 * tol_r) {
                report.residual_evaluations += evals.get();
                return converged_at(cache, layout, du, du_platen, None);
            }
            // Fail fast: a non-finite residual, or no progress over the last
            // STAGNATION_ITERATIONS iterations (module docs, "Newton strategy").
            let stagnant = it >= STAGNATION_ITERATIONS
                && e.norm_n > STAGNATION_RATE * history[(it - STAGNATION_ITERATIONS) as usize];
            if it == MAX_ITERATIONS || !e.norm_n.is_finite() || stagnant {
                break;
            }
            report.newton_iterations += 1;
            let mut attempts = 0;
            loop {
                attempts += 1;
                if need_refactor {
                    let t0 = Instant::now();
                    eval_at(self, du, tangent, Some(&mut cache.lu));
                    report.tangent_time_s += t0.elapsed().as_secs_f64();
                    let ok = cache.factor(report);
                    if !ok {
                        report.residual_evaluations += evals.get();
                        return Attempt::NotConverged {
                            residual_n: e.norm_n,
                            tolerance_n: tol_r,
                        };
                    }
                    fresh = true;
                    need_refactor = false;
                    // The secant pairs corrected the previous factorisation.
                    cache.secant.clear();
                }
                // The step H r with the secant-corrected inverse (module `secant`).
                let secant_used = cache.secant.len() > 0;
                if secant_used {
                    cache.secant.project(&e.r, w, inv_w, step);
                } else {
                    step.clone_from(&e.r);
                }
                zero_pinned(&e.pinned, step);
                let t0 = Instant::now();
                // With the residual within tolerance the solve only has to tell whether
                // the correction's energy is (sparse::CHECK_TOLERANCE).
                cache.lu.set_check_only(small);
                let solved = cache.solve(step, report);
                report.solve_time_s += t0.elapsed().as_secs_f64();
                if !solved {
                    report.residual_evaluations += evals.get();
                    return Attempt::NotConverged {
                        residual_n: e.norm_n,
                        tolerance_n: tol_r,
                    };
                }
                if secant_used {
                    cache.secant.correct(step);
                    zero_pinned(&e.pinned, step);
                }
                // No part along the free rotations of the current iterate (the world holds
                // it, `e` its evaluation; module docs, "Singular cases").
                self.find_free_rotations(layout, e);
                self.remove_free_rotations(&e.free_rotations, layout, step);
                let energy = step.iter().zip(&e.r).map(|(a, b)| a * b).sum::<f64>().abs();
                if small && energy <= tol_e {
                    // The residual is within tolerance and the correction it asks for has
                    // negligible energy: converged at the current iterate (the world holds
                    // it and `e` its evaluation).
                    report.residual_evaluations += evals.get();
                    // The correction is the exact solve of the kept factorisation only in
                    // the block LU (the large-block method's check is a rough one).
                    let correction = cache.small_active.then_some(&step[..]);
                    return converged_at(cache, layout, du, du_platen, correction);
                }
                let norm_old = e.norm_n;
                r_old.clone_from(&e.r);
                let mut alpha = 1.0;
                let mut accepted = false;
                for _ in 0..=LINE_SEARCH_HALVINGS {
                    for k in 0..n {
                        trial[k] = du[k] + alpha * step[k];
                    }
                    let mut t = std::mem::take(e);
                    eval_at(self, trial, &mut t, None);
                    *e = t;
                    if e.norm_n < norm_old || e.norm_n <= tol_r {
                        accepted = true;
                        break;
                    }
                    if !fresh {
                        break;
                    }
                    alpha *= 0.5;
                }
                if !accepted && !fresh && attempts < 3 {
                    // A kept factorisation that does not reduce the residual: retry the
                    // step without the secant pairs if it had them, else refactor at the
                    // current iterate and retry.
                    let mut t = std::mem::take(e);
                    eval_at(self, du, &mut t, None);
                    *e = t;
                    if secant_used {
                        cache.secant.clear();
                    } else {
                        need_refactor = true;
                    }
                    continue;
                }
                for k in 0..n {
                    step[k] = trial[k] - du[k];
                }
                cache.secant.push(step, r_old, &e.r, w);
                du.clone_from(trial);
                last_energy = alpha * energy;
                let rate = e.norm_n / norm_old;
                fresh = false;
                // A slow contraction matters only while the residual is not yet small.
                if rate > cache.reuse_rate() && e.norm_n > REFACTOR_MARGIN * tol_r {
                    need_refactor = true;
                }
                break;
            }
        }
        report.residual_evaluations += evals.get();
        Attempt::NotConverged {
            residual_n: e.norm_n,
            tolerance_n: (TOL_RESIDUAL * e.scale_n.max(1e-12))
                .max(floor_n(cache.translational_stiffness_n_m())),
        }
    }

    /// Writes the trial state for increment `du` and platen displacement `u_m` into the
    /// particles (positions, orientations) and sets the velocities to increment / h, so that
    /// the contact laws see the trial increment of the contact-point displacement.
    fn set_trial(&mut self, layout: &Layout, c: &Committed, du: &[f64], u_m: f64, h_s: f64) {
        let p = &mut self.particles;
        let n_p = p.len();
        let (cx, cq) = (&c.x[..n_p], &c.q[..n_p]);
        let index = &layout.index[..n_p];
        for i in 0..n_p {
            match index[i] {
                k if k != u32::MAX => {
                    let d: &[f64; 6] = du[6 * k as usize..6 * k as usize + 6]
                        .try_into()
                        .expect("6 unknowns per free particle");
                    let dx = Vector3::new(d[0], d[1], d[2]);
                    let th = Vector3::new(d[3], d[4], d[5]);
                    p.position_m[i] = cx[i] + dx;
                    p.orientation[i] = UnitQuaternion::new_normalize(
                        (UnitQuaternion::from_scaled_axis(th) * cq[i]).into_inner(),
                    );
                    p.velocity_m_s[i] = dx / h_s;
                    p.angular_velocity_rad_s[i] = th / h_s;
                }
                _ => {
                    if p.constraint[i] == Constraint::TopPlaten {
                        p.position_m[i] = p.initial_position_m[i] - Vector3::z() * u_m;
                    }
                    p.velocity_m_s[i] = (p.position_m[i] - c.x[i]) / h_s;
                    p.angular_velocity_rad_s[i] = Vector3::zeros();
                }
            }
        }
        self.platens.displacement_m = u_m;
        self.platens.velocity_m_s = (u_m - c.u_m) / h_s;
    }

    /// Residual (and, with `lu`, the tangent into its block matrix) at the trial state
    /// already written by [`Self::set_trial`].
    fn evaluate(
        &mut self,
        layout: &Layout,
        c: &Committed,
        du: &[f64],
        h_s: f64,
        e: &mut Eval,
        mut lu: Option<&mut BlockLu>,
    ) {
        let n_p = self.particles.len();
        let n_free = layout.free.len();
        e.free_rotations_found = false;
        self.update_neighbors(c);
        if let Some(lu) = lu.as_deref_mut() {
            let mut pairs: Vec<(u32, u32)> = Vec::new();
            let b = &self.bonds;
            let coupled = |i: usize, j: usize| -> Option<(u32, u32)> {
                Some((layout.dof(i)? as u32, layout.dof(j)? as u32))
            };
            for (k, &(i, j)) in b.ends.iter().enumerate() {
                if b.intact[k] {
                    pairs.extend(coupled(i as usize, j as usize));
                }
            }
            for &(i, j) in &self.neighbors.pairs {
                pairs.extend(coupled(i as usize, j as usize));
            }
            lu.set_pattern(n_free, &pairs);
            let x = &self.particles.position_m;
            lu.set_positions(layout.free.iter().map(|&i| x[i].into()));
        }
        let theta = |k: usize| Vector3::new(du[6 * k + 3], du[6 * k + 4], du[6 * k + 5]);
        let p = &self.particles;
        // External loads and gravity: the explicit step's force reset.
        e.forces.resize(n_p, Vector3::zeros());
        e.torques.resize(n_p, Vector3::zeros());
        ForceBase {
            external_force_n: &p.external_force_n,
            external_torque_n_m: &p.external_torque_n_m,
            mass_kg: &p.mass_kg,
            gravity_m_s2: self.params.gravity_m_s2,
        }
        .reset(0, &mut e.forces, &mut e.torques);
        let mut scale: f64 = e.forces.iter().map(|f| f.norm()).fold(0.0, f64::max);
        // Connected components through intact bonds and active contacts, and whether each is
        // anchored (a platen contact or a held particle): the singular-case rule.
        let mut groups = std::mem::take(&mut e.groups);
        groups.reset_to(&layout.bond_root, &layout.bond_size);
        for i in 0..n_p {
            if p.constraint[i] != Constraint::Free {
                groups.anchor(i);
            }
        }
        // Bonds: the model's law, by the explicit solver's bond kernel (the same bits as
        // `bond::deformation`, `local_loads` and `action`; its failure test is the squared
        // form of `bond::fails`), summed here in bond order.
        self.bond_kernel.trial_loads(
            &self.bonds,
            &self.particles.position_m,
            &self.particles.orientation,
            &mut e.bond_actions,
            &mut e.bond_loads,
            &mut e.bond_failing,
        );
        let b = &self.bonds;
        e.failing = false;
        for k in 0..b.len() {
            let (i, j) = (b.ends[k].0 as usize, b.ends[k].1 as usize);
            if !b.intact[k] {
                continue;
            }
            // (Joined in `groups` already: `Layout::bond_root`.)
            e.failing |= e.bond_failing[k];
            let a = &e.bond_actions[k];
            let force_on_j_n = Vector3::new(a[0], a[1], a[2]);
            scale = scale.max(force_on_j_n.norm());
            e.forces[i] -= force_on_j_n;
            e.forces[j] += force_on_j_n;
            e.torques[i] += Vector3::new(a[3], a[4], a[5]);
            e.torques[j] += Vector3::new(a[6], a[7], a[8]);
            if let Some(lu) = lu.as_deref_mut() {
                let mut jac = linearize::bond_jacobian(&self.bond_geometry(k), &b.coefficients[k]);
                // Spatial rotation increments -> unknowns theta: columns times J_l(theta).
                for (end, part) in [(0usize, i), (1, j)] {
                    if let Some(f) = layout.dof(part) {
                        let jl = left_jacobian(&theta(f));
                        for row in jac.iter_mut() {
                            let c0 = 6 * end + 3;
                            let v = Vector3::new(row[c0], row[c0 + 1], row[c0 + 2]);
                            let w = jl.transpose() * v;
                            row[c0..c0 + 3].copy_from_slice(w.as_slice());
                        }
                    }
                }
                lu.add_pair(layout.dof(i), layout.dof(j), &jac);
            }
        }
        // Particle-particle contacts: the model's law through `particle_contact`.
        self.neighbors
            .ensure_touch_reach2_m2(&self.particles.radius_m);
        let p = &self.particles;
        let nb = &self.neighbors;
        // (Every entry is written below: the history of a pair not in contact is zero.)
        e.pp_history.resize(nb.pairs.len(), Vector3::zeros());
        let reach2 = &nb.touch_reach2_m2[..nb.pairs.len()];
        for k in 0..nb.pairs.len() {
            let (i, j) = (nb.pairs[k].0 as usize, nb.pairs[k].1 as usize);
            // The squared-distance rejection of `particle_contact` with the list's kept
            // squares (as the explicit contact loop): most neighbours do not touch.
            let apart = (p.position_m[j] - p.position_m[i]).norm_squared() > reach2[k];
            let contact = if apart {
                None
            } else {
                self.particle_contact(i, j)
            };
            let Some(pc) = contact else {
                e.pp_history[k] = Vector3::zeros();
                continue;
            };
            groups.join(i, j);
            let mut pair = pc.pair;
            pair.beta = 0.0;
            let n = pc.normal;
            let mut hist = nb.history_m[k];
            let f = pair.evaluate(
                pc.overlap_m,
                &n,
                &pc.v_rel_m_s,
                &pc.w_rel_rad_s,
                &mut hist,
                h_s,
            );
            e.pp_history[k] = hist;
            scale = scale.max(f.force_on_2_n.norm());
            let (ri, rj) = (pc.radius_i_m, pc.radius_j_m);
            e.forces[j] += f.force_on_2_n;
            e.forces[i] -= f.force_on_2_n;
            e.torques[j] += (-n * rj).cross(&f.tangential_on_2_n) + f.rolling_torque_on_2_n_m;
            e.torques[i] += (n * ri).cross(&(-f.tangential_on_2_n)) - f.rolling_torque_on_2_n_m;
            if let Some(lu) = lu.as_deref_mut() {
                let zero = Vector3::zeros();
                let th = |q: usize| layout.dof(q).map_or(zero, theta);
                let jac = linearize::particle_contact_jacobian(
                    &pair,
                    &p.position_m[i],
                    &p.position_m[j],
                    &(p.position_m[i] - c.x[i]),
                    &(p.position_m[j] - c.x[j]),
                    &th(i),
                    &th(j),
                    ri,
                    rj,
                    &nb.history_m[k],
                    h_s,
                );
                lu.add_pair(layout.dof(i), layout.dof(j), &jac);
            }
        }
        // Platen contacts: the model's law with `platen_contact_pair`.
        e.platen_points.clear();
        e.bottom_history.clone_from(&self.platens.bottom_history_m);
        e.top_history.clone_from(&self.platens.top_history_m);
        let (mut top, mut bottom) = (0.0, 0.0);
        if self.platens.enabled {
            let top_z = self.platens.top_z_m();
            let bottom_z = self.platens.bottom_z_m;
            let platen_v = -Vector3::z() * self.platens.velocity_m_s;
            let dplaten_top = -Vector3::z() * (self.platens.displacement_m - c.u_m);
            for i in 0..n_p {
                let r = p.radius_m[i];
                let z = p.position_m[i].z;
                let ob = bottom_z - (z - r);
                let ot = (z + r) - top_z;
                if ob <= 0.0 && ot <= 0.0 {
                    // Touching neither platen (the loop below would do just this).
                    e.bottom_history[i] = Vector3::zeros();
                    e.top_history[i] = Vector3::zeros();
                    continue;
                }
                let mut pair = self.platen_contact_pair(i);
                pair.beta = 0.0;
                for (overlap, nz, vp, dplaten, plane, hist) in [
                    (
                        ob,
                        1.0,
                        Vector3::zeros(),
                        Vector3::zeros(),
                        bottom_z,
                        &mut e.bottom_history[i],
                    ),
                    (
                        ot,
                        -1.0,
                        platen_v,
                        dplaten_top,
                        top_z,
                        &mut e.top_history[i],
                    ),
                ] {
                    if overlap <= 0.0 {
                        *hist = Vector3::zeros();
                        continue;
                    }
                    groups.anchor(i);
                    if layout.dof(i).is_some() {
                        let x = p.position_m[i];
                        e.platen_points.push((
                            i as u32,
                            if nz > 0.0 {
                                x - Vector3::z() * r
                            } else {
                                x + Vector3::z() * r
                            },
                        ));
                    }
                    let n = Vector3::z() * nz;
                    let committed = *hist;
                    let v_rel =
                        p.velocity_m_s[i] + p.angular_velocity_rad_s[i].cross(&(-n * r)) - vp;
                    let f =
                        pair.evaluate(overlap, &n, &v_rel, &p.angular_velocity_rad_s[i], hist, h_s);
                    scale = scale.max(f.force_on_2_n.norm());
                    e.forces[i] += f.force_on_2_n;
                    e.torques[i] +=
                        (-n * r).cross(&f.tangential_on_2_n) + f.rolling_torque_on_2_n_m;
                    if nz > 0.0 {
                        bottom += f.force_on_2_n.z;
                    } else {
                        top -= f.force_on_2_n.z;
                    }
                    if let (Some(lu), Some(k)) = (lu.as_deref_mut(), layout.dof(i)) {
                        let jac = linearize::platen_contact_jacobian(
                            &pair,
                            &p.position_m[i],
                            &(p.position_m[i] - c.x[i]),
                            &theta(k),
                            r,
                            nz,
                            plane,
                            &dplaten,
                            &committed,
                            h_s,
                        );
                        lu.add_single(k, &jac);
                    }
                }
            }
        }
        // Reactions of particles held by the platens (as the explicit force loop).
        for i in 0..n_p {
            match p.constraint[i] {
                Constraint::TopPlaten => top += e.forces[i].z,
                Constraint::BottomPlaten => bottom -= e.forces[i].z,
                _ => {}
            }
        }
        e.top_n = top;
        e.bottom_n = bottom;
        scale = scale.max(top.abs()).max(bottom.abs());
        e.scale_n = scale;
        // Residual over the free particles; the pinned one of every floating component
        // excluded.
        // (Every entry is written below: zero on the pinned particles.)
        e.r.resize(6 * n_free, 0.0);
        e.pinned.clear();
        groups.find_pinned();
        let mut norm2 = 0.0;
        for (k, &i) in layout.free.iter().enumerate() {
            let pinned = groups.pinned[i];
            e.pinned.push(pinned);
            if pinned {
                e.r[6 * k..6 * k + 6].fill(0.0);
                continue;
            }
            let inv_r = 1.0 / layout.radius_m[k];
            for a in 0..3 {
                e.r[6 * k + a] = e.forces[i][a];
                e.r[6 * k + 3 + a] = e.torques[i][a];
                norm2 += e.forces[i][a].powi(2) + (e.torques[i][a] * inv_r).powi(2);
            }
        }
        e.norm_n = norm2.sqrt();
        e.groups = groups;
        if let Some(lu) = lu {
            lu.set_pinned(&e.pinned);
        }
    }

    /// Brings the neighbour list to the trial positions the particles hold. A rebuild there
    /// carries the histories of the list it replaces, which can be an earlier trial's that
    /// lacked a pair the committed state has in contact (a trial that moved a particle out of
    /// the pair's reach and was then rejected, by the line search or by a failed attempt):
    /// the pair would come back with no history, its committed tangential displacement lost
    /// for good (tests/quasi_static.rs,
    /// `a_trial_beyond_the_skin_keeps_the_committed_contact_history`). So after a rebuild
    /// every pair takes its history from the committed list, by pair (zero for a pair that
    /// list does not hold): the list's histories are always the committed ones, as the
    /// contact laws of `evaluate` need. Without a pair lost this changes no value.
    fn update_neighbors(&mut self, c: &Committed) {
        let p = &self.particles;
        if !self.neighbors.update(&p.position_m, &p.radius_m) {
            return;
        }
        let nb = &mut self.neighbors;
        let (pairs, history) = (&c.neighbors.pairs, &c.neighbors.history_m);
        // Both lists are sorted by pair.
        let mut k = 0;
        for (pair, h) in nb.pairs.iter().zip(nb.history_m.iter_mut()) {
            while k < pairs.len() && pairs[k] < *pair {
                k += 1;
            }
            *h = if k < pairs.len() && pairs[k] == *pair {
                history[k]
            } else {
                Vector3::zeros()
            };
        }
    }

    /// Commits the converged trial state of `e` (positions and orientations are already
    /// in the particles): tangential histories, forces, reactions; velocities
    /// zero.
    fn commit(&mut self, layout: &Layout, e: &Eval, u_m: f64) {
        let _ = layout;
        self.neighbors.history_m.clone_from(&e.pp_history);
        self.platens.bottom_history_m.clone_from(&e.bottom_history);
        self.platens.top_history_m.clone_from(&e.top_history);
        self.particles.force_n.clone_from(&e.forces);
        self.particles.torque_n_m.clone_from(&e.torques);
        self.platens.top_reaction_n = e.top_n;
        self.platens.bottom_reaction_n = e.bottom_n;
        self.platens.displacement_m = u_m;
        self.zero_velocities();
    }
}

/// A rotation that no stiffness resists ([`World::free_rotations`]).
struct FreeRotation {
    /// The component's free particles (by free index).
    members: Vec<usize>,
    /// A point on the axis (m).
    point: Vector3<f64>,
    /// Unit axes: one for a line, three for a single point.
    axes: Vec<Vector3<f64>>,
}

/// Connected components of particles (union-find with path halving and union by size)
/// and whether each is anchored (module docs, "Singular cases").
#[derive(Default)]
struct Components {
    parent: Vec<u32>,
    size: Vec<u32>,
    anchored: Vec<bool>,
    seen: Vec<bool>,
    /// Per particle, after [`Self::find_pinned`]: whether it is pinned.
    pinned: Vec<bool>,
}

impl Components {
    /// `n` particles, each its own component, none anchored (buffers reused).
    fn reset(&mut self, n: usize) {
        self.parent.clear();
        self.parent.extend(0..n as u32);
        self.size.clear();
        self.size.resize(n, 1);
        self.anchored.clear();
        self.anchored.resize(n, false);
    }

    /// The components of a forest `parent` with the sizes `size` of its roots, none
    /// anchored (buffers reused).
    fn reset_to(&mut self, parent: &[u32], size: &[u32]) {
        self.parent.clear();
        self.parent.extend_from_slice(parent);
        self.size.clear();
        self.size.extend_from_slice(size);
        self.anchored.clear();
        self.anchored.resize(parent.len(), false);
    }

    fn root(&mut self, mut i: usize) -> usize {
        while self.parent[i] as usize != i {
            let grand = self.parent[self.parent[i] as usize];
            self.parent[i] = grand;
            i = grand as usize;
        }
        i
    }

    fn join(&mut self, i: usize, j: usize) {
        let (mut a, mut b) = (self.root(i), self.root(j));
        if a == b {
            return;
        }
        if self.size[a] < self.size[b] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b] = a as u32;
        self.size[a] += self.size[b];
        self.anchored[a] |= self.anchored[b];
    }

    fn anchor(&mut self, i: usize) {
        let r = self.root(i);
        self.anchored[r] = true;
    }

    /// Per particle: whether it is the pinned one of its component, i.e. the lowest-index
    /// particle of a component that is not anchored (all particles of such a component are
    /// free, since a held particle anchors its component).
    fn find_pinned(&mut self) {
        let n = self.parent.len();
        let mut seen = std::mem::take(&mut self.seen);
        let mut pinned = std::mem::take(&mut self.pinned);
        seen.clear();
        seen.resize(n, false);
        pinned.clear();
        pinned.resize(n, false);
        for i in 0..n {
            let r = self.root(i);
            if !self.anchored[r] && !seen[r] {
                seen[r] = true;
                pinned[i] = true;
            }
        }
        self.seen = seen;
        self.pinned = pinned;
    }
}

/// `dst` becomes a copy of `src`, in its own allocation when that is large enough.
fn copy_into<T: Copy>(dst: &mut Vec<T>, src: &[T]) {
    dst.clear();
    dst.extend_from_slice(src);
}

fn zero_pinned(pinned: &[bool], v: &mut [f64]) {
    for (k, &p) in pinned.iter().enumerate() {
        if p {
            v[6 * k..6 * k + 6].fill(0.0);
        }
    }
}

/// Records a converged increment `du` for the predictor, with the Newton correction
/// computed at the converged state and not applied, if there is one: the increment of the
/// equilibrium estimates (`Cache::correction`) is du + correction - the committed state's
/// correction.
fn converged_at(
    cache: &mut Cache,
    layout: &Layout,
    du: &[f64],
    du_platen: f64,
    correction: Option<&[f64]>,
) -> Attempt {
    if du_platen != 0.0 {
        if cache.last_free != layout.free {
            cache.increments.clear();
            cache.correction.clear();
            cache.last_free.clone_from(&layout.free);
        }
        let points = PREDICTOR_POINTS;
        let mut slot = if cache.increments.len() >= points {
            cache
                .increments
                .pop_back()
                .map(|(v, _)| v)
                .unwrap_or_default()
        } else {
            Vec::new()
        };
        slot.clear();
        slot.extend_from_slice(du);
        if cache.correction.len() == du.len() {
            for (d, s) in slot.iter_mut().zip(&cache.correction) {
                *d -= s;
            }
        }
        if let Some(c) = correction {
            for (d, s) in slot.iter_mut().zip(c) {
                *d += s;
            }
        }
        cache.increments.push_front((slot, du_platen));
    }
    match correction {
        Some(c) if du_platen != 0.0 => copy_into(&mut cache.correction, c),
        _ => cache.correction.clear(),
    }
    Attempt::Converged
}

/// The predictor's increment `du` from the committed state for the platen increment
/// `du_platen` (module docs, "Newton strategy"): the extrapolation of the equilibrium
/// estimates ([`predict`] over `Cache::increments`) plus the committed state's correction
/// (`Cache::correction`), which is the committed state's estimate of its equilibrium.
fn predicted_increment(cache: &Cache, n: usize, du_platen: f64, du: &mut [f64]) {
    predict(&cache.increments, n, du_platen, du);
    if cache.correction.len() == n {
        for (d, s) in du.iter_mut().zip(&cache.correction) {
            *d += s;
        }
    }
}

/// Converged increments kept for the predictor (module docs, "Newton strategy").
pub const PREDICTOR_POINTS: usize = 5;
/// Degree of the predictor's least-squares polynomial through the committed state and the
/// [`PREDICTOR_POINTS`] earlier ones (the interpolating polynomial while fewer are kept).
pub const PREDICTOR_DEGREE: usize = 3;
/// A slow contraction (rate above [`REUSE_RATE`]) refactorises the tangent only while the
/// residual is above this multiple of its tolerance (module docs, "Newton strategy").
pub const REFACTOR_MARGIN: f64 = 3.0;
const _: () = assert!(PREDICTOR_DEGREE <= PREDICTOR_POINTS && PREDICTOR_POINTS < 8);

/// Weights w_j (j = 0..m, abscissae `s`, m + 1 > `degree`) of the least-squares polynomial
/// of `degree` through values y_j at `s`, evaluated at `t`: p(t) = sum_j w_j y_j. With the
/// Vandermonde matrix V (rows (1, s_j, ..., s_j^degree)) and v(t) its row at t, the
/// coefficients are (V^T V)^-1 V^T y, so w = V (V^T V)^-1 v(t) (the normal equations, in
/// abscissae scaled by the largest |s_j|). Left zero when V^T V is singular.
fn least_squares_weights(s: &[f64], t: f64, degree: usize, w: &mut [f64; 8]) {
    let d1 = degree + 1;
    let scale = s.iter().map(|v| v.abs()).fold(0.0, f64::max);
    if scale == 0.0 {
        return;
    }
    let pw = |x: f64, k: usize| x.powi(k as i32);
    let mut g = nalgebra::DMatrix::<f64>::zeros(d1, d1);
    for &sj in s {
        let x = sj / scale;
        for a in 0..d1 {
            for b in 0..d1 {
                g[(a, b)] += pw(x, a) * pw(x, b);
            }
        }
    }
    let v = nalgebra::DVector::<f64>::from_fn(d1, |a, _| pw(t / scale, a));
    let Some(ch) = g.cholesky() else {
        return;
    };
    let z = ch.solve(&v);
    for (j, &sj) in s.iter().enumerate() {
        let x = sj / scale;
        w[j] = (0..d1).map(|a| z[a] * pw(x, a)).sum();
    }
}

/// The predictor (module docs, "Newton strategy"): the states s_0 = 0 (the committed one,
/// increment 0), s_1 = -a_1 (increment -d_1), s_2 = -a_1 - a_2 (-d_1 - d_2), ... of the
/// last m converged increments d_k with platen increments a_k (latest first), fitted by the
/// least-squares polynomial of degree [`PREDICTOR_DEGREE`] in the platen displacement
/// (the interpolating Lagrange polynomial of degree m while m <= `PREDICTOR_DEGREE`) and
/// evaluated at s = `du_platen`. Zero without a usable history.
fn predict(
    increments: &std::collections::VecDeque<(Vec<f64>, f64)>,
    n: usize,
    du_platen: f64,
    du: &mut [f64],
) {
    let m = increments
        .iter()
        .take_while(|(d, a)| d.len() == n && *a != 0.0)
        .count();
    if m == 0 || du_platen == 0.0 {
        du.fill(0.0);
        return;
    }
    // Abscissae s_0 .. s_m.
    let mut s = [0.0f64; 8];
    let m = m.min(s.len() - 1);
    for k in 1..=m {
        s[k] = s[k - 1] - increments[k - 1].1;
    }
    let mut cum_weight = [0.0f64; 8];
    if PREDICTOR_DEGREE < m {
        least_squares_weights(&s[..=m], du_platen, PREDICTOR_DEGREE, &mut cum_weight);
    } else {
        // Lagrange weights L_j(du_platen), j = 0..m; point j > 0 is the negative cumulative
        // increment -(d_1 + ... + d_j); point 0 is zero.
        for j in 1..=m {
            let mut l = 1.0;
            for i in 0..=m {
                if i != j {
                    l *= (du_platen - s[i]) / (s[j] - s[i]);
                }
            }
            cum_weight[j] = l;
        }
    }
    // sum_j L_j (-(d_1 + .. + d_j)) = -sum_k d_k sum_{j >= k} L_j.
    for k in (1..m).rev() {
        cum_weight[k] += cum_weight[k + 1];
    }
    let mut w = [0.0f64; 8];
    for k in 1..=m {
        w[k - 1] = -cum_weight[k];
    }
    match m {
        1 => weighted_sum::<1>(&w, increments, du),
        2 => weighted_sum::<2>(&w, increments, du),
        3 => weighted_sum::<3>(&w, increments, du),
        4 => weighted_sum::<4>(&w, increments, du),
        5 => weighted_sum::<5>(&w, increments, du),
        6 => weighted_sum::<6>(&w, increments, du),
        // m <= PREDICTOR_POINTS (the increments kept), at most 7 (checked at compile time).
        _ => weighted_sum::<7>(&w, increments, du),
    }
}

const _: () = assert!(
    PREDICTOR_POINTS <= 7,
    "predict's weighted sums go up to 7 vectors"
);

/// du_i = ((0 + w_0 d_0,i) + w_1 d_1,i) + ... + w_(M-1) d_(M-1),i over the first `M`
/// vectors d of `increments` (each at least as long as `du`): one pass over `du`, with the
/// terms of each entry added in the order of a pass per vector (the same bits).
fn weighted_sum<const M: usize>(
    w: &[f64; 8],
    increments: &std::collections::VecDeque<(Vec<f64>, f64)>,
    du: &mut [f64],
) {
    let n = du.len();
    let d: [&[f64]; M] = std::array::from_fn(|k| &increments[k].0[..n]);
    for (i, o) in du.iter_mut().enumerate() {
        let mut v = 0.0;
        for k in 0..M {
            v += w[k] * d[k][i];
        }
        *o = v;
    }
}

/// The mutable state restored after a failed attempt or between bisection solves.
struct Snapshot {
    committed: Committed,
    bottom_history: Vec<Vector3<f64>>,
    top_history: Vec<Vector3<f64>>,
    forces: Vec<Vector3<f64>>,
    torques: Vec<Vector3<f64>>,
    reactions: (f64, f64),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Params;
    use crate::structure::Structure;

    /// The predictor extrapolates the equilibrium estimates (committed state + the
    /// correction of its energy check), not the committed states: on a quadratic
    /// equilibrium path E(u) = a u + b u^2 (one free particle, 6 unknowns), which the
    /// quadratic predictor reproduces exactly, committed states off the path by their
    /// corrections s_k (X_k = E(u_k) - s_k) give the prediction E(u_3) - X_2 from X_2.
    /// Extrapolating the committed states instead (no correction kept) is off by
    /// 3 s_2 - 3 s_1 + s_0-like terms; adding the correction with the wrong sign, or not
    /// subtracting the previous one from a recorded increment, fails too.
    #[test]
    fn the_predictor_extrapolates_the_corrected_states() {
        let layout = Layout {
            free: vec![0],
            index: vec![0],
            radius_m: vec![2e-3],
            bond_root: vec![0],
            bond_size: vec![1],
            constraint: vec![Constraint::Free],
            intact: Vec::new(),
        };
        let a = [1.0, -2.0, 0.5, 3.0, 0.25, -1.0];
        let b = [4.0, 1.0, -8.0, 2.0, -0.5, 16.0];
        let path = |u: f64| -> Vec<f64> { (0..6).map(|k| a[k] * u + b[k] * u * u).collect() };
        // Corrections at X_1 and X_2 (none at X_0 = E(0), the start).
        let s1 = [1e-9, -2e-9, 3e-9, 0.0, 5e-10, -1e-9];
        let s2 = [-3e-9, 1e-9, 2e-9, -4e-10, 0.0, 2e-9];
        let h = 2e-6; // platen increment per call (m)
        let x = |u: f64, s: &[f64; 6]| -> Vec<f64> {
            path(u).iter().zip(s).map(|(e, s)| e - s).collect()
        };
        let (x0, x1, x2) = (vec![0.0; 6], x(h, &s1), x(2.0 * h, &s2));
        let mut cache = Cache::default();
        cache.last_free.clone_from(&layout.free);
        let d1: Vec<f64> = x1.iter().zip(&x0).map(|(p, q)| p - q).collect();
        let d2: Vec<f64> = x2.iter().zip(&x1).map(|(p, q)| p - q).collect();
        converged_at(&mut cache, &layout, &d1, h, Some(&s1));
        converged_at(&mut cache, &layout, &d2, h, Some(&s2));
        let mut du = vec![0.0; 6];
        predicted_increment(&cache, 6, h, &mut du);
        let expect: Vec<f64> = path(3.0 * h).iter().zip(&x2).map(|(e, p)| e - p).collect();
        for k in 0..6 {
            assert!(
                (du[k] - expect[k]).abs() <= 1e-12 * expect[k].abs().max(1e-6),
                "unknown {k}: {} against {}",
                du[k],
                expect[k]
            );
        }
        // An increment converged without a correction forgets it.
        converged_at(&mut cache, &layout, &d2, h, None);
        assert!(cache.correction.is_empty());
    }

    /// The predictor's one-pass weighted sum against a hand calculation: with weights
    /// (2, -1, 0.5) and vectors (1, 2), (4, 8), (2, -2): 2 - 4 + 1 = -1 and 4 - 8 - 1 = -5;
    /// only the first M vectors count (a sum over all kept ones would give other values),
    /// and entries beyond `du` are ignored.
    #[test]
    fn weighted_sum_matches_a_hand_calculation() {
        let increments: std::collections::VecDeque<(Vec<f64>, f64)> = [
            (vec![1.0, 2.0, 100.0], 1.0),
            (vec![4.0, 8.0, 100.0], 1.0),
            (vec![2.0, -2.0, 100.0], 1.0),
            (vec![1e3, 1e3, 1e3], 1.0),
        ]
        .into_iter()
        .collect();
        let mut w = [0.0; 8];
        w[..4].copy_from_slice(&[2.0, -1.0, 0.5, 7.0]);
        let mut du = [9.0; 2];
        weighted_sum::<3>(&w, &increments, &mut du);
        assert_eq!(du, [-1.0, -5.0]);
        weighted_sum::<1>(&w, &increments, &mut du);
        assert_eq!(du, [2.0, 4.0]);
    }

    /// The least-squares weights of the predictor against closed forms: the straight line
    /// through 4 equally spaced points s = 0, -1, -2, -3 at t = 1 has the weights
    /// w_j = 1/4 + (s_j - sbar)(t - sbar) / sum_i (s_i - sbar)^2 with sbar = -1.5 and the
    /// sum 5: (1, 0.5, 0, -0.5); degree 0 is the mean (1/3 each); and a cubic over 6
    /// unequally spaced points reproduces any cubic exactly (sum_j w_j p(s_j) = p(t)), which
    /// the interpolating weights of a lower degree, or weights from mis-indexed powers, do
    /// not.
    #[test]
    fn least_squares_weights_match_closed_forms() {
        let mut w = [0.0; 8];
        least_squares_weights(&[0.0, -1.0, -2.0, -3.0], 1.0, 1, &mut w);
        for (k, want) in [1.0, 0.5, 0.0, -0.5].into_iter().enumerate() {
            assert!((w[k] - want).abs() < 1e-14, "line: w_{k} = {}", w[k]);
        }
        let mut w = [0.0; 8];
        least_squares_weights(&[0.0, -2e-6, -4e-6], 2e-6, 0, &mut w);
        for k in 0..3 {
            assert!((w[k] - 1.0 / 3.0).abs() < 1e-14, "mean: w_{k} = {}", w[k]);
        }
        let s = [0.0, -2e-6, -3e-6, -5e-6, -6e-6, -9e-6];
        let t = 2e-6;
        let mut w = [0.0; 8];
        least_squares_weights(&s, t, 3, &mut w);
        let p =
            |x: f64| 0.3 - 2.0 * (x / 1e-6) + 0.7 * (x / 1e-6).powi(2) - 0.05 * (x / 1e-6).powi(3);
        let fit: f64 = s.iter().zip(&w).map(|(&x, &wj)| wj * p(x)).sum();
        assert!(
            (fit - p(t)).abs() < 1e-10 * p(t).abs(),
            "cubic: {fit} against {}",
            p(t)
        );
    }

    /// `World::observables` after a quasi-static call takes the bond loads of the converged
    /// evaluation (`Cache::observed`) and the fragments of the layout: every field prints
    /// (shortest round-trip form, so bit for bit) as that of a clone of the world, whose
    /// empty cache makes it run the bond kernel's `each_local_loads` and `World::fragments`.
    /// Loads kept from an earlier trial instead of the converged one, lanes mixed up, or
    /// loads still used after a particle has been moved by hand fail it.
    #[test]
    fn observables_from_the_converged_evaluation_are_those_of_a_fresh_pass() {
        let params = Params {
            seed: 1,
            ..Params::default()
        };
        let s = crate::structure::StructureKind::parse("cubic_tetrahedral", None)
            .unwrap()
            .build(&params)
            .unwrap();
        let mut w = World::new(&params, &s).unwrap();
        let same = |w: &World| {
            format!("{:?}", w.observables()) == format!("{:?}", w.clone().observables())
        };
        for k in 1..=6 {
            let o = w.equilibrate(20e-6 * k as f64, 1e-3).unwrap();
            assert!(matches!(o, QuasiStaticOutcome::Converged(_)));
            assert!(w.observed_bond_loads().is_some(), "call {k}");
            assert!(w.fragments_by_layout().is_some());
            assert!(same(&w), "call {k}");
        }
        assert!(w.observables().peak_bond_stress_pa > 0.0);
        // A free particle moved by hand: the kept loads are not those of this state.
        let i = w
            .particles()
            .constraint
            .iter()
            .position(|c| *c == Constraint::Free)
            .unwrap();
        w.particles_mut().position_m[i].x += 1e-9;
        assert!(w.observed_bond_loads().is_none());
        assert!(same(&w));
    }

    /// A pinned particle (free, held by nothing: the singular-case rule) keeps its
    /// committed state, and a particle held by the top platen sits at its commanded place
    /// (initial position - u e_z), also when Newton converges at the predictor, here with
    /// nothing loaded at all (the residual is zero at iteration 0). The predictor is given
    /// a history in which the pinned particle moved (as one does that had been anchored
    /// and lost its last contact), so it predicts a move: keeping the predicted state for
    /// that particle fails this test, as does a held particle left at its committed place.
    #[test]
    fn pinned_and_held_particles_end_at_their_places_when_the_predictor_converges() {
        let r = 2.0e-3; // SPEC particle radius (m)
        let params = Params::default();
        // Particle 0 (free) far beside particle 1, which defines the top platen's first
        // touch and is held by it; no bonds, no contact.
        let centres = vec![Vector3::zeros(), Vector3::new(20e-3, 0.0, 5e-3)];
        let s = Structure {
            name: "a loose particle and a held one".into(),
            centres_m: centres,
            radii_m: vec![r; 2],
            bonds: Some(Vec::new()),
            default_contact_radius_m: 2.15e-3,
        };
        let mut w = World::new(&params, &s).unwrap();
        w.take_warnings();
        w.particles_mut().constraint[1] = Constraint::TopPlaten;
        let start = w.particles().position_m.clone();
        for k in 1..=2 {
            let o = w.equilibrate(1e-6 * k as f64, 1e-3).unwrap();
            assert!(matches!(o, QuasiStaticOutcome::Converged(_)));
        }
        // The history the predictor extrapolates: particle 0 moved by 1 um along x and
        // turned by 1 mrad about z in each of the last increments.
        assert!(!w.quasi_static.increments.is_empty());
        for (d, _) in w.quasi_static.increments.iter_mut() {
            d.copy_from_slice(&[1e-6, 0.0, 0.0, 0.0, 0.0, 1e-3]);
        }
        let u = 3e-6;
        let report = match w.equilibrate(u, 1e-3).unwrap() {
            QuasiStaticOutcome::Converged(r) => r,
            o => panic!("{o:?}"),
        };
        // Converged at the predictor: no Newton iteration.
        assert_eq!(report.newton_iterations, 0);
        let p = w.particles();
        assert_eq!(p.position_m[0], start[0]);
        assert_eq!(p.orientation[0], UnitQuaternion::identity());
        assert_eq!(p.position_m[1], p.initial_position_m[1] - Vector3::z() * u);
    }
}
