"""Trained models in formats that run without imlectl's training stack (ONNX for ONNX Runtime)."""

from imlectl.export.onnx import export_onnx, onnx_model_bytes

__all__ = ["export_onnx", "onnx_model_bytes"]
