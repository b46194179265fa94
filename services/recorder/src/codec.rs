//! Field-by-field encoding of every bus message, generated from one field list per type:
//!
//! - a **packed binary** form: every field in declaration order, little-endian, no padding. It is what the
//!   `/raw/<topic>` channels carry and what replay decodes, so replay is bit-exact in every value. Fields are
//!   read one by one instead of copying the `repr(C)` struct as bytes because several messages have implicit
//!   trailing padding, and reading padding bytes is undefined behaviour in Rust.
//! - a **JSON** form (fields named as in `ipc_schemas`, `_pad`/`_reserved` left out) for Foxglove's plot and raw
//!   message panels, with a JSON Schema generated from the same list.
//! - a Python `struct` format string of the packed form, written into each raw channel's metadata so any reader
//!   can unpack the bytes without this crate.

use ipc_schemas::{
    ControlStatus, Goal, Header, JointCommand, ObjectState, PlannerLog, RobotState, SafetyOverride,
    Text, VlmReply, VlmRequest,
};
use serde_json::{json, Map, Value};
use std::fmt::Write as _;

/// A packed message that could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CodecError {
    #[error("packed message ends early: needed {needed} more bytes")]
    Truncated { needed: usize },
    #[error("packed message has {0} trailing bytes")]
    Trailing(usize),
    #[error("topic {0} has no packed form")]
    Unsupported(&'static str),
}

/// One encodable field type.
pub trait Field: Sized {
    fn put(&self, out: &mut Vec<u8>);
    fn take(inp: &mut &[u8]) -> Result<Self, CodecError>;
    fn json(&self, out: &mut String);
    fn schema() -> Value;
    /// Appends this field's Python `struct` format characters.
    fn pyfmt(out: &mut String);
}

fn take_bytes<'a>(inp: &mut &'a [u8], n: usize) -> Result<&'a [u8], CodecError> {
    if inp.len() < n {
        return Err(CodecError::Truncated {
            needed: n - inp.len(),
        });
    }
    let (head, tail) = inp.split_at(n);
    *inp = tail;
    Ok(head)
}

