//! The binary file format (version 1). All integers little-endian.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `b"LMMTMPL\n"` |
//! | 8 | 4 | format version, u32 = 1 |
//! | 12 | 4 | ns, u32 |
//! | 16 | 4 | kI, f32 bits as u32 |
//! | 20 | 4 | number of subgrid points N, u32 = ns³ |
//! | 24 | 4 | total number of offsets M, u32 |
//! | 28 | 8 N | per subgrid point (index `(c ns + b) ns + a`): set length u32, boundary length u32 |
//! | 28 + 8 N | 3 M | offsets (di, dj, dk) as i8, set after set |
//! | 28 + 8 N + 3 M | 4 | CRC-32 (IEEE) of every byte before it |

use thiserror::Error;

use crate::params::Params;
use crate::template::{Entry, Template};

pub const MAGIC: [u8; 8] = *b"LMMTMPL\n";
pub const FORMAT_VERSION: u32 = 1;
pub(crate) const HEADER_LEN: usize = 28;
const ENTRY_LEN: usize = 8;
const CHECKSUM_LEN: usize = 4;

/// Why bytes are not a valid template file for the expected parameters.
/// Checked in this order: magic (once its 8 bytes are there), length of the
/// fixed header, version, parameters, declared point count, declared sizes
/// against the length, checksum, contents.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FormatError {
    #[error("truncated: {len} bytes, at least {needed} needed")]
    Truncated { len: usize, needed: usize },
    #[error("bad magic {found:02x?}: not a lightmesh template file")]
    BadMagic { found: [u8; 8] },
    #[error("unsupported format version {found} (this build reads version {FORMAT_VERSION})")]
    UnsupportedVersion { found: u32 },
    #[error("parameters differ: file has ns={found_ns} kI={found_ki:?}, expected {expected}")]
    ParamsMismatch {
        found_ns: u32,
        found_ki: f32,
        expected: Params,
    },
    #[error("checksum mismatch: stored {stored:#010x}, computed {computed:#010x}")]
    ChecksumMismatch { stored: u32, computed: u32 },
    #[error("inconsistent contents: {0}")]
    Inconsistent(String),
}

impl Template {
    /// The file bytes. Same parameters give the same bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(
            HEADER_LEN + ENTRY_LEN * self.entries.len() + 3 * self.offsets.len() + CHECKSUM_LEN,
        );
        out.extend_from_slice(&MAGIC);
        for word in [
            FORMAT_VERSION,
            self.ns(),
            self.ki().to_bits(),
            self.entries.len() as u32,
            self.offsets.len() as u32,
        ] {
            out.extend_from_slice(&word.to_le_bytes());
        }
        for e in &self.entries {
            out.extend_from_slice(&e.len.to_le_bytes());
            out.extend_from_slice(&e.boundary_len.to_le_bytes());
        }
        for o in &self.offsets {
            out.extend(o.map(|d| d as u8));
        }
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// Parses and validates file bytes written for `expected`.
    ///
    /// Beyond the checksum, the contents are checked so that a template that
    /// loads can be indexed without panics: set lengths add up, boundary
    /// lengths fit, offsets lie within [`Params::offset_bounds`] and each
    /// group is strictly increasing in `(dk, dj, di)` order (no duplicates).
    /// Sphere membership itself is not re-derived.
    pub fn from_bytes(bytes: &[u8], expected: Params) -> Result<Self, FormatError> {
        let (header, needed) = Header::parse_for(bytes, expected)?;
        let n = header.points as usize;
        let body_end = needed - CHECKSUM_LEN as u64;
        let len = bytes.len() as u64;
        if len < needed {
            return Err(FormatError::Truncated {
                len: bytes.len(),
                needed: usize::try_from(needed).unwrap_or(usize::MAX),
            });
        }
        if len > needed {
            return Err(FormatError::Inconsistent(format!(
                "{} bytes after the checksum",
                len - needed
            )));
        }
        // Now body_end < bytes.len(), so it fits usize.
        let body_end = body_end as usize;
        let stored = read_u32(bytes, body_end);
        let computed = crc32fast::hash(&bytes[..body_end]);
        if stored != computed {
            return Err(FormatError::ChecksumMismatch { stored, computed });
        }
        let entries = parse_entries(&bytes[HEADER_LEN..HEADER_LEN + ENTRY_LEN * n], &header)?;
        let offsets: Vec<[i8; 3]> = bytes[HEADER_LEN + ENTRY_LEN * n..body_end]
            .chunks_exact(3)
            .map(|c| [c[0] as i8, c[1] as i8, c[2] as i8])
            .collect();
        check_offsets(&entries, &offsets, expected)?;
        Ok(Self {
            params: expected,
            entries,
            offsets,
        })
    }
}

