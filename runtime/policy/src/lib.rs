//! Policy contract, ONNX loader, allocation-free executor, observation builder, action mapping.
