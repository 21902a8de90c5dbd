"""sphpose: 6DoF object pose estimation by spatial feature mapping.

Package layout, by stage of the data flow (see docs/architecture.md):
``data`` (BOP datasets, converters, synthetic renderer), ``geometry`` (rotations, cameras),
``model`` (segmentation CNN, spherical branch, graph stages), ``engine`` (training, inference),
``eval`` (the trusted evaluator), ``cli`` (typer commands).
"""

__version__ = "0.1.0"
