"""The engine's warnings reach the host's log at warning level (status fmi2Warning), and do
not stop the run: a structure without bonds, a structure with a loose particle and two
clusters, and an impossible compression (Hertz out of its range, warned once per run)."""

from robustness_helpers import LoggedSlave, WARNING


def warnings_of(slave):
    return [text for status, _, text in slave.messages if status == WARNING]


def test_structure_without_bonds_is_accepted_with_a_warning(fmu_path, tmp_path):
    far = tmp_path / "no_bonds.csv"
    far.write_text("0,0,-5e-3\n0,0,5e-3\n")
    s = LoggedSlave(fmu_path)
    try:
        s.initialize(structure=str(far))
        found = [w for w in warnings_of(s) if "no bonds" in w]
        assert len(found) == 1, s.messages
        assert str(far) in found[0]
        s.ramp(2)
        s.assert_finite()
        assert s.get("intact_bonds") == 0
    finally:
        s.close()


def test_loose_particle_and_clusters_are_named(fmu_path, tmp_path):
    """Particles 0-1 and 2-3 bonded pairs (4.25 mm, within the 4.3 mm bonding distance of a
    file), particle 4 far away: 1 of 5 particles without a bond (index 4), 3 clusters."""
    path = tmp_path / "loose.csv"
    path.write_text(
        "x,y,z\n0,0,0\n0,0,4.25e-3\n20e-3,0,0\n20e-3,0,4.25e-3\n-20e-3,0,0\n"
    )
    s = LoggedSlave(fmu_path)
    try:
        s.initialize(structure=str(path))
        w = warnings_of(s)
        assert any("1 of 5 particles have no bond" in x and "index: 4" in x for x in w), w
        assert any("3 separate clusters" in x for x in w), w
        assert s.get("fragments") == 3
    finally:
        s.close()


def test_impossible_compression_warns_once(fmu_path, tmp_path):
    """Two unbonded spheres stacked between the platens (bond_contact_radius 1 mm: nothing
    bonds), compressed by 1 mm at 0.1 m/s: the particle-particle overlap passes 0.1 r
    (about 0.42 mm at the end, tests/structure_warnings.rs), one warning for the run."""
    path = tmp_path / "stack.csv"
    path.write_text("0,0,-2e-3\n0,0,2e-3\n")
    s = LoggedSlave(fmu_path)
    try:
        s.initialize(structure=str(path), bond_contact_radius=1e-3)
        s.messages.clear()
        s.ramp(10, h=1e-3, speed=0.1)
        w = [x for x in warnings_of(s) if "Hertz" in x]
        assert len(w) == 1, s.messages
        assert "particles 0 and 1" in w[0] and "out of its range" in w[0], w
        s.assert_finite()
    finally:
        s.close()
