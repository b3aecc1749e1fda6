use std::collections::BTreeMap;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::{
    Array, ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray, UInt32Array, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};

use crate::{FileError, atomic_write};

/// One column of a [`Table`].
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    F64(Vec<f64>),
    U32(Vec<u32>),
    U64(Vec<u64>),
    I64(Vec<i64>),
    Str(Vec<String>),
}

impl Column {
    pub fn len(&self) -> usize {
        match self {
            Column::F64(v) => v.len(),
            Column::U32(v) => v.len(),
            Column::U64(v) => v.len(),
            Column::I64(v) => v.len(),
            Column::Str(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn type_name(&self) -> &'static str {
        match self {
            Column::F64(_) => "f64",
            Column::U32(_) => "u32",
            Column::U64(_) => "u64",
            Column::I64(_) => "i64",
            Column::Str(_) => "string",
        }
    }

    fn data_type(&self) -> DataType {
        match self {
            Column::F64(_) => DataType::Float64,
            Column::U32(_) => DataType::UInt32,
            Column::U64(_) => DataType::UInt64,
            Column::I64(_) => DataType::Int64,
            Column::Str(_) => DataType::Utf8,
        }
    }

    fn to_arrow(&self) -> ArrayRef {
        match self {
            Column::F64(v) => Arc::new(Float64Array::from(v.clone())),
            Column::U32(v) => Arc::new(UInt32Array::from(v.clone())),
            Column::U64(v) => Arc::new(UInt64Array::from(v.clone())),
            Column::I64(v) => Arc::new(Int64Array::from(v.clone())),
            Column::Str(v) => Arc::new(StringArray::from(v.clone())),
        }
    }

    fn empty_like(dt: &DataType) -> Option<Column> {
        Some(match dt {
            DataType::Float64 => Column::F64(vec![]),
            DataType::UInt32 => Column::U32(vec![]),
            DataType::UInt64 => Column::U64(vec![]),
            DataType::Int64 => Column::I64(vec![]),
            DataType::Utf8 => Column::Str(vec![]),
            _ => return None,
        })
    }

    /// Appends an arrow array of the same type; false on a null value.
    fn extend_from(&mut self, a: &dyn Array) -> bool {
        if a.null_count() > 0 {
            return false;
        }
        let any = a.as_any();
        match self {
            Column::F64(v) => v.extend(any.downcast_ref::<Float64Array>().unwrap().values()),
            Column::U32(v) => v.extend(any.downcast_ref::<UInt32Array>().unwrap().values()),
            Column::U64(v) => v.extend(any.downcast_ref::<UInt64Array>().unwrap().values()),
            Column::I64(v) => v.extend(any.downcast_ref::<Int64Array>().unwrap().values()),
            Column::Str(v) => {
                let s = any.downcast_ref::<StringArray>().unwrap();
                v.extend((0..s.len()).map(|i| s.value(i).to_string()));
            }
        }
        true
    }
}

/// A column table with string key-value metadata, the unit every grancool
/// Parquet file is made of. Remembers the file it was read from, so that the
/// typed getters can name it in their errors.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    pub columns: Vec<(String, Column)>,
    pub meta: BTreeMap<String, String>,
    pub source: Option<std::path::PathBuf>,
}

impl Table {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn with(mut self, name: &str, col: Column) -> Self {
        self.push(name, col);
        self
    }

    pub fn push(&mut self, name: &str, col: Column) {
        self.columns.push((name.to_string(), col));
    }

    pub fn set_meta(&mut self, key: &str, value: impl ToString) {
        self.meta.insert(key.to_string(), value.to_string());
    }

    /// Stacks tables row-wise: every part must have the first's columns, in
    /// order and of the same types (a mismatch is an error naming `what`
    /// and the part, never a dropped column); the metadata every part
    /// shares is kept.
    pub fn concat(parts: Vec<Table>, what: &Path) -> Result<Table, FileError> {
        let mut it = parts.into_iter();
        let Some(mut t) = it.next() else {
            return Err(FileError::new(what, "nothing to concatenate"));
        };
        t.source = None;
        let names = |t: &Table| {
            t.columns
                .iter()
                .map(|(n, c)| format!("{n}:{}", c.type_name()))
                .collect::<Vec<_>>()
        };
        for (k, part) in it.enumerate() {
            if names(&t) != names(&part) {
                return Err(FileError::new(
                    what,
                    format!(
                        "part {} has the columns {:?}, the first {:?}; the parts must share one \
                         schema",
                        k + 2,
                        names(&part),
                        names(&t)
                    ),
                ));
            }
            t.meta.retain(|key, v| part.meta.get(key) == Some(v));
            for ((_, a), (_, b)) in t.columns.iter_mut().zip(part.columns) {
                match (a, b) {
                    (Column::F64(a), Column::F64(b)) => a.extend(b),
                    (Column::U32(a), Column::U32(b)) => a.extend(b),
                    (Column::U64(a), Column::U64(b)) => a.extend(b),
                    (Column::I64(a), Column::I64(b)) => a.extend(b),
                    (Column::Str(a), Column::Str(b)) => a.extend(b),
                    _ => unreachable!("types checked above"),
                }
            }
        }
        Ok(t)
    }

