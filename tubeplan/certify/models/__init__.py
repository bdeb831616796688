"""Models as values (learned, RCCM-P, gain form), their file format and the ONNX export."""
