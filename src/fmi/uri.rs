//! Decoding of `fmuResourceLocation`: a percent-encoded `file:` URI (RFC 8089), e.g.
//! `file:///tmp/my%20model/resources` or `file:/tmp/x/resources`, usually without a trailing
//! slash (FMI.md rule 4).
//!
//! Owns: the URI-to-path conversion only. No file system access.

use std::path::PathBuf;

/// Decodes `%XX` escapes into bytes. Refuses a `%` not followed by two hex digits.
pub fn percent_decode(s: &str) -> Result<Vec<u8>, String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut k = 0;
    while k < bytes.len() {
        if bytes[k] == b'%' {
            // Exactly two hex digits (RFC 3986, 2.1): `from_str_radix` alone would take a
            // sign, so that `%+1` decoded to 0x01.
            let hex = bytes
                .get(k + 1..k + 3)
                .filter(|h| h.iter().all(u8::is_ascii_hexdigit))
                .and_then(|h| std::str::from_utf8(h).ok())
                .and_then(|h| u8::from_str_radix(h, 16).ok())
                .ok_or_else(|| format!("invalid percent escape at byte {k} of `{s}`"))?;
            out.push(hex);
            k += 3;
        } else {
            out.push(bytes[k]);
            k += 1;
        }
    }
    Ok(out)
}

#[cfg(unix)]
fn bytes_to_path(bytes: Vec<u8>) -> Result<PathBuf, String> {
    use std::os::unix::ffi::OsStringExt;
    Ok(PathBuf::from(std::ffi::OsString::from_vec(bytes)))
}

#[cfg(not(unix))]
fn bytes_to_path(bytes: Vec<u8>) -> Result<PathBuf, String> {
    let s = String::from_utf8(bytes).map_err(|_| "the decoded path is not UTF-8".to_string())?;
    // file:///C:/dir -> /C:/dir -> C:/dir
    let b = s.as_bytes();
    let s = if b.len() >= 3 && b[0] == b'/' && b[1].is_ascii_alphabetic() && b[2] == b':' {
        s[1..].to_string()
    } else {
        s
    };
    Ok(PathBuf::from(s))
}

/// The local path of a `file:` URI: `file:///p`, `file://localhost/p` and `file:/p` give `/p`.
/// A URI with another host or scheme is refused. A plain absolute path (no scheme), which
/// some importers pass, is accepted as it is.
pub fn file_uri_to_path(uri: &str) -> Result<PathBuf, String> {
    let uri = uri.trim();
    let rest = if let Some(r) = uri.strip_prefix("file:") {
        r
    } else if uri.starts_with('/') {
        return Ok(PathBuf::from(uri));
    } else {
        return Err(format!("`{uri}` is not a file: URI"));
    };
    let path = if let Some(after) = rest.strip_prefix("//") {
        // Authority part: empty or localhost.
        let (host, path) = match after.find('/') {
            Some(i) => after.split_at(i),
            None => (after, ""),
        };
        if !(host.is_empty() || host.eq_ignore_ascii_case("localhost")) {
            return Err(format!(
                "`{uri}` names the remote host `{host}`: only local files are supported"
            ));
        }
        path
    } else {
        rest
    };
    if !path.starts_with('/') {
        return Err(format!("`{uri}` has no absolute path"));
    }
    // A query or fragment is not part of the path.
    let path = path.split(['?', '#']).next().unwrap_or(path);
    bytes_to_path(percent_decode(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn forms_of_file_uris() {
        assert_eq!(
            file_uri_to_path("file:///a/b%20c/").unwrap(),
            Path::new("/a/b c/")
        );
        assert_eq!(file_uri_to_path("file:/a/b").unwrap(), Path::new("/a/b"));
        assert_eq!(
            file_uri_to_path("file://localhost/a/b").unwrap(),
            Path::new("/a/b")
        );
        assert_eq!(
            file_uri_to_path("file:///tmp/x/resources").unwrap(),
            Path::new("/tmp/x/resources")
        );
        assert_eq!(
            file_uri_to_path("/plain/path").unwrap(),
            Path::new("/plain/path")
        );
    }

    #[test]
    fn space_and_non_ascii() {
        // "Müller Ω" percent-encoded as UTF-8.
        let p = file_uri_to_path("file:///home/M%C3%BCller%20%CE%A9/res").unwrap();
        assert_eq!(p, Path::new("/home/Müller Ω/res"));
        // Unencoded non-ASCII characters pass through unchanged.
        let p = file_uri_to_path("file:///home/Müller/res").unwrap();
        assert_eq!(p, Path::new("/home/Müller/res"));
        // Lower-case hex and an encoded percent sign.
        assert_eq!(
            file_uri_to_path("file:///a%2fb%25").unwrap(),
            Path::new("/a/b%")
        );
    }

    #[test]
    fn refused() {
        for bad in ["%+1", "%-1", "a%+fb", "%1", "%", "%g0", "% 1"] {
            assert!(percent_decode(bad).is_err(), "{bad}");
        }
        assert_eq!(percent_decode("%2b%2B").unwrap(), b"++");
        assert!(file_uri_to_path("http://x/y").is_err());
        assert!(file_uri_to_path("file://server/share").is_err());
        assert!(file_uri_to_path("file:///a%2").is_err());
        assert!(file_uri_to_path("file:///a%zz").is_err());
        assert!(file_uri_to_path("file:relative").is_err());
        assert!(file_uri_to_path("relative/path").is_err());
    }
}
