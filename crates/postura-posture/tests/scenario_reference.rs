//! `docs/scenario.md` and the scenario reader agree:
//! - every TOML block of the reference parses;
//! - every key of every key table is used in some block (for a table of one `type`, in a
//!   block of that type), and every key a block or an `examples/*.toml` file uses is
//!   documented for its section and type;
//! - the keys documented for each section are exactly those the reader accepts, read from
//!   its error for an unknown key ("unknown field `x`, expected one of ...").
use postura_posture::{parse_scenario, ScenarioOptions};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn repo_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// The key tables of the reference: (section, type or "" for the common keys) → keys.
type Tables = BTreeMap<(String, String), BTreeSet<String>>;

struct Reference {
    tables: Tables,
    /// The tables as written: section, the types they are for (empty: common), keys.
    groups: Vec<(String, Vec<String>, BTreeSet<String>)>,
    blocks: Vec<String>,
}

/// Reads the tables marked `<!-- keys: SECTION [type=T1,T2] -->` (the first column of the
/// next Markdown table, in backticks) and the ```toml blocks.
fn read_reference() -> Reference {
    let path = repo_path("docs/scenario.md");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut tables = Tables::new();
    let mut groups = Vec::new();
    let mut blocks = Vec::new();
    let mut lines = text.lines();
    while let Some(line) = lines.next() {
        if let Some(marker) = line
            .trim()
            .strip_prefix("<!-- keys:")
            .and_then(|m| m.strip_suffix("-->"))
        {
            let mut words = marker.split_whitespace();
            let section = words.next().expect("a section after `keys:`").to_string();
            let types: Vec<String> = match words.next() {
                Some(t) => t
                    .strip_prefix("type=")
                    .expect("`type=` after the section")
                    .split(',')
                    .map(str::to_string)
                    .collect(),
                None => vec![String::new()],
            };
            let mut keys = BTreeSet::new();
            for row in lines.by_ref() {
                let row = row.trim();
                if !row.starts_with('|') {
                    break;
                }
                let first = row.trim_matches('|').split('|').next().unwrap_or("").trim();
                if let Some(key) = first.strip_prefix('`').and_then(|k| k.strip_suffix('`')) {
                    keys.insert(key.to_string());
                } else {
                    assert!(
                        first == "key" || first.starts_with("---"),
                        "row of `{section}` without a `key`: {row}"
                    );
                }
            }
            groups.push((section.clone(), types.clone(), keys.clone()));
            for t in types {
                let entry = tables.entry((section.clone(), t.clone())).or_default();
                assert!(entry.is_empty(), "two tables for {section} {t}");
                entry.extend(keys.iter().cloned());
            }
        } else if line.trim() == "```toml" {
            let mut block = String::new();
            for l in lines.by_ref() {
                if l.trim() == "```" {
                    break;
                }
                block.push_str(l);
                block.push('\n');
            }
            blocks.push(block);
        }
    }
    Reference {
        tables,
        groups,
        blocks,
    }
}

impl Reference {
    fn keys(&self, section: &str, kind: &str) -> Option<&BTreeSet<String>> {
        self.tables.get(&(section.to_string(), kind.to_string()))
    }

    /// Every key documented for a section, common and per type.
    fn section_keys(&self, section: &str) -> BTreeSet<String> {
        self.tables
            .iter()
            .filter(|((s, _), _)| s == section)
            .flat_map(|(_, k)| k.iter().cloned())
            .collect()
    }

    /// The types documented for a section.
    fn types(&self, section: &str) -> BTreeSet<String> {
        self.tables
            .keys()
            .filter(|(s, t)| s == section && !t.is_empty())
            .map(|(_, t)| t.clone())
            .collect()
    }
}

/// Every table of a scenario with its section name and type: (section, type, table).
fn tables_of(doc: &toml::Table) -> Vec<(String, String, &toml::Table)> {
    let mut out = vec![("top".to_string(), String::new(), doc)];
    if let Some(toml::Value::Table(s)) = doc.get("solver") {
        out.push(("solver".into(), String::new(), s));
        if let Some(toml::Value::Array(fs)) = s.get("fallback") {
            for f in fs.iter().filter_map(toml::Value::as_table) {
                out.push(("solver.fallback".into(), String::new(), f));
            }
        }
    }
    for section in ["robot", "object", "contact", "task", "cost"] {
        let Some(toml::Value::Array(items)) = doc.get(section) else {
            continue;
        };
        for t in items.iter().filter_map(toml::Value::as_table) {
            let kind = t.get("type").and_then(toml::Value::as_str).unwrap_or("");
            out.push((section.into(), kind.into(), t));
            if let Some(toml::Value::Table(b)) = t.get("initial_base") {
                out.push(("robot.initial_base".into(), String::new(), b));
            }
        }
    }
    out
}

