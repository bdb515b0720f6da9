"""The DreamCell in torch (training only; the runtime uses the ONNX export)."""

__all__: list[str] = []
