"""Dataset converters into sphpose's BOP layout (issue #4); see docs/datasets.md.

- :func:`~sphpose_cli.data.convert.ycb.prepare_ycb` -- YCB-Video (original PoseCNN layout).
- :func:`~sphpose_cli.data.convert.linemod.prepare_linemod` -- DenseFusion's Linemod_preprocessed,
  with PVNet fuse composition onto VOC/SUN2012 backgrounds (:mod:`.fuse`).
- :func:`~sphpose_cli.data.convert.bop_check.prepare_bop` -- check a BOP dataset, write the manifest.

Submodules import numpy/scipy/cv2; import them where they are used.
"""
