//! Collects the doc comments of the configuration structs (the one place each field and its
//! default are documented) so that `spectramap config --default` can print them as comments.

use std::collections::BTreeMap;
use std::path::Path;

/// Config sources, relative to the workspace root.
const SOURCES: &[&str] = &[
    "sensors/src/log/topics.rs",
    "sensors/src/sync.rs",
    "registration/src/fusion/config.rs",
    "registration/src/odometry/config.rs",
    "maps/src/map.rs",
    "maps/src/query/mod.rs",
    "mapping/src/config.rs",
];

/// The sections of `spectramap.toml` and the struct each is.
const SECTIONS: &[(&str, &str)] = &[
    ("topics", "Topics"),
    ("sync", "SyncConfig"),
    ("fusion", "FusionConfig"),
    ("odometry", "OdometryConfig"),
    ("map", "MapConfig"),
    ("query", "QueryConfig"),
    ("pipeline", "PipelineConfig"),
];

struct Field {
    name: String,
    ty: String,
    doc: String,
}

struct Struct {
    doc: String,
    fields: Vec<Field>,
}

fn parse(text: &str, out: &mut BTreeMap<String, Struct>) {
    let lines: Vec<&str> = text.lines().collect();
    let mut doc: Vec<String> = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let t = lines[i].trim();
        if let Some(d) = t.strip_prefix("///") {
            doc.push(d.trim().to_string());
        } else if let Some(rest) = t.strip_prefix("pub struct ") {
            let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            let sdoc = doc.join(" ");
            doc.clear();
            let mut fields = Vec::new();
            if rest.trim_end().ends_with('{') {
                i += 1;
                let mut fdoc: Vec<String> = Vec::new();
                while i < lines.len() && !lines[i].starts_with('}') {
                    let f = lines[i].trim();
                    if let Some(d) = f.strip_prefix("///") {
                        fdoc.push(d.trim().to_string());
                    } else if let Some(decl) = f.strip_prefix("pub ") {
                        if let Some((n, ty)) = decl.split_once(':') {
                            fields.push(Field {
                                name: n.trim().to_string(),
                                ty: ty.trim().trim_end_matches(',').to_string(),
                                doc: fdoc.join(" "),
                            });
                        }
                        fdoc.clear();
                    } else if !f.starts_with("#[") {
                        fdoc.clear();
                    }
                    i += 1;
                }
            }
            out.insert(name, Struct { doc: sdoc, fields });
        } else if !t.starts_with("#[") {
            doc.clear();
        }
        i += 1;
    }
}

fn walk(key: &str, name: &str, structs: &BTreeMap<String, Struct>, docs: &mut BTreeMap<String, String>, depth: usize) {
    let Some(s) = structs.get(name) else { return };
    docs.insert(key.to_string(), s.doc.clone());
    for f in &s.fields {
        let k = format!("{key}.{}", f.name);
        docs.insert(k.clone(), f.doc.clone());
        if depth < 4 && structs.contains_key(&f.ty) {
            walk(&k, &f.ty, structs, docs, depth + 1);
            docs.insert(k, f.doc.clone());
        }
    }
}

fn main() {
    // Read at run time, not `env!` (fixed when the build script was compiled): a build script
    // binary reused from another checkout's target directory must read this checkout's sources.
    let manifest = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let root = Path::new(&manifest).join("..");
    let mut structs = BTreeMap::new();
    for src in SOURCES {
        let p = root.join(src);
        println!("cargo:rerun-if-changed={}", p.display());
        if let Ok(text) = std::fs::read_to_string(&p) {
            parse(&text, &mut structs);
        }
    }
    let mut docs = BTreeMap::new();
    for (section, name) in SECTIONS {
        walk(section, name, &structs, &mut docs, 0);
    }
    let mut code = String::from("/// `section.field` -> one-line documentation, from the config structs' doc comments.\npub const CONFIG_DOCS: &[(&str, &str)] = &[\n");
    for (k, d) in &docs {
        code += &format!("    ({k:?}, {d:?}),\n");
    }
    code += "];\n";
    let out = Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("config_docs.rs");
    std::fs::write(out, code).expect("OUT_DIR is writable");
}
