//! Seeded mutations of a corpus entry: byte flips, truncation, insertions, and edits of numeric
//! fields to boundary values (the values where sizes overflow, wrap or stop being finite).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Boundary values written over numeric fields of text inputs (TOML, JSON, CSV, safetensors
/// headers): zero and one, the powers where 32- and 64-bit sizes wrap, `usize::MAX`, values
/// that overflow f32, NaN, infinities and negatives.
pub const BOUNDARY_TEXT: [&str; 26] = [
    "0",
    "1",
    "2",
    "-1",
    "2147483648",
    "4294967295",
    "4294967296",
    "4611686018427387904",
    "9223372036854775806",
    "9223372036854775807",
    "9223372036854775808",
    "9223372036854775809",
    "9223372036854775810",
    "18446744073709551615",
    "1000000000",
    "100000",
    "nan",
    "inf",
    "-inf",
    "NaN",
    "1e39",
    "3e38",
    "-1e308",
    "1e308",
    "1e-320",
    "0.0",
];

/// The same boundaries as little-endian integers, for binary fields.
pub const BOUNDARY_INT: [u64; 12] = [
    0,
    1,
    2,
    u64::MAX,
    1 << 31,
    (1 << 32) - 1,
    1 << 32,
    1 << 62,
    (1 << 63) - 1,
    1 << 63,
    (1 << 63) + 1,
    1_000_000_000,
];

/// The `index`-th input of a campaign: the corpus entries themselves first (the seed corpus and
/// the known repros run unchanged), then mutants of them, each fixed by `(seed, index)` alone so
/// that a child process can rebuild any input from its number.
pub fn input(corpus: &[Vec<u8>], seed: u64, index: usize) -> Vec<u8> {
    if index < corpus.len() {
        return corpus[index].clone();
    }
    let mut rng =
        ChaCha8Rng::seed_from_u64(seed ^ (index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let mut x = corpus[rng.random_range(0..corpus.len())].clone();
    for _ in 0..rng.random_range(1..=3) {
        mutate(&mut x, corpus, &mut rng);
    }
    x
}

fn mutate(x: &mut Vec<u8>, corpus: &[Vec<u8>], rng: &mut impl Rng) {
    match rng.random_range(0..11) {
        // numeric edits are the most productive for text formats: weight them up
        0..=3 => {
            if !edit_number(x, rng) {
                flip(x, rng)
            }
        }
        4 => flip(x, rng),
        5 => {
            let cut = rng.random_range(0..=x.len());
            x.truncate(cut);
        }
        6 => {
            let at = rng.random_range(0..=x.len());
            let v = BOUNDARY_INT[rng.random_range(0..BOUNDARY_INT.len())];
            let width = [1, 2, 4, 8][rng.random_range(0..4)];
            let end = (at + width).min(x.len());
            let bytes = v.to_le_bytes();
            x.splice(at..end, bytes[..width].iter().copied());
        }
        7 => {
            if !x.is_empty() {
                let a = rng.random_range(0..x.len());
                let b = rng.random_range(a..=x.len().min(a + 64));
                x.drain(a..b);
            }
        }
        8 => {
            // a piece of another entry (a valid key or section in an unexpected place)
            let other = &corpus[rng.random_range(0..corpus.len())];
            if !other.is_empty() {
                let a = rng.random_range(0..other.len());
                let b = rng.random_range(a..=other.len().min(a + 48));
                let at = rng.random_range(0..=x.len());
                x.splice(at..at, other[a..b].iter().copied());
            }
        }
        9 => {
            // a one-byte varint (a small count or index in postcard) made a boundary value
            let small: Vec<usize> = (0..x.len()).filter(|&i| x[i] < 0x80).collect();
            if let Some(&at) = small.get(rng.random_range(0..small.len().max(1))) {
                let v =
                    [20, 198, 100_000, 1 << 32, (1 << 63) - 1, u64::MAX][rng.random_range(0..6)];
                x.splice(at..=at, varint(v));
            }
        }
        _ => {
            let at = rng.random_range(0..=x.len());
            let mut b = [0u8; 4];
            rng.fill_bytes(&mut b);
            x.splice(at..at, b.iter().copied());
        }
    }
}

/// The LEB128 varint of `v`, as postcard writes integers.
fn varint(mut v: u64) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return out;
        }
        out.push(b | 0x80);
    }
}

fn flip(x: &mut [u8], rng: &mut impl Rng) {
    if !x.is_empty() {
        let i = rng.random_range(0..x.len());
        x[i] ^= 1 << rng.random_range(0..8);
    }
}

/// Replaces one number (a run of digits with its sign, point and exponent) by a boundary value.
fn edit_number(x: &mut Vec<u8>, rng: &mut impl Rng) -> bool {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < x.len() {
        if x[i].is_ascii_digit() {
            let mut a = i;
            if a > 0 && x[a - 1] == b'-' {
                a -= 1;
            }
            let mut b = i;
            while b < x.len()
                && (x[b].is_ascii_digit()
                    || x[b] == b'.'
                    || x[b] == b'e'
                    || x[b] == b'E'
                    || x[b] == b'+')
            {
                b += 1;
            }
            spans.push((a, b));
            i = b;
        } else {
            i += 1;
        }
    }
    if spans.is_empty() {
        return false;
    }
    let (a, b) = spans[rng.random_range(0..spans.len())];
    let v = BOUNDARY_TEXT[rng.random_range(0..BOUNDARY_TEXT.len())];
    x.splice(a..b, v.bytes());
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_are_fixed_by_seed_and_index_and_start_with_the_corpus() {
        let corpus = vec![b"a = 12\nb = [1, 2]\n".to_vec(), b"x".to_vec()];
        assert_eq!(input(&corpus, 5, 0), corpus[0]);
        assert_eq!(input(&corpus, 5, 1), corpus[1]);
        assert_eq!(input(&corpus, 5, 17), input(&corpus, 5, 17));
        let distinct: std::collections::BTreeSet<Vec<u8>> =
            (2..200).map(|i| input(&corpus, 5, i)).collect();
        assert!(distinct.len() > 100, "{}", distinct.len());
        assert!(distinct.iter().any(|x| x.windows(19).any(|w| w == b"9223372036854775807")));
    }
}