    pub fn n_rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, c)| c.len())
    }

    pub fn path(&self) -> &Path {
        self.source.as_deref().unwrap_or(Path::new("<table>"))
    }

    /// Whether the table has a column of this name.
    pub fn has_column(&self, name: &str) -> bool {
        self.columns.iter().any(|(n, _)| n == name)
    }

    pub fn column(&self, name: &str) -> Result<&Column, FileError> {
        self.columns
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| c)
            .ok_or_else(|| FileError::field(self.path(), name, "missing column"))
    }

    fn wrong_type(&self, name: &str, want: &str, got: &Column) -> FileError {
        FileError::field(
            self.path(),
            name,
            format!("column has type {}, expected {want}", got.type_name()),
        )
    }

    pub fn f64(&self, name: &str) -> Result<&[f64], FileError> {
        match self.column(name)? {
            Column::F64(v) => Ok(v),
            c => Err(self.wrong_type(name, "f64", c)),
        }
    }

    pub fn u32(&self, name: &str) -> Result<&[u32], FileError> {
        match self.column(name)? {
            Column::U32(v) => Ok(v),
            c => Err(self.wrong_type(name, "u32", c)),
        }
    }

    pub fn u64(&self, name: &str) -> Result<&[u64], FileError> {
        match self.column(name)? {
            Column::U64(v) => Ok(v),
            c => Err(self.wrong_type(name, "u64", c)),
        }
    }

    pub fn str(&self, name: &str) -> Result<&[String], FileError> {
        match self.column(name)? {
            Column::Str(v) => Ok(v),
            c => Err(self.wrong_type(name, "string", c)),
        }
    }

    /// A metadata value, or an error naming the missing key.
    pub fn meta_str(&self, key: &str) -> Result<&str, FileError> {
        self.meta
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| FileError::field(self.path(), key, "missing metadata key"))
    }

    /// A metadata value parsed as `T`, or an error naming the key and value.
    pub fn meta_parse<T: std::str::FromStr>(&self, key: &str) -> Result<T, FileError> {
        let s = self.meta_str(key)?;
        s.parse().map_err(|_| {
            FileError::field(
                self.path(),
                key,
                format!(
                    "metadata value {s:?} is not a valid {}",
                    std::any::type_name::<T>()
                ),
            )
        })
    }

    /// Writes the table atomically as one Parquet file (uncompressed), metadata both
    /// as Parquet key-value pairs and as Arrow schema metadata.
    pub fn write(&self, path: &Path) -> Result<(), FileError> {
        let n = self.n_rows();
        if let Some((name, _)) = self.columns.iter().find(|(_, c)| c.len() != n) {
            return Err(FileError::field(
                path,
                name,
                "column length differs from the first column",
            ));
        }
        let fields: Vec<Field> = self
            .columns
            .iter()
            .map(|(name, c)| Field::new(name, c.data_type(), false))
            .collect();
        let schema = Arc::new(Schema::new_with_metadata(
            fields,
            self.meta
                .clone()
                .into_iter()
                .collect::<std::collections::HashMap<_, _>>(),
        ));
        let arrays: Vec<ArrayRef> = self.columns.iter().map(|(_, c)| c.to_arrow()).collect();
        let batch = RecordBatch::try_new(schema.clone(), arrays)
            .map_err(|e| FileError::new(path, format!("cannot build record batch: {e}")))?;
        let kv = self
            .meta
            .iter()
            .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
            .collect();
        // No dictionaries, no compression, no statistics: the big tables are
        // floats and unique ids, where a dictionary never pays (trying one
        // was about half of the time of writing a 400000-particle snapshot),
        // Snappy saves nothing (20.8 MB either way) and no reader here
        // prunes by min/max. Without the last two the outputs of a
        // 2000-step md run at N = 400000 on 2 threads went from 3.1-3.2 % to
        // 2.5-2.8 % of its wall time. Snappy files still read.
        let props = WriterProperties::builder()
            .set_compression(Compression::UNCOMPRESSED)
            .set_statistics_enabled(EnabledStatistics::None)
            .set_dictionary_enabled(false)
            .set_key_value_metadata(Some(kv))
            .build();
        atomic_write(path, |file| {
            let mut w = ArrowWriter::try_new(file, schema, Some(props))?;
            w.write(&batch)?;
            w.close()?;
            Ok::<(), parquet::errors::ParquetError>(())
        })
    }

    /// Reads a Parquet file written by [`Table::write`] (or any file with
    /// non-null columns of the supported types).
    pub fn read(path: &Path) -> Result<Table, FileError> {
        let file =
            File::open(path).map_err(|e| FileError::new(path, format!("cannot open: {e}")))?;
        let builder = ParquetRecordBatchReaderBuilder::try_new(file)
            .map_err(|e| FileError::new(path, format!("not a readable Parquet file: {e}")))?;
        let mut meta: BTreeMap<String, String> = builder
            .schema()
            .metadata()
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        if let Some(kv) = builder.metadata().file_metadata().key_value_metadata() {
            for e in kv {
                if e.key != "ARROW:schema"
                    && let Some(v) = &e.value
                {
                    meta.insert(e.key.clone(), v.clone());
                }
            }
        }
        let mut columns = Vec::new();
        for f in builder.schema().fields() {
            let col = Column::empty_like(f.data_type()).ok_or_else(|| {
                FileError::field(
                    path,
                    f.name(),
                    format!("unsupported column type {}", f.data_type()),
                )
            })?;
            columns.push((f.name().clone(), col));
        }
        let reader = builder
            .build()
            .map_err(|e| FileError::new(path, format!("cannot read: {e}")))?;
        for batch in reader {
            let batch = batch.map_err(|e| FileError::new(path, format!("corrupt data: {e}")))?;
            for (k, (name, col)) in columns.iter_mut().enumerate() {
                if !col.extend_from(batch.column(k).as_ref()) {
                    return Err(FileError::field(path, name, "column holds null values"));
                }
            }
        }
        Ok(Table {
            columns,
            meta,
            source: Some(path.to_path_buf()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concatenation_refuses_mismatched_columns_and_keeps_shared_metadata() {
        let part = |c: Column, tag: &str| {
            let mut t = Table::new().with("t", Column::F64(vec![1.0])).with("x", c);
            t.set_meta("grancool.schema", "x/1");
            t.set_meta("tag", tag);
            t
        };
        let ok = Table::concat(
            vec![
                part(Column::F64(vec![2.0]), "a"),
                part(Column::F64(vec![3.0]), "b"),
            ],
            Path::new("x"),
        )
        .unwrap();
        assert_eq!(ok.f64("x").unwrap(), &[2.0, 3.0]);
        assert_eq!(ok.meta_str("grancool.schema").unwrap(), "x/1");
        assert!(
            !ok.meta.contains_key("tag"),
            "a key the parts disagree on is dropped"
        );
        let err = Table::concat(
            vec![
                part(Column::F64(vec![2.0]), "a"),
                part(Column::U64(vec![3]), "a"),
            ],
            Path::new("x"),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("x:") && err.contains("one schema"), "{err}");
    }

    #[test]
    fn round_trip_all_types() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.parquet");
        let mut t = Table::new()
            .with("a", Column::F64(vec![1.5, f64::MIN_POSITIVE, -0.0]))
            .with("b", Column::U32(vec![1, 2, u32::MAX]))
            .with("c", Column::U64(vec![0, 1 << 40, 3]))
            .with("d", Column::I64(vec![-1, 0, 1]))
            .with(
                "e",
                Column::Str(vec!["x".into(), String::new(), "zz".into()]),
            );
        t.set_meta("k", "v");
        t.write(&p).unwrap();
        let mut back = Table::read(&p).unwrap();
        assert_eq!(back.source.take().unwrap(), p);
        assert_eq!(back, t);
        assert_eq!(back.f64("b").unwrap_err().field.as_deref(), Some("b"));
        assert!(
            back.f64("nope")
                .unwrap_err()
                .to_string()
                .contains("missing column")
        );
    }

    #[test]
    fn rejects_ragged_columns() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.parquet");
        let t = Table::new()
            .with("a", Column::F64(vec![1.0]))
            .with("b", Column::F64(vec![]));
        assert_eq!(t.write(&p).unwrap_err().field.as_deref(), Some("b"));
        assert!(!p.exists());
    }
}
