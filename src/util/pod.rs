//! `PodVec<T>`: a vector of plain numbers that serializes as one byte string, so that large
//! arrays (joint positions, channel values) load from the cache with a single copy.
//!
//! The bytes are the in-memory representation, little-endian on every platform this runs on.

use std::fmt;
use std::ops::{Deref, DerefMut};

use bytemuck::Pod;
use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

#[derive(Clone, Debug, Default, PartialEq)]
pub struct PodVec<T: Pod>(pub Vec<T>);

impl<T: Pod> Deref for PodVec<T> {
    type Target = Vec<T>;
    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<T: Pod> DerefMut for PodVec<T> {
    fn deref_mut(&mut self) -> &mut Vec<T> {
        &mut self.0
    }
}

impl<T: Pod> From<Vec<T>> for PodVec<T> {
    fn from(v: Vec<T>) -> Self {
        PodVec(v)
    }
}

impl<T: Pod> Serialize for PodVec<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(bytemuck::cast_slice(&self.0))
    }
}

struct PodVisitor<T>(std::marker::PhantomData<T>);

impl<'de, T: Pod> Visitor<'de> for PodVisitor<T> {
    type Value = PodVec<T>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "a byte string holding {}-byte values", std::mem::size_of::<T>())
    }
    fn visit_bytes<E: de::Error>(self, v: &[u8]) -> Result<Self::Value, E> {
        let size = std::mem::size_of::<T>();
        if size == 0 || v.len() % size != 0 {
            return Err(E::custom(format!("{} bytes is not a whole number of {size}-byte values", v.len())));
        }
        Ok(PodVec(bytemuck::pod_collect_to_vec(v)))
    }
    fn visit_byte_buf<E: de::Error>(self, v: Vec<u8>) -> Result<Self::Value, E> {
        self.visit_bytes(&v)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut bytes = Vec::new();
        while let Some(b) = seq.next_element::<u8>()? {
            bytes.push(b);
        }
        self.visit_bytes(&bytes)
    }
}

impl<'de, T: Pod> Deserialize<'de> for PodVec<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_bytes(PodVisitor(std::marker::PhantomData))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_postcard() {
        let v = PodVec(vec![1.5f32, -2.25, 3.0e-7]);
        let bytes = postcard::to_allocvec(&v).unwrap();
        let back: PodVec<f32> = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back, v);
        let vecs = PodVec(vec![glam::Vec3::new(1.0, 2.0, 3.0)]);
        let back: PodVec<glam::Vec3> = postcard::from_bytes(&postcard::to_allocvec(&vecs).unwrap()).unwrap();
        assert_eq!(back, vecs);
    }
}
