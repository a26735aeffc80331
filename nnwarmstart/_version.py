"""The package version, in one place: ``pyproject.toml`` reads it from here (``tool.setuptools.dynamic``),
``nnwarmstart.__version__``, ``nnws --version``, checkpoints and ONNX exports report it."""

__version__ = "0.11.0"
