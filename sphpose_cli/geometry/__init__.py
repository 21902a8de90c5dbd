"""Geometry: rotations, rigid transforms and the pinhole camera. Conventions: docs/conventions.md."""
