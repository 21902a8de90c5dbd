"""The renderer: moderngl over EGL (headless Mesa), with trimesh + embree ray casting as fallback.

One GL pass writes three targets — shaded RGB, float32 camera-frame z (metric depth, exact on
the triangle plane) and int32 instance ids — with occlusion by the z-buffer. A second cheap
pass, without depth test and with MAX blending into two RGBA8 targets, draws the full
(unoccluded) mask of up to 8 instances at once.

Conventions (OpenCV/BOP): camera x right, y down, z forward; pixel (row r, col c) has its
centre at (u, v) = (c, r). Model-to-camera: ``x_c = R_m2c @ x_m + t_m2c`` (metres).
Instance image: ``-1`` nothing, ``-2`` an occluder (support plane, clutter), ``i >= 0`` the
i-th entry of ``instances``.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field

import numpy as np

from sphpose_cli.data.synthetic.mesh import Mesh

EGL_APT = "apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri libgl1"


@dataclass
class Light:
    """Directional light in the camera frame: ``direction`` (3,) unit, surface -> light."""

    direction: np.ndarray = field(default_factory=lambda: np.array([0.3, -0.5, -0.8]) / np.linalg.norm([0.3, -0.5, -0.8]))
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    ambient: float = 0.35
    specular: float = 0.15


@dataclass
class Instance:
    """A mesh (by the key it was added under) at a pose: R_m2c (3, 3), t_m2c (3,) metres."""

    key: str
    R_m2c: np.ndarray
    t_m2c: np.ndarray


@dataclass
class RenderOutput:
    """rgb (H, W, 3) uint8 (0 where nothing); depth_m (H, W) float32 camera z, 0 where nothing;
    inst (H, W) int32 (-1 nothing, -2 occluder, i instance); full_masks (n, H, W) bool or None."""

    rgb: np.ndarray
    depth_m: np.ndarray
    inst: np.ndarray
    full_masks: np.ndarray | None


def gl_projection(K: np.ndarray, width: int, height: int, near: float, far: float) -> np.ndarray:
    """OpenGL clip matrix (4, 4) for an OpenCV camera K (3, 3), image rows flipped on read-back.

    Derivation: pixel column c covers window x in [c, c+1] with centre c + 0.5 = u + 0.5, so
    ``x_ndc = 2 (u + 0.5) / W - 1``; rows are read back bottom-up, so ``y_ndc = 1 - 2 (v + 0.5) / H``.
    With ``u = fx x/z + cx`` and ``w_clip = z``: P[0,0] = 2fx/W, P[0,2] = 2(cx+0.5)/W - 1,
    P[1,1] = -2fy/H, P[1,2] = 1 - 2(cy+0.5)/H. Depth maps z = near -> -1, z = far -> +1.
    """
    fx, fy, cx, cy, s = K[0, 0], K[1, 1], K[0, 2], K[1, 2], K[0, 1]
    P = np.zeros((4, 4))
    P[0, 0], P[0, 1], P[0, 2] = 2 * fx / width, 2 * s / width, 2 * (cx + 0.5) / width - 1
    P[1, 1], P[1, 2] = -2 * fy / height, 1 - 2 * (cy + 0.5) / height
    P[2, 2], P[2, 3] = (far + near) / (far - near), -2 * far * near / (far - near)
    P[3, 2] = 1.0
    return P


def model_view(R_m2c: np.ndarray, t_m2c: np.ndarray) -> np.ndarray:
    """(4, 4) homogeneous model-to-camera transform."""
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R_m2c, np.asarray(t_m2c).reshape(3)
    return M


_VS = """
#version 330
uniform mat4 mv; uniform mat4 proj;
in vec3 in_pos; in vec3 in_col; in vec2 in_uv;
out vec3 v_pc; out vec3 v_col; out vec2 v_uv;
void main() { vec4 pc = mv * vec4(in_pos, 1.0); v_pc = pc.xyz; v_col = in_col; v_uv = in_uv;
              gl_Position = proj * pc; }
