//! The configuration parsers fuzzed with a million mutated files (a
//! property test, seeded so a failure reproduces): the scenario
//! (`--scenario FILE`), the command guard's limits (`motor-io`'s
//! `[limits]`) and the calibration file. Mutations: bytes flipped, dropped
//! and inserted, lines dropped and duplicated, values replaced by extremes
//! (NaN, infinities, huge, negative, wrong types), keys misspelt. No input
//! panics; a rejected file's error names what was mutated: the field by its
//! full path (with the fields its range follows from), or for a parse
//! error the line where the parser meets the mutation; an accepted file is
//! valid and round-trips.

use eval::calibration_file::CalibrationFile;
use eval::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

const EXTREMES: [&str; 12] = [
    "nan",
    "inf",
    "-inf",
    "1e999",
    "-1e308",
    "0",
    "-1",
    "18446744073709551616",
    "\"text\"",
    "[]",
    "{}",
    "true",
];

/// One line of a TOML document: where it came from in the original, and the
/// full path of what it holds (the key of a `key = value` line or of the
/// multi-line array it is in, the table of a header).
#[derive(Debug, Clone)]
struct Line {
    text: String,
    /// Its index in the original text.
    id: usize,
    path: String,
    /// The original lines its value spans (a multi-line array's key line to
    /// its closing bracket), and the header of its table.
    span: std::ops::RangeInclusive<usize>,
    header: Option<usize>,
    mutated: bool,
}

/// The lines of `text` with their paths (`calibration.dofs[0].servo.damping`:
/// an array of tables counts its elements).
fn lines_with_paths(text: &str) -> Vec<Line> {
    let mut table = String::new();
    let mut header = None;
    let mut parent_header = None;
    let mut headers: HashMap<String, usize> = HashMap::new();
    let mut elements: HashMap<String, usize> = HashMap::new();
    let mut array: Option<(String, usize)> = None;
    let mut lines: Vec<Line> = vec![];
    for (id, l) in text.lines().enumerate() {
        let t = l.trim();
        let mut span = id..=id;
        let path = if let Some((key, from)) = array.clone() {
            if t.starts_with(']') && !t.starts_with("],") {
                array = None;
                for line in &mut lines[from..] {
                    line.span = from..=id;
                }
            }
            span = from..=id;
            key
        } else if let Some((name, array)) = header_name(t) {
            let n = elements.get(name).copied().unwrap_or(0);
            table = match array {
                true => format!("{}[{n}]", resolved(name, &elements, true)),
                false => resolved(name, &elements, false),
            };
            if array {
                elements.insert(name.to_string(), n + 1);
            }
            // A missing or repeated table is reported at the header of
            // the table it is in.
            parent_header = table
                .rsplit_once('.')
                .and_then(|(parent, _)| headers.get(parent).copied());
            headers.insert(table.clone(), id);
            header = Some(id);
            table.clone()
        } else if let Some((key, value)) = t.split_once(" = ") {
            let path = match table.as_str() {
                "" => key.to_string(),
                table => format!("{table}.{key}"),
            };
            if value.starts_with('[') && !value.ends_with(']') {
                array = Some((path.clone(), id));
            }
            path
        } else {
            table.clone()
        };
        let is_header = header == Some(id);
        lines.push(Line {
            text: l.to_string(),
            id,
            path,
            span,
            header: if is_header { parent_header } else { header },
            mutated: false,
        });
    }
    lines
}

/// The table a header line opens, and whether it is an element of an
/// array of tables.
fn header_name(line: &str) -> Option<(&str, bool)> {
    if let Some(name) = line.strip_prefix("[[").and_then(|t| t.strip_suffix("]]")) {
        return Some((name, true));
    }
    let name = line.strip_prefix('[').and_then(|t| t.strip_suffix(']'))?;
    // A line of a multi-line array is no header.
    (!name.is_empty() && !name.contains([',', '[', ']'])).then_some((name, false))
}

