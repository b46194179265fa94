//! The one seed-mutation engine of the fuzz targets (feature `fuzz`, for tests): every parser of an outside
//! input is fed its real seed files edited — truncated, bytes flipped, set, inserted or removed, crossed over with
//! another seed — or arbitrary bytes. Here, in the lowest crate the tests already link, so it is written once.

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, FileFailurePersistence};

/// A fuzz target's runner: `cases` cases, failures kept beside the test's source (`regressions/`) so that a found
/// case is replayed first next time.
pub fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("regressions"))),
        ..Config::default()
    }
}

/// One edit of a seed; positions are indices into whatever the input is at that point.
#[derive(Debug, Clone)]
pub enum Edit {
    Truncate(Index),
    Flip(Index, u8),
    Set(Index, u8),
    Insert(Index, Vec<u8>),
    Remove(Index, Index),
    /// Replace everything from here with the tail of another seed (cross-over).
    Splice(Index, Index, Index),
}

/// One random edit.
pub fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        any::<Index>().prop_map(Edit::Truncate),
        (any::<Index>(), 1u8..=255).prop_map(|(i, b)| Edit::Flip(i, b)),
        (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Edit::Set(i, b)),
        (any::<Index>(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(i, b)| Edit::Insert(i, b)),
        (any::<Index>(), any::<Index>()).prop_map(|(i, n)| Edit::Remove(i, n)),
        (any::<Index>(), any::<Index>(), any::<Index>())
            .prop_map(|(a, s, b)| Edit::Splice(a, s, b)),
    ]
}

/// `edits` applied in order to seed `seed`.
pub fn apply(seeds: &[Vec<u8>], seed: &Index, edits: &[Edit]) -> Vec<u8> {
    let mut b = seed.get(seeds).clone();
    for e in edits {
        let at = |i: &Index, len: usize| if len == 0 { 0 } else { i.index(len + 1) };
        match e {
            Edit::Truncate(i) => b.truncate(at(i, b.len())),
            Edit::Flip(i, x) if !b.is_empty() => {
                let k = i.index(b.len());
                b[k] ^= x;
            }
            Edit::Set(i, x) if !b.is_empty() => {
                let k = i.index(b.len());
                b[k] = *x;
            }
            Edit::Insert(i, x) => {
                let k = at(i, b.len());
                b.splice(k..k, x.iter().copied());
            }
            Edit::Remove(i, n) if !b.is_empty() => {
                let k = i.index(b.len());
                let end = (k + n.index(64) + 1).min(b.len());
                b.drain(k..end);
            }
            Edit::Splice(a, s, o) => {
                let other = s.get(seeds);
                let k = at(a, b.len());
                b.truncate(k);
                b.extend_from_slice(&other[at(o, other.len()).min(other.len())..]);
            }
            _ => {}
        }
    }
    b
}

/// A mutated seed or, one time in four, arbitrary bytes.
pub fn input(seeds: Vec<Vec<u8>>, max_arbitrary: usize) -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        3 => (any::<Index>(), prop::collection::vec(edit(), 1..8))
            .prop_map(move |(s, e)| apply(&seeds, &s, &e)),
        1 => prop::collection::vec(any::<u8>(), 0..max_arbitrary),
    ]
}
