"""Training tools for the sign detector: dataset generator, SignNet, training, export,
evaluation, int8 quantization.

Importing this package loads nothing heavy. ``dataset`` and ``evaluate`` need only numpy,
OpenCV and the simulator; ``quantize`` needs onnx besides (the ``quantize`` extra); ``model``,
``train`` and ``export`` need PyTorch (the ``train`` extra) and import it when they are imported.
"""