/// The keys documented for a table of `section` and `kind`: common ones, and its type's
/// (`None` for an undocumented type). A fallback takes the keys of `[solver]` but
/// `fallback`.
fn documented(r: &Reference, section: &str, kind: &str) -> Option<BTreeSet<String>> {
    if section == "solver.fallback" {
        let mut k = r.keys("solver", "")?.clone();
        k.remove("fallback");
        return Some(k);
    }
    let mut k = r.keys(section, "")?.clone();
    if !r.types(section).is_empty() {
        k.extend(r.keys(section, kind)?.iter().cloned());
    }
    Some(k)
}

/// A binary STL of one triangle-fan tetrahedron (4 triangles).
fn tetrahedron_stl() -> Vec<u8> {
    let p = [
        [0.0f32, 0.0, 0.0],
        [0.3, 0.0, 0.0],
        [0.0, 0.3, 0.0],
        [0.0, 0.0, 0.3],
    ];
    let tris = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in tris {
        out.extend_from_slice(&[0u8; 12]);
        for i in t {
            for c in p[i] {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        out.extend_from_slice(&[0u8; 2]);
    }
    out
}

/// The example MJCF humanoid with ball joints, for blocks naming an `.xml` robot.
const BALL_HUMANOID_MJCF: &str = include_str!("../../../examples/robots/mjcf_ball_humanoid.xml");

/// A scratch robots root holding, at the relative paths the blocks name, the built-in
/// humanoid's URDF (`urdf`; the example ball-joint humanoid's MJCF for an `.xml`), its
/// SRDF (`srdf`) and a small convex STL (`file`).
fn scratch_root(docs: &[toml::Table]) -> PathBuf {
    let root = std::env::temp_dir().join(format!("postura-scenario-ref-{}", std::process::id()));
    let write = |rel: &str, bytes: &[u8]| {
        let p = root.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, bytes).unwrap();
    };
    for doc in docs {
        for (section, _, t) in tables_of(doc) {
            let path = |k: &str| t.get(k).and_then(toml::Value::as_str).map(str::to_string);
            match section.as_str() {
                "robot" => {
                    if let Some(u) = path("urdf").filter(|u| !u.starts_with("builtin:")) {
                        if u.ends_with(".xml") {
                            write(&u, BALL_HUMANOID_MJCF.as_bytes());
                        } else {
                            write(&u, postura_robot::humanoid::urdf().as_bytes());
                        }
                    }
                    if let Some(s) = path("srdf") {
                        write(&s, postura_robot::humanoid::srdf().as_bytes());
                    }
                }
                "object" => {
                    if let Some(f) = path("file") {
                        write(&f, &tetrahedron_stl());
                    }
                }
                _ => {}
            }
        }
    }
    root
}

#[test]
fn every_reference_block_parses_and_every_documented_key_is_used() {
    let r = read_reference();
    assert!(
        r.blocks.len() >= 8,
        "too few TOML blocks: {}",
        r.blocks.len()
    );
    let docs: Vec<toml::Table> = r
        .blocks
        .iter()
        .enumerate()
        .map(|(i, b)| {
            b.parse()
                .unwrap_or_else(|e| panic!("block {i} is not TOML: {e}\n{b}"))
        })
        .collect();
    let root = scratch_root(&docs);
    let options = ScenarioOptions {
        robots_root: Some(root.clone()),
    };
    let file = root.join("reference.toml").display().to_string();
    let mut used: BTreeMap<(String, String), BTreeSet<String>> = BTreeMap::new();
    for (i, (block, doc)) in r.blocks.iter().zip(&docs).enumerate() {
        if let Err(e) = parse_scenario(block, &file, &options) {
            panic!("block {i} does not parse: {e}\n{block}");
        }
        for (section, kind, t) in tables_of(doc) {
            let known = documented(&r, &section, &kind)
                .unwrap_or_else(|| panic!("block {i}: undocumented {section} type '{kind}'"));
            for k in t.keys() {
                assert!(
                    known.contains(k),
                    "block {i}: key `{k}` is not documented for {section} '{kind}'"
                );
                used.entry((section.clone(), kind.clone()))
                    .or_default()
                    .insert(k.clone());
            }
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    for (section, types, keys) in &r.groups {
        let in_blocks: BTreeSet<&String> = used
            .iter()
            .filter(|((s, t), _)| {
                s == section && (types.iter().all(String::is_empty) || types.contains(t))
            })
            .flat_map(|(_, k)| k)
            .collect();
        for k in keys {
            assert!(
                in_blocks.contains(k),
                "`{k}` of {section} {types:?} is used in no block of docs/scenario.md"
            );
        }
    }
}

#[test]
fn every_key_of_the_examples_is_documented() {
    let r = read_reference();
    let mut files: Vec<PathBuf> = std::fs::read_dir(repo_path("examples"))
        .expect("examples/")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.push(repo_path(
        "crates/postura-posture/src/default_scenario.toml",
    ));
    assert!(files.len() > 1);
    for f in files {
        let doc: toml::Table = std::fs::read_to_string(&f).unwrap().parse().unwrap();
        for (section, kind, t) in tables_of(&doc) {
            let known = documented(&r, &section, &kind)
                .unwrap_or_else(|| panic!("{}: undocumented {section} type '{kind}'", f.display()));
            for k in t.keys() {
                assert!(
                    known.contains(k),
                    "{}: key `{k}` is not documented for {section} '{kind}'",
                    f.display()
                );
            }
        }
    }
}

/// The keys the reader accepts in a table, from its error for an unknown key in it.
fn accepted_keys(text_with_unknown_key: &str) -> BTreeSet<String> {
    let err = parse_scenario(text_with_unknown_key, "s.toml", &ScenarioOptions::default())
        .expect_err("an unknown key is an error")
        .to_string();
    let rest = err
        .split_once("unknown field `zz_unknown`, expected")
        .unwrap_or_else(|| panic!("not an unknown-field error: {err}"))
        .1;
    rest.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

#[test]
fn documented_keys_are_exactly_the_accepted_keys() {
    let r = read_reference();
    let robot = "[[robot]]\nname = \"h\"\nurdf = \"builtin:humanoid\"\n";
    let cases = [
        ("top", "zz_unknown = 1\n".to_string()),
        ("solver", "[solver]\nzz_unknown = 1\n".into()),
        ("robot", "[[robot]]\nzz_unknown = 1\n".into()),
        (
            "robot.initial_base",
            "[[robot]]\ninitial_base = { zz_unknown = 1 }\n".into(),
        ),
        ("object", format!("{robot}[[object]]\nzz_unknown = 1\n")),
        ("contact", format!("{robot}[[contact]]\nzz_unknown = 1\n")),
        ("task", format!("{robot}[[task]]\nzz_unknown = 1\n")),
        ("cost", format!("{robot}[[cost]]\nzz_unknown = 1\n")),
    ];
    let mut checked = BTreeSet::new();
    for (section, text) in &cases {
        let accepted = accepted_keys(text);
        let documented = r.section_keys(section);
        assert!(!accepted.is_empty(), "{section}: no accepted keys read");
        let undocumented: Vec<_> = accepted.difference(&documented).collect();
        let unknown: Vec<_> = documented.difference(&accepted).collect();
        assert!(
            undocumented.is_empty() && unknown.is_empty(),
            "{section}: accepted but not in docs/scenario.md: {undocumented:?}; \
             documented but not accepted: {unknown:?}"
        );
        checked.insert(section.to_string());
    }
    // A fallback is read as a [solver] table (its own `fallback` is refused later).
    let fallback = accepted_keys("[[solver.fallback]]\nzz_unknown = 1\n");
    assert_eq!(fallback, r.section_keys("solver"), "[[solver.fallback]]");
    let sections: BTreeSet<String> = r.tables.keys().map(|(s, _)| s.clone()).collect();
    assert_eq!(sections, checked, "every documented section is checked");
}

/// A value of `key` as some reference block writes it in a `section` table.
fn sample_value(r: &Reference, section: &str, key: &str) -> Option<toml::Value> {
    r.blocks.iter().find_map(|b| {
        let doc: toml::Table = toml::from_str(b).ok()?;
        tables_of(&doc)
            .into_iter()
            .filter(|(s, _, _)| s == section)
            .find_map(|(_, _, t)| t.get(key).cloned())
    })
}

#[test]
fn a_key_of_another_type_is_refused() {
    let r = read_reference();
    let base = "[[robot]]\nname = \"h\"\nurdf = \"builtin:humanoid\"\n\
                [[object]]\nname = \"ground\"\ntype = \"plane\"\npoint = [0, 0, 0]\nnormal = [0, 0, 1]\n\
                [[contact]]\nname = \"left_foot\"\nlink = \"left_sole\"\ntype = \"planar\"\n\
                surface = \"ground\"\nsole = [0.1, 0.05]\n";
    let mut refused = 0;
    for section in ["contact", "task", "cost"] {
        for kind in r.types(section) {
            let own = documented(&r, section, &kind).unwrap();
            for key in r.section_keys(section).difference(&own) {
                let value = sample_value(&r, section, key)
                    .unwrap_or_else(|| panic!("no sample of {section}.{key}"));
                let named = if section == "contact" {
                    "name = \"c\"\nlink = \"right_hand\"\n"
                } else {
                    ""
                };
                let text =
                    format!("{base}[[{section}]]\n{named}type = \"{kind}\"\n{key} = {value}\n");
                let err = parse_scenario(&text, "s.toml", &ScenarioOptions::default())
                    .expect_err(&format!("{section} '{kind}' with `{key}`"))
                    .to_string();
                assert!(
                    err.contains(&format!(".{key}: does not apply to a '{kind}' {section}")),
                    "{section} '{kind}' with `{key}`: {err}"
                );
                refused += 1;
            }
        }
    }
    assert!(refused > 20, "{refused} cases");
}
