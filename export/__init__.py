"""The torch side: seed networks, training and ONNX export.

Installed with the `export` extra; runtime never imports it.
"""
