"""The planner at run time: a DreamCell exported to ONNX, run with onnxruntime (planner).
Never imports torch."""
