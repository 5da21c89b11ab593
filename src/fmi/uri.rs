//! Resource locations: RFC 3986 `file` URIs as FMI 2 masters pass them (fmi-standard #146, #389):
//! `file:///abs/path`, `file://localhost/abs/path` and `file:/abs/path`, percent-escaped
//! (`%20`). Other schemes, other hosts, relative paths and bad escapes are errors that quote
//! the URI. A bare absolute path (no scheme) is accepted as a convenience for hand-written
//! masters.

use std::ffi::OsString;
use std::os::unix::ffi::OsStringExt;
use std::path::PathBuf;

/// Parses a `file` URI into an absolute local path (no trailing-slash requirement).
pub fn file_uri_to_path(uri: &str) -> Result<PathBuf, String> {
    let err = |why: &str| Err(format!("resource location \"{uri}\": {why}"));
    if uri.starts_with('/') {
        return decode(uri).map_err(|e| format!("resource location \"{uri}\": {e}"));
    }
    let Some(colon) = uri.find(':') else {
        return err("not a URI (no scheme) and not an absolute path");
    };
    let scheme = &uri[..colon];
    if !scheme.eq_ignore_ascii_case("file") {
        return err(&format!(
            "unsupported scheme \"{scheme}\" (only file: is supported)"
        ));
    }
    let rest = &uri[colon + 1..];
    if rest.contains('?') || rest.contains('#') {
        return err("query or fragment not supported");
    }
    let path = if let Some(auth_and_path) = rest.strip_prefix("//") {
        let slash = auth_and_path.find('/').unwrap_or(auth_and_path.len());
        let host = &auth_and_path[..slash];
        if !(host.is_empty() || host.eq_ignore_ascii_case("localhost")) {
            return err(&format!("host \"{host}\" is not local"));
        }
        &auth_and_path[slash..]
    } else {
        rest
    };
    if !path.starts_with('/') {
        return err("path is not absolute");
    }
    decode(path).map_err(|e| format!("resource location \"{uri}\": {e}"))
}

fn decode(s: &str) -> Result<PathBuf, String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = |c: u8| (c as char).to_digit(16);
            match (
                b.get(i + 1).and_then(|&c| hex(c)),
                b.get(i + 2).and_then(|&c| hex(c)),
            ) {
                (Some(h), Some(l)) => out.push((h * 16 + l) as u8),
                _ => return Err(format!("bad percent escape at byte {i}")),
            }
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    if out.contains(&0) {
        return Err("escaped NUL byte".into());
    }
    Ok(PathBuf::from(OsString::from_vec(out)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_the_three_file_forms_and_escapes() {
        for u in [
            "file:///tmp/a%20b/resources",
            "file://localhost/tmp/a%20b/resources",
            "FILE://LocalHost/tmp/a%20b/resources",
            "file:/tmp/a%20b/resources",
            "/tmp/a b/resources",
        ] {
            assert_eq!(
                file_uri_to_path(u).unwrap(),
                PathBuf::from("/tmp/a b/resources"),
                "{u}"
            );
        }
        assert_eq!(
            file_uri_to_path("file:///x/").unwrap(),
            PathBuf::from("/x/")
        );
        assert_eq!(
            file_uri_to_path("file:///%C3%A9").unwrap(),
            PathBuf::from("/é")
        );
    }

    #[test]
    fn rejects_with_the_uri_in_the_message() {
        for (u, why) in [
            ("http://x/y", "unsupported scheme"),
            ("file://server/share", "not local"),
            ("file:relative/x", "not absolute"),
            ("file:///a%2", "bad percent escape"),
            ("file:///a%zz", "bad percent escape"),
            ("file:///a%00b", "NUL"),
            ("resources", "no scheme"),
            ("file:///a?b", "query"),
        ] {
            let e = file_uri_to_path(u).unwrap_err();
            assert!(e.contains(u) && e.contains(why), "{u}: {e}");
        }
    }
}
