//! The FMU's variables as the harness needs them: name, value reference, type, causality and
//! unit, read from the modelDescription.xml inside the imported .fmu.
//!
//! Names, value references, types and causalities come from the `fmi` crate's FMI 2 schema.
//! That schema does not keep the `unit` attribute of a `<Real>` element, so units are read
//! from the same XML text with a tokenizer (the variable's own `unit`, else the one of its
//! `declaredType`).

use std::collections::HashMap;

use fmi::fmi2::schema::{Causality, Fmi2ModelDescription, ScalarVariableElement};

use crate::error::Error;

/// Most names a "did you mean" hint lists.
const MAX_SUGGESTIONS: usize = 3;

/// The FMI 2 base type of a variable (Enumerations are Integers at the API).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// fmi2Real
    Real,
    /// fmi2Integer (and Enumeration)
    Integer,
    /// fmi2Boolean
    Boolean,
    /// fmi2String
    String,
}

/// One scalar variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Unique name.
    pub name: String,
    /// Value reference.
    pub vr: u32,
    /// Base type.
    pub ty: VarType,
    /// Causality.
    pub causality: Causality,
    /// Unit name, if declared.
    pub unit: Option<String>,
}

impl Variable {
    /// CSV column header: `name [unit]`, or the bare name for a variable without unit.
    pub fn header(&self) -> String {
        match &self.unit {
            Some(u) => format!("{} [{u}]", self.name),
            None => self.name.clone(),
        }
    }
}

/// A value to set, already converted to the variable's type.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// fmi2Real
    Real(f64),
    /// fmi2Integer
    Integer(i32),
    /// fmi2Boolean
    Boolean(bool),
    /// fmi2String
    String(String),
}

/// All variables of the model description, in declaration order.
#[derive(Debug, Clone)]
pub struct VariableTable {
    vars: Vec<Variable>,
    by_name: HashMap<String, usize>,
}

impl VariableTable {
    /// Builds the table from the parsed model description and its XML text (for units).
    pub fn new(md: &Fmi2ModelDescription, xml: &str) -> Result<Self, String> {
        let units = units_by_variable(xml)?;
        let vars: Vec<Variable> = md
            .get_model_variables()
            .map(|sv| Variable {
                name: sv.name.clone(),
                vr: sv.value_reference,
                ty: match sv.elem {
                    ScalarVariableElement::Real(_) => VarType::Real,
                    ScalarVariableElement::Integer(_) | ScalarVariableElement::Enumeration => {
                        VarType::Integer
                    }
                    ScalarVariableElement::Boolean(_) => VarType::Boolean,
                    ScalarVariableElement::String => VarType::String,
                },
                causality: sv.causality.clone(),
                unit: units.get(&sv.name).cloned(),
            })
            .collect();
        let by_name = vars
            .iter()
            .enumerate()
            .map(|(i, v)| (v.name.clone(), i))
            .collect();
        Ok(Self { vars, by_name })
    }

    /// The variable called `name`.
    pub fn get(&self, name: &str) -> Result<&Variable, String> {
        self.by_name
            .get(name)
            .map(|&i| &self.vars[i])
            .ok_or_else(|| format!("the FMU has no variable `{name}`"))
    }

    /// The variable called `name`, which must have type `ty` (for the interface contract).
    pub fn get_typed(&self, name: &str, ty: VarType) -> Result<&Variable, String> {
        let v = self.get(name)?;
        if v.ty == ty {
            Ok(v)
        } else {
            Err(format!(
                "variable `{name}` is {:?} in the model description, expected {ty:?}",
                v.ty
            ))
        }
    }

    /// All outputs in declaration order.
    pub fn outputs(&self) -> impl Iterator<Item = &Variable> {
        self.vars
            .iter()
            .filter(|v| v.causality == Causality::Output)
    }