struct Header {
    ns: u32,
    ki_bits: u32,
    points: u32,
    offsets: u32,
}

/// The length in bytes of the file whose first bytes are `prefix` (at
/// least the header's [`HEADER_LEN`] where the file has them), checked
/// against the parameters it was written for: what a reader may read
/// without trusting the file any further.
pub(crate) fn declared_len(prefix: &[u8], expected: Params) -> Result<u64, FormatError> {
    Header::parse_for(prefix, expected).map(|(_, needed)| needed)
}

impl Header {
    /// The header of a file written for `expected`, and the file's length.
    fn parse_for(bytes: &[u8], expected: Params) -> Result<(Self, u64), FormatError> {
        let header = Header::parse(bytes)?;
        if header.ns != expected.ns() || header.ki_bits != expected.ki().to_bits() {
            return Err(FormatError::ParamsMismatch {
                found_ns: header.ns,
                found_ki: f32::from_bits(header.ki_bits),
                expected,
            });
        }
        let n = header.points as usize;
        if n != expected.subgrid_points() {
            return Err(FormatError::Inconsistent(format!(
                "{n} subgrid points declared, ns³ = {}",
                expected.subgrid_points()
            )));
        }
        // Before a reader allocates for them: no template of these
        // parameters holds more offsets than generation tests.
        if u64::from(header.offsets) > expected.candidates() {
            return Err(FormatError::Inconsistent(format!(
                "{} offsets declared, more than the {} a template of ns = {} and kI = {} can hold",
                header.offsets,
                expected.candidates(),
                expected.ns(),
                expected.ki()
            )));
        }
        // In u64 so that a hostile offset count cannot overflow usize.
        let body_end = (HEADER_LEN + ENTRY_LEN * n) as u64 + 3 * u64::from(header.offsets);
        Ok((header, body_end + CHECKSUM_LEN as u64))
    }

    fn parse(bytes: &[u8]) -> Result<Self, FormatError> {
        if bytes.len() < MAGIC.len() {
            return Err(FormatError::Truncated {
                len: bytes.len(),
                needed: HEADER_LEN,
            });
        }
        let mut found = [0u8; 8];
        found.copy_from_slice(&bytes[..8]);
        if found != MAGIC {
            return Err(FormatError::BadMagic { found });
        }
        if bytes.len() < HEADER_LEN {
            return Err(FormatError::Truncated {
                len: bytes.len(),
                needed: HEADER_LEN,
            });
        }
        let version = read_u32(bytes, 8);
        if version != FORMAT_VERSION {
            return Err(FormatError::UnsupportedVersion { found: version });
        }
        Ok(Self {
            ns: read_u32(bytes, 12),
            ki_bits: read_u32(bytes, 16),
            points: read_u32(bytes, 20),
            offsets: read_u32(bytes, 24),
        })
    }
}

/// Caller guarantees `at + 4 <= bytes.len()`.
fn read_u32(bytes: &[u8], at: usize) -> u32 {
    let mut word = [0u8; 4];
    word.copy_from_slice(&bytes[at..at + 4]);
    u32::from_le_bytes(word)
}

