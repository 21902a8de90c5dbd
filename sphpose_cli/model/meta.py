"""What the network needs to know about a dataset, saved into every checkpoint.

:class:`DatasetMeta` holds the object list (class index ``c = position + 1``, 0 = background),
names, the ADD(-S) symmetric flags, the models' symmetries (BOP ``symmetries_discrete`` /
``symmetries_continuous`` in metres, for symmetry-aware training targets), surface points (with normals) sampled from each model for
the losses, the K + 1 keypoints of the graph branch, diameters, the mean object depth (plane
initialisation without depth) and the image size. ``to_dict``/``from_dict`` make it part of a
checkpoint, so ``sphpose infer`` needs only the run folder (the models' meshes, for the mesh
silhouette, are the exception: read from the dataset ``sphpose infer --data`` names).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sphpose_cli.errors import SphposeError
from sphpose_cli.geometry.camera import facing_camera, transform_points

META_VERSION = 1


@dataclass
class DatasetMeta:
    """Dataset facts, metres inside.

    obj_ids: object ids in dataset order; names, symmetric: per object, same order.
    model_points: obj_id → (N, 3) float32 surface points, metres, model frame.
    model_normals: obj_id → (N, 3) float32 unit outward normals (model frame), or absent.
    model_colours: obj_id → (N, 3) float32 RGB albedo in [0, 1] of the model points (vertex
        colours × texture, ``model/colour.py``), or absent (runs before issue #13's session 10:
        :meth:`with_colours` reads them from the dataset's models).
    model_meshes: obj_id → ((V, 3) float32 vertices, metres, model frame; (F, 3) int32 triangles),
        the models' meshes (the silhouette's ``model.silhouette_raster=mesh``), or absent. Kept in
        memory only, never in a checkpoint (a real dataset's meshes run to millions of numbers):
        a meta read back from one has none until :meth:`with_meshes` reads them from the dataset.
    keypoints: obj_id → (K+1, 3) float32 metres, model frame (rows 0..K-1 FPS, row K centre).
    diameters_m: obj_id → diameter, metres. mean_depth_m: mean GT z of the training split.
    image_size: (W, H) pixels.
    symmetries_discrete: obj_id → (S, 4, 4) float64 model-frame transforms ``x ↦ R x + t`` (t in
        metres) that map the model onto itself, identity not listed (BOP's form); absent or missing
        ids: none. symmetries_continuous: obj_id → list of {"axis": (3,) unit, "offset": (3,)
        metres}: the model is invariant to any rotation about the line ``offset + s · axis``.
    """

    obj_ids: list[int]
    names: list[str]
    symmetric: list[bool]
    model_points: dict[int, np.ndarray]
    keypoints: dict[int, np.ndarray]
    diameters_m: dict[int, float]
    mean_depth_m: float
    image_size: tuple[int, int]
    model_normals: dict[int, np.ndarray] | None = None
    dataset_name: str = ""
    symmetries_discrete: dict[int, np.ndarray] | None = None
    symmetries_continuous: dict[int, list[dict]] | None = None
    model_colours: dict[int, np.ndarray] | None = None
    model_meshes: dict[int, tuple[np.ndarray, np.ndarray]] | None = None

    @property
    def num_classes(self) -> int:
        """N + 1 segmentation classes (background = 0)."""
        return len(self.obj_ids) + 1

    def cls_of(self, obj_id: int) -> int:
        """Class index of an object id (position in ``obj_ids`` + 1)."""
        try:
            return self.obj_ids.index(int(obj_id)) + 1
        except ValueError:
            raise SphposeError(f"object {obj_id} is not one of this model's objects {self.obj_ids}") from None

    def obj_of(self, cls: int) -> int:
        """Object id of a class index ≥ 1."""
        return self.obj_ids[int(cls) - 1]

    def is_symmetric(self, obj_id: int) -> bool:
        return bool(self.symmetric[self.cls_of(obj_id) - 1])

    def symmetries(self, obj_id: int) -> tuple[np.ndarray, list[dict]]:
        """The object's symmetries: discrete (S, 4, 4) float64 (t metres; S may be 0) and the
        continuous list of {"axis", "offset" metres} (may be empty)."""
        disc = (self.symmetries_discrete or {}).get(int(obj_id))
        cont = (self.symmetries_continuous or {}).get(int(obj_id))
        return (np.zeros((0, 4, 4)) if disc is None else np.asarray(disc, np.float64).reshape(-1, 4, 4),
                list(cont or []))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dataset(cls, ds, keypoints_path: str | Path | None = None, num_keypoints: int = 8,
                     num_points: int = 2000, seed: int = 0) -> "DatasetMeta":
        """Build from a :class:`~sphpose_cli.data.bop.BopDataset`.

        Keypoints are read from ``keypoints_path`` (default ``<dataset>/models/
        sphpose_keypoints.json``) when it exists with this K; otherwise they are computed (seeded
        FPS over the mesh vertices + bbox centre, ``graph.keypoints``) and kept in the meta, which
        the run's checkpoints store. Nothing is written into the dataset.

        Args:
            ds: the dataset. num_keypoints: K. num_points: surface points per object.
            seed: seed of the surface sampling and of FPS.
        """
        from sphpose_cli.model.graph.keypoints import KEYPOINTS_FILE, load_keypoints, object_keypoints

        kp_path = Path(keypoints_path) if keypoints_path else ds.models_dir / KEYPOINTS_FILE
        obj_ids = list(ds.obj_ids)
        kps = load_keypoints(kp_path) if kp_path.is_file() else {}
        if any(i not in kps or len(kps[i]) != num_keypoints + 1 for i in obj_ids):
            # computed, never written into the dataset: they travel in the run's checkpoints (meta)
            kps = {i: object_keypoints(ds.model(i).vertices, num_keypoints, seed) for i in obj_ids}
        pts, nrm = {}, {}
        for k, i in enumerate(obj_ids):
            p, n = sample_model_surface(ds.model(i), num_points, seed + k)
            pts[i] = p.astype(np.float32)
            if n is not None:
                nrm[i] = n.astype(np.float32)
        return cls(obj_ids=obj_ids, names=[ds.name(i) for i in obj_ids],
                   symmetric=[bool(ds.objects[i].symmetric) for i in obj_ids], model_points=pts,
                   keypoints={i: np.asarray(kps[i], np.float32) for i in obj_ids},
                   diameters_m={i: float(ds.objects[i].diameter_m) for i in obj_ids},
                   mean_depth_m=float(ds.mean_object_depth_m()), image_size=dataset_image_size(ds),
                   model_normals=nrm if len(nrm) == len(obj_ids) else None,
                   dataset_name=(ds.manifest.name if ds.manifest and ds.manifest.name else ds.root.name),
                   symmetries_discrete={i: np.asarray(ds.objects[i].symmetries_discrete, np.float64).reshape(-1, 4, 4)
                                        for i in obj_ids},
                   symmetries_continuous={i: [_continuous(s) for s in ds.objects[i].symmetries_continuous]
                                          for i in obj_ids},
                   model_colours=model_colours(ds, pts), model_meshes=model_meshes(ds))

    def twins(self, obj_id: int) -> np.ndarray:
        """(S, 3, 3) the model's geometric twins (:func:`~sphpose_cli.model.colour.geometric_twins`
        of its surface points; computed once per object)."""
        from sphpose_cli.model.colour import geometric_twins

        cache = self.__dict__.setdefault("_twins", {})
        if int(obj_id) not in cache:
            cache[int(obj_id)] = geometric_twins(self.model_points[int(obj_id)], self.diameters_m[int(obj_id)])
        return cache[int(obj_id)]

    def near_axis(self, obj_id: int) -> tuple[int, np.ndarray] | None:
        """The model's near-symmetry axis (:func:`~sphpose_cli.model.axis_turns.near_symmetry_axis` of its
        surface points; None for an object scored as symmetric; computed once per object)."""
        from sphpose_cli.model.axis_turns import near_symmetry_axis

        cache = self.__dict__.setdefault("_near_axis", {})
        if int(obj_id) not in cache:
            cache[int(obj_id)] = None if self.is_symmetric(obj_id) else near_symmetry_axis(
                self.model_points[int(obj_id)], self.diameters_m[int(obj_id)])
        return cache[int(obj_id)]

    def verification_geometry(self, obj_id: int, m) -> dict:
        """What the depth verification needs of the model's shape, as the ``model`` config ``m`` asks:
        ``twins`` (``hypothesis_twins``) and ``axis`` (``hypothesis_axis_turns``), each None when not asked."""
        return dict(twins=self.twins(obj_id) if m.hypothesis_twins else None,
                    axis=self.near_axis(obj_id) if m.hypothesis_axis_turns >= 2 else None)

    def normals(self, obj_id: int) -> np.ndarray | None:
        """(N, 3) the outward normals at :attr:`model_points` ``[obj_id]``, or None (none kept)."""
        return None if self.model_normals is None else self.model_normals[int(obj_id)]

    def with_colours(self, ds) -> "DatasetMeta":
        """This meta with :attr:`model_colours` (read from ``ds``'s models when absent; in place)."""
        if self.model_colours is None:
            self.model_colours = model_colours(ds, self.model_points)
        return self

    def with_meshes(self, ds) -> "DatasetMeta":
        """This meta with :attr:`model_meshes` (read from ``ds``'s models when absent; in place)."""
        if self.model_meshes is None:
            self.model_meshes = model_meshes(ds)
        return self

    def mesh(self, obj_id: int) -> tuple[np.ndarray, np.ndarray] | None:
        """((V, 3) vertices metres, (F, 3) triangles) of the object's mesh, or None (none kept, or
        a model without faces)."""
        mesh = (self.model_meshes or {}).get(int(obj_id))
        return None if mesh is None or len(mesh[1]) == 0 else mesh

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict:
        """Plain data (lists) for ``torch.save``/JSON; inverse of :meth:`from_dict`."""
        arr = lambda d: {str(k): np.asarray(v).tolist() for k, v in d.items()}  # noqa: E731
        return {"version": META_VERSION, "obj_ids": list(self.obj_ids), "names": list(self.names),
                "symmetric": list(self.symmetric), "model_points": arr(self.model_points),
                "model_normals": None if self.model_normals is None else arr(self.model_normals),
                "keypoints": arr(self.keypoints),
                "diameters_m": {str(k): float(v) for k, v in self.diameters_m.items()},
                "mean_depth_m": float(self.mean_depth_m), "image_size": list(self.image_size),
                "dataset_name": self.dataset_name,
                "model_colours": None if self.model_colours is None else arr(self.model_colours),
                "symmetries_discrete": None if self.symmetries_discrete is None else arr(self.symmetries_discrete),
                "symmetries_continuous": None if self.symmetries_continuous is None else {
                    str(k): [{"axis": np.asarray(s["axis"]).tolist(), "offset": np.asarray(s["offset"]).tolist()}
                             for s in v] for k, v in self.symmetries_continuous.items()}}

    @classmethod
    def from_dict(cls, d: dict) -> "DatasetMeta":
        if not isinstance(d, dict) or d.get("version") != META_VERSION:
            raise SphposeError("checkpoint has no compatible dataset meta (re-train with this version)")
        arr = lambda x: {int(k): np.asarray(v, np.float32) for k, v in x.items()}  # noqa: E731
        return cls(obj_ids=[int(i) for i in d["obj_ids"]], names=list(d["names"]),
                   symmetric=[bool(s) for s in d["symmetric"]], model_points=arr(d["model_points"]),
                   keypoints=arr(d["keypoints"]),
                   diameters_m={int(k): float(v) for k, v in d["diameters_m"].items()},
                   mean_depth_m=float(d["mean_depth_m"]), image_size=tuple(int(x) for x in d["image_size"]),
                   model_normals=None if d.get("model_normals") is None else arr(d["model_normals"]),
                   dataset_name=d.get("dataset_name", ""),
                   model_colours=None if d.get("model_colours") is None else arr(d["model_colours"]),
                   # absent in checkpoints before issue #13: no symmetries known (targets as given)
                   symmetries_discrete=None if d.get("symmetries_discrete") is None else {
                       int(k): np.asarray(v, np.float64).reshape(-1, 4, 4) for k, v in d["symmetries_discrete"].items()},
                   symmetries_continuous=None if d.get("symmetries_continuous") is None else {
                       int(k): [_continuous(s) for s in v] for k, v in d["symmetries_continuous"].items()})

    # ------------------------------------------------------------------ loss targets
    def visible_points(self, obj_id: int, R_m2c: np.ndarray, t_m2c: np.ndarray, K: np.ndarray,
                       n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` camera-facing surface points of an instance, camera frame (Chamfer target).

        See :func:`visible_surface_points`; ``R_m2c`` (3, 3), ``t_m2c`` (3,) metres, ``K`` (3, 3).
        Returns (n, 3) float32 metres, camera frame.
        """
        nrm = self.normals(obj_id)
        return visible_surface_points(self.model_points[obj_id], nrm, R_m2c, t_m2c, K, n, rng,
                                      self.diameters_m[obj_id]).astype(np.float32)


def _continuous(s: dict) -> dict:
    """A continuous symmetry {"axis", "offset" metres} as float64 arrays, the axis made unit."""
    axis = np.asarray(s["axis"], np.float64).reshape(3)
    if not np.linalg.norm(axis) > 0:
        raise SphposeError(f"continuous symmetry with a zero axis {axis.tolist()}")
    return {"axis": axis / np.linalg.norm(axis), "offset": np.asarray(s.get("offset", np.zeros(3)), np.float64).reshape(3)}


def model_meshes(ds) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """obj_id → ((V, 3) float32 vertices, metres, model frame; (F, 3) int32 triangles) of ``ds``'s
    models (the PLY reader has split polygons into triangles; a point-cloud model: no triangles)."""
    out = {}
    for i in ds.obj_ids:
        mesh = ds.model(i)
        faces = np.zeros((0, 3), np.int32) if mesh.faces is None else np.asarray(mesh.faces, np.int32).reshape(-1, 3)
        out[int(i)] = (np.asarray(mesh.vertices, np.float32).reshape(-1, 3), faces)
    return out


def model_colours(ds, pts: dict[int, np.ndarray]) -> dict[int, np.ndarray]:
    """obj_id → (N, 3) float32 albedo in [0, 1] of the points ``pts[obj_id]`` (metres, model
    frame) on ``ds``'s meshes (:func:`~sphpose_cli.model.colour.surface_colours`)."""
    from sphpose_cli.model.colour import read_texture, surface_colours

    out = {}
    for i, p in pts.items():
        mesh = ds.model(i)
        out[int(i)] = surface_colours(mesh, p, read_texture(ds.model_path(i), mesh.texture_file))
    return out


def sample_model_surface(mesh, n: int, seed: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Area-uniform surface samples of a mesh (trimesh), or vertices of a point-cloud model.

    Args:
        mesh: :class:`~sphpose_cli.data.ply.PlyData` in metres (faces may be None).
        n: points to return. seed: sampling seed.
    Returns:
        points (n, 3) metres model frame; normals (n, 3) unit (face normals) or None.
    """
    rng = np.random.default_rng(seed)
    V = np.asarray(mesh.vertices, np.float64)
    if mesh.faces is not None and len(mesh.faces):
        import trimesh

        tm = trimesh.Trimesh(V, np.asarray(mesh.faces), process=False)
        pts, fi = trimesh.sample.sample_surface(tm, n, seed=rng)
        return np.asarray(pts), np.asarray(tm.face_normals[fi])
    idx = rng.choice(len(V), size=n, replace=len(V) < n)
    nrm = None if mesh.normals is None else np.asarray(mesh.normals, np.float64)[idx]
    return V[idx], nrm


def visible_surface_points(pts_m: np.ndarray, normals: np.ndarray | None, R_m2c: np.ndarray,
                           t_m2c: np.ndarray, K: np.ndarray, n: int, rng: np.random.Generator,
                           diameter_m: float) -> np.ndarray:
    """Surface points seen by the camera: front-facing and unoccluded by the object itself
    (:func:`visible_surface`). Fixed count ``n`` (drawn with replacement if fewer are visible).

    Args:
        pts_m: (N, 3) model points, metres, model frame; normals: (N, 3) or None.
        R_m2c: (3, 3); t_m2c: (3,) metres; K: (3, 3) pixels.
        n: points returned; rng: numpy Generator; diameter_m: object diameter, metres.
    Returns:
        (n, 3) float64 metres, camera frame.
    """
    x, seen = visible_surface(pts_m, normals, R_m2c, t_m2c, K, diameter_m)
    vis = x[seen]
    idx = rng.choice(len(vis), size=n, replace=len(vis) < n)
    return vis[idx]


def visible_surface(pts_m: np.ndarray, normals: np.ndarray | None, R_m2c: np.ndarray,
                    t_m2c: np.ndarray, K: np.ndarray, diameter_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The model points posed in the camera frame, (N, 3) float64 metres, and which of them the
    camera sees, (N,) bool (arguments as :func:`visible_surface_points`).

    Front-facing: :func:`~sphpose_cli.geometry.camera.facing_camera` (skipped without normals).
    Self-occlusion: a point z-buffer in the image, cells chosen so that about 4 points fall in each;
    a point is visible when its depth is within ``0.05 · diameter`` of the nearest point in its
    cell. Never empty: with fewer
    than 4 front-facing points, those in front of the camera (else all) are candidates.
    """
    R = np.asarray(R_m2c, np.float64)
    x = transform_points(np.asarray(pts_m, np.float64), R, t_m2c)
    keep = np.ones(len(x), bool)
    if normals is not None:
        keep &= facing_camera(normals, pts_m, R, t_m2c)
    keep &= x[:, 2] > 1e-6
    if keep.sum() < 4:
        keep = x[:, 2] > 1e-6 if (x[:, 2] > 1e-6).any() else np.ones(len(x), bool)
    cand = x[keep]
    uv = cand[:, :2] / cand[:, 2:3] * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])
    lo, hi = uv.min(0), uv.max(0)
    cells = max(1.0, np.sqrt(len(cand) / 10.0))
    cell = np.maximum((hi - lo) / cells, 1e-6)
    ij = np.floor((uv - lo) / cell).astype(np.int64)
    key = ij[:, 0] * (int(cells) + 2) + ij[:, 1]
    _, inv = np.unique(key, return_inverse=True)
    zmin = np.full(inv.max() + 1, np.inf)
    np.minimum.at(zmin, inv, cand[:, 2])
    seen = np.zeros(len(x), bool)
    seen[np.flatnonzero(keep)[cand[:, 2] <= zmin[inv] + 0.05 * diameter_m]] = True
    return x, seen


def dataset_image_size(ds) -> tuple[int, int]:
    """(W, H) from ``camera.json``, else from the first RGB image of the first split."""
    cam = ds.camera_json()
    if "width" in cam and "height" in cam:
        return int(cam["width"]), int(cam["height"])
    for split in ds.splits():
        for scene, im in ds.frames(split)[:1]:
            from PIL import Image

            with Image.open(ds.rgb_path(split, scene, im)) as img:
                return int(img.width), int(img.height)
    raise SphposeError(f"{ds.root}: cannot tell the image size (no camera.json and no images)")