/// Header `name` with each array of tables on its way given its current
/// element (`calibration.dofs.servo` in the first dof is
/// `calibration.dofs[0].servo`); `opening` for a new element of `name`.
fn resolved(name: &str, elements: &HashMap<String, usize>, opening: bool) -> String {
    let parts: Vec<&str> = name.split('.').collect();
    let mut out = String::new();
    for (i, part) in parts.iter().enumerate() {
        if i > 0 {
            out.push('.');
        }
        out.push_str(part);
        let last = i + 1 == parts.len();
        if let Some(&n) = elements
            .get(&parts[..=i].join("."))
            .filter(|_| !(last && opening))
        {
            out.push_str(&format!("[{}]", n.saturating_sub(1)));
        }
    }
    out
}

/// What the mutations touched, so that a rejection can be checked for
/// naming it: the full paths of the fields changed, removed or repeated,
/// and the (1-based) lines of the mutated text where a parser finds them.
#[derive(Debug, Default)]
struct Touched {
    paths: Vec<String>,
    lines: Vec<usize>,
}

/// `text` with one to three random mutations, and what they touched.
fn mutate(text: &str, rng: &mut ChaCha8Rng) -> (String, Touched) {
    let mut lines = lines_with_paths(text);
    let mut touched_ids: Vec<usize> = vec![];
    let mut paths = vec![];
    for _ in 0..rng.gen_range(1..4) {
        if lines.is_empty() {
            break;
        }
        let i = rng.gen_range(0..lines.len());
        paths.push(lines[i].path.clone());
        let line = &lines[i];
        // A value not closed is found on the next line that holds
        // anything.
        let end = *line.span.end();
        let after = lines
            .iter()
            .find(|l| l.id > end && !l.text.trim().is_empty())
            .map(|l| l.id);
        touched_ids.extend(line.span.clone().chain(after).chain(line.header));
        if header_name(line.text.trim()).is_some() {
            // A table's header gone or broken: its fields and sub-tables
            // are where a parser misses it.
            let within = |p: &str| p.starts_with(&format!("{}.", line.path));
            touched_ids.extend(lines.iter().filter(|l| within(&l.path)).map(|l| l.id));
        }
        match rng.gen_range(0..7) {
            0 => {
                // Where a line was, its neighbours are where a parser
                // misses it.
                let id = lines.remove(i).id;
                touched_ids.extend([id.saturating_sub(1), id + 1]);
                continue;
            }
            1 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            2 => {
                // A value replaced by an extreme.
                if let Some((key, _)) = lines[i].text.split_once(" = ") {
                    let v = EXTREMES[rng.gen_range(0..EXTREMES.len())];
                    lines[i].text = format!("{key} = {v}");
                }
            }
            3 => {
                // A key misspelt.
                if let Some((key, value)) = lines[i].text.split_once(" = ") {
                    lines[i].text = format!("{key}x = {value}");
                }
            }
            _ => {
                // A byte flipped, dropped or inserted.
                let mut bytes = lines[i].text.clone().into_bytes();
                let at = rng.gen_range(0..=bytes.len());
                match (rng.gen_range(0..3), at < bytes.len()) {
                    (0, true) => bytes[at] ^= 1 << rng.gen_range(0..7),
                    (1, true) => {
                        bytes.remove(at);
                    }
                    _ => bytes.insert(at, rng.gen_range(0x20..0x7f)),
                }
                lines[i].text = String::from_utf8_lossy(&bytes).into_owned();
            }
        }
        lines[i].mutated = true;
    }
    let lines_touched = (1..=lines.len())
        .filter(|&n| lines[n - 1].mutated || touched_ids.contains(&lines[n - 1].id))
        .collect();
    let text = lines
        .iter()
        .map(|l| l.text.as_str())
        .collect::<Vec<_>>()
        .join("\n");
    (
        text,
        Touched {
            paths,
            lines: lines_touched,
        },
    )
}

/// A rejection names what was mutated: a touched field by its full path,
/// or, for a check across the fields of a table, the table by its path and
/// the field by its key; or a line of a touched field (a parse error).
fn names_the_mutation(error: &str, touched: &Touched) -> bool {
    let line_named = |n: &usize| {
        error
            .match_indices(&format!("line {n}"))
            .any(|(at, m)| !error[at + m.len()..].starts_with(|c: char| c.is_ascii_digit()))
    };
    touched.lines.iter().any(line_named)
        || touched
            .paths
            .iter()
            .filter(|p| !p.is_empty())
            .any(|p| error.contains(p.as_str()) || names_key_of_table(error, p))
}

