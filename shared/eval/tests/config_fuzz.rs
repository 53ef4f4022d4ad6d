//! The configuration parsers fuzzed with a million mutated files (a
//! property test, seeded so a failure reproduces): the scenario
//! (`--scenario FILE`), the command guard's limits (`motor-io`'s
//! `[limits]`) and the calibration file. Mutations: bytes flipped, dropped
//! and inserted, lines dropped and duplicated, values replaced by extremes
//! (NaN, infinities, huge, negative, wrong types), keys misspelt. No input
//! panics; a rejected file's error says where (a line, or the field and its
//! value); an accepted one is valid and round-trips.

use eval::calibration_file::CalibrationFile;
use eval::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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

/// `text` with one to three random mutations.
fn mutate(text: &str, rng: &mut ChaCha8Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..rng.gen_range(1..4) {
        if lines.is_empty() {
            break;
        }
        let i = rng.gen_range(0..lines.len());
        match rng.gen_range(0..7) {
            0 => {
                lines.remove(i);
            }
            1 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            2 => {
                // A value replaced by an extreme.
                if let Some((key, _)) = lines[i].split_once(" = ") {
                    let v = EXTREMES[rng.gen_range(0..EXTREMES.len())];
                    lines[i] = format!("{key} = {v}");
                }
            }
            3 => {
                // A key misspelt.
                if let Some((key, value)) = lines[i].split_once(" = ") {
                    lines[i] = format!("{key}x = {value}");
                }
            }
            _ => {
                // A byte flipped, dropped or inserted.
                let mut bytes = lines[i].clone().into_bytes();
                let at = rng.gen_range(0..=bytes.len());
                match (rng.gen_range(0..3), at < bytes.len()) {
                    (0, true) => bytes[at] ^= 1 << rng.gen_range(0..7),
                    (1, true) => {
                        bytes.remove(at);
                    }
                    _ => bytes.insert(at, rng.gen_range(0x20..0x7f)),
                }
                lines[i] = String::from_utf8_lossy(&bytes).into_owned();
            }
        }
    }
    lines.join("\n")
}

/// The keys of a TOML document (`key = value` lines).
fn keys(text: &str) -> Vec<String> {
    let mut keys: Vec<String> = text
        .lines()
        .filter_map(|l| l.split_once(" = "))
        .map(|(k, _)| k.trim().to_string())
        .filter(|k| !k.is_empty())
        .collect();
    keys.sort();
    keys.dedup();
    keys
}

/// A rejection says where: a line of the file, or a field by name.
fn says_where(error: &str, keys: &[String]) -> bool {
    error.contains("line ") || keys.iter().any(|k| error.contains(k.as_str()))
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
    let keys = keys(text);
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (parse, round_trip, keys) = (&parse, &round_trip, &keys);
                scope.spawn(move || {
                    let mut rng = ChaCha8Rng::seed_from_u64(seed + t);
                    let (mut accepted, mut rejected) = (0, 0);
                    for _ in 0..cases / threads {
                        let input = mutate(text, &mut rng);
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
                                assert!(says_where(&e.to_string(), keys), "{e:?} for:\n{input}");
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
fn a_million_mutated_configuration_files_never_panic_and_every_rejection_says_where() {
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
