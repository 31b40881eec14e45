<?xml version="1.0" encoding="UTF-8"?>
<!-- Generated from the variable table in src/fmi/variables.rs by the write_model_description binary: do not edit. -->
<fmiModelDescription
  fmiVersion="2.0"
  modelName="AgglomerateCompression"
  guid="{37572807-b973-1efa-fb72-cb26aada1074}"
  description="DEM of a bonded agglomerate (rigid spheres, Timoshenko beam bonds, Hertz-Mindlin contacts) crushed between two flat platens"
  version="0.1.0"
  generationTool="agglomerate_fmu 0.1.0"
  author="agglomerate_fmu maintainers"
  license="MIT OR Apache-2.0"
  generationDateAndTime="2026-12-15T00:00:00Z"
  variableNamingConvention="flat">
  <CoSimulation
    modelIdentifier="AgglomerateCompression"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="true"
    maxOutputDerivativeOrder="0"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="Pa"><BaseUnit kg="1" m="-1" s="-2"/></Unit>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="kg/m3"><BaseUnit kg="1" m="-3"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="1/s"><BaseUnit s="-1"/></Unit>
    <Unit name="1"><BaseUnit/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Errors: the reason of every fmi2Error / fmi2Fatal return"/>
    <Category name="logStatusWarning" description="Warnings: the reason of every fmi2Warning return"/>
    <Category name="logEvents" description="Events: world built (particles, bonds, time step), reset, FMU state restored"/>
    <Category name="logAll" description="All categories"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="0.5" stepSize="0.001"/>
  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="platen_displacement" valueReference="1" causality="input" variability="continuous" description="Top platen travel from first contact with the highest particle, positive down (&gt;= 0). Within a step the platen moves linearly from where it is to this value, reaching it at the end of the step; with input derivatives set it follows u + du/dt tau + d2u/dt2 tau^2/2 instead">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="reaction_force" valueReference="101" causality="output" variability="continuous" initial="calculated" description="Force of the particles on the top platen, positive in compression">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="peak_bond_stress" valueReference="102" causality="output" variability="continuous" initial="calculated" description="Largest of max_compressive_bond_stress, max_tensile_bond_stress and max_shear_bond_stress over intact bonds (0 without intact bonds)">
      <Real unit="Pa"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="applied_displacement" valueReference="103" causality="output" variability="continuous" initial="calculated" description="Where the top platen actually is (displacement from first contact, positive down)">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="bottom_reaction_force" valueReference="104" causality="output" variability="continuous" initial="calculated" description="Force of the particles on the bottom platen, positive in compression">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="max_compressive_bond_stress" valueReference="105" causality="output" variability="continuous" initial="calculated" description="Largest compressive bond stress sigma_C (axial plus bending) over intact bonds">
      <Real unit="Pa"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="max_tensile_bond_stress" valueReference="106" causality="output" variability="continuous" initial="calculated" description="Largest tensile bond stress sigma_T (axial plus bending) over intact bonds">
      <Real unit="Pa"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="max_shear_bond_stress" valueReference="107" causality="output" variability="continuous" initial="calculated" description="Largest bond shear stress tau (shear force plus torsion) over intact bonds">
      <Real unit="Pa"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="max_bond_strain" valueReference="108" causality="output" variability="continuous" initial="calculated" description="Largest bond strain |L - L_now| / L (initial length L, current length L_now) over intact bonds">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="intact_bonds" valueReference="109" causality="output" variability="discrete" initial="calculated" description="Number of intact bonds">
      <Integer/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="broken_bonds" valueReference="110" causality="output" variability="discrete" initial="calculated" description="Number of broken bonds">
      <Integer/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="kinetic_energy" valueReference="111" causality="output" variability="continuous" initial="calculated" description="Translational plus rotational kinetic energy of all particles">
      <Real unit="J"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="total_compressive_bond_stress" valueReference="112" causality="output" variability="continuous" initial="calculated" description="Sum over intact bonds of each bond&apos;s compressive stress sigma_Cmax (0 without intact bonds)">
      <Real unit="Pa"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="total_tensile_bond_stress" valueReference="113" causality="output" variability="continuous" initial="calculated" description="Sum over intact bonds of each bond&apos;s tensile stress sigma_Tmax (0 without intact bonds)">
      <Real unit="Pa"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="total_shear_bond_stress" valueReference="114" causality="output" variability="continuous" initial="calculated" description="Sum over intact bonds of each bond&apos;s shear stress tau_max (0 without intact bonds)">
      <Real unit="Pa"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="mean_bond_strain" valueReference="115" causality="output" variability="continuous" initial="calculated" description="Mean bond strain |L - L_now| / L over intact bonds (0 without intact bonds)">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="fragments" valueReference="116" causality="output" variability="discrete" initial="calculated" description="Number of fragments: connected clusters of particles through intact bonds (a lone particle is a fragment)">
      <Integer/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="largest_fragment_mass_fraction" valueReference="117" causality="output" variability="continuous" initial="calculated" description="Mass of the largest fragment over the total particle mass">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="max_bond_gap_strain" valueReference="118" causality="output" variability="continuous" initial="calculated" description="Largest bond gap strain |L - L_now| / l over intact bonds, l = L - r_i - r_j the printed gap between the particle surfaces">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="mean_bond_gap_strain" valueReference="119" causality="output" variability="continuous" initial="calculated" description="Mean bond gap strain |L - L_now| / l over intact bonds (0 without intact bonds)">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="max_quadratic_mean_bond_stress" valueReference="120" causality="output" variability="continuous" initial="calculated" description="Largest quadratic-mean bond stress sqrt((sigma_Cmax^2 + sigma_Tmax^2 + tau_max^2) / 3) over intact bonds">
      <Real unit="Pa"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="structure" valueReference="201" causality="parameter" variability="fixed" initial="exact" description="Agglomerate: cubic_tetrahedral (91 particles), spherical_random (120 particles), doublet (2 particles), diamond_block_N (the cube&apos;s diamond lattice with N = 1 ... 50 cells per edge, ((2N+1)^3+1)/2 + 4N^3 - 4 particles and 16N^3 bonds: diamond_block_2 is cubic_tetrahedral, diamond_block_16 has 34,349 particles), or a path to a CSV structure file (a relative path is looked up in the working directory first, then in the FMU resources folder)">
      <String start="cubic_tetrahedral"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="seed" valueReference="202" causality="parameter" variability="fixed" initial="exact" description="Seed of the random generators (spherical_random packing, bond strength scatter), &gt;= 0">
      <Integer start="1"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="time_step" valueReference="203" causality="parameter" variability="fixed" initial="exact" description="DEM time step; 0 = automatic (time_step_safety_factor x critical step); a value above the critical step is refused">
      <Real unit="s" start="0"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="particle_radius" valueReference="210" causality="parameter" variability="fixed" initial="exact" description="Primary particle radius r_p (built-in structures; a structure file may give its own radii)">
      <Real unit="m" start="0.002"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="particle_density" valueReference="211" causality="parameter" variability="fixed" initial="exact" description="Particle density">
      <Real unit="kg/m3" start="1200"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="particle_youngs_modulus" valueReference="212" causality="parameter" variability="fixed" initial="exact" description="Particle Young&apos;s modulus E_p">
      <Real unit="Pa" start="1.1e9"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="particle_poisson_ratio" valueReference="213" causality="parameter" variability="fixed" initial="exact" description="Particle Poisson&apos;s ratio, in (-1, 0.5)">
      <Real unit="1" start="0.3"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="particle_friction" valueReference="214" causality="parameter" variability="fixed" initial="exact" description="Static friction coefficient, particle-particle">
      <Real unit="1" start="0.3"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="particle_restitution" valueReference="215" causality="parameter" variability="fixed" initial="exact" description="Coefficient of restitution, particle-particle, in (0, 1]">
      <Real unit="1" start="0.9"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="bond_youngs_modulus" valueReference="216" causality="parameter" variability="fixed" initial="exact" description="Bond Young&apos;s modulus E_b (calibrated from doublet tests)">
      <Real unit="Pa" start="1.36e8"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="bond_poisson_ratio" valueReference="217" causality="parameter" variability="fixed" initial="exact" description="Bond Poisson&apos;s ratio; G_b = E_b / (2 (1 + nu_b))">
      <Real unit="1" start="0.4"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="bond_radius_multiplier" valueReference="218" causality="parameter" variability="fixed" initial="exact" description="Bond radius r_b / r_p, in (0, 1]">
      <Real unit="1" start="0.65"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="bond_compressive_strength" valueReference="219" causality="parameter" variability="fixed" initial="exact" description="Bond compressive strength (mean)">
      <Real unit="Pa" start="5e7"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="bond_tensile_strength" valueReference="220" causality="parameter" variability="fixed" initial="exact" description="Bond tensile strength (mean)">
      <Real unit="Pa" start="1e7"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="bond_shear_strength" valueReference="221" causality="parameter" variability="fixed" initial="exact" description="Bond shear strength (mean)">
      <Real unit="Pa" start="1e7"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="bond_strength_cov" valueReference="222" causality="parameter" variability="fixed" initial="exact" description="Coefficient of variation of the bond strengths (normal, truncated at 0); 0 = every bond has the mean">
      <Real unit="1" start="0"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="bond_shear_coefficient" valueReference="223" causality="parameter" variability="fixed" initial="exact" description="Timoshenko shear coefficient kappa of the bond section (0.9 for a circle)">
      <Real unit="1" start="0.9"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="bond_contact_radius" valueReference="224" causality="parameter" variability="fixed" initial="exact" description="Bonding contact radius: pairs with centre distance &lt;= 2 x this are bonded; 0 = the structure&apos;s default (2.15e-3 m cubic, 2.28e-3 m spherical)">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="platen_shear_modulus" valueReference="225" causality="parameter" variability="fixed" initial="exact" description="Platen shear modulus">
      <Real unit="Pa" start="7e10"/>
    </ScalarVariable>
    <!-- index 41 -->
    <ScalarVariable name="platen_poisson_ratio" valueReference="226" causality="parameter" variability="fixed" initial="exact" description="Platen Poisson&apos;s ratio, in (-1, 0.5)">
      <Real unit="1" start="0.3"/>
    </ScalarVariable>
    <!-- index 42 -->
    <ScalarVariable name="platen_friction" valueReference="227" causality="parameter" variability="fixed" initial="exact" description="Static friction coefficient, platen-particle">
      <Real unit="1" start="0.3"/>
    </ScalarVariable>
    <!-- index 43 -->
    <ScalarVariable name="platen_restitution" valueReference="228" causality="parameter" variability="fixed" initial="exact" description="Coefficient of restitution, platen-particle, in (0, 1]">
      <Real unit="1" start="0.9"/>
    </ScalarVariable>
    <!-- index 44 -->
    <ScalarVariable name="rolling_friction" valueReference="229" causality="parameter" variability="fixed" initial="exact" description="Rolling friction coefficient (constant directional torque model); 0 = none">
      <Real unit="1" start="0"/>
    </ScalarVariable>
    <!-- index 45 -->
    <ScalarVariable name="gravity" valueReference="230" causality="parameter" variability="fixed" initial="exact" description="Gravitational acceleration along -z; 0 = no gravity">
      <Real unit="m/s2" start="0"/>
    </ScalarVariable>
    <!-- index 46 -->
    <ScalarVariable name="time_step_safety_factor" valueReference="231" causality="parameter" variability="fixed" initial="exact" description="Safety factor applied to the critical time step for the automatic time step, in (0, 1]">
      <Real unit="1" start="0.2"/>
    </ScalarVariable>
    <!-- index 47 -->
    <ScalarVariable name="doublet_gap" valueReference="232" causality="parameter" variability="fixed" initial="exact" description="Surface gap between the two particles of the doublet structure">
      <Real unit="m" start="2.5e-4"/>
    </ScalarVariable>
    <!-- index 48 -->
    <ScalarVariable name="global_damping" valueReference="233" causality="parameter" variability="fixed" initial="exact" description="Mass-proportional viscous damping rate on particle velocities; 0 = none (not part of the published model)">
      <Real unit="1/s" start="0"/>
    </ScalarVariable>
    <!-- index 49 -->
    <ScalarVariable name="max_platen_speed" valueReference="234" causality="parameter" variability="fixed" initial="exact" description="Largest accepted platen speed within a communication step; a faster command (a sudden jump of platen_displacement) is refused with fmi2Error (not fmi2Discard: no shorter step can meet a speed limit) and nothing moves">
      <Real unit="m/s" start="0.5"/>
    </ScalarVariable>
    <!-- index 50 -->
    <ScalarVariable name="solver" valueReference="235" causality="parameter" variability="fixed" initial="exact" description="explicit: explicit time integration through every communication step (dynamics, breakage, rate effects); quasi_static: the static equilibrium for the platen position at the end of every step (kinetic_energy 0, no speed limit), switching to explicit for the rest of the run at the onset of the first bond failure; any other value is refused">
      <String start="explicit"/>
    </ScalarVariable>
    <!-- index 51 -->
    <ScalarVariable name="vtk_output_dir" valueReference="301" causality="parameter" variability="fixed" initial="exact" description="Folder for the ParaView time series (agglomerate.pvd indexing agglomerate_NNNNNN.vtp and platens_NNNNNN.vtp; created if needed; a relative path is looked up in the working directory first, then in the FMU resources folder, else created in the working directory); empty = nothing is written">
      <String start=""/>
    </ScalarVariable>
    <!-- index 52 -->
    <ScalarVariable name="vtk_interval" valueReference="302" causality="parameter" variability="fixed" initial="exact" description="Simulated time between VTK frames (&gt;= 0): a frame is written at the end of initialization and at the end of every fmi2DoStep after which at least this much time has passed since the last frame; 0 = a frame every communication step">
      <Real unit="s" start="0"/>
    </ScalarVariable>
    <!-- index 53 -->
    <ScalarVariable name="bond_csv_displacements" valueReference="303" causality="parameter" variability="fixed" initial="exact" description="Comma-separated platen displacements in m (e.g. 2e-4,5e-4,1e-3): when applied_displacement first reaches one at the end of an fmi2DoStep, the per-bond table bonds_u&lt;value as written&gt;.csv is written into vtk_output_dir (or the current working directory if that is empty); empty = none">
      <String start=""/>
    </ScalarVariable>
    <!-- index 54 -->
    <ScalarVariable name="threads" valueReference="304" causality="parameter" variability="fixed" initial="exact" description="Worker threads of this instance&apos;s own thread pool for the bond force loop (0 = one per core); every call of the instance runs in this pool, which fmi2FreeInstance joins; results are bitwise identical for every value">
      <Integer start="0"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies="" dependenciesKind=""/>
      <Unknown index="3" dependencies="" dependenciesKind=""/>
      <Unknown index="4" dependencies="" dependenciesKind=""/>
      <Unknown index="5" dependencies="" dependenciesKind=""/>
      <Unknown index="6" dependencies="" dependenciesKind=""/>
      <Unknown index="7" dependencies="" dependenciesKind=""/>
      <Unknown index="8" dependencies="" dependenciesKind=""/>
      <Unknown index="9" dependencies="" dependenciesKind=""/>
      <Unknown index="10" dependencies="" dependenciesKind=""/>
      <Unknown index="11" dependencies="" dependenciesKind=""/>
      <Unknown index="12" dependencies="" dependenciesKind=""/>
      <Unknown index="13" dependencies="" dependenciesKind=""/>
      <Unknown index="14" dependencies="" dependenciesKind=""/>
      <Unknown index="15" dependencies="" dependenciesKind=""/>
      <Unknown index="16" dependencies="" dependenciesKind=""/>
      <Unknown index="17" dependencies="" dependenciesKind=""/>
      <Unknown index="18" dependencies="" dependenciesKind=""/>
      <Unknown index="19" dependencies="" dependenciesKind=""/>
      <Unknown index="20" dependencies="" dependenciesKind=""/>
      <Unknown index="21" dependencies="" dependenciesKind=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="3" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="4" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="5" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="6" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="7" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="8" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="9" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="10" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="11" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="12" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="13" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="14" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="15" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="16" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="17" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="18" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="19" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="20" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
      <Unknown index="21" dependencies="22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
