//! The CSV structure file format.
//!
//! ```text
//! # comment lines start with '#'; blank lines are ignored
//! # an optional header line: x,y,z[,radius]
//! # particle rows, SI units (m): x,y,z            (radius = the particle_radius parameter)
//! #                         or: x,y,z,radius
//! 0.0,0.0,-2.125e-3
//! 0.0,0.0,2.125e-3,2.0e-3
//! # optional explicit bonds, 0-based indices of the particle rows in file order:
//! bond,0,1
//! ```
//! Without any `bond` row, bonds are created by the contact-radius rule (SPEC.md section 2).

use std::fmt::Write as _;

use nalgebra::Vector3;

use super::{Structure, StructureError, CUBIC_CONTACT_RADIUS_M};

/// Longest accepted line (characters); longer lines are refused, not parsed.
const MAX_LINE_CHARS: usize = 4096;

/// Parses a structure file's text. `path` names the file in errors; `default_radius_m` is
/// used for rows without a radius. Errors name the 1-based line and the problem.
pub fn parse_structure_csv(
    text: &str,
    path: &str,
    default_radius_m: f64,
) -> Result<Structure, StructureError> {
    parse_with_lines(text, path, default_radius_m).map(|(s, _)| s)
}

/// [`parse_structure_csv`], also returning the 1-based line of every particle row.
pub(crate) fn parse_with_lines(
    text: &str,
    path: &str,
    default_radius_m: f64,
) -> Result<(Structure, Vec<usize>), StructureError> {
    let mut particle_lines = Vec::new();
    let err = |line: usize, message: String| StructureError::Parse {
        path: path.to_string(),
        line,
        message,
    };
    let mut centres_m = Vec::new();
    let mut radii_m = Vec::new();
    let mut bonds: Vec<(usize, usize, usize)> = Vec::new();
    let mut seen_data = false;
    for (idx, raw) in text.lines().enumerate() {
        let line_no = idx + 1;
        if raw.len() > MAX_LINE_CHARS {
            return Err(err(
                line_no,
                format!("line is longer than {MAX_LINE_CHARS} characters"),
            ));
        }
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if !seen_data && fields[0].eq_ignore_ascii_case("x") {
            let header_ok = matches!(fields.len(), 3 | 4)
                && fields[1].eq_ignore_ascii_case("y")
                && fields[2].eq_ignore_ascii_case("z")
                && (fields.len() == 3 || fields[3].eq_ignore_ascii_case("radius"));
            if !header_ok {
                return Err(err(
                    line_no,
                    format!("header must be `x,y,z` or `x,y,z,radius`, found `{line}`"),
                ));
            }
            seen_data = true;
            continue;
        }
        seen_data = true;
        if fields[0].eq_ignore_ascii_case("bond") {
            if fields.len() != 3 {
                return Err(err(
                    line_no,
                    format!("a bond row has 3 fields (bond,i,j), found {}", fields.len()),
                ));
            }
            let index = |k: usize| -> Result<usize, StructureError> {
                fields[k].parse::<usize>().map_err(|_| {
                    err(
                        line_no,
                        format!(
                            "field {} `{}` is not a particle index (a non-negative integer)",
                            k + 1,
                            fields[k]
                        ),
                    )
                })
            };
            bonds.push((index(1)?, index(2)?, line_no));
            continue;
        }
        if !matches!(fields.len(), 3 | 4) {
            return Err(err(
                line_no,
                format!(
                    "a particle row has 3 or 4 fields (x,y,z[,radius]), found {}",
                    fields.len()
                ),
            ));
        }
        let mut values = [0.0; 4];
        for (k, f) in fields.iter().enumerate() {
            let v: f64 = f
                .parse()
                .map_err(|_| err(line_no, format!("field {} `{}` is not a number", k + 1, f)))?;
            if !v.is_finite() {
                return Err(err(
                    line_no,
                    format!("field {} `{}` is not finite", k + 1, f),
                ));
            }
            values[k] = v;
        }
        let radius = if fields.len() == 4 {
            if values[3] <= 0.0 {
                return Err(err(line_no, format!("radius {} must be > 0", values[3])));
            }
            values[3]
        } else {
            default_radius_m
        };
        centres_m.push(Vector3::new(values[0], values[1], values[2]));
        particle_lines.push(line_no);
        radii_m.push(radius);
    }
    if centres_m.is_empty() {
        return Err(StructureError::Empty(path.to_string()));
    }
    let n = centres_m.len();
    // First line of every bond (unordered pair), so that a duplicate names both lines.
    let mut first_line = std::collections::HashMap::new();
    for &(i, j, line_no) in &bonds {
        if i >= n || j >= n {
            return Err(err(
                line_no,
                format!("bond {i},{j} names a particle beyond the {n} particle rows"),
            ));
        }
        if i == j {
            return Err(err(
                line_no,
                format!("bond {i},{j} joins a particle to itself"),
            ));
        }
        if let Some(first) = first_line.insert((i.min(j), i.max(j)), line_no) {
            return Err(err(
                line_no,
                format!("bond {i},{j} duplicates the bond on line {first}"),
            ));
        }
    }
    let structure = Structure {
        name: path.to_string(),
        centres_m,
        radii_m,
        bonds: if bonds.is_empty() {
            None
        } else {
            Some(bonds.iter().map(|&(i, j, _)| (i, j)).collect())
        },
        default_contact_radius_m: CUBIC_CONTACT_RADIUS_M,
    };
    Ok((structure, particle_lines))
}

