"""Rotation heads behind one interface: the spherical head (paper §3.1) and the MLP ablation.

``build_rotation_head(cfg, in_channels)`` returns a module with

- ``forward(feat (B, C, H, W) float32) -> dict``: ``"R"`` (B, 3, 3) coarse ``R_m2c`` (camera
  frame), ``"point_feat"`` (what :meth:`sample_points` reads), and for the sphere head
  ``"coeffs"`` (B, so3_dim) band-limited output, ``"index"`` (B,) argmax cell and ``"logits"``
  (B, G^3) when ``B * G^3 <= cfg.max_dense_logits`` (else streamed, never materialised);
- ``loss(out, R_gt (B, 3, 3), orbit=None, sigma_deg=0) -> scalar``: sphere: the paper's L_s
  (eq. 9), cross-entropy of the softmax over the grid at the cell nearest to ``R_gt``; with
  ``orbit`` (B, M, 3, 3) the probability mass of all of the orbit's cells; with ``sigma_deg > 0``
  the cross-entropy against a Gaussian over the geodesic distance to the target(s)
  (``loss.sym_target``, ``loss.sph_soft_sigma_deg``); mlp: mean squared Frobenius distance
  ``|R - R_gt|_F^2 = 4 (1 - cos angle)``, with ``orbit`` its minimum over the members;
- ``sample_points(out, uv (B, P, 2) crop coords in [-1, 1]) -> (B, P, out_channels)``;
- ``out_channels``.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as Fn
from torch.utils.checkpoint import checkpoint

from sphpose_cli.config import SphereConfig
from sphpose_cli.geometry.torch_rotations import rot6d_to_R
from sphpose_cli.model.sphere.fourier import SO3Fourier
from sphpose_cli.model.sphere.layers import S2Conv, SO3Act, SO3Conv, SO3Norm
from sphpose_cli.model.sphere.projection import HemisphereProjection, sample_alpha_beta_map, uv_to_sphere
from sphpose_cli.model.sphere.so3grid import (R_to_index, index_to_R, local_mean_rotation, orbit_cell_mask, soft_targets,
                                              split_index)


class SphereStack(nn.Module):
    """One S2 correlation + SO(3) correlations, a grid nonlinearity after each but the last.

    ``forward(f (B, C_in, (L+1)^2)) -> (F (B, C_last, so3_dim), hidden)`` where ``hidden`` is the
    last nonlinearity's grid values (B, C_hidden, n, n_beta, n) (Euler order alpha, beta, gamma).
    ``norm``: an equivariant :class:`SO3Norm` before every nonlinearity (``sphere.norm``);
    ``act_grid_beta``: the nonlinearities' grid size in beta (None: ``act_grid``).
    """

    def __init__(self, c_in: int, s2_channels: int, so3_channels: tuple[int, ...], L: int,
                 act_grid: int, act: str = "relu", norm: bool = False, act_grid_beta: int | None = None):
        super().__init__()
        self.s2 = S2Conv(c_in, s2_channels, L)
        chans = (s2_channels,) + tuple(so3_channels)
        self.convs = nn.ModuleList(SO3Conv(a, b, L) for a, b in zip(chans[:-1], chans[1:]))
        self.acts = nn.ModuleList(SO3Act(L, act_grid, act, act_grid_beta) for _ in range(len(so3_channels)))
        self.norms = nn.ModuleList(SO3Norm(c) if norm else nn.Identity() for c in chans[:-1])
        self.hidden_channels = chans[-2]

    def forward(self, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        F = self.s2(f)
        for i, (norm, act, conv) in enumerate(zip(self.norms, self.acts, self.convs)):
            if i + 1 < len(self.convs):
                F = act(norm(F))
            else:  # only the last nonlinearity's grid values are kept
                F, hidden = act(norm(F), return_grid=True)
            F = conv(F)
        return F, hidden


class SphericalHead(nn.Module):
    """Hemisphere projection -> :class:`SphereStack` -> correlation on the G^3 rotation grid."""

    def __init__(self, cfg: SphereConfig, in_channels: int):
        super().__init__()
        self.cfg, self.G = cfg, cfg.grid
        self.proj = HemisphereProjection(in_channels, cfg.proj_channels, cfg.lmax, cfg.proj_bandwidth,
                                         cfg.proj_radius)
        self.stack = SphereStack(cfg.proj_channels, cfg.s2_channels, cfg.so3_channels, cfg.lmax,
                                 cfg.act_grid_size, cfg.act, cfg.norm, cfg.act_grid_beta_size)
        self.out_grid = SO3Fourier(cfg.lmax, self.G, self.G, self.G)
        self._readout_cache: tuple | None = None
        self.out_channels = self.stack.hidden_channels

    def forward_coeffs(self, f: torch.Tensor) -> dict:
        """From S2 coefficients (B, C_p, (L+1)^2) of the hemisphere to the output dict."""
        F, hidden = self.stack(f)
        F = F[:, 0]
        fiber = hidden.amax(dim=-1).transpose(-1, -2)  # max over gamma: (B, C, n_beta, n_alpha)
        return {"point_feat": torch.cat([fiber, fiber[..., :1]], dim=-1), **self.read(F)}

    def read(self, F: torch.Tensor) -> dict:
        """The read-out of output coefficients F (B, so3_dim): ``coeffs``, ``index``, ``R`` and the
        dense ``logits`` (as :meth:`forward_coeffs`)."""
        out = {"coeffs": F}
        B = F.shape[0]
        if B * self.out_grid.size <= self.cfg.max_dense_logits:
            out["logits"] = self.out_grid.to_grid(F).reshape(B, -1)
            out["index"] = out["logits"].detach().argmax(dim=1)
        else:
            out["index"] = self._stream_argmax(F.detach())
        out["R"] = index_to_R(out["index"], self.G).to(F)
        readout = None if self.training else self.readout(F.device)
        if readout is not None:                                # the same function, read finer
            Gr = self.cfg.readout_grid
            out["R"] = index_to_R(self._stream_argmax(F.detach(), readout, Gr), Gr).to(F)
        elif not self.training and self.cfg.readout_mean_deg > 0:    # a sub-cell estimate
            out["R"] = local_mean_rotation(self.grid_logits(out), out["index"], self.G,
                                           math.radians(self.cfg.readout_mean_deg)).to(F)
        return out

    def readout(self, device=None) -> SO3Fourier | None:
        """The inference readout grid (``sphere.readout_grid``; None = the output grid); built on
        first use, not a submodule (no state), so an inference override of ``self.cfg`` takes."""
        Gr = self.cfg.readout_grid
        if not Gr or Gr == self.G:
            return None
        if self._readout_cache is None or self._readout_cache[0] != Gr:
            self._readout_cache = (Gr, SO3Fourier(self.cfg.lmax, Gr, Gr, Gr))
        return self._readout_cache[1].to(device) if device is not None else self._readout_cache[1]

    def forward(self, feat: torch.Tensor) -> dict:
        """feat: (B, C_in, H, W) float32 crop features of one object each."""
        return self.forward_coeffs(self.proj(feat))

    def _chunks(self, B: int, G: int | None = None) -> list[slice]:
        G = G or self.G
        per_row = max(1, B * G * G)
        step = max(1, min(G, self.cfg.max_dense_logits // (4 * per_row)))
        return [slice(j, min(G, j + step)) for j in range(0, G, step)]

    def _stream_argmax(self, F: torch.Tensor, grid: SO3Fourier | None = None, G: int | None = None) -> torch.Tensor:
        """(B,) flat argmax index on ``grid`` (default the output grid, G per Euler angle)."""
        best_v = torch.full((F.shape[0],), -torch.inf, device=F.device)
        best_i = torch.zeros(F.shape[0], dtype=torch.long, device=F.device)
        grid, G = (grid, G) if grid is not None else (self.out_grid, self.G)
        with torch.no_grad():
            for sl in self._chunks(F.shape[0], G):
                v = grid.to_grid(F, sl)  # (B, G, nb, G)
                nb = v.shape[-2]
                m, i = v.reshape(F.shape[0], -1).max(dim=1)
                idx = ((i // (nb * G)) * G + i // G % nb + sl.start) * G + i % G
                better = m > best_v
                best_v, best_i = torch.where(better, m, best_v), torch.where(better, idx, best_i)
        return best_i

    def log_normaliser(self, F: torch.Tensor) -> torch.Tensor:
        """``logsumexp`` of the grid logits (B,), streamed over beta chunks (checkpointed)."""
        parts = [checkpoint(lambda x, s=sl: self.out_grid.to_grid(x, s).flatten(1).logsumexp(1), F,
                            use_reentrant=False) for sl in self._chunks(F.shape[0])]
        return torch.stack(parts, dim=1).logsumexp(dim=1)

    def _grid_reduce(self, F: torch.Tensor, fn) -> torch.Tensor:
        """``fn(values (B, G, nb, G), beta slice) -> (B,)`` per beta chunk, stacked: (B, chunks)
        (checkpointed like :meth:`log_normaliser`: the grid is never held at once)."""
        return torch.stack([checkpoint(lambda x, s=sl: fn(self.out_grid.to_grid(x, s), s), F, use_reentrant=False)
                            for sl in self._chunks(F.shape[0])], dim=1)

    def loss(self, out: dict, R_gt: torch.Tensor, orbit: torch.Tensor | None = None,
             sigma_deg: float = 0.0) -> torch.Tensor:
        """Cross-entropy of the grid softmax ``p = softmax(f)`` (B, G^3), mean over the batch.

        - default (``orbit`` None, ``sigma_deg`` 0): paper eq. 9, ``-log p[i*]`` with ``i*`` the
          cell nearest to ``R_gt`` (B, 3, 3);
        - ``orbit`` (B, M, 3, 3), the allocentric rotations of the orbit's members: ``-log
          sum_{i in O} p_i = logsumexp_all f - logsumexp_{i in O} f``, O the set of the
          members' nearest cells (the probability mass of the whole orbit);
        - ``sigma_deg > 0``: ``-sum_i q_i log p_i = logsumexp f - sum_i q_i f_i`` with ``q`` the
          Gaussian over the geodesic distance of every cell to ``R_gt`` or, with ``orbit``, to
          the nearest member (:func:`~sphpose_cli.model.sphere.so3grid.soft_targets`).
        """
        F = out["coeffs"]
        if orbit is None and sigma_deg <= 0:
            target = R_to_index(R_gt.detach(), self.G).to(F.device)
            if "logits" in out:
                return Fn.cross_entropy(out["logits"], target)
            a, j, c = split_index(target, self.G)
            return (self.log_normaliser(F) - self.out_grid.at_cells(F, a, j, c)).mean()
        targets = R_gt[:, None] if orbit is None else orbit
        G, B = self.G, F.shape[0]
        if sigma_deg > 0:
            q = soft_targets(targets, G, math.radians(sigma_deg)).to(F.device, F.dtype)
            if "logits" in out:
                return -(q * Fn.log_softmax(out["logits"], dim=1)).sum(dim=1).mean()
            q4 = q.reshape(B, G, G, G)
            qf = self._grid_reduce(F, lambda v, s: (v * q4[:, :, s]).flatten(1).sum(1)).sum(dim=1)
            return (self.log_normaliser(F) - qf).mean()
        mask = orbit_cell_mask(targets, G).to(F.device)
        if "logits" in out:
            lg = out["logits"]
            return (lg.logsumexp(dim=1) - lg.masked_fill(~mask, -math.inf).logsumexp(dim=1)).mean()
        m4 = mask.reshape(B, G, G, G)
        lo = self._grid_reduce(F, lambda v, s: v.masked_fill(~m4[:, :, s], -math.inf).flatten(1).logsumexp(1))
        return (self.log_normaliser(F) - lo.logsumexp(dim=1)).mean()

    def grid_logits(self, out: dict) -> torch.Tensor:
        """All grid logits (B, G^3), flat index order: the dense ones, else streamed (no grad)."""
        if "logits" in out:
            return out["logits"].detach()
        F = out["coeffs"].detach()
        with torch.no_grad():
            parts = [self.out_grid.to_grid(F, sl) for sl in self._chunks(F.shape[0])]  # (B, G, nb, G)
        return torch.cat(parts, dim=2).reshape(F.shape[0], -1)

    def top_cells(self, out: dict, k: int, radius_rad: float) -> list[torch.Tensor]:
        """Up to ``k`` distinct top cells per object, the argmax ``out["index"]`` first; any two
        more than ``radius_rad`` radians apart (``model/hypotheses.py``, :func:`nms_cells`)."""
        from sphpose_cli.model.hypotheses import nms_cells

        return nms_cells(self.grid_logits(out), self.G, k, radius_rad, first=out["index"])

    def probabilities(self, out: dict) -> torch.Tensor:
        """Softmax over the grid (B, G^3) (needs dense logits)."""
        return out["logits"].softmax(dim=1)

    def sample_points(self, out: dict, uv: torch.Tensor) -> torch.Tensor:
        """Spherical features at crop points: uv (B, P, 2) in [-1, 1] -> (B, P, out_channels).

        The feature of a direction ``x`` is the max of the last hidden SO(3) feature over the
        fiber ``{g : g e_y = x}`` (equivariant: rotating the input rotates this S2 map), read at
        the point's orthographic correspondence on the visible hemisphere.
        """
        return sample_alpha_beta_map(out["point_feat"], uv_to_sphere(uv, self.cfg.proj_radius))


class MLPHead(nn.Module):
    """1x1 conv, global avg+max pool, MLP to 6D, Gram-Schmidt: the ablation's "MLP" row."""

    def __init__(self, cfg: SphereConfig, in_channels: int):
        super().__init__()
        self.cfg = cfg
        self.conv = nn.Sequential(nn.Conv2d(in_channels, cfg.proj_channels, 1), nn.ReLU())
        h = cfg.mlp_hidden
        self.mlp = nn.Sequential(nn.Linear(2 * cfg.proj_channels, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU(),
                                 nn.Linear(h, 6))
        with torch.no_grad():  # start at the identity rotation
            self.mlp[-1].weight.mul_(0.01)
            self.mlp[-1].bias.copy_(torch.tensor([1.0, 0, 0, 0, 1.0, 0]))
        self.out_channels = cfg.proj_channels

    def forward(self, feat: torch.Tensor) -> dict:
        x = self.conv(feat)
        pooled = torch.cat([x.mean(dim=(2, 3)), x.amax(dim=(2, 3))], dim=1)
        return {"R": rot6d_to_R(self.mlp(pooled)), "point_feat": x}

    def loss(self, out: dict, R_gt: torch.Tensor, orbit: torch.Tensor | None = None,
             sigma_deg: float = 0.0) -> torch.Tensor:
        """Mean squared Frobenius distance ``|R - R_gt|_F^2`` (= 4 (1 - cos angle)); with ``orbit``
        (B, M, 3, 3) its minimum over the members ``min_m |R - R_m|_F^2``. ``sigma_deg``: unused
        (soft targets are a classifier's)."""
        if orbit is None:
            return ((out["R"] - R_gt.to(out["R"])) ** 2).sum(dim=(1, 2)).mean()
        return ((out["R"][:, None] - orbit.to(out["R"])) ** 2).sum(dim=(2, 3)).amin(dim=1).mean()

    def sample_points(self, out: dict, uv: torch.Tensor) -> torch.Tensor:
        """Projected CNN features at crop points: uv (B, P, 2) -> (B, P, out_channels)."""
        s = Fn.grid_sample(out["point_feat"], uv[:, :, None, :].to(out["point_feat"]), align_corners=False)
        return s[..., 0].transpose(1, 2)


def build_rotation_head(cfg: SphereConfig, in_channels: int) -> nn.Module:
    """The spherical head (``cfg.head == "sphere"``) or the MLP head (``"mlp"``)."""
    return SphericalHead(cfg, in_channels) if cfg.head == "sphere" else MLPHead(cfg, in_channels)
