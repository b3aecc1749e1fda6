//! A flat parameter struct's fields as [`Leaf`] values, straight from its
//! `Serialize` implementation (serde's data model, no text in between):
//! what the cache keys, the manifests and `--set` read a struct through.

use std::fmt;

use serde::ser::{self, Impossible, Serialize, SerializeSeq, SerializeStruct, SerializeTuple};

use super::params::Leaf;

/// Why a value is not a flat struct's field (a nested map or struct, a
/// variant with data): parameter structs have none.
#[derive(Debug)]
pub(crate) struct NotFlat(String);

impl fmt::Display for NotFlat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NotFlat {}

impl ser::Error for NotFlat {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        NotFlat(msg.to_string())
    }
}

fn not_flat<T>(what: &str) -> Result<T, NotFlat> {
    Err(NotFlat(format!("{what} is not a flat parameter's value")))
}

/// The fields of a flat struct, in declaration order (serde's
/// `skip` and `skip_serializing_if` leave theirs out).
pub(crate) fn struct_fields<T: Serialize + ?Sized>(x: &T) -> Result<Vec<(String, Leaf)>, NotFlat> {
    x.serialize(StructSer)
}

/// One field's value.
struct LeafSer;

/// A list's elements.
struct SeqSer(Vec<Leaf>);

/// The top level: a struct (or a map, or unit for an empty struct).
struct StructSer;

/// A struct's fields so far.
struct FieldsSer(Vec<(String, Leaf)>);

impl ser::Serializer for LeafSer {
    type Ok = Leaf;
    type Error = NotFlat;
    type SerializeSeq = SeqSer;
    type SerializeTuple = SeqSer;
    type SerializeTupleStruct = Impossible<Leaf, NotFlat>;
    type SerializeTupleVariant = Impossible<Leaf, NotFlat>;
    type SerializeMap = Impossible<Leaf, NotFlat>;
    type SerializeStruct = Impossible<Leaf, NotFlat>;
    type SerializeStructVariant = Impossible<Leaf, NotFlat>;

