//! Recordings with any damage, as `kino inspect` / `kino replay` / recovery read them: valid MCAP files (zstd and
//! uncompressed chunks) truncated, with bytes flipped, inserted or removed, spliced, or arbitrary bytes. Reading
//! never panics, never allocates what a length field claims beyond the file's own limits, and an error names the file.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use kino_recorder::read;
use kino_rt::fuzz::input;
use proptest::prelude::*;

fn seed(compression: Option<mcap::Compression>) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(512))
            .create(&mut out)
            .unwrap();
        let schema = w.add_schema("kino.Test", "jsonschema", b"{}").unwrap();
        let a = w
            .add_channel(schema, "/robot_state", "json", &Default::default())
            .unwrap();
        let b = w
            .add_channel(schema, "/goal", "json", &Default::default())
            .unwrap();
        for i in 0..60u64 {
            let ch = if i % 3 == 0 { b } else { a };
            let data = format!("{{\"tick\":{i},\"root_pos\":[{i},0.5,0.75]}}");
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: i as u32,
                    log_time: 1_000_000 * i,
                    publish_time: 1_000_000 * i,
                },
                data.as_bytes(),
            )
            .unwrap();
        }
        w.finish().unwrap();
    }
    out.into_inner()
}

fn record(op: u8, body: &[u8]) -> Vec<u8> {
    let mut v = vec![op];
    v.extend_from_slice(&(body.len() as u64).to_le_bytes());
    v.extend_from_slice(body);
    v
}

fn string(s: &str) -> Vec<u8> {
    let mut v = (s.len() as u32).to_le_bytes().to_vec();
    v.extend_from_slice(s.as_bytes());
    v
}

/// A file whose one zstd chunk holds a message record claiming 2^40 bytes.
fn terabyte_record_in_a_zstd_chunk() -> Vec<u8> {
    let mut inner = vec![mcap::records::op::MESSAGE];
    inner.extend_from_slice(&(1u64 << 40).to_le_bytes());
    inner.extend_from_slice(&[0u8; 32]);
    let compressed = zstd::bulk::compress(&inner, 3).unwrap();
    let mut chunk = Vec::new();
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message start time
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message end time
    chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes()); // uncompressed size
    chunk.extend_from_slice(&0u32.to_le_bytes()); // uncompressed crc (0: not checked)
    chunk.extend_from_slice(&string("zstd"));
    chunk.extend_from_slice(&(compressed.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&compressed);
    let mut header = string("");
    header.extend_from_slice(&string("kino-test"));
    let mut f = mcap::MAGIC.to_vec();
    f.extend(record(mcap::records::op::HEADER, &header));
    f.extend(record(mcap::records::op::CHUNK, &chunk));
    f.extend(record(mcap::records::op::DATA_END, &0u32.to_le_bytes()));
    f.extend_from_slice(mcap::MAGIC);
    f
}

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("kino-mcap-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Every reader of the recorder on one file: each returns, and an error names the file.
fn read_all(path: &Path) -> Result<(), String> {
    let p = path.display().to_string();
    let named = |e: read::ReadError| {
        let m = e.to_string();
        if m.contains(&p) {
            Ok(())
        } else {
            Err(format!("error does not name {p}: {m}"))
        }
    };
    if let Err(e) = read::inspect(path) {
        named(e)?;
    }
    if let Err(e) = read::bus_messages(path, None) {
        named(e)?;
    }
    let out = path.with_extension("recovered.mcap");
    if let Err(e) = read::recover(path, &out) {
        named(e)?;
    }
    let _ = std::fs::remove_file(out);
    Ok(())
}

#[test]
fn the_seed_recordings_are_read_in_full() {
    for c in [Some(mcap::Compression::Zstd), None] {
        let p = dir().join(format!("seed-{}.mcap", c.is_some()));
        std::fs::write(&p, seed(c)).unwrap();
        let r = read::inspect(&p).unwrap();
        assert_eq!(r.messages, 60, "{r:?}");
        assert!(r.has_summary && r.error.is_none(), "{r:?}");
    }
}

#[test]
fn a_record_claiming_a_terabyte_inside_a_compressed_chunk_is_refused_without_allocating_it() {
    let p = dir().join("terabyte.mcap");
    std::fs::write(&p, terabyte_record_in_a_zstd_chunk()).unwrap();
    // Before the record-length limit, reading this reserved and zero-filled 2^40 bytes.
    let r = read::inspect(&p).unwrap();
    assert_eq!(r.messages, 0);
    assert!(r.error.is_some(), "{r:?}");
    read_all(&p).unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn a_truncated_or_corrupted_recording_is_read_up_to_its_damage_or_refused_naming_the_file(
        bytes in input(
            vec![seed(Some(mcap::Compression::Zstd)), seed(None), terabyte_record_in_a_zstd_chunk()],
            2048,
        ),
        case in any::<u64>(),
    ) {
        let p = dir().join(format!("case-{case}.mcap"));
        std::fs::write(&p, &bytes).unwrap();
        let r = read_all(&p);
        let _ = std::fs::remove_file(&p);
        prop_assert!(r.is_ok(), "{:?}", r);
    }
}
