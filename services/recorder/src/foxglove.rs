//! The recorder's one protobuf schema of its own, `kino.PackedMessage { bytes data = 1; }`, which wraps the packed
//! bytes of each bus message for bit-exact replay. The channels a person looks at (FK transforms, markers,
//! images) use the Foxglove SDK's well-known types and schemas instead (`kino_viz`).
//!
//! The descriptor is encoded here by hand (a dozen tags) rather than pulling in a protobuf code generator for one
//! message with one field.

use std::fmt::Write as _;

/// Full name of the protobuf message wrapping packed bus messages.
pub const PACKED_SCHEMA_NAME: &str = "kino.PackedMessage";

fn varint(mut v: u64, out: &mut Vec<u8>) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

fn len_field(tag: u32, data: &[u8], out: &mut Vec<u8>) {
    varint(((tag as u64) << 3) | 2, out);
    varint(data.len() as u64, out);
    out.extend_from_slice(data);
}

fn int_field(tag: u32, v: u64, out: &mut Vec<u8>) {
    varint((tag as u64) << 3, out);
    varint(v, out);
}

/// The binary `google.protobuf.FileDescriptorSet` declaring `kino.PackedMessage`.
pub fn packed_descriptor_set() -> Vec<u8> {
    // FieldDescriptorProto: name = 1, number = 3, label = 4 (LABEL_OPTIONAL = 1), type = 5 (TYPE_BYTES = 12),
    // json_name = 10.
    let mut field = Vec::new();
    len_field(1, b"data", &mut field);
    int_field(3, 1, &mut field);
    int_field(4, 1, &mut field);
    int_field(5, 12, &mut field);
    len_field(10, b"data", &mut field);
    // DescriptorProto: name = 1, field = 2.
    let mut message = Vec::new();
    len_field(1, b"PackedMessage", &mut message);
    len_field(2, &field, &mut message);
    // FileDescriptorProto: name = 1, package = 2, message_type = 4, syntax = 12.
    let mut file = Vec::new();
    len_field(1, b"kino/packed_message.proto", &mut file);
    len_field(2, b"kino", &mut file);
    len_field(4, &message, &mut file);
    len_field(12, b"proto3", &mut file);
    // FileDescriptorSet: file = 1.
    let mut set = Vec::new();
    len_field(1, &file, &mut set);
    set
}

/// Wraps packed bytes as a `kino.PackedMessage` (field 1, length-delimited).
pub fn packed_message(data: &[u8], out: &mut Vec<u8>) {
    out.clear();
    len_field(1, data, out);
}

/// Unwraps a `kino.PackedMessage`; `None` if it is not one.
pub fn unpack_message(msg: &[u8]) -> Option<&[u8]> {
    if msg.is_empty() {
        // proto3 omits an empty bytes field.
        return Some(msg);
    }
    let (&tag, rest) = msg.split_first()?;
    if tag != 0x0a {
        return None;
    }
    let mut len: u64 = 0;
    let mut shift = 0;
    let mut i = 0;
    loop {
        let b = *rest.get(i)?;
        len |= ((b & 0x7f) as u64) << shift;
        i += 1;
        if b & 0x80 == 0 {
            break;
        }
        shift += 7;
        if shift > 63 {
            return None;
        }
    }
    let body = rest.get(i..)?;
    (body.len() as u64 == len).then_some(body)
}

/// `{sec, nsec}` of a time in ns.
pub fn time_json(ns: u64, out: &mut String) {
    let _ = write!(
        out,
        "{{\"sec\":{},\"nsec\":{}}}",
        ns / 1_000_000_000,
        ns % 1_000_000_000
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_packed_message_unwraps_to_its_payload_for_every_length_class() {
        for n in [0usize, 1, 127, 128, 300, 70_000] {
            let data: Vec<u8> = (0..n).map(|i| (i * 7) as u8).collect();
            let mut msg = Vec::new();
            packed_message(&data, &mut msg);
            assert_eq!(unpack_message(&msg).unwrap(), &data[..]);
        }
        assert!(unpack_message(&[0x12, 0x00]).is_none());
    }

    #[test]
    fn times_are_written_as_seconds_and_nanoseconds() {
        let mut s = String::new();
        time_json(3_500_000_000, &mut s);
        assert_eq!(s, "{\"sec\":3,\"nsec\":500000000}");
    }
}