/// Writes a structure in the CSV format above (with radii and, if `bonds` is given, bonds).
pub fn write_structure_csv(s: &Structure, bonds: Option<&[(usize, usize)]>) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# agglomerate structure `{}`: {} particles, SI units (m)",
        s.name,
        s.len()
    );
    let _ = writeln!(out, "x,y,z,radius");
    for (c, r) in s.centres_m.iter().zip(&s.radii_m) {
        let _ = writeln!(out, "{:e},{:e},{:e},{:e}", c.x, c.y, c.z, r);
    }
    if let Some(bonds) = bonds {
        for (i, j) in bonds {
            let _ = writeln!(out, "bond,{i},{j}");
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Structure, StructureError> {
        parse_structure_csv(text, "t.csv", 2e-3)
    }

    fn line_of(e: StructureError) -> usize {
        match e {
            StructureError::Parse { line, .. } => line,
            other => panic!("expected a parse error, got {other}"),
        }
    }

    #[test]
    fn round_trip() {
        let s = super::super::doublet(2e-3, 0.25e-3);
        let text = write_structure_csv(&s, Some(&[(0, 1)]));
        let back = parse(&text).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back.bonds, Some(vec![(0, 1)]));
        assert!((back.centres_m[1] - s.centres_m[1]).norm() < 1e-18);
    }

    #[test]
    fn errors_name_the_line() {
        assert_eq!(line_of(parse("# c\n0,0,0\n1,2\n").unwrap_err()), 3);
        assert_eq!(line_of(parse("0,0,0\n0,abc,1\n").unwrap_err()), 2);
        assert_eq!(line_of(parse("0,0,0\n0,0,1,-1\n").unwrap_err()), 2);
        assert_eq!(line_of(parse("0,0,0\n0,0,1\nbond,0,5\n").unwrap_err()), 3);
        assert_eq!(line_of(parse("0,0,0\nbond,0,x\n").unwrap_err()), 2);
        // A duplicate bond (either order) names its own line and the first one.
        let e = parse("0,0,0\n0,0,1\nbond,0,1\n# c\nbond,1,0\n").unwrap_err();
        assert!(
            e.to_string().contains("t.csv:5") && e.to_string().contains("line 3"),
            "{e}"
        );
        assert_eq!(line_of(parse("0,0,0\n0,0,inf\n").unwrap_err()), 2);
        let msg = parse("0,0,0\n0,abc,1\n").unwrap_err().to_string();
        assert!(msg.contains("t.csv:2") && msg.contains("abc"), "{msg}");
        assert!(matches!(parse("# only\n"), Err(StructureError::Empty(_))));
    }
}
