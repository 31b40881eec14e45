"""The .fmu passes fmpy's validation and keeps the interface contract of FMI.md."""

from fmpy.validation import validate_fmu

from fmu_helpers import variable

# Interface contract (FMI.md): name -> (causality, type, unit); None = no unit.
CONTRACT = {
    "platen_displacement": ("input", "Real", "m"),
    "reaction_force": ("output", "Real", "N"),
    "peak_bond_stress": ("output", "Real", "Pa"),
    "applied_displacement": ("output", "Real", "m"),
    "bottom_reaction_force": ("output", "Real", "N"),
    "max_compressive_bond_stress": ("output", "Real", "Pa"),
    "max_tensile_bond_stress": ("output", "Real", "Pa"),
    "max_shear_bond_stress": ("output", "Real", "Pa"),
    "max_bond_strain": ("output", "Real", "1"),
    "intact_bonds": ("output", "Integer", None),
    "broken_bonds": ("output", "Integer", None),
    "kinetic_energy": ("output", "Real", "J"),
    "max_bond_gap_strain": ("output", "Real", "1"),
    "mean_bond_gap_strain": ("output", "Real", "1"),
    "max_quadratic_mean_bond_stress": ("output", "Real", "Pa"),
    "structure": ("parameter", "String", None),
    "seed": ("parameter", "Integer", None),
    "time_step": ("parameter", "Real", "s"),
    "bond_youngs_modulus": ("parameter", "Real", "Pa"),
}


def unit_of(v):
    if v.unit is not None:
        return v.unit
    return v.declaredType.unit if v.declaredType is not None else None


def test_validate_fmu_reports_no_problems(fmu_path):
    problems = validate_fmu(str(fmu_path))
    assert problems == [], "validate_fmu found problems:\n" + "\n".join(problems)


def test_model_identifier_and_interface(model_description):
    md = model_description
    assert md.fmiVersion == "2.0"
    assert md.coSimulation is not None
    assert md.coSimulation.modelIdentifier == "AgglomerateCompression"


def test_contract_variables_have_their_names_types_and_units(model_description):
    wrong = []
    for name, (causality, type_, unit) in CONTRACT.items():
        v = variable(model_description, name)
        got = (v.causality, v.type, unit_of(v) if type_ == "Real" else None)
        if got != (causality, type_, unit) and not (
            unit == "1" and got == (causality, type_, None)  # dimensionless: "1" or no unit
        ):
            wrong.append(f"{name}: expected {(causality, type_, unit)}, got {got}")
    assert not wrong, "\n".join(wrong)


def test_structure_parameter_defaults_to_the_cubic_agglomerate(model_description):
    assert variable(model_description, "structure").start == "cubic_tetrahedral"
    assert float(variable(model_description, "platen_displacement").start) == 0.0
