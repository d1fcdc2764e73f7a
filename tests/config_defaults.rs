//! A run config's defaults are written in the code once (the `Default` impls and serde's
//! defaults); the field docs and the table of keys in docs/guide.md say them again for readers, and
//! these tests check, key by key, that both say what the code does.

use swarm_bench::train::TrainParams;
use toml::Value;

/// A config that sets only the keys without a default.
const MINIMAL: &str =
    "[env]\nkind = \"swarm\"\n[env.scenario]\ntask = \"assemble\"\n[env.scenario.agents]\ncount = \
        2\n[[env.scenario.objects]]\nshape = \"square\"\ncount = 1\n";

/// Every key of [`MINIMAL`] with `overrides`, as the code fills it in and writes it back (keys at
/// their default that the run folder's `config.toml` leaves out are absent).
fn defaults(overrides: &[String]) -> toml::Table {
    let params = TrainParams::from_toml(MINIMAL, overrides).expect("the minimal config parses");
    toml::Table::try_from(&params).expect("configs serialise")
}

/// The value at a dotted key (`[[env.scenario.objects]] kind` is the first object's `kind`);
/// `None` when the key is absent (an unset option).
fn lookup<'a>(table: &'a toml::Table, key: &str) -> Option<&'a Value> {
    let key = key.replace("[[env.scenario.objects]] ", "env.scenario.objects.0.");
    let mut parts = key.split('.');
    let mut cur = table.get(parts.next()?)?;
    for p in parts {
        cur = match (cur, p.parse::<usize>()) {
            (Value::Array(a), Ok(i)) => a.get(i)?,
            (Value::Table(t), _) => t.get(p)?,
            _ => return None,
        };
    }
    Some(cur)
}