    fn serialize_bool(self, v: bool) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Bool(v))
    }
    fn serialize_i8(self, v: i8) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Int(v.into()))
    }
    fn serialize_i16(self, v: i16) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Int(v.into()))
    }
    fn serialize_i32(self, v: i32) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Int(v.into()))
    }
    fn serialize_i64(self, v: i64) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Int(v.into()))
    }
    fn serialize_i128(self, v: i128) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Int(v))
    }
    fn serialize_u8(self, v: u8) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Int(v.into()))
    }
    fn serialize_u16(self, v: u16) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Int(v.into()))
    }
    fn serialize_u32(self, v: u32) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Int(v.into()))
    }
    fn serialize_u64(self, v: u64) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Int(v.into()))
    }
    fn serialize_u128(self, v: u128) -> Result<Leaf, NotFlat> {
        i128::try_from(v)
            .map(Leaf::Int)
            .or_else(|_| not_flat("a u128 past i128"))
    }
    fn serialize_f32(self, v: f32) -> Result<Leaf, NotFlat> {
        // The f32's shortest decimal, as a file states it: 0.1f32 is 0.1.
        Ok(Leaf::Float(v.to_string().parse().unwrap_or(f64::from(v))))
    }
    fn serialize_f64(self, v: f64) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Float(v))
    }
    fn serialize_char(self, v: char) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Str(v.to_string()))
    }
    fn serialize_str(self, v: &str) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Str(v.to_string()))
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<Leaf, NotFlat> {
        not_flat("bytes")
    }
    fn serialize_none(self) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Null)
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<Leaf, NotFlat> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Null)
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Null)
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
    ) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Str(variant.to_string()))
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<Leaf, NotFlat> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: &T,
    ) -> Result<Leaf, NotFlat> {
        not_flat(&format!("the variant {variant} with data"))
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<SeqSer, NotFlat> {
        Ok(SeqSer(Vec::with_capacity(len.unwrap_or(0))))
    }
    fn serialize_tuple(self, len: usize) -> Result<SeqSer, NotFlat> {
        Ok(SeqSer(Vec::with_capacity(len)))
    }
    fn serialize_tuple_struct(
        self,
        name: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, NotFlat> {
        not_flat(name)
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, NotFlat> {
        not_flat(variant)
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, NotFlat> {
        not_flat("a map")
    }
    fn serialize_struct(
        self,
        name: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStruct, NotFlat> {
        not_flat(name)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, NotFlat> {
        not_flat(variant)
    }
}

impl SerializeSeq for SeqSer {
    type Ok = Leaf;
    type Error = NotFlat;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), NotFlat> {
        self.0.push(v.serialize(LeafSer)?);
        Ok(())
    }
    fn end(self) -> Result<Leaf, NotFlat> {
        Ok(Leaf::Seq(self.0))
    }
}

impl SerializeTuple for SeqSer {
    type Ok = Leaf;
    type Error = NotFlat;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), NotFlat> {
        SerializeSeq::serialize_element(self, v)
    }
    fn end(self) -> Result<Leaf, NotFlat> {
        SerializeSeq::end(self)
    }
}

impl SerializeStruct for FieldsSer {
    type Ok = Vec<(String, Leaf)>;
    type Error = NotFlat;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), NotFlat> {
        self.0.push((key.to_string(), v.serialize(LeafSer)?));
        Ok(())
    }
    fn end(self) -> Result<Self::Ok, NotFlat> {
        Ok(self.0)
    }
}

type Fields = Vec<(String, Leaf)>;

impl ser::Serializer for StructSer {
    type Ok = Fields;
    type Error = NotFlat;
    type SerializeSeq = Impossible<Fields, NotFlat>;
    type SerializeTuple = Impossible<Fields, NotFlat>;
    type SerializeTupleStruct = Impossible<Fields, NotFlat>;
    type SerializeTupleVariant = Impossible<Fields, NotFlat>;
    type SerializeMap = Impossible<Fields, NotFlat>;
    type SerializeStruct = FieldsSer;
    type SerializeStructVariant = Impossible<Fields, NotFlat>;

    fn serialize_struct(self, _: &'static str, len: usize) -> Result<FieldsSer, NotFlat> {
        Ok(FieldsSer(Vec::with_capacity(len)))
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<Fields, NotFlat> {
        Ok(Vec::new())
    }
    fn serialize_unit(self) -> Result<Fields, NotFlat> {
        Ok(Vec::new())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<Fields, NotFlat> {
        v.serialize(self)
    }
    fn serialize_bool(self, _: bool) -> Result<Fields, NotFlat> {
        not_flat("a bool")
    }
    fn serialize_i8(self, _: i8) -> Result<Fields, NotFlat> {
        not_flat("a number")
    }
    fn serialize_i16(self, _: i16) -> Result<Fields, NotFlat> {
        not_flat("a number")
    }
    fn serialize_i32(self, _: i32) -> Result<Fields, NotFlat> {
        not_flat("a number")
    }
    fn serialize_i64(self, _: i64) -> Result<Fields, NotFlat> {
        not_flat("a number")
    }
    fn serialize_u8(self, _: u8) -> Result<Fields, NotFlat> {
        not_flat("a number")
    }
    fn serialize_u16(self, _: u16) -> Result<Fields, NotFlat> {
        not_flat("a number")
    }
    fn serialize_u32(self, _: u32) -> Result<Fields, NotFlat> {
        not_flat("a number")
    }
    fn serialize_u64(self, _: u64) -> Result<Fields, NotFlat> {
        not_flat("a number")
    }
    fn serialize_f32(self, _: f32) -> Result<Fields, NotFlat> {
        not_flat("a number")
    }
    fn serialize_f64(self, _: f64) -> Result<Fields, NotFlat> {
        not_flat("a number")
    }
    fn serialize_char(self, _: char) -> Result<Fields, NotFlat> {
        not_flat("a char")
    }
    fn serialize_str(self, _: &str) -> Result<Fields, NotFlat> {
        not_flat("a string")
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<Fields, NotFlat> {
        not_flat("bytes")
    }
    fn serialize_none(self) -> Result<Fields, NotFlat> {
        Ok(Vec::new())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<Fields, NotFlat> {
        v.serialize(self)
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        v: &'static str,
    ) -> Result<Fields, NotFlat> {
        not_flat(v)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        v: &'static str,
        _: &T,
    ) -> Result<Fields, NotFlat> {
        not_flat(v)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, NotFlat> {
        not_flat("a list")
    }
    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, NotFlat> {
        not_flat("a tuple")
    }
    fn serialize_tuple_struct(
        self,
        n: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, NotFlat> {
        not_flat(n)
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        v: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, NotFlat> {
        not_flat(v)
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, NotFlat> {
        not_flat("a map")
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        v: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, NotFlat> {
        not_flat(v)
    }
}
