//! How shards' lighting and cache entries are stored: CBOR (RFC 8949, `ciborium`), binary and
//! self-describing (auto's plans hold untagged enums), with the large arrays of plain numbers
//! (texel samples, RSM pixels, per-sample light) as byte strings of their little-endian
//! values, so reading them back is a copy rather than a parse.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{BakeError, Result};

pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    ciborium::into_writer(value, &mut bytes).map_err(|e| BakeError::Internal(format!("CBOR encoding: {e}")))?;
    Ok(bytes)
}

pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> std::result::Result<T, String> {
    ciborium::from_reader(bytes).map_err(|e: ciborium::de::Error<std::io::Error>| e.to_string())
}

/// A `Vec` of plain numbers as one byte string (`#[serde(with = "pod_vec")]`).
pub mod pod_vec {
    use bytemuck::Pod;
    use serde::de::{Error, Visitor};
    use serde::{Deserializer, Serializer};

    // Byte strings hold the host's order; every platform lightbake targets is little-endian.
    const _: () = assert!(cfg!(target_endian = "little"));

    pub fn serialize<T: Pod, S: Serializer>(v: &[T], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(bytemuck::cast_slice(v))
    }

    pub fn deserialize<'de, T: Pod, D: Deserializer<'de>>(d: D) -> Result<Vec<T>, D::Error> {
        struct Bytes;
        impl Visitor<'_> for Bytes {
            type Value = Vec<u8>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a byte string")
            }
            fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
                Ok(v.to_vec())
            }
            fn visit_byte_buf<E: Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
                Ok(v)
            }
        }
        let bytes = d.deserialize_byte_buf(Bytes)?;
        if bytes.len() % std::mem::size_of::<T>().max(1) != 0 {
            return Err(D::Error::custom("a byte string of the wrong length"));
        }
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }
}

/// A `Vec` of `Vec`s of plain numbers, each one byte string.
pub mod pod_vecs {
    use bytemuck::Pod;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(bound = "T: Pod")]
    struct One<T: Pod>(#[serde(with = "super::pod_vec")] Vec<T>);

    /// One borrowed `Vec`, written as `One` reads it (CBOR newtypes are their content).
    struct Borrowed<'a, T: Pod>(&'a [T]);

    impl<T: Pod> Serialize for Borrowed<'_, T> {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            super::pod_vec::serialize(self.0, s)
        }
    }

    pub fn serialize<T: Pod, S: Serializer>(v: &[Vec<T>], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|x| Borrowed(x)))
    }

    pub fn deserialize<'de, T: Pod, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<T>>, D::Error> {
        Ok(Vec::<One<T>>::deserialize(d)?.into_iter().map(|o| o.0).collect())
    }
}
