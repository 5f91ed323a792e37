//! A model's large number arrays (support vectors, coefficients, codebook centres), stored
//! two ways by one serde attribute: in human-readable formats (the JSON of older catalog rows,
//! `models show`) as plain number sequences, exactly as before; in binary ones (the model
//! file's CBOR, `workflows::model_file`) as byte strings of little-endian values, which decode
//! as a copy instead of one visitor call per number.
//!
//! Use `#[serde(with = "packed::rows")]` on a `Vec<Vec<f32>>` / `Vec<Vec<f64>>` and
//! `#[serde(with = "packed::flat")]` on a `Vec<f32>` / `Vec<f64>`.

use std::fmt;
use std::marker::PhantomData;

use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::ser::Serializer;
use serde::{Deserialize, Serialize};

/// A number type packed as its little-endian bytes.
pub trait Packable: Copy + Serialize + for<'de> Deserialize<'de> {
    const SIZE: usize;
    fn put(self, out: &mut Vec<u8>);
    fn get(bytes: &[u8]) -> Self;
}

impl Packable for f32 {
    const SIZE: usize = 4;
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn get(b: &[u8]) -> Self {
        f32::from_le_bytes([b[0], b[1], b[2], b[3]])
    }
}

impl Packable for f64 {
    const SIZE: usize = 8;
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn get(b: &[u8]) -> Self {
        f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])
    }
}

/// One array, as a sequence or as packed bytes by the format.
struct Packed<'a, T>(&'a [T]);

impl<T: Packable> Serialize for Packed<'_, T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            s.collect_seq(self.0)
        } else {
            let mut bytes = Vec::with_capacity(self.0.len() * T::SIZE);
            for &v in self.0 {
                v.put(&mut bytes);
            }
            s.serialize_bytes(&bytes)
        }
    }
}

/// One array read back: packed bytes, or (any format) a sequence of numbers.
struct Unpacked<T>(Vec<T>);

struct UnpackVisitor<T>(PhantomData<T>);

impl<'de, T: Packable> Visitor<'de> for UnpackVisitor<T> {
    type Value = Unpacked<T>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "a byte string of little-endian {}-byte numbers, or a sequence of numbers", T::SIZE)
    }

    fn visit_bytes<E: de::Error>(self, v: &[u8]) -> Result<Self::Value, E> {
        if !v.len().is_multiple_of(T::SIZE) {
            return Err(E::custom(format!(
                "{} bytes are not a whole number of {}-byte values",
                v.len(),
                T::SIZE
            )));
        }
        Ok(Unpacked(v.chunks_exact(T::SIZE).map(T::get).collect()))
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        // At most 64 Ki elements reserved ahead: the declared length is outside input.
        let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 16));
        while let Some(v) = seq.next_element()? {
            out.push(v);
        }
        Ok(Unpacked(out))
    }
}

impl<'de, T: Packable> Deserialize<'de> for Unpacked<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        if d.is_human_readable() {
            d.deserialize_seq(UnpackVisitor(PhantomData))
        } else {
            // `byte_buf`, not `bytes`: ciborium reads a byte string longer than its 4 KiB
            // scratch buffer only into an owned buffer (growing as the bytes come, so a
            // declared length allocates nothing ahead).
            d.deserialize_byte_buf(UnpackVisitor(PhantomData))
        }
    }
}

/// `Vec<T>`.
pub mod flat {
    use super::*;

    pub fn serialize<T: Packable, S: Serializer>(v: &[T], s: S) -> Result<S::Ok, S::Error> {
        Packed(v).serialize(s)
    }

    pub fn deserialize<'de, T: Packable, D: Deserializer<'de>>(d: D) -> Result<Vec<T>, D::Error> {
        Ok(Unpacked::<T>::deserialize(d)?.0)
    }
}

/// `Vec<Vec<T>>`: a sequence of arrays.
pub mod rows {
    use super::*;

    pub fn serialize<T: Packable, S: Serializer>(v: &[Vec<T>], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|r| Packed(r)))
    }

    pub fn deserialize<'de, T: Packable, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<T>>, D::Error> {
        let rows: Vec<Unpacked<T>> = Vec::deserialize(d)?;
        Ok(rows.into_iter().map(|r| r.0).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct M {
        #[serde(with = "rows")]
        support: Vec<Vec<f32>>,
        #[serde(with = "rows")]
        coef: Vec<Vec<f64>>,
        #[serde(with = "flat")]
        centres: Vec<f32>,
    }

    fn m() -> M {
        M {
            support: vec![vec![0.0, -1.5, f32::MIN_POSITIVE, 1e-7], vec![], vec![3.25]],
            coef: vec![vec![0.1 + 0.2, -1.0 / 3.0], vec![f64::MAX]],
            centres: (0..100).map(|i| (i as f32).sqrt()).collect(),
        }
    }

    #[test]
    fn arrays_longer_than_the_decoders_scratch_buffer_round_trip() {
        let big = M {
            support: vec![(0..5000).map(|i| i as f32 * 0.25).collect(); 3],
            coef: vec![(0..3000).map(|i| -(i as f64) / 7.0).collect()],
            centres: (0..20_000).map(|i| (i as f32).ln_1p()).collect(),
        };
        let mut cbor = Vec::new();
        ciborium::into_writer(&big, &mut cbor).unwrap();
        let back: M = ciborium::from_reader(cbor.as_slice()).unwrap();
        assert_eq!(back, big);
    }

    #[test]
    fn json_stays_numbers_and_cbor_packs_bytes_both_bit_exact() {
        let json = serde_json::to_value(m()).unwrap();
        assert_eq!(json["support"][0][1], serde_json::json!(-1.5));
        assert_eq!(json["coef"][1][0], serde_json::json!(f64::MAX));
        assert_eq!(serde_json::from_value::<M>(json).unwrap(), m());

        let mut cbor = Vec::new();
        ciborium::into_writer(&m(), &mut cbor).unwrap();
        let back: M = ciborium::from_reader(cbor.as_slice()).unwrap();
        assert_eq!(back, m());
        // packed: 100 centres take 400 bytes plus a header, not 100 float items
        assert!(cbor.len() < 400 + 4 * 4 + 3 * 8 + 64, "{} bytes", cbor.len());
    }

    #[test]
    fn a_byte_string_of_a_broken_length_is_refused() {
        #[derive(Serialize)]
        struct Raw {
            #[serde(with = "serde_bytes_shim")]
            centres: Vec<u8>,
            support: Vec<Vec<f32>>,
            coef: Vec<Vec<f64>>,
        }
        mod serde_bytes_shim {
            pub fn serialize<S: serde::Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
                s.serialize_bytes(v)
            }
        }
        let raw = Raw { centres: vec![0; 7], support: vec![], coef: vec![] };
        let mut cbor = Vec::new();
        ciborium::into_writer(&raw, &mut cbor).unwrap();
        let e = ciborium::from_reader::<M, _>(cbor.as_slice()).unwrap_err().to_string();
        assert!(e.contains("7 bytes"), "{e}");
    }
}
