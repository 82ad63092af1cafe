//! The index Arrow IPC file: round trip, atomic replace, schema checks.

use std::sync::Arc;

use arrow_array::{Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use carp_ingest::index::{IndexRow, index_schema, read_index, write_index};

fn rows() -> Vec<IndexRow> {
    vec![
        IndexRow {
            token: "0a0b0c0d0e0f1011".into(),
            log_name: "2021.05.12.22.00.38_veh-35_01008_01518".into(),
            db_path: "/data/splits/mini/2021.05.12.22.00.38_veh-35_01008_01518.db".into(),
            location: "us-nv-las-vegas-strip".into(),
            scenario_type: "changing_lane".into(),
            timestamp_us: 1_620_858_198_150_622,
            scene_name: "scene-0003".into(),
            roadblock_ids: vec![17_001, -3, 42],
        },
        IndexRow {
            token: "ffee".into(),
            log_name: "b".into(),
            db_path: "b.db".into(),
            location: "sg-one-north".into(),
            scenario_type: "unknown".into(),
            timestamp_us: -1,
            scene_name: String::new(),
            roadblock_ids: vec![],
        },
    ]
}

/// `rows()` as read back: the relative `b.db` was stored against the current directory.
fn rows_absolute() -> Vec<IndexRow> {
    let mut r = rows();
    r[1].db_path = std::env::current_dir()
        .unwrap()
        .join("b.db")
        .to_string_lossy()
        .into_owned();
    r
}

#[test]
fn round_trip_and_atomic_replace() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("index.arrow");
    write_index(&rows(), &p).unwrap();
    assert_eq!(read_index(&p).unwrap(), rows_absolute());
    // Overwrite with fewer rows; no temp file is left behind.
    write_index(&rows()[1..], &p).unwrap();
    assert_eq!(read_index(&p).unwrap(), rows_absolute()[1..].to_vec());
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names, ["index.arrow"]);
    // Empty index round-trips too.
    write_index(&[], &p).unwrap();
    assert!(read_index(&p).unwrap().is_empty());
}

#[test]
fn many_rows_span_batches_and_bytes_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let many: Vec<IndexRow> = (0..70_000)
        .map(|i| IndexRow {
            token: format!("{i:016x}"),
            timestamp_us: i,
            roadblock_ids: vec![i % 7; (i % 3) as usize],
            ..Default::default()
        })
        .collect();
    let (p1, p2) = (dir.path().join("a.arrow"), dir.path().join("b.arrow"));
    write_index(&many, &p1).unwrap();
    write_index(&many, &p2).unwrap();
    assert_eq!(std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
    let back = read_index(&p1).unwrap();
    assert_eq!(back.len(), 70_000);
    assert_eq!(back[65_537], many[65_537]);
    assert_eq!(back, many);
}

#[test]
fn a_relative_db_path_in_the_file_is_read_against_the_index_folder() {
    use arrow_array::builder::{Int64Builder, ListBuilder};
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("cache");
    std::fs::create_dir_all(&sub).unwrap();
    let p = sub.join("index.arrow");
    // Written by hand (not by write_index, which stores absolute paths).
    let schema = Arc::new(index_schema());
    let text = |v: &str| -> arrow_array::ArrayRef { Arc::new(StringArray::from(vec![v, v])) };
    let mut rb = ListBuilder::new(Int64Builder::new());
    for _ in 0..2 {
        rb.values().append_slice(&[1]);
        rb.append(true);
    }
    let paths: arrow_array::ArrayRef =
        Arc::new(StringArray::from(vec!["../logs/x.db", "/abs/y.db"]));
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            text("t"),
            text("x"),
            paths,
            text("loc"),
            text("unknown"),
            Arc::new(Int64Array::from(vec![1, 2])),
            text("s"),
            Arc::new(rb.finish()),
        ],
    )
    .unwrap();
    let mut w = arrow_ipc::writer::FileWriter::try_new(std::fs::File::create(&p).unwrap(), &schema)
        .unwrap();
    w.write(&batch).unwrap();
    w.finish().unwrap();
    let back = read_index(&p).unwrap();
    assert_eq!(
        std::path::Path::new(&back[0].db_path),
        sub.join("../logs/x.db")
    );
    assert_eq!(back[1].db_path, "/abs/y.db");
}

#[test]
fn written_schema_is_the_documented_one() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("index.arrow");
    write_index(&rows(), &p).unwrap();
    let reader =
        arrow_ipc::reader::FileReader::try_new(std::fs::File::open(&p).unwrap(), None).unwrap();
    let names: Vec<_> = reader
        .schema()
        .fields()
        .iter()
        .map(|f| f.name().clone())
        .collect();
    assert_eq!(
        names,
        [
            "token",
            "log_name",
            "db_path",
            "location",
            "scenario_type",
            "timestamp_us",
            "scene_name",
            "roadblock_ids"
        ]
    );
    assert_eq!(reader.schema().as_ref(), &index_schema());
}

#[test]
fn foreign_file_is_an_arrow_error_naming_the_column() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("other.arrow");
    let schema = Arc::new(Schema::new(vec![
        Field::new("token", DataType::Utf8, false),
        Field::new("timestamp_us", DataType::Int64, false),
    ]));
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(StringArray::from(vec!["a"])),
            Arc::new(Int64Array::from(vec![1])),
        ],
    )
    .unwrap();
    let mut w = arrow_ipc::writer::FileWriter::try_new(std::fs::File::create(&p).unwrap(), &schema)
        .unwrap();
    w.write(&batch).unwrap();
    w.finish().unwrap();
    let e = read_index(&p).unwrap_err();
    assert_eq!(e.reason_code(), "arrow");
    assert!(e.to_string().contains("log_name"), "{e}");
    std::fs::write(&p, b"garbage").unwrap();
    assert_eq!(read_index(&p).unwrap_err().reason_code(), "arrow");
}