macro_rules! primitive {
    ($t:ty, $fmt:literal, $schema:literal) => {
        impl Field for $t {
            fn put(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn take(inp: &mut &[u8]) -> Result<Self, CodecError> {
                let b = take_bytes(inp, core::mem::size_of::<$t>())?;
                Ok(<$t>::from_le_bytes(b.try_into().expect("length checked")))
            }
            fn json(&self, out: &mut String) {
                let _ = write!(out, "{}", self);
            }
            fn schema() -> Value {
                json!({ "type": $schema })
            }
            fn pyfmt(out: &mut String) {
                out.push_str($fmt);
            }
        }
    };
}

primitive!(u8, "B", "integer");
primitive!(u32, "I", "integer");
primitive!(u64, "Q", "integer");

impl Field for f32 {
    fn put(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn take(inp: &mut &[u8]) -> Result<Self, CodecError> {
        let b = take_bytes(inp, 4)?;
        Ok(f32::from_le_bytes(b.try_into().expect("length checked")))
    }
    fn json(&self, out: &mut String) {
        // JSON has no NaN or infinity; the packed channel keeps the exact bits.
        if self.is_finite() {
            // Display prints the shortest decimal that reads back to the same f32.
            let _ = write!(out, "{}", self);
        } else {
            out.push_str("null");
        }
    }
    fn schema() -> Value {
        json!({ "type": ["number", "null"] })
    }
    fn pyfmt(out: &mut String) {
        out.push('f');
    }
}

impl<T: Field + Copy + Default, const N: usize> Field for [T; N] {
    fn put(&self, out: &mut Vec<u8>) {
        for v in self {
            v.put(out);
        }
    }
    fn take(inp: &mut &[u8]) -> Result<Self, CodecError> {
        let mut a = [T::default(); N];
        for v in a.iter_mut() {
            *v = T::take(inp)?;
        }
        Ok(a)
    }
    fn json(&self, out: &mut String) {
        out.push('[');
        for (i, v) in self.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            v.json(out);
        }
        out.push(']');
    }
    fn schema() -> Value {
        json!({ "type": "array", "items": T::schema(), "minItems": N, "maxItems": N })
    }
    fn pyfmt(out: &mut String) {
        let mut one = String::new();
        T::pyfmt(&mut one);
        if one.len() == 1 {
            let _ = write!(out, "{N}{one}");
        } else {
            for _ in 0..N {
                out.push_str(&one);
            }
        }
    }
}

impl<const N: usize> Field for Text<N> {
    fn put(&self, out: &mut Vec<u8>) {
        self.len.put(out);
        out.extend_from_slice(&self.bytes);
    }
    fn take(inp: &mut &[u8]) -> Result<Self, CodecError> {
        let len = u32::take(inp)?;
        let b = take_bytes(inp, N)?;
        let mut t = Text::<N> {
            len,
            ..Default::default()
        };
        t.bytes.copy_from_slice(b);
        Ok(t)
    }
    fn json(&self, out: &mut String) {
        match self.as_str() {
            Some(s) => json_str(s, out),
            None => out.push_str("null"),
        }
    }
    fn schema() -> Value {
        json!({ "type": ["string", "null"], "maxLength": N })
    }
    fn pyfmt(out: &mut String) {
        let _ = write!(out, "I{N}s");
    }
}

/// Appends `s` as a JSON string literal.
pub fn json_str(s: &str, out: &mut String) {
    out.push_str(&serde_json::to_string(s).expect("a str always serialises"));
}

fn schema_of<S, F: Field>(_: fn(&S) -> &F) -> Value {
    F::schema()
}

fn pyfmt_of<S, F: Field>(_: fn(&S) -> &F, out: &mut String) {
    F::pyfmt(out)
}

/// Implements [`Field`] for a struct from its complete field list (a missing field is a compile error, because
/// `take` builds the struct literal without `..Default`).
macro_rules! record {
    ($t:ty { $($f:ident),* $(,)? }) => {
        impl Field for $t {
            fn put(&self, out: &mut Vec<u8>) {
                $( self.$f.put(out); )*
            }
            fn take(inp: &mut &[u8]) -> Result<Self, CodecError> {
                // Struct expression fields are evaluated in the order written: the packed order.
                Ok(Self { $( $f: Field::take(inp)?, )* })
            }
            fn json(&self, out: &mut String) {
                out.push('{');
                let mut first = true;
                $(
                    if !stringify!($f).starts_with('_') {
                        if !first {
                            out.push(',');
                        }
                        first = false;
                        out.push_str(concat!("\"", stringify!($f), "\":"));
                        self.$f.json(out);
                    }
                )*
                let _ = first;
                out.push('}');
            }
            fn schema() -> Value {
                let mut props = Map::new();
                $(
                    if !stringify!($f).starts_with('_') {
                        props.insert(stringify!($f).to_string(), schema_of(|s: &$t| &s.$f));
                    }
                )*
                json!({ "type": "object", "properties": props })
            }
            fn pyfmt(out: &mut String) {
                $( pyfmt_of(|s: &$t| &s.$f, out); )*
            }
        }
    };
}

record!(Header {
    seq,
    stamp_ns,
    source,
    _reserved
});
record!(RobotState {
    header,
    tick,
    applied_command_seq,
    base_lin_vel,
    base_ang_vel,
    imu_quat,
    projected_gravity,
    accel,
    q,
    dq,
    tau,
    root_pos,
    root_quat,
    torso_imu_quat,
    torso_gyro,
    foot_contact,
    _pad,
    flags,
});
record!(ObjectState {
    header,
    pos,
    quat,
    half_extents,
    object_id,
    valid,
    attached,
    contacts,
    source,
    age_ms
});
record!(JointCommand {
    header,
    state_seq,
    goal_id,
    q,
    dq,
    kp,
    kd,
    tau_ff,
    mode,
    _pad
});
record!(Goal {
    header,
    goal_id,
    root_pos,
    root_quat,
    q,
    object_pos,
    object_quat,
    has_object,
    _pad,
    library_index,
    kind,
    duration_s,
});
record!(ControlStatus {
    header,
    mode,
    mode_reason,
    goal_id,
    root_err_m,
    joint_rmse_rad,
    object_err_m,
    stationary,
    rt_ok,
    joint_goal_untracked,
    goal_in_progress,
    ticks,
    overruns,
    skipped_ticks,
    safety_interventions,
    loop_allocations,
    state_age_us,
    wake_p50_us,
    wake_p99_us,
    wake_max_us,
    compute_p50_us,
    compute_p99_us,
    compute_max_us,
});
record!(PlannerLog { header, json });
record!(SafetyOverride {
    header,
    mode,
    reason
});
record!(VlmRequest {
    header,
    request_id,
    camera_seq,
    instruction,
    context_json
});
record!(VlmReply {
    header,
    request_id,
    status,
    keyframe_index,
    keyframe,
    object_to_manipulate,
    task_complete,
    _pad,
    latency_us,
    model_us,
    error,
});

/// The packed bytes of `v`.
pub fn encode<T: Field>(v: &T) -> Vec<u8> {
    let mut out = Vec::with_capacity(256);
    v.put(&mut out);
    out
}

/// Decodes a complete packed message (trailing bytes are an error: a layout mismatch, not data).
pub fn decode<T: Field>(mut bytes: &[u8]) -> Result<T, CodecError> {
    let v = T::take(&mut bytes)?;
    if !bytes.is_empty() {
        return Err(CodecError::Trailing(bytes.len()));
    }
    Ok(v)
}

/// The JSON text of `v`.
pub fn to_json<T: Field>(v: &T) -> String {
    let mut s = String::with_capacity(512);
    v.json(&mut s);
    s
}

/// The little-endian Python `struct` format of `T`'s packed form.
pub fn struct_format<T: Field>() -> String {
    let mut s = String::from("<");
    T::pyfmt(&mut s);
    s
}

/// JSON Schema (draft 2020-12) of `T`'s JSON form.
pub fn json_schema<T: Field>(title: &str) -> Value {
    let mut s = T::schema();
    if let Some(obj) = s.as_object_mut() {
        obj.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
        obj.insert("title".into(), json!(title));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_state() -> RobotState {
        let mut s = RobotState {
            header: Header {
                seq: 7,
                stamp_ns: 123_456_789,
                source: 2,
                _reserved: 0,
            },
            root_quat: [0.9, 0.1, -0.2, 0.3],
            foot_contact: [1, 0],
            flags: 5,
            ..Default::default()
        };
        for i in 0..29 {
            s.q[i] = i as f32 * 0.1 - 1.3;
            s.dq[i] = -(i as f32) * 1e-3;
            s.tau[i] = 1.0 / (i as f32 + 3.0);
        }
        s
    }

    #[test]
    fn a_packed_robot_state_decodes_to_the_identical_value() {
        let s = sample_state();
        let bytes = encode(&s);
        assert_eq!(decode::<RobotState>(&bytes).unwrap(), s);
    }

    #[test]
    fn a_packed_message_with_missing_or_extra_bytes_is_refused() {
        let bytes = encode(&sample_state());
        assert!(matches!(
            decode::<RobotState>(&bytes[..bytes.len() - 1]),
            Err(CodecError::Truncated { .. })
        ));
        let mut longer = bytes.clone();
        longer.push(0);
        assert_eq!(decode::<RobotState>(&longer), Err(CodecError::Trailing(1)));
    }

    #[test]
    fn the_json_form_names_every_public_field_and_reads_back_the_same_numbers() {
        let s = sample_state();
        let v: Value = serde_json::from_str(&to_json(&s)).unwrap();
        assert_eq!(v["header"]["seq"], 7);
        assert!(v.get("_pad").is_none());
        for i in 0..29 {
            assert_eq!(v["q"][i].as_f64().unwrap() as f32, s.q[i]);
        }
        let schema = json_schema::<RobotState>("kino.RobotState");
        let props = schema["properties"].as_object().unwrap();
        for key in v.as_object().unwrap().keys() {
            assert!(props.contains_key(key), "schema lacks {key}");
        }
    }

    #[test]
    fn non_finite_values_become_json_null_but_keep_their_bits_when_packed() {
        let mut s = sample_state();
        s.q[0] = f32::NAN;
        let v: Value = serde_json::from_str(&to_json(&s)).unwrap();
        assert!(v["q"][0].is_null());
        let back = decode::<RobotState>(&encode(&s)).unwrap();
        assert_eq!(back.q[0].to_bits(), s.q[0].to_bits());
    }

    #[test]
    fn the_struct_format_describes_exactly_the_packed_length() {
        // Python's struct.calcsize of "<" formats has no padding: count bytes per format character.
        fn calcsize(fmt: &str) -> usize {
            let mut n = 0;
            let mut count = String::new();
            for c in fmt.chars().skip(1) {
                if c.is_ascii_digit() {
                    count.push(c);
                    continue;
                }
                let k: usize = if count.is_empty() {
                    1
                } else {
                    count.parse().unwrap()
                };
                count.clear();
                n += k * match c {
                    'B' | 's' => 1,
                    'I' | 'f' => 4,
                    'Q' => 8,
                    other => panic!("unexpected format char {other}"),
                };
            }
            n
        }
        assert_eq!(
            calcsize(&struct_format::<RobotState>()),
            encode(&sample_state()).len()
        );
        let log = PlannerLog {
            header: Header::default(),
            json: Text::new("{\"a\":1}").unwrap(),
        };
        assert_eq!(calcsize(&struct_format::<PlannerLog>()), encode(&log).len());
    }

    #[test]
    fn text_fields_become_json_strings_with_escapes() {
        let mut r = VlmRequest::default();
        r.instruction.set("pick \"the\" box\n").unwrap();
        let v: Value = serde_json::from_str(&to_json(&r)).unwrap();
        assert_eq!(v["instruction"], "pick \"the\" box\n");
    }
}
