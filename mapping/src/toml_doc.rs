//! Writes a configuration as TOML with a comment above every field, from a table of docs, so
//! `spectramap config --default` documents each field next to its default value.

use std::collections::BTreeMap;

/// Renders `value` (a table of tables) as TOML; `docs` maps `section` and `section.field` to
/// their one-line documentation. Returns the text and the keys that had no documentation.
pub fn documented_toml(value: &toml::Table, docs: &BTreeMap<&str, &str>, header: &str) -> (String, Vec<String>) {
    let mut out = String::new();
    let mut missing = Vec::new();
    for line in header.lines() {
        out += &format!("# {line}\n");
    }
    for (section, body) in value {
        out.push('\n');
        match docs.get(section.as_str()) {
            Some(d) => out += &format!("# {d}\n"),
            None => missing.push(section.clone()),
        }
        let Some(table) = body.as_table() else {
            out += &format!("{section} = {body}\n");
            continue;
        };
        out += &format!("[{section}]\n");
        write_table(&mut out, section, table, docs, &mut missing);
    }
    (out, missing)
}

fn write_table(out: &mut String, prefix: &str, table: &toml::Table, docs: &BTreeMap<&str, &str>, missing: &mut Vec<String>) {
    let mut nested = Vec::new();
    for (key, v) in table {
        let full = format!("{prefix}.{key}");
        if let Some(t) = v.as_table() {
            nested.push((full, t));
            continue;
        }
        match docs.get(full.as_str()) {
            Some(d) => *out += &format!("# {d}\n"),
            None => missing.push(full.clone()),
        }
        *out += &format!("{key} = {v}\n");
    }
    for (full, t) in nested {
        out.push('\n');
        if let Some(d) = docs.get(full.as_str()) {
            *out += &format!("# {d}\n");
        } else {
            missing.push(full.clone());
        }
        *out += &format!("[{full}]\n");
        write_table(out, &full, t, docs, missing);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_field_gets_its_comment_and_the_text_parses_back() {
        let v: toml::Table = toml::from_str("[a]\nx = 1\ny = \"s\"\n[a.inner]\nz = 2.5\n").expect("toml");
        let docs = BTreeMap::from([("a", "section a"), ("a.x", "the x"), ("a.inner", "inner"), ("a.inner.z", "zed")]);
        let (text, missing) = documented_toml(&v, &docs, "header");
        assert_eq!(missing, vec!["a.y".to_string()]);
        assert!(text.contains("# the x\nx = 1"));
        let back: toml::Table = toml::from_str(&text).expect("reparses");
        assert_eq!(back, v);
    }
}
