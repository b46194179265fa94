//! Async gateway to VLM servers (Ollama, OpenAI-compatible) with strict reply validation.