    /// The parameters whose names are nearest to `name` (a misspelling): those that contain
    /// it or are contained in it (3 letters or more), and those within a Levenshtein distance of a third of its
    /// length (at least 1), ignoring case; nearest first, at most [`MAX_SUGGESTIONS`].
    pub fn parameter_suggestions(&self, name: &str) -> Vec<&str> {
        let query = name.to_lowercase();
        let limit = (query.chars().count() / 3).max(1);
        let mut near: Vec<(usize, &str)> = self
            .vars
            .iter()
            .filter(|v| v.causality == Causality::Parameter)
            .filter_map(|v| {
                let candidate = v.name.to_lowercase();
                let distance = strsim::levenshtein(&query, &candidate);
                // Containment only for names of 3 or more letters (`E` is in most words).
                let contains = (query.len() >= 3 && candidate.contains(&query))
                    || (candidate.len() >= 3 && query.contains(&candidate));
                (distance <= limit || contains).then_some((distance, v.name.as_str()))
            })
            .collect();
        near.sort_unstable();
        near.into_iter()
            .take(MAX_SUGGESTIONS)
            .map(|(_, n)| n)
            .collect()
    }

    /// Converts `text` to a value for parameter `name`, by the type the model description gives.
    pub fn parse_parameter(&self, name: &str, text: &str) -> Result<(&Variable, Value), Error> {
        let Ok(v) = self.get(name) else {
            let near = self.parameter_suggestions(name);
            let hint = if near.is_empty() {
                "no parameter has a similar name; the parameter table is in README.md and \
                 in the FMU's documentation/index.html"
                    .to_owned()
            } else {
                let quoted: Vec<String> = near.iter().map(|n| format!("`{n}`")).collect();
                format!("did you mean {}?", quoted.join(" or "))
            };
            return Err(Error::with_hint(
                format!("the FMU has no variable `{name}`"),
                hint,
            ));
        };
        if v.causality != Causality::Parameter {
            return Err(format!(
                "`{name}` is not a parameter (causality {}); only parameters can be set with --set",
                v.causality
            )
            .into());
        }
        let bad = |what: &str| format!("--set {name}={text}: `{text}` is not {what}");
        let value = match v.ty {
            VarType::Real => Value::Real(text.parse::<f64>().map_err(|_| bad("a real number"))?),
            VarType::Integer => {
                Value::Integer(text.parse::<i32>().map_err(|_| bad("a 32-bit integer"))?)
            }
            VarType::Boolean => Value::Boolean(match text {
                "true" | "1" => true,
                "false" | "0" => false,
                _ => return Err(bad("a Boolean (true, false, 1, 0)").into()),
            }),
            VarType::String => Value::String(text.to_owned()),
        };
        Ok((v, value))
    }
}

/// Replaces the five predefined XML entities (units and names use no others).
fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

