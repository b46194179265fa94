//! Typed iceoryx2 layer: nodes under a root, pre-created services, overwrite-oldest overflow, latest-sample polling.
