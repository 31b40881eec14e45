//! The allowed range of every parameter at its edges: `Params::validate` refuses a value just
//! outside with a typed error naming the parameter, the value and the range, and accepts the
//! edge value itself where the range is closed. The ranges and their texts are typed here
//! (as the FMU's parameter descriptions state them where they do, e.g. `bond_radius_multiplier`
//! and `time_step_safety_factor` "in (0, 1]"), not read from the code.
//!
//! Wrong models these catch: a non-negative check that lets a negative friction, rolling
//! friction, strength scatter, contact radius, time step or damping through (e.g. `&&` turned
//! into `||`, or the check dropped); a closed upper bound turned open (r_b = r_p or a safety
//! factor of 1 refused) or an upper bound tested with `==` (every value above it accepted).

use agglomerate_fmu::model::{ParamError, Params};

/// The error of `p`, which must be refused.
fn refused(p: &Params) -> ParamError {
    p.validate()
        .expect_err("expected the parameter set to be refused")
}

/// `p` is refused for `name` with `value` and the typed range `allowed`.
fn assert_refused(p: &Params, name: &str, value: f64, allowed: &str) {
    let e = refused(p);
    assert_eq!(e.name, name, "{e}");
    assert!(
        e.value == value || (e.value.is_nan() && value.is_nan()),
        "{name}: reported {} instead of {value}",
        e.value
    );
    assert_eq!(e.allowed, allowed, "{e}");
    let msg = e.to_string();
    assert!(msg.contains(name) && msg.contains(allowed), "{msg}");
}

/// The defaults with one parameter changed by `set`.
fn with(set: impl FnOnce(&mut Params)) -> Params {
    let mut p = Params::default();
    set(&mut p);
    p
}

type Setter = fn(&mut Params, f64);

/// The parameters documented as finite and >= 0 (0 = off, or 0 = automatic).
const NON_NEGATIVE: [(&str, Setter); 7] = [
    ("particle_friction", |p, v| p.particle_friction = v),
    ("bond_strength_cov", |p, v| p.bond_strength_cov = v),
    ("bond_contact_radius", |p, v| p.bond_contact_radius_m = v),
    ("platen_friction", |p, v| p.platen_friction = v),
    ("rolling_friction", |p, v| p.rolling_friction = v),
    ("time_step", |p, v| p.time_step_s = v),
    ("global_damping", |p, v| p.global_damping_per_s = v),
];

#[test]
fn negative_values_of_non_negative_parameters_are_refused() {
    for (name, set) in NON_NEGATIVE {
        // The smallest negative values and an ordinary one: each is outside [0, inf).
        for v in [-1e-300, -0.1, -1.0, f64::NEG_INFINITY] {
            assert_refused(&with(|p| set(p, v)), name, v, "finite and >= 0");
        }
        assert_refused(
            &with(|p| set(p, f64::INFINITY)),
            name,
            f64::INFINITY,
            "finite and >= 0",
        );
        assert_refused(
            &with(|p| set(p, f64::NAN)),
            name,
            f64::NAN,
            "finite and >= 0",
        );
        // 0 is inside: off (friction, scatter, damping) or automatic (contact radius, step).
        with(|p| set(p, 0.0))
            .validate()
            .unwrap_or_else(|e| panic!("{name} = 0 must be accepted: {e}"));
    }
}

#[test]
fn closed_upper_bounds_accept_the_bound_and_refuse_above() {
    // bond_radius_multiplier r_b / r_p in (0, 1]: a bond as wide as the particle is allowed.
    with(|p| p.bond_radius_multiplier = 1.0).validate().unwrap();
    for v in [1.0 + f64::EPSILON, 1.5, 10.0] {
        assert_refused(
            &with(|p| p.bond_radius_multiplier = v),
            "bond_radius_multiplier",
            v,
            "in (0, 1]",
        );
    }
    // time_step_safety_factor in (0, 1]: the critical step itself is allowed.
    with(|p| p.time_step_safety_factor = 1.0)
        .validate()
        .unwrap();
    for v in [1.0 + f64::EPSILON, 1.5, 10.0] {
        assert_refused(
            &with(|p| p.time_step_safety_factor = v),
            "time_step_safety_factor",
            v,
            "in (0, 1]",
        );
    }
    // Both restitution coefficients in (0, 1]: a perfectly elastic contact is allowed.
    with(|p| p.particle_restitution = 1.0).validate().unwrap();
    with(|p| p.platen_restitution = 1.0).validate().unwrap();
}

#[test]
fn open_bounds_refuse_the_bound() {
    // Poisson's ratios in (-1, 0.5), restitution in (0, 1].
    for v in [-1.0, 0.5] {
        assert_refused(
            &with(|p| p.particle_poisson_ratio = v),
            "particle_poisson_ratio",
            v,
            "in (-1, 0.5)",
        );
        assert_refused(
            &with(|p| p.bond_poisson_ratio = v),
            "bond_poisson_ratio",
            v,
            "in (-1, 0.5)",
        );
        assert_refused(
            &with(|p| p.platen_poisson_ratio = v),
            "platen_poisson_ratio",
            v,
            "in (-1, 0.5)",
        );
    }
    for v in [-0.999, 0.0, 0.499] {
        with(|p| p.particle_poisson_ratio = v).validate().unwrap();
    }
    assert_refused(
        &with(|p| p.platen_restitution = 0.0),
        "platen_restitution",
        0.0,
        "in (0, 1]",
    );
    assert_refused(
        &with(|p| p.bond_radius_multiplier = 0.0),
        "bond_radius_multiplier",
        0.0,
        "finite and > 0",
    );
    assert_refused(
        &with(|p| p.time_step_safety_factor = 0.0),
        "time_step_safety_factor",
        0.0,
        "finite and > 0",
    );
}

#[test]
fn particle_radius_range_is_closed() {
    // r_p in [1e-9, 10] m, both ends included.
    for v in [1e-9, 10.0] {
        with(|p| p.particle_radius_m = v).validate().unwrap();
    }
    for v in [0.99e-9, 10.000001] {
        assert_refused(
            &with(|p| p.particle_radius_m = v),
            "particle_radius",
            v,
            "in [1e-9, 10] m",
        );
    }
}

#[test]
fn gravity_may_be_negative_but_not_infinite() {
    // Gravity acts along -z; a negative value (pointing up) is a finite, allowed choice.
    with(|p| p.gravity_m_s2 = -9.81).validate().unwrap();
    for v in [f64::INFINITY, f64::NEG_INFINITY] {
        assert_refused(&with(|p| p.gravity_m_s2 = v), "gravity", v, "finite");
    }
}
