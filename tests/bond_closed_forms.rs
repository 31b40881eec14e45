//! TBBM bond stresses and the failure test against hand values (SPEC.md section 2). Written
//! to kill the survivors of the cargo-mutants survey of `src/model/bond.rs`
//! (docs/testing.md): every expected value is typed here from a hand calculation, never
//! taken from the code under test.
//!
//! Section used throughout: r_b = 1 mm, A = pi r_b^2 = 3.1415927e-6 m^2,
//! I = pi r_b^4 / 4 = 7.8539816e-13 m^4.

use agglomerate_fmu::model::bond::{fails, BondStresses, LocalLoads};

const R_B: f64 = 1e-3;

fn rel(got: f64, expect: f64) -> f64 {
    (got - expect).abs() / expect.abs()
}

/// Tension 1 N with a bending moment (3, 4) mN m at one end only, |M_b| = 5 mN m:
/// F_x/A = 1 / 3.1415927e-6 = 318309.89 Pa, r_b |M_b| / I = 1e-3 * 5e-3 / 7.8539816e-13
/// = 6366197.72 Pa, so sigma_Tmax = 318309.89 + 6366197.72 = 6684507.61 Pa and
/// sigma_Cmax = -(318309.89 - 6366197.72) = 6047887.84 Pa, whichever end carries the
/// moment (the maximum over both ends); no shear. Tolerance 1e-8 relative (the digits typed).
/// Catches a stress taken at one end only, a bending norm missing a component, a lost
/// r_b / I factor or a sign error in F_x/A.
#[test]
fn normal_stresses_from_either_end() {
    let tensile = 6_684_507.609_86;
    let compressive = 6_047_887.837_49;
    let at_j = LocalLoads {
        axial_n: 1.0,
        shear_n: [0.0, 0.0],
        torsion_n_m: 0.0,
        bending_i_n_m: [0.0, 0.0],
        bending_j_n_m: [3e-3, -4e-3],
    };
    let at_i = LocalLoads {
        bending_i_n_m: [-4e-3, 3e-3],
        bending_j_n_m: [0.0, 0.0],
        ..at_j
    };
    for (end, loads) in [("j", at_j), ("i", at_i)] {
        let s = loads.stresses(R_B);
        println!("moment at end {end}: {s:?}");
        assert!(rel(s.tensile_pa, tensile) < 1e-8, "end {end}: {s:?}");
        assert!(
            rel(s.compressive_pa, compressive) < 1e-8,
            "end {end}: {s:?}"
        );
        assert_eq!(s.shear_pa, 0.0, "end {end}");
    }
    // Pure compression -2 N, a moment 1 mN m at end j and a larger 2 mN m at end i:
    // sigma_Cmax = 2/A + r_b 2e-3/I = 636619.77 + 2546479.09 = 3183098.86 Pa,
    // sigma_Tmax = -2/A + r_b 2e-3/I = 1909859.32 Pa (the larger moment at i governs both).
    let loads = LocalLoads {
        axial_n: -2.0,
        shear_n: [0.0, 0.0],
        torsion_n_m: 0.0,
        bending_i_n_m: [0.0, 2e-3],
        bending_j_n_m: [1e-3, 0.0],
    };
    let s = loads.stresses(R_B);
    assert!(rel(s.compressive_pa, 3_183_098.861_84) < 1e-8, "{s:?}");
    assert!(rel(s.tensile_pa, 1_909_859.317_10) < 1e-8, "{s:?}");
}

/// tau_max = |M_x| r_b / (2 I) + 4 |F_s| / (3 A): a torsion of 1 mN m gives
/// 1e-3 * 1e-3 / (2 * 7.8539816e-13) = 636619.77 Pa, a shear force (3, 4) N (|F_s| = 5 N)
/// gives 4 * 5 / (3 * 3.1415927e-6) = 2122065.91 Pa; together 2758685.68 Pa, for either
/// sign of the torsion. Tolerance 1e-8 relative. Catches a lost shear component, a signed
/// torsion, a wrong 4/3 or 1/2 factor.
#[test]
fn shear_stress_from_torsion_and_shear_force() {
    for torsion in [1e-3, -1e-3] {
        let loads = LocalLoads {
            axial_n: 0.0,
            shear_n: [3.0, -4.0],
            torsion_n_m: torsion,
            bending_i_n_m: [0.0, 0.0],
            bending_j_n_m: [0.0, 0.0],
        };
        let s = loads.stresses(R_B);
        assert!(rel(s.shear_pa, 2_758_685.680_26) < 1e-8, "{s:?}");
        assert_eq!(s.tensile_pa, 0.0);
        assert_eq!(s.compressive_pa, 0.0);
    }
    let torsion_only = LocalLoads {
        torsion_n_m: 1e-3,
        ..LocalLoads::default()
    };
    assert!(rel(torsion_only.stresses(R_B).shear_pa, 636_619.772_37) < 1e-8);
    let shear_only = LocalLoads {
        shear_n: [0.0, 5.0],
        ..LocalLoads::default()
    };
    assert!(rel(shear_only.stresses(R_B).shear_pa, 2_122_065.907_89) < 1e-8);
}

/// First exceedance (SPEC.md section 2): a bond fails when any one of the three stresses
/// exceeds its strength, and not while all three are at or below it. Each criterion is
/// checked on its own, just above (1.01 x) and just below (0.99 x) its strength, with the
/// other two far below theirs.
#[test]
fn each_strength_fails_on_its_own() {
    let s = BondStresses {
        compressive_pa: 2e6,
        tensile_pa: 3e6,
        shear_pa: 5e6,
    };
    let big = 1e12;
    assert!(!fails(&s, big, big, big));
    assert!(fails(&s, 0.99 * 2e6, big, big), "compressive");
    assert!(!fails(&s, 1.01 * 2e6, big, big), "compressive");
    assert!(fails(&s, big, 0.99 * 3e6, big), "tensile");
    assert!(!fails(&s, big, 1.01 * 3e6, big), "tensile");
    assert!(fails(&s, big, big, 0.99 * 5e6), "shear");
    assert!(!fails(&s, big, big, 1.01 * 5e6), "shear");
    // All three just below: intact.
    assert!(!fails(&s, 1.01 * 2e6, 1.01 * 3e6, 1.01 * 5e6));
}