/// Splits a cell at commas outside brackets and quotes.
fn split_cell(cell: &str) -> Vec<String> {
    let (mut parts, mut cur, mut depth, mut quoted) = (Vec::new(), String::new(), 0, false);
    for c in cell.chars() {
        match c {
            '"' => quoted = !quoted,
            '[' if !quoted => depth += 1,
            ']' if !quoted => depth -= 1,
            ',' if depth == 0 && !quoted => {
                parts.push(cur.trim().to_string());
                cur.clear();
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    parts.push(cur.trim().to_string());
    parts
}

/// The guide's `(key, default)` pairs: a cell of several keys shares the first one's table
/// (`trpo.max_kl`, `cg_iters` is `trpo.cg_iters`).
fn guide_rows() -> Vec<(String, String)> {
    let guide = include_str!("../docs/guide.md");
    let start = guide
        .find("| key | default | meaning |")
        .expect("docs/guide.md has the table of config keys");
    let mut rows = Vec::new();
    for line in guide[start..].lines().skip(2).take_while(|l| l.starts_with('|')) {
        let cells: Vec<&str> = line.trim_matches('|').split(" | ").map(str::trim).collect();
        let keys: Vec<String> =
            split_cell(cells[0]).iter().map(|k| k.trim_matches('`').to_string()).collect();
        let values = split_cell(cells[1]);
        if values == ["-"] {
            // keys without a default: the config must set them
            continue;
        }
        assert_eq!(
            keys.len(),
            values.len(),
            "guide row {line:?}: {} keys, {} defaults",
            keys.len(),
            values.len()
        );
        let prefix = keys[0].rsplit_once('.').map_or(String::new(), |(p, _)| format!("{p}."));
        for (i, (k, v)) in keys.iter().zip(values).enumerate() {
            let key = if i == 0 || k.contains('.') { k.clone() } else { format!("{prefix}{k}") };
            rows.push((key, v));
        }
    }
    rows
}

/// A default of the guide as a TOML value: backticks stripped, `unset` is none.
fn guide_value(text: &str) -> Option<Value> {
    let t = text.trim_matches('`');
    if t.starts_with("unset") {
        return None;
    }
    let table: toml::Table = toml::from_str(&format!("v = {t}"))
        .unwrap_or_else(|e| panic!("guide default {text:?}: {e}"));
    table.get("v").cloned()
}

/// The same value, allowing a one-element list for its element (a pooling list is written as
/// one pooling) and an integer for the float it is.
fn same(guide: &Value, code: &Value) -> bool {
    match (guide, code) {
        (r, Value::Array(a)) if !matches!(r, Value::Array(_)) && a.len() == 1 => same(r, &a[0]),
        (Value::Integer(i), Value::Float(f)) => *i as f64 == *f,
        (r, c) => r == c,
    }
}

/// Whether the default written as `text` is the code's for `key` (in `table`, the defaults).
fn states_the_default(table: &toml::Table, key: &str, text: &str) -> Result<(), String> {
    let code = lookup(table, key);
    let ok = match (guide_value(text), code) {
        (None, None) => true,
        // an empty list is not written; nor is a key at its default, so setting it to the
        // written value must leave it out too
        (Some(Value::Array(a)), None) => a.is_empty(),
        (Some(_), None) => {
            lookup(&defaults(&[format!("{key}={}", text.trim_matches('`'))]), key).is_none()
        }
        (Some(r), Some(c)) => same(&r, c),
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{key}: {text} is written, the code has {}",
            code.map_or("nothing".into(), |c| c.to_string())
        ))
    }
}

/// `(key, default)` of every field of `structure` in `source` whose doc ends in `Default X.`;
/// fields without one are listed in the second vector.
fn documented(source: &str, structure: &str, prefix: &str) -> (Vec<(String, String)>, Vec<String>) {
    let start = source
        .find(&format!("pub struct {structure} {{"))
        .unwrap_or_else(|| panic!("no struct {structure}"));
    let (mut found, mut missing, mut doc) = (Vec::new(), Vec::new(), String::new());
    for line in source[start..].lines().skip(1).take_while(|l| !l.starts_with('}')) {
        let t = line.trim();
        if let Some(d) = t.strip_prefix("///") {
            doc.push(' ');
            doc.push_str(d.trim());
        } else if let Some(field) =
            t.strip_prefix("pub ").and_then(|f| f.split_once(':')).map(|(n, _)| n)
        {
            let key = format!("{prefix}{field}");
            match doc.rfind(" Default ") {
                Some(i) => found.push((key, doc[i + 9..].trim().trim_end_matches('.').to_string())),
                None => missing.push(key),
            }
            doc.clear();
        }
    }
    (found, missing)
}

#[test]
fn every_field_doc_states_the_default_of_the_code() {
    let table = defaults(&[]);
    let sources = [
        (include_str!("../swarm-bench/src/train/config.rs"), "TrainParams", ""),
        (include_str!("../swarm-bench/src/train/config.rs"), "NetworkConfig", "network."),
        (include_str!("../swarm-bench/src/rl/trpo/config.rs"), "TrpoParams", "trpo."),
    ];
    let mut wrong = Vec::new();
    let mut checked = 0;
    for (source, structure, prefix) in sources {
        let (found, missing) = documented(source, structure, prefix);
        // the tables of a run config have no default of their own
        wrong.extend(
            missing
                .into_iter()
                .filter(|k| !["env", "network", "trpo"].contains(&k.as_str()))
                .map(|k| format!("{k}: no default in its doc")),
        );
        for (key, text) in found {
            checked += 1;
            if let Err(e) = states_the_default(&table, &key, &text) {
                wrong.push(e);
            }
        }
    }
    assert!(checked > 30, "{checked} field docs");
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn the_guide_table_states_every_default_of_the_code() {
    let table = defaults(&[]);
    let rows = guide_rows();
    assert!(rows.len() > 30, "{} rows", rows.len());
    let wrong: Vec<String> =
        rows.iter().filter_map(|(key, text)| states_the_default(&table, key, text).err()).collect();
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}
