"""2D pose: keypoint schema, keypoint files, ONNX pose models and their decoders."""
