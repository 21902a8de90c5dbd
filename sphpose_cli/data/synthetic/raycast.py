"""trimesh + embree ray casting: the pip-only fallback renderer and the GL renderer's test oracle.

One ray per pixel centre (u, v) = (col, row) through K^-1 [u, v, 1]; the first hit gives the
camera-frame z, the instance and (by barycentric interpolation) colour and uv. Same interface
and outputs as :class:`sphpose_cli.data.synthetic.render.GLRenderer`.
"""

from __future__ import annotations

import numpy as np

from sphpose_cli.data.synthetic.mesh import Mesh
from sphpose_cli.data.synthetic.render import Instance, Light, RenderOutput


def pixel_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H*W, 3) camera-frame ray directions through pixel centres, row-major, z = 1."""
    v, u = np.mgrid[0:height, 0:width]
    uv1 = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], 1).astype(np.float64)
    return uv1 @ np.linalg.inv(np.asarray(K, np.float64)).T


def _intersector(mesh_c):
    import trimesh

    try:
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        return RayMeshIntersector(mesh_c)
    except Exception:  # pragma: no cover - embreex missing: trimesh's pure-numpy intersector
        return trimesh.ray.ray_triangle.RayMeshIntersector(mesh_c)


class EmbreeRenderer:
    """Ray-casting renderer (CPU, pip only). Args: width, height pixels."""

    name = "embree"

    def __init__(self, width: int, height: int):
        self.W, self.H = int(width), int(height)
        self.meshes: dict[str, Mesh] = {}

    def add_mesh(self, key: str, mesh: Mesh) -> None:
        self.meshes[key] = mesh

    def release_mesh(self, key: str) -> None:
        self.meshes.pop(key, None)

    def render(self, K: np.ndarray, instances: list[Instance], light: Light | None = None,
               occluders: list[Instance] = (), full_masks: bool = True) -> RenderOutput:
        import trimesh

        light = light or Light()
        items = [(i, x) for i, x in enumerate(instances)] + [(-2, x) for x in occluders]
        verts, faces, labels, owners, off = [], [], [], [], 0
        for label, inst in items:
            m = self.meshes[inst.key]
            verts.append(m.vertices @ np.asarray(inst.R_m2c).T + np.asarray(inst.t_m2c).reshape(1, 3))
            faces.append(m.faces + off)
            labels.append(np.full(len(m.faces), label, np.int32))
            owners.append(np.stack([np.full(len(m.faces), len(owners)), np.arange(len(m.faces))], 1))
            off += len(m.vertices)
        H, W = self.H, self.W
        rgb = np.zeros((H * W, 3), np.uint8)
        depth = np.zeros(H * W, np.float32)
        inst_img = np.full(H * W, -1, np.int32)
        dirs = pixel_rays(K, W, H)
        if items:
            V, F = np.concatenate(verts), np.concatenate(faces)
            tm = trimesh.Trimesh(V, F, process=False)
            tri, ray, loc = _intersector(tm).intersects_id(np.zeros_like(dirs), dirs, multiple_hits=False,
                                                           return_locations=True)
            depth[ray] = loc[:, 2]
            lab = np.concatenate(labels)
            inst_img[ray] = lab[tri]
            rgb[ray] = self._shade(tm, tri, loc, np.concatenate(owners), items, light)
        masks = None
        if full_masks:
            masks = np.zeros((len(instances), H, W), bool)
            for i, inst in enumerate(instances):
                m = self.meshes[inst.key]
                vc = m.vertices @ np.asarray(inst.R_m2c).T + np.asarray(inst.t_m2c).reshape(1, 3)
                hit = _intersector(trimesh.Trimesh(vc, m.faces, process=False)).intersects_any(np.zeros_like(dirs), dirs)
                masks[i] = hit.reshape(H, W)
        return RenderOutput(rgb.reshape(H, W, 3), depth.reshape(H, W), inst_img.reshape(H, W), masks)

    def _shade(self, tm, tri, loc, owners, items, light: Light) -> np.ndarray:
        """Lambert + Blinn-Phong like the GL shader: (n_hits, 3) uint8."""
        from trimesh.triangles import points_to_barycentric

        bary = points_to_barycentric(tm.triangles[tri], loc)
        albedo = np.ones((len(tri), 3))
        which, local = owners[tri, 0], owners[tri, 1]
        for k, (_, inst) in enumerate(items):
            sel = which == k
            if not sel.any():
                continue
            m = self.meshes[inst.key]
            fv = m.faces[local[sel]]
            b = bary[sel][:, :, None]
            col = (m.vertex_colors_float()[fv] * b).sum(1)
            if m.texture is not None and m.uv is not None:
                uv = (m.uv[fv] * b).sum(1)
                th, tw = m.texture.shape[:2]
                x = np.clip(np.floor((uv[:, 0] % 1.0) * tw), 0, tw - 1).astype(int)
                y = np.clip(np.floor((1 - uv[:, 1] % 1.0) * th), 0, th - 1).astype(int)
                col = col * m.texture[y, x] / 255.0
            albedo[sel] = col
        n = tm.face_normals[tri]
        view = -loc / np.linalg.norm(loc, axis=1, keepdims=True)
        n = np.where((np.sum(n * view, 1) < 0)[:, None], -n, n)
        ldir = light.direction / np.linalg.norm(light.direction)
        h = ldir + view
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        spec = light.specular * np.maximum((n * h).sum(1), 0) ** 32
        c = albedo * (light.ambient + np.maximum(n @ ldir, 0)[:, None] * light.color) + spec[:, None] * light.color
        return np.clip(np.round(c * 255), 0, 255).astype(np.uint8)

    def close(self) -> None:
        self.meshes.clear()