"""
_FS = """
#version 330
uniform sampler2D tex; uniform int inst_id; uniform vec3 light_dir; uniform vec3 light_col;
uniform float ambient; uniform float spec;
in vec3 v_pc; in vec3 v_col; in vec2 v_uv;
layout(location = 0) out vec4 out_rgb; layout(location = 1) out float out_z; layout(location = 2) out int out_id;
void main() {
  vec3 n = normalize(cross(dFdx(v_pc), dFdy(v_pc)));
  vec3 view = normalize(-v_pc);
  if (dot(n, view) < 0.0) n = -n;
  vec3 albedo = v_col * texture(tex, vec2(v_uv.x, 1.0 - v_uv.y)).rgb;
  vec3 h = normalize(light_dir + view);
  float s = spec * pow(max(dot(n, h), 0.0), 32.0);
  out_rgb = vec4(albedo * (ambient + max(dot(n, light_dir), 0.0) * light_col) + s * light_col, 1.0);
  out_z = v_pc.z; out_id = inst_id;
}
"""
_MASK_VS = """
#version 330
uniform mat4 mv; uniform mat4 proj; in vec3 in_pos;
void main() { gl_Position = proj * (mv * vec4(in_pos, 1.0)); }
"""
_MASK_FS = """
#version 330
uniform int slot;
layout(location = 0) out vec4 m0; layout(location = 1) out vec4 m1;
void main() {
  m0 = vec4(float(slot == 0), float(slot == 1), float(slot == 2), float(slot == 3));
  m1 = vec4(float(slot == 4), float(slot == 5), float(slot == 6), float(slot == 7));
}
"""


class GLRenderer:
    """moderngl over EGL. Each process (worker) makes its own; raises if EGL is unavailable.

    Args:
        width, height: image size, pixels. near, far: clip planes, metres.
    """

    name = "moderngl-egl"

    def __init__(self, width: int, height: int, near: float = 0.02, far: float = 20.0):
        import moderngl

        self.mgl = moderngl
        self.W, self.H, self.near, self.far = int(width), int(height), near, far
        self.ctx = moderngl.create_context(standalone=True, backend="egl")
        self.prog = self.ctx.program(vertex_shader=_VS, fragment_shader=_FS)
        self.mask_prog = self.ctx.program(vertex_shader=_MASK_VS, fragment_shader=_MASK_FS)
        size = (self.W, self.H)
        self.fbo = self.ctx.framebuffer(
            color_attachments=[self.ctx.renderbuffer(size, 4), self.ctx.renderbuffer(size, 1, dtype="f4"),
                               self.ctx.renderbuffer(size, 1, dtype="i4")],
            depth_attachment=self.ctx.depth_renderbuffer(size))
        self.mask_fbo = self.ctx.framebuffer(
            color_attachments=[self.ctx.renderbuffer(size, 4), self.ctx.renderbuffer(size, 4)])
        self.meshes: dict[str, tuple] = {}
        self._white = self._texture(np.full((1, 1, 3), 255, np.uint8))

    def _texture(self, img: np.ndarray):
        img = np.ascontiguousarray(img, dtype=np.uint8)
        tex = self.ctx.texture((img.shape[1], img.shape[0]), 3, img.tobytes(), alignment=1)
        tex.build_mipmaps()
        tex.filter = (self.mgl.LINEAR_MIPMAP_LINEAR, self.mgl.LINEAR)
        tex.repeat_x = tex.repeat_y = True
        return tex

    def add_mesh(self, key: str, mesh: Mesh) -> None:
        """Upload a mesh (replacing one under the same key)."""
        if key in self.meshes:
            self.release_mesh(key)
        data = np.concatenate([mesh.vertices.astype(np.float32), mesh.vertex_colors_float(), mesh.uv_or_zero()], 1)
        vbo = self.ctx.buffer(np.ascontiguousarray(data, dtype=np.float32).tobytes())
        ibo = self.ctx.buffer(np.ascontiguousarray(mesh.faces, dtype=np.int32).tobytes())
        vao = self.ctx.vertex_array(self.prog, [(vbo, "3f 3f 2f", "in_pos", "in_col", "in_uv")], ibo)
        mvao = self.ctx.vertex_array(self.mask_prog, [(vbo, "3f 20x", "in_pos")], ibo)
        tex = self._texture(mesh.texture) if (mesh.texture is not None and mesh.uv is not None) else None
        self.meshes[key] = (vao, mvao, vbo, ibo, tex)

    def release_mesh(self, key: str) -> None:
        for obj in self.meshes.pop(key, ()):
            if obj is not None:
                obj.release()

    def render(self, K: np.ndarray, instances: list[Instance], light: Light | None = None,
               occluders: list[Instance] = (), full_masks: bool = True) -> RenderOutput:
        """Render ``instances`` (ids 0..n-1) and ``occluders`` (id -2) with camera K (3, 3)."""
        light = light or Light()
        proj = gl_projection(np.asarray(K, np.float64), self.W, self.H, self.near, self.far)
        ctx = self.ctx
        self.fbo.use()
        ctx.disable(self.mgl.BLEND | self.mgl.CULL_FACE)
        ctx.enable(self.mgl.DEPTH_TEST)
        self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        p = self.prog
        p["proj"].write(proj.T.astype(np.float32).tobytes())
        p["light_dir"].value = tuple(float(x) for x in light.direction / np.linalg.norm(light.direction))
        p["light_col"].value = tuple(float(x) for x in light.color)
        p["ambient"].value = float(light.ambient)
        p["spec"].value = float(light.specular)
        for label, inst in [(i + 1, x) for i, x in enumerate(instances)] + [(-1, x) for x in occluders]:
            vao, _, _, _, tex = self.meshes[inst.key]
            (tex or self._white).use(0)
            p["mv"].write(model_view(inst.R_m2c, inst.t_m2c).T.astype(np.float32).tobytes())
            p["inst_id"].value = label
            vao.render(self.mgl.TRIANGLES)
        H, W = self.H, self.W
        rgb = np.frombuffer(self.fbo.read(components=3, attachment=0, alignment=1), np.uint8).reshape(H, W, 3)[::-1]
        z = np.frombuffer(self.fbo.read(components=1, attachment=1, dtype="f4"), np.float32).reshape(H, W)[::-1]
        raw = np.frombuffer(self.fbo.read(components=1, attachment=2, dtype="i4"), np.int32).reshape(H, W)[::-1]
        inst_img = np.where(raw > 0, raw - 1, np.where(raw < 0, -2, -1)).astype(np.int32)
        masks = self._full_masks(proj, instances) if full_masks else None
        return RenderOutput(rgb.copy(), np.ascontiguousarray(z), inst_img, masks)

    def _full_masks(self, proj: np.ndarray, instances: list[Instance]) -> np.ndarray:
        ctx, n = self.ctx, len(instances)
        out = np.zeros((n, self.H, self.W), dtype=bool)
        self.mask_fbo.use()
        ctx.disable(self.mgl.DEPTH_TEST)
        ctx.enable(self.mgl.BLEND)
        ctx.blend_func = self.mgl.ONE, self.mgl.ONE
        ctx.blend_equation = self.mgl.MAX
        self.mask_prog["proj"].write(proj.T.astype(np.float32).tobytes())
        for start in range(0, n, 8):
            self.mask_fbo.clear(0.0, 0.0, 0.0, 0.0)
            for slot, inst in enumerate(instances[start:start + 8]):
                self.mask_prog["mv"].write(model_view(inst.R_m2c, inst.t_m2c).T.astype(np.float32).tobytes())
                self.mask_prog["slot"].value = slot
                self.meshes[inst.key][1].render(self.mgl.TRIANGLES)
            chans = [np.frombuffer(self.mask_fbo.read(components=4, attachment=a, alignment=1), np.uint8)
                     .reshape(self.H, self.W, 4)[::-1] for a in (0, 1)]
            m = np.concatenate(chans, axis=2) > 127
            k = min(8, n - start)
            out[start:start + k] = np.moveaxis(m[:, :, :k], 2, 0)
        ctx.blend_equation = self.mgl.FUNC_ADD
        ctx.disable(self.mgl.BLEND)
        return out

    def close(self) -> None:
        for key in list(self.meshes):
            self.release_mesh(key)
        self.ctx.release()


_NOTED = False


def egl_available() -> bool:
    """Whether a headless moderngl EGL context can be created in this process."""
    try:
        import moderngl

        moderngl.create_context(standalone=True, backend="egl").release()
        return True
    except Exception:
        return False


def make_renderer(width: int, height: int, backend: str = "auto"):
    """A renderer for (width, height): ``"gl"``, ``"embree"`` or ``"auto"`` (GL, else embree).

    ``SPHPOSE_RENDERER=gl|embree`` overrides ``auto``. When the EGL context cannot be made,
    ``auto`` prints a one-line note (once per process) and returns the embree ray caster.
    """
    global _NOTED
    backend = os.environ.get("SPHPOSE_RENDERER", backend) if backend == "auto" else backend
    if backend in ("auto", "gl"):
        try:
            return GLRenderer(width, height)
        except Exception as exc:  # no EGL / no Mesa: fall back
            if backend == "gl":
                raise
            if not _NOTED:
                print(f"note: OpenGL over EGL is unavailable ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
                      f"rendering with embree ray casting (slower). Fix: {EGL_APT}", file=sys.stderr)
                _NOTED = True
    from sphpose_cli.data.synthetic.raycast import EmbreeRenderer

    return EmbreeRenderer(width, height)
