//! `modelDescription.xml` and the GUID, rendered from the variable table
//! ([`super::variables`]).

use std::fmt::Write as _;

use super::logging::LogCategory;
use super::variables::*;

/// Escapes text for an XML / HTML attribute or element.
pub(super) fn escape_xml(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// The units used by at least one variable, in [`UNITS`] order.
pub(super) fn used_units() -> Vec<&'static Unit> {
    UNITS
        .iter()
        .filter(|u| VARIABLES.iter().any(|v| v.unit == Some(u.name)))
        .collect()
}

/// `author` of the model description.
pub const AUTHOR: &str = "agglomerate_fmu maintainers";

/// `generationDateAndTime`: the date of this interface version, fixed (not the build time)
/// so that the committed XML and the GUID do not change with every build. Update it when the
/// interface changes and the XML is regenerated.
pub const GENERATION_DATE_AND_TIME: &str = "2026-12-15T00:00:00Z";

const GUID_PLACEHOLDER: &str = "{00000000-0000-0000-0000-000000000000}";

fn render_model_description(guid: &str) -> String {
    let mut x = String::new();
    let version = env!("CARGO_PKG_VERSION");
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        "<!-- Generated from the variable table in src/fmi/variables.rs by the write_model_description binary: do not edit. -->"
    );
    let _ = writeln!(x, "<fmiModelDescription");
    let _ = writeln!(x, r#"  fmiVersion="2.0""#);
    let _ = writeln!(x, r#"  modelName="{MODEL_IDENTIFIER}""#);
    let _ = writeln!(x, r#"  guid="{guid}""#);
    let _ = writeln!(
        x,
        r#"  description="{}""#,
        escape_xml(
            "DEM of a bonded agglomerate (rigid spheres, Timoshenko beam bonds, Hertz-Mindlin \
             contacts) crushed between two flat platens"
        )
    );
    let _ = writeln!(x, r#"  version="{version}""#);
    let _ = writeln!(x, r#"  generationTool="agglomerate_fmu {version}""#);
    let _ = writeln!(x, r#"  author="{}""#, escape_xml(AUTHOR));
    let _ = writeln!(
        x,
        r#"  license="{}""#,
        escape_xml(env!("CARGO_PKG_LICENSE"))
    );
    let _ = writeln!(x, r#"  generationDateAndTime="{GENERATION_DATE_AND_TIME}""#);
    // No numberOfEventIndicators: a Model Exchange attribute, and this FMU is Co-Simulation
    // only.
    let _ = writeln!(x, r#"  variableNamingConvention="flat">"#);
    let _ = writeln!(x, "  <CoSimulation");
    let _ = writeln!(x, r#"    modelIdentifier="{MODEL_IDENTIFIER}""#);
    let _ = writeln!(x, r#"    needsExecutionTool="false""#);
    let _ = writeln!(x, r#"    canHandleVariableCommunicationStepSize="true""#);
    let _ = writeln!(x, r#"    canInterpolateInputs="true""#);
    let _ = writeln!(x, r#"    maxOutputDerivativeOrder="0""#);
    let _ = writeln!(x, r#"    canBeInstantiatedOnlyOncePerProcess="false""#);
    let _ = writeln!(x, r#"    canNotUseMemoryManagementFunctions="true""#);
    let _ = writeln!(x, r#"    canGetAndSetFMUstate="true""#);
    let _ = writeln!(x, r#"    canSerializeFMUstate="true""#);
    let _ = writeln!(x, r#"    providesDirectionalDerivative="false"/>"#);
    let _ = writeln!(x, "  <UnitDefinitions>");
    for u in used_units() {
        let mut base = String::new();
        for (sym, e) in [("kg", u.kg), ("m", u.m), ("s", u.s)] {
            if e != 0 {
                let _ = write!(base, r#" {sym}="{e}""#);
            }
        }
        let _ = writeln!(
            x,
            r#"    <Unit name="{}"><BaseUnit{base}/></Unit>"#,
            escape_xml(u.name)
        );
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(x, "  <LogCategories>");
    for c in LogCategory::ALL {
        let _ = writeln!(
            x,
            r#"    <Category name="{}" description="{}"/>"#,
            c.name(),
            escape_xml(c.description())
        );
    }
    let _ = writeln!(x, "  </LogCategories>");
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="{}" stopTime="{}" stepSize="{}"/>"#,
        format_real(DEFAULT_START_TIME_S),
        format_real(DEFAULT_STOP_TIME_S),
        format_real(DEFAULT_STEP_SIZE_S)
    );
    let _ = writeln!(x, "  <ModelVariables>");
    for (k, v) in VARIABLES.iter().enumerate() {
        let _ = writeln!(x, "    <!-- index {} -->", k + 1);
        let _ = write!(
            x,
            r#"    <ScalarVariable name="{}" valueReference="{}" causality="{}" variability="{}""#,
            escape_xml(v.name),
            v.value_reference,
            v.causality.name(),
            v.variability.name()
        );
        if let Some(i) = v.initial {
            let _ = write!(x, r#" initial="{}""#, i.name());
        }
        let _ = writeln!(x, r#" description="{}">"#, escape_xml(v.description));
        let _ = write!(x, "      <{}", v.var_type.name());
        if let Some(u) = v.unit {
            let _ = write!(x, r#" unit="{}""#, escape_xml(u));
        }
        if let Some(s) = v.start() {
            let _ = write!(x, r#" start="{}""#, escape_xml(&s.to_xml_text()));
        }
        let _ = writeln!(x, "/>");
        let _ = writeln!(x, "    </ScalarVariable>");
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let parameters: Vec<String> = VARIABLES
        .iter()
        .filter(|v| v.causality == Causality::Parameter && v.affects_outputs())
        .map(|v| v.index().to_string())
        .collect();
    let outputs: Vec<&Variable> = VARIABLES
        .iter()
        .filter(|v| v.causality == Causality::Output)
        .collect();
    let _ = writeln!(x, "  <ModelStructure>");
    let _ = writeln!(x, "    <Outputs>");
    // No output depends directly on the input: setting `platen_displacement` changes no
    // output until the next fmi2DoStep has moved the platen (the outputs are those of the
    // last communication point). An empty list declares that (FMI 2.0.4, 2.2.8), so that a
    // host sees no algebraic loop in a feedback coupling.
    for v in &outputs {
        let _ = writeln!(
            x,
            r#"      <Unknown index="{}" dependencies="" dependenciesKind=""/>"#,
            v.index()
        );
    }
    let _ = writeln!(x, "    </Outputs>");
    let _ = writeln!(x, "    <InitialUnknowns>");
    // At initialization the platen is at 0 whatever the input: the initial outputs depend
    // on the model parameters (structure, geometry, bonding rule) only, not on the export
    // settings and the thread count.
    for v in &outputs {
        let _ = writeln!(
            x,
            r#"      <Unknown index="{}" dependencies="{}"/>"#,
            v.index(),
            parameters.join(" ")
        );
    }
    let _ = writeln!(x, "    </InitialUnknowns>");
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

/// FNV-1a, 64 bit, from `basis`.
fn fnv1a64(bytes: &[u8], basis: u64) -> u64 {
    let mut h = basis;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The GUID: two FNV-1a hashes of the model description (with a placeholder in place of the
/// GUID) formatted as `{8-4-4-4-12}`. Changes whenever the interface changes.
/// Computed once per process (it renders the whole description).
pub fn guid() -> &'static str {
    static GUID: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    GUID.get_or_init(compute_guid)
}

fn compute_guid() -> String {
    let text = render_model_description(GUID_PLACEHOLDER);
    let a = fnv1a64(text.as_bytes(), 0xcbf2_9ce4_8422_2325);
    let b = fnv1a64(text.as_bytes(), a ^ 0x9e37_79b9_7f4a_7c15);
    let hex = format!("{a:016x}{b:016x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

/// The complete `modelDescription.xml`.
pub fn model_description_xml() -> String {
    render_model_description(guid())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn committed_model_description_is_current() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("modelDescription/modelDescription.xml");
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == model_description_xml(),
            "{} is out of date: run `cargo run --bin write_model_description`",
            path.display()
        );
    }

    #[test]
    fn xml_comments_are_well_formed() {
        let xml = model_description_xml();
        for part in xml.split("<!--").skip(1) {
            let inner = part.split("-->").next().unwrap();
            assert!(!inner.contains("--"), "`--` inside an XML comment: {inner}");
        }
    }

    #[test]
    fn guid_is_stable_and_formatted() {
        let g = guid();
        assert_eq!(g, guid());
        assert_eq!(g.len(), 38);
        let parts: Vec<usize> = g
            .trim_matches(|c| c == '{' || c == '}')
            .split('-')
            .map(str::len)
            .collect();
        assert_eq!(parts, vec![8, 4, 4, 4, 12]);
        assert!(model_description_xml().contains(&format!("guid=\"{g}\"")));
    }

    #[test]
    fn model_structure_lists_every_output() {
        let xml = model_description_xml();
        for v in VARIABLES
            .iter()
            .filter(|v| v.causality == Causality::Output)
        {
            let tag = format!(r#"<Unknown index="{}""#, v.index());
            assert!(xml.contains(&tag), "{}", v.name);
        }
        for u in used_units() {
            assert!(xml.contains(&format!(r#"<Unit name="{}">"#, u.name)));
        }
    }

    #[test]
    fn outputs_do_not_depend_directly_on_the_input() {
        // FMI 2.0.4, 2.2.8: dependencies="" = the output depends on no input directly.
        let xml = model_description_xml();
        let doc = roxmltree::Document::parse(&xml).unwrap();
        let outputs = doc
            .descendants()
            .find(|n| n.has_tag_name("Outputs"))
            .unwrap();
        let unknowns: Vec<_> = outputs
            .children()
            .filter(|n| n.has_tag_name("Unknown"))
            .collect();
        let n_outputs = VARIABLES
            .iter()
            .filter(|v| v.causality == Causality::Output)
            .count();
        assert_eq!(unknowns.len(), n_outputs);
        for u in unknowns {
            assert_eq!(u.attribute("dependencies"), Some(""), "{u:?}");
            assert_eq!(u.attribute("dependenciesKind"), Some(""), "{u:?}");
        }
    }

    #[test]
    fn header_attributes_of_a_co_simulation_fmu() {
        let xml = model_description_xml();
        let doc = roxmltree::Document::parse(&xml).unwrap();
        let root = doc.root_element();
        // A Model Exchange attribute: absent on a Co-Simulation-only FMU.
        assert_eq!(root.attribute("numberOfEventIndicators"), None);
        assert!(!root.children().any(|n| n.has_tag_name("ModelExchange")));
        assert_eq!(root.attribute("author"), Some(AUTHOR));
        assert_eq!(root.attribute("license"), Some("MIT OR Apache-2.0"));
        // xs:dateTime, UTC: YYYY-MM-DDThh:mm:ssZ.
        let date = root.attribute("generationDateAndTime").unwrap();
        let b = date.as_bytes();
        assert_eq!(b.len(), 20, "{date}");
        for (k, &c) in b.iter().enumerate() {
            match k {
                4 | 7 => assert_eq!(c, b'-'),
                10 => assert_eq!(c, b'T'),
                13 | 16 => assert_eq!(c, b':'),
                19 => assert_eq!(c, b'Z'),
                _ => assert!(c.is_ascii_digit(), "{date}"),
            }
        }
    }

    #[test]
    fn guid_is_computed_once() {
        // The same allocation every time: rendered once per process, not per call.
        assert!(std::ptr::eq(guid(), guid()));
        assert_eq!(guid(), compute_guid());
    }
}