fn parse_entries(raw: &[u8], header: &Header) -> Result<Vec<Entry>, FormatError> {
    let mut entries = Vec::with_capacity(raw.len() / ENTRY_LEN);
    let mut start: u64 = 0;
    for (index, chunk) in raw.chunks_exact(ENTRY_LEN).enumerate() {
        let len = read_u32(chunk, 0);
        let boundary_len = read_u32(chunk, 4);
        if boundary_len > len {
            return Err(FormatError::Inconsistent(format!(
                "subgrid point {index}: boundary length {boundary_len} > set length {len}"
            )));
        }
        // Truncation is harmless: a wrong sum is refused below.
        entries.push(Entry {
            start: start as u32,
            len,
            boundary_len,
        });
        start += u64::from(len);
    }
    if start != u64::from(header.offsets) {
        return Err(FormatError::Inconsistent(format!(
            "set lengths add up to {start}, {} offsets declared",
            header.offsets
        )));
    }
    Ok(entries)
}

fn check_offsets(
    entries: &[Entry],
    offsets: &[[i8; 3]],
    params: Params,
) -> Result<(), FormatError> {
    let (lo, hi) = params.offset_bounds();
    if let Some(bad) = offsets
        .iter()
        .find(|o| o.iter().any(|d| !(lo..=hi).contains(d)))
    {
        return Err(FormatError::Inconsistent(format!(
            "offset {bad:?} outside {lo}..={hi}"
        )));
    }
    let key = |o: &[i8; 3]| [o[2], o[1], o[0]];
    for (index, e) in entries.iter().enumerate() {
        let set = &offsets[e.start as usize..(e.start + e.len) as usize];
        let (boundary, interior) = set.split_at(e.boundary_len as usize);
        for group in [boundary, interior] {
            if group.windows(2).any(|w| key(&w[0]) >= key(&w[1])) {
                return Err(FormatError::Inconsistent(format!(
                    "subgrid point {index}: offsets not strictly increasing in (dk, dj, di)"
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap: a panic is a failure.
mod tests {
    use super::*;

    fn sample() -> (Template, Vec<u8>) {
        let t = Template::generate(Params::new(2, 1.2).unwrap());
        let bytes = t.to_bytes();
        (t, bytes)
    }

    fn params(ns: u32, ki: f32) -> Params {
        Params::new(ns, ki).unwrap()
    }

    /// Rewrites the checksum so that a deliberate edit reaches the checks
    /// after it.
    fn reseal(bytes: &mut [u8]) {
        let end = bytes.len() - CHECKSUM_LEN;
        let crc = crc32fast::hash(&bytes[..end]);
        bytes[end..].copy_from_slice(&crc.to_le_bytes());
    }

    #[test]
    fn round_trip_gives_the_same_template() {
        let (t, bytes) = sample();
        let back = Template::from_bytes(&bytes, t.params()).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn same_parameters_give_byte_identical_bytes() {
        for (ns, ki) in [(1, 1.1), (4, 2.0), (8, 3.0)] {
            let a = Template::generate(params(ns, ki)).to_bytes();
            let b = Template::generate(params(ns, ki)).to_bytes();
            assert_eq!(a, b);
        }
        assert_ne!(
            Template::generate(params(4, 2.0)).to_bytes(),
            Template::generate(params(4, 2.000_001)).to_bytes()
        );
    }

    /// The layout table of the module docs, checked on real bytes.
    #[test]
    fn layout_matches_the_documented_table() {
        let (t, bytes) = sample();
        assert_eq!(&bytes[..8], b"LMMTMPL\n");
        assert_eq!(read_u32(&bytes, 8), 1);
        assert_eq!(read_u32(&bytes, 12), 2);
        assert_eq!(read_u32(&bytes, 16), 1.2f32.to_bits());
        assert_eq!(read_u32(&bytes, 20), 8);
        let m = read_u32(&bytes, 24) as usize;
        assert_eq!(m, t.total_offsets());
        assert_eq!(bytes.len(), 28 + 8 * 8 + 3 * m + 4);
        let set = t.set_for(1, 0, 0).unwrap();
        assert_eq!(read_u32(&bytes, 28 + 8), set.len() as u32);
        assert_eq!(read_u32(&bytes, 28 + 12), set.boundary().len() as u32);
        let first = 28 + 64;
        assert_eq!(
            bytes[first..first + 3],
            t.set_for(0, 0, 0).unwrap().all()[0].map(|d| d as u8)
        );
        let end = bytes.len() - 4;
        assert_eq!(read_u32(&bytes, end), crc32fast::hash(&bytes[..end]));
    }

    #[test]
    fn truncation_at_any_length_is_reported_as_truncated() {
        let (t, bytes) = sample();
        for len in [
            0,
            1,
            7,
            8,
            12,
            27,
            28,
            29,
            100,
            bytes.len() - 4,
            bytes.len() - 1,
        ] {
            let err = Template::from_bytes(&bytes[..len], t.params()).unwrap_err();
            assert!(
                matches!(err, FormatError::Truncated { .. }),
                "len {len}: {err}"
            );
        }
    }

    #[test]
    fn each_corruption_has_its_own_error() {
        let (t, bytes) = sample();
        let p = t.params();

        let mut b = bytes.clone();
        b[0] ^= 0x20;
        assert!(matches!(
            Template::from_bytes(&b, p),
            Err(FormatError::BadMagic { .. })
        ));

        let mut b = bytes.clone();
        b[8..12].copy_from_slice(&2u32.to_le_bytes());
        assert_eq!(
            Template::from_bytes(&b, p),
            Err(FormatError::UnsupportedVersion { found: 2 })
        );

        let err = Template::from_bytes(&bytes, params(4, 1.2)).unwrap_err();
        assert!(
            matches!(err, FormatError::ParamsMismatch { found_ns: 2, .. }),
            "{err}"
        );
        let err = Template::from_bytes(&bytes, params(2, 1.1)).unwrap_err();
        assert!(matches!(err, FormatError::ParamsMismatch { .. }), "{err}");
        // Both sides name kI alike (an integer kI printed as 2 and 2.0).
        let two = Template::generate(params(2, 2.0)).to_bytes();
        let err = Template::from_bytes(&two, params(2, 3.0)).unwrap_err();
        assert_eq!(
            err.to_string(),
            "parameters differ: file has ns=2 kI=2.0, expected ns=2 kI=3.0"
        );

        // A flipped bit in the declared offset count changes the expected
        // length, so it is caught before the checksum.
        let mut b = bytes.clone();
        b[24] ^= 1;
        assert!(matches!(
            Template::from_bytes(&b, p),
            Err(FormatError::Truncated { .. } | FormatError::Inconsistent(_))
        ));

        for at in [30, 28 + 64, bytes.len() - 10, bytes.len() - 2] {
            let mut b = bytes.clone();
            b[at] ^= 0x01;
            let err = Template::from_bytes(&b, p).unwrap_err();
            assert!(
                matches!(err, FormatError::ChecksumMismatch { .. }),
                "at {at}: {err}"
            );
        }

        let mut b = bytes.clone();
        b.push(0);
        assert!(matches!(
            Template::from_bytes(&b, p),
            Err(FormatError::Inconsistent(_))
        ));
    }

    #[test]
    fn resealed_inconsistent_contents_are_refused() {
        let (t, bytes) = sample();
        let p = t.params();
        let first_offset = 28 + 64;
        let first = t.set_for(0, 0, 0).unwrap();

        // Boundary length above set length.
        let mut b = bytes.clone();
        b[32..36].copy_from_slice(&(first.len() as u32 + 1).to_le_bytes());
        reseal(&mut b);
        assert!(matches!(
            Template::from_bytes(&b, p),
            Err(FormatError::Inconsistent(_))
        ));

        // Set lengths that do not add up to the declared total.
        let mut b = bytes.clone();
        b[28..32].copy_from_slice(&(first.len() as u32 - 1).to_le_bytes());
        b[32..36].copy_from_slice(&0u32.to_le_bytes());
        reseal(&mut b);
        assert!(matches!(
            Template::from_bytes(&b, p),
            Err(FormatError::Inconsistent(_))
        ));

        // An offset out of range.
        let mut b = bytes.clone();
        b[first_offset] = 100;
        reseal(&mut b);
        assert!(matches!(
            Template::from_bytes(&b, p),
            Err(FormatError::Inconsistent(_))
        ));

        // A duplicate offset (second copied onto the first).
        let mut b = bytes.clone();
        let (x, y) = b.split_at_mut(first_offset + 3);
        x[first_offset..].copy_from_slice(&y[..3]);
        reseal(&mut b);
        assert!(matches!(
            Template::from_bytes(&b, p),
            Err(FormatError::Inconsistent(_))
        ));

        // Subgrid point count different from ns³.
        let mut b = bytes;
        b[20..24].copy_from_slice(&9u32.to_le_bytes());
        reseal(&mut b);
        assert!(matches!(
            Template::from_bytes(&b, p),
            Err(FormatError::Inconsistent(_))
        ));
    }

    mod never_panics {
        use proptest::prelude::*;

        use super::*;

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(512))]

            /// Random bytes never carry the magic and a matching checksum.
            #[test]
            fn random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
                prop_assert!(Template::from_bytes(&bytes, params(2, 1.2)).is_err());
            }

            #[test]
            fn random_bytes_behind_a_valid_header(
                tail in proptest::collection::vec(any::<u8>(), 0..400),
                points in 0u32..20,
                offsets in 0u32..200,
            ) {
                let mut bytes = MAGIC.to_vec();
                for w in [FORMAT_VERSION, 2, 1.2f32.to_bits(), points, offsets] {
                    bytes.extend_from_slice(&w.to_le_bytes());
                }
                bytes.extend_from_slice(&tail);
                // Short, or a random checksum (wrong but for 2^-32 of tails).
                prop_assert!(Template::from_bytes(&bytes, params(2, 1.2)).is_err());
                // Resealed, only a structurally whole template may load.
                reseal_if_long(&mut bytes);
                if let Ok(t) = Template::from_bytes(&bytes, params(2, 1.2)) {
                    prop_assert_eq!(t.ns(), 2);
                    prop_assert!((0..2).all(|a| t.set_for(a, a, a).is_some()));
                }
            }

            /// A single changed byte is always detected (CRC-32 catches
            /// every burst of up to 32 bits).
            #[test]
            fn one_mutated_byte_is_an_error(at in any::<prop::sample::Index>(), x in 1u8..=255) {
                let (t, mut bytes) = sample();
                let i = at.index(bytes.len());
                bytes[i] ^= x;
                prop_assert!(Template::from_bytes(&bytes, t.params()).is_err());
            }

            #[test]
            fn cut_or_extended_bytes_are_an_error(cut in 0usize..600, extra in proptest::collection::vec(any::<u8>(), 1..8)) {
                let (t, bytes) = sample();
                let cut = cut.min(bytes.len() - 1);
                prop_assert!(Template::from_bytes(&bytes[..cut], t.params()).is_err());
                let mut longer = bytes.clone();
                longer.extend_from_slice(&extra);
                prop_assert!(Template::from_bytes(&longer, t.params()).is_err());
            }
        }

        fn reseal_if_long(bytes: &mut [u8]) {
            if bytes.len() >= HEADER_LEN + CHECKSUM_LEN {
                reseal(bytes);
            }
        }
    }
}