/// Whether `error` says `table: ... key ...` for `path` = `table.key`, with
/// the key a word of its own; or, as TOML's parser does, "key `key` in
/// table `table`" (the table without its elements' indices).
fn names_key_of_table(error: &str, path: &str) -> bool {
    let unindexed = |p: &str| -> String {
        let mut depth = 0;
        p.chars()
            .filter(|&c| {
                depth += i32::from(c == '[') - i32::from(c == ']');
                depth == 0 && c != ']'
            })
            .collect()
    };
    let parsers = unindexed(path);
    if let Some((table, key)) = parsers.rsplit_once('.') {
        if error.contains(&format!("key `{key}` in table `{table}`")) {
            return true;
        }
    }
    let Some((table, key)) = path.rsplit_once('.') else {
        return false;
    };
    let word = |text: &str| {
        text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .any(|w| w == key)
    };
    let across = error
        .split_once(&format!("{table}: "))
        .is_some_and(|(_, rest)| word(rest));
    across
}

/// Runs `cases` mutations of `text` through `parse` on both cores;
/// returns (accepted, rejected).
fn fuzz<T: PartialEq + std::fmt::Debug, E: std::fmt::Display + std::fmt::Debug>(
    text: &str,
    cases: u64,
    seed: u64,
    parse: impl Fn(&str) -> Result<T, E> + Sync,
    round_trip: impl Fn(&T) -> String + Sync,
) -> (u64, u64) {
    let threads = 2;
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (parse, round_trip) = (&parse, &round_trip);
                scope.spawn(move || {
                    let mut rng = ChaCha8Rng::seed_from_u64(seed + t);
                    let (mut accepted, mut rejected) = (0, 0);
                    for _ in 0..cases / threads {
                        let (input, touched) = mutate(text, &mut rng);
                        match parse(&input) {
                            Ok(value) => {
                                accepted += 1;
                                match parse(&round_trip(&value)) {
                                    Ok(again) => {
                                        assert_eq!(again, value, "round trip of:\n{input}")
                                    }
                                    Err(e) => panic!("round trip of:\n{input}: {e}"),
                                }
                            }
                            Err(e) => {
                                rejected += 1;
                                assert!(
                                    names_the_mutation(&e.to_string(), &touched),
                                    "{e} does not name {touched:?} in:\n{input}"
                                );
                            }
                        }
                    }
                    (accepted, rejected)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap())
            .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
    })
}

#[test]
fn a_million_mutated_configuration_files_never_panic_and_every_rejection_names_the_mutation() {
    let scenario = toml::to_string(&Scenario::paper()).unwrap();
    let (accepted, rejected) = fuzz(&scenario, 700_000, 1, Scenario::from_toml, |s| {
        toml::to_string(s).unwrap()
    });
    eprintln!("scenario: {accepted} accepted, {rejected} rejected");
    assert!(accepted > 10_000 && rejected > 100_000);

    let limits = toml::to_string(&guard::Limits::default()).unwrap();
    let parse_limits = |text: &str| -> Result<guard::Limits, String> {
        let l: guard::Limits = toml::from_str(text).map_err(|e| format!("limits: {e}"))?;
        l.validate().map_err(|e| e.to_string())?;
        Ok(l)
    };
    let (accepted, rejected) = fuzz(&limits, 290_000, 2, parse_limits, |l| {
        toml::to_string(l).unwrap()
    });
    eprintln!("guard limits: {accepted} accepted, {rejected} rejected");
    assert!(accepted > 1_000 && rejected > 100_000);

    let calibration = CalibrationFile::from_toml(ads::calibration::SHIPPED_SIM_TOML)
        .unwrap()
        .to_toml();
    let (accepted, rejected) = fuzz(
        &calibration,
        10_000,
        3,
        CalibrationFile::from_toml,
        CalibrationFile::to_toml,
    );
    eprintln!("calibration file: {accepted} accepted, {rejected} rejected");
    assert!(accepted > 100 && rejected > 1_000);
}
