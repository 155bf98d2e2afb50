"""The paper's point-to-keypoint voting network: the model (`model`), the
training samples of `posebench prepare-data samples` (`data`), and the ONNX
export with the contract of posebench's ONNX backend (`export`)."""