/// Maps each variable name to its unit: the `unit` of its type element, else the `unit` of the
/// `SimpleType` its `declaredType` names.
fn units_by_variable(xml: &str) -> Result<HashMap<String, String>, String> {
    use xmlparser::{ElementEnd, Token, Tokenizer};

    // (variable name, own unit, declared type), in document order.
    let mut variables: Vec<(String, Option<String>, Option<String>)> = Vec::new();
    let mut type_units: HashMap<String, String> = HashMap::new();
    // Element stack of local names, to know whose attributes we are reading.
    let mut stack: Vec<String> = Vec::new();
    let mut simple_type_name: Option<String> = None;

    for token in Tokenizer::from(xml) {
        let token = token.map_err(|e| format!("modelDescription.xml: {e}"))?;
        match token {
            Token::ElementStart { local, .. } => {
                let parent = stack.last().map(String::as_str);
                if local.as_str() == "ScalarVariable" {
                    variables.push((String::new(), None, None));
                }
                if local.as_str() == "SimpleType" {
                    simple_type_name = None;
                }
                // Type elements hold the unit; remember which parent they belong to.
                stack.push(match (parent, local.as_str()) {
                    (Some("ScalarVariable"), "Real" | "Integer") => "var-type".to_owned(),
                    (Some("SimpleType"), "Real" | "Integer") => "simple-type-type".to_owned(),
                    (_, other) => other.to_owned(),
                });
            }
            Token::Attribute { local, value, .. } => {
                let value = unescape(value.as_str());
                match (stack.last().map(String::as_str), local.as_str()) {
                    (Some("ScalarVariable"), "name") => {
                        if let Some(v) = variables.last_mut() {
                            v.0 = value;
                        }
                    }
                    (Some("var-type"), "unit") => {
                        if let Some(v) = variables.last_mut() {
                            v.1 = Some(value);
                        }
                    }
                    (Some("var-type"), "declaredType") => {
                        if let Some(v) = variables.last_mut() {
                            v.2 = Some(value);
                        }
                    }
                    (Some("SimpleType"), "name") => simple_type_name = Some(value),
                    (Some("simple-type-type"), "unit") => {
                        if let Some(t) = &simple_type_name {
                            type_units.insert(t.clone(), value);
                        }
                    }
                    _ => {}
                }
            }
            Token::ElementEnd { end, .. } => match end {
                ElementEnd::Open => {}
                ElementEnd::Close(..) | ElementEnd::Empty => {
                    stack.pop();
                }
            },
            _ => {}
        }
    }

    Ok(variables
        .into_iter()
        .filter_map(|(name, unit, declared)| {
            let unit = unit.or_else(|| declared.and_then(|t| type_units.get(&t).cloned()))?;
            Some((name, unit))
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="M" guid="{x}">
  <CoSimulation modelIdentifier="M"/>
  <UnitDefinitions><Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit></UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Force"><Real quantity="Force" unit="N"/></SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous">
      <Real start="0" unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="F" valueReference="2" causality="output" variability="continuous">
      <Real declaredType="Force"/>
    </ScalarVariable>
    <ScalarVariable name="n" valueReference="3" causality="output" variability="discrete">
      <Integer/>
    </ScalarVariable>
    <ScalarVariable name="E" valueReference="4" causality="parameter" variability="fixed">
      <Real start="1e8" unit="Pa"/>
    </ScalarVariable>
    <ScalarVariable name="seed" valueReference="5" causality="parameter" variability="fixed">
      <Integer start="1"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2"/><Unknown index="3"/></Outputs>
    <InitialUnknowns><Unknown index="2"/><Unknown index="3"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>"#;

    fn table() -> VariableTable {
        let md: Fmi2ModelDescription = XML.parse().expect("test XML parses");
        VariableTable::new(&md, XML).unwrap()
    }

    #[test]
    fn units_from_the_element_or_the_declared_type() {
        let t = table();
        assert_eq!(t.get("u").unwrap().header(), "u [m]");
        assert_eq!(t.get("F").unwrap().header(), "F [N]");
        assert_eq!(t.get("n").unwrap().header(), "n");
        let outputs: Vec<_> = t.outputs().map(|v| (v.name.as_str(), v.vr, v.ty)).collect();
        assert_eq!(
            outputs,
            vec![("F", 2, VarType::Real), ("n", 3, VarType::Integer)]
        );
    }

    #[test]
    fn parameters_are_typed_by_the_model_description() {
        let t = table();
        assert_eq!(t.parse_parameter("E", "2e8").unwrap().1, Value::Real(2e8));
        assert_eq!(t.parse_parameter("seed", "7").unwrap().1, Value::Integer(7));
        assert!(t.parse_parameter("seed", "7.5").is_err());
        assert!(t
            .parse_parameter("F", "1")
            .unwrap_err()
            .message
            .contains("not a parameter"));
        let e = t.parse_parameter("nope", "1").unwrap_err();
        assert!(e.message.contains("no variable `nope`"), "{e}");
        assert!(e.hint.unwrap().contains("no parameter has a similar name"));
    }

    #[test]
    fn a_misspelled_parameter_gets_the_nearest_names() {
        let t = table();
        // One edit from `seed` (levenshtein 1), case ignored; `E` is 4 edits away.
        assert_eq!(t.parameter_suggestions("sed"), vec!["seed"]);
        assert_eq!(t.parameter_suggestions("SEEDS"), vec!["seed"]);
        // Outputs are not suggested (--set sets parameters only): `F` itself is 0 edits from
        // `f`, the parameter `E` one.
        assert_eq!(t.parameter_suggestions("f"), vec!["E"]);
        assert!(t.parameter_suggestions("frobnicate").is_empty());
        let e = t.parse_parameter("seeed", "1").unwrap_err();
        assert_eq!(e.hint.as_deref(), Some("did you mean `seed`?"));
    }
}
