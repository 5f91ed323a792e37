//! Writer path: tracker samples per second through CDR encode + MCAP write (zstd chunks),
//! against the `mcap` crate writing the same pre-encoded bytes alone, in the same run.
//!
//! Run: `cargo bench --bench writer` (results and the ratio: BENCHMARKS.md).

use std::hint::black_box;
use std::io::Cursor;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use graspdb::encoding::{
    CdrWriter, Header, Message, MessageType, TfMessage, TransformStamped, MESSAGE_ENCODING, SCHEMA_ENCODING,
};
use mcap::records::MessageHeader;

const SAMPLES: usize = 2400; // 10 s of one 240 Hz Liberty
const ROLES: [&str; 6] = ["thumb", "index", "middle", "ring", "little", "object"];

fn samples() -> Vec<(u64, TfMessage)> {
    (0..SAMPLES)
        .map(|k| {
            let t = 1_797_120_000_000_000_000 + k as u64 * 4_166_667;
            let transforms = ROLES
                .iter()
                .enumerate()
                .map(|(i, role)| TransformStamped {
                    header: Header::new(t, "tracker"),
                    child_frame_id: (*role).to_string(),
                    translation_m: [0.3 + i as f64 * 0.01, 0.1 + k as f64 * 1e-4, 0.05],
                    rotation_xyzw: [0.0, 0.0, (k as f64 * 1e-3).sin(), (k as f64 * 1e-3).cos()],
                })
                .collect();
            (t, TfMessage { transforms })
        })
        .collect()
}

fn writer() -> (mcap::Writer<Cursor<Vec<u8>>>, u16) {
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(1 << 20))
        .create(Cursor::new(Vec::with_capacity(1 << 22)))
        .expect("in-memory writer");
    let ty = MessageType::TfMessage;
    let schema = w.add_schema(ty.name(), SCHEMA_ENCODING, ty.schema_text().as_bytes()).expect("schema");
    let channel =
        w.add_channel(schema, "/tracker/tf", MESSAGE_ENCODING, &Default::default()).expect("channel");
    (w, channel)
}

fn header(channel_id: u16, seq: usize, t: u64) -> MessageHeader {
    MessageHeader { channel_id, sequence: seq as u32, log_time: t, publish_time: t }
}

fn bench(c: &mut Criterion) {
    let input = samples();
    let encoded: Vec<(u64, Vec<u8>)> = input
        .iter()
        .map(|(t, m)| {
            let mut w = CdrWriter::new();
            m.encode(&mut w);
            (*t, w.into_bytes())
        })
        .collect();
    let mut group = c.benchmark_group("writer_path");
    group.throughput(Throughput::Elements(SAMPLES as u64));
    group.bench_function("graspdb_encode_and_write", |b| {
        b.iter_batched(
            writer,
            |(mut w, ch)| {
                let mut cdr = CdrWriter::with_capacity(4096);
                for (seq, (t, msg)) in input.iter().enumerate() {
                    cdr.reset();
                    msg.encode(&mut cdr);
                    w.write_to_known_channel(&header(ch, seq, *t), cdr.as_bytes()).expect("write");
                }
                w.finish().expect("finish");
                black_box(w.into_inner().into_inner().len())
            },
            BatchSize::LargeInput,
        )
    });
    group.bench_function("mcap_write_pre_encoded", |b| {
        b.iter_batched(
            writer,
            |(mut w, ch)| {
                for (seq, (t, bytes)) in encoded.iter().enumerate() {
                    w.write_to_known_channel(&header(ch, seq, *t), bytes).expect("write");
                }
                w.finish().expect("finish");
                black_box(w.into_inner().into_inner().len())
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
