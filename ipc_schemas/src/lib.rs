//! The bus vocabulary: fixed-size repr(C) messages, service names, schema version.
