"""Geometry: rotations, rigid transforms and the pinhole camera (numpy: ``rotations.py``,
``camera.py``; torch, differentiable: ``torch_rotations.py``). Conventions: docs/conventions.md."""
