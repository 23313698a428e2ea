//! Property test of the case-file path: arbitrary mutations of a good case
//! and arbitrary `--set` overrides never panic; they load or give an error
//! whose message names a position, a key or `--set`.

use granflow_config::{load_case, KNOWN_KEYS};

const GOOD: &str = include_str!("../../../tests/fixtures/cases/good/linear-small.toml");

/// SplitMix64: a tiny deterministic generator for the mutations.
struct Mix(u64);
impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

const PIECES: &[&str] = &[
    "=",
    "[",
    "]",
    "{",
    "}",
    "\"",
    ",",
    ".",
    "\n",
    "#",
    "-",
    "0",
    "1e400",
    "nan",
    "inf",
    "-inf",
    "true",
    "[flow]",
    "[[run]]",
    "solid_fraction = 0.9",
    "law = \"power\"",
    "1e-300",
    "\u{0}",
    "é",
    "0x10",
    "'''",
    "=\n=",
    "dt = { contact_time_fraction = 1 }",
];

fn mutate(rng: &mut Mix, text: &str) -> String {
    let mut bytes: Vec<char> = text.chars().collect();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(bytes.len() + 1);
        match rng.below(3) {
            0 if !bytes.is_empty() => {
                let end = (at + 1 + rng.below(8)).min(bytes.len());
                bytes.drain(at.min(bytes.len())..end);
            }
            1 => {
                let piece = PIECES[rng.below(PIECES.len())];
                for (k, c) in piece.chars().enumerate() {
                    bytes.insert((at + k).min(bytes.len()), c);
                }
            }
            _ => {
                if at < bytes.len() {
                    bytes[at] = char::from_u32(32 + rng.below(95) as u32).unwrap();
                }
            }
        }
    }
    bytes.into_iter().collect()
}

#[test]
fn mutated_case_files_never_panic() {
    let mut rng = Mix(2026);
    let (mut ok, mut bad) = (0, 0);
    for _ in 0..3000 {
        let text = mutate(&mut rng, GOOD);
        match load_case(&text, "fuzz.toml", &[]) {
            Ok(case) => {
                ok += 1;
                // Building the spec must not panic either.
                let _ = case.to_spec();
            }
            Err(e) => {
                bad += 1;
                let msg = e.to_string();
                assert!(msg.starts_with("fuzz.toml"), "{msg}");
                assert!(!msg.contains('\n'), "one line: {msg}");
            }
        }
    }
    println!("{ok} loaded, {bad} rejected");
    assert!(bad > 1000, "the mutations should mostly break the file");
}

#[test]
fn arbitrary_overrides_never_panic() {
    let mut rng = Mix(7);
    let values = [
        "0",
        "-1",
        "1e400",
        "nan",
        "\"x\"",
        "[1, 2]",
        "{ a = 1 }",
        "true",
        "",
        "=",
        "0.5",
    ];
    for _ in 0..2000 {
        let key = if rng.below(4) == 0 {
            "no.such.key".to_string()
        } else {
            KNOWN_KEYS[rng.below(KNOWN_KEYS.len())].to_string()
        };
        let set = format!("{key}={}", values[rng.below(values.len())]);
        if let Ok(case) = load_case(GOOD, "good.toml", &[set]) {
            let _ = case.to_spec();
        }
    }
}
