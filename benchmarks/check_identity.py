"""Bit-identity check of PoseNet across a refactor: losses, every gradient and the predicted
poses of 12 variants on the tiny generated batch of ``tests/model/conftest.py`` (two SGD steps,
then oracle, predicted (faked segmentation, depth band) and RGB-only inference), compared with
``torch.equal``. Not a timing: nothing goes to ``results/``.

    PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/check_identity.py save /tmp/ref.pt      # before
    PYTHONPATH=$PWD OMP_NUM_THREADS=1 python benchmarks/check_identity.py compare /tmp/ref.pt   # after

``compare`` exits 1 when any tensor differs. Optional trailing arguments pick variants.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _fixtures():
    """tests/model/conftest.py (tiny_config, tiny_meta, tiny_batch), loaded by path."""
    spec = importlib.util.spec_from_file_location("model_conftest", ROOT / "tests" / "model" / "conftest.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


VARIANTS = {
    "mini": [],
    "poisson": ["model.sampler=poisson", "model.global_feature=0"],
    "mlp": ["sphere.head=mlp"],
    "nosphere": ["model.use_sphere=false"],
    "cnn": ["model.regression=cnn"],
    "param": ["model.target=parameter"],
    "cnnparam": ["model.regression=cnn", "model.target=parameter"],
    "norefine": ["model.refine=false"],
    "nodepth": ["model.use_depth=false"],
    "maxinst": ["model.max_train_instances=1", "model.kp_relative=false", "model.coarse_feature=false"],
    "closest": ["graph.matching=closest", "model.t_from_centre=false"],
    "icp": ["model.icp=true", "model.mask_depth_band=0.1", "model.min_mask_px=1"],
}

def run(extra: list[str]) -> dict:
    """name → tensor of one variant: losses and gradients of two steps, predictions."""
    from sphpose_cli.model.network import build_model

    mc = _fixtures()
    torch.manual_seed(0)
    np.random.seed(0)
    cfg = mc.tiny_config(*extra)
    meta = mc.tiny_meta()
    net = build_model(cfg, meta)
    net.train()
    res = {}
    for step in range(2):
        batch = mc.tiny_batch(step)
        out = net(batch)
        net.zero_grad()
        out["loss"].backward()
        for k, v in out.items():
            res[f"s{step}.{k}"] = v.detach().clone()
        for pn, p in net.named_parameters():
            if p.grad is not None:
                res[f"s{step}.grad.{pn}"] = p.grad.detach().clone()
        with torch.no_grad():
            for p in net.parameters():
                if p.grad is not None:
                    p.sub_(0.05 * p.grad)
    batch = mc.tiny_batch(7)
    for mode, depth, gt in (("pred", batch["depth"], None), ("pred_rgb", None, None),
                            ("oracle", batch["depth"], batch["instances"]),
                            ("oracle_rgb", None, batch["instances"])):
        net.cfg.model.oracle_masks = gt is not None
        dets = net.predict(batch["rgb"], depth, batch["K"], gt)
        for b, lst in enumerate(dets):
            res[f"{mode}.n{b}"] = torch.tensor(len(lst))
            for j, d in enumerate(lst):
                res[f"{mode}.{b}.{j}.R"] = torch.from_numpy(np.asarray(d.R_m2c, np.float64))
                res[f"{mode}.{b}.{j}.t"] = torch.from_numpy(np.asarray(d.t_m2c, np.float64))
                res[f"{mode}.{b}.{j}.Rc"] = torch.from_numpy(np.asarray(d.R_coarse, np.float64))
                res[f"{mode}.{b}.{j}.mask"] = torch.from_numpy(np.asarray(d.mask))
                res[f"{mode}.{b}.{j}.obj"] = torch.tensor(d.obj_id)
                res[f"{mode}.{b}.{j}.score"] = torch.tensor(d.score, dtype=torch.float64)
    # predicted masks from a faked segmentation: class 1 bleeds over a bridge onto object 2
    orig = net.seg.forward
    lab = batch["label"].clone()
    lab[:, 8:26, 26:36] = 1
    lab[:, 20:38, 36:44] = 1

    def fake(rgb, depth=None):
        o = orig(rgb, depth)
        o["logits"] = 10.0 * torch.nn.functional.one_hot(lab, 3).permute(0, 3, 1, 2).float() + 0.1 * o["logits"]
        return o

    net.seg.forward = fake
    net.cfg.model.oracle_masks = False
    for mode, depth in (("fake", batch["depth"]), ("fake_rgb", None)):
        dets = net.predict(batch["rgb"], depth, batch["K"])
        for b, lst in enumerate(dets):
            res[f"{mode}.n{b}"] = torch.tensor(len(lst))
            for j, d in enumerate(lst):
                res[f"{mode}.{b}.{j}.R"] = torch.from_numpy(np.asarray(d.R_m2c, np.float64))
                res[f"{mode}.{b}.{j}.t"] = torch.from_numpy(np.asarray(d.t_m2c, np.float64))
                res[f"{mode}.{b}.{j}.mask"] = torch.from_numpy(np.asarray(d.mask))
                res[f"{mode}.{b}.{j}.score"] = torch.tensor(d.score, dtype=torch.float64)
    return res

def main() -> None:
    torch.set_num_threads(1)
    mode, path = sys.argv[1], sys.argv[2]
    only = sys.argv[3:] or list(VARIANTS)
    allres = {n: run(VARIANTS[n]) for n in only}
    if mode == "save":
        torch.save(allres, path)
        for n, r in allres.items():
            print(n, len(r), "entries", "loss", float(r["s0.loss"]), "n_pred", int(r.get("pred.n0", -1)))
    else:
        ref = torch.load(path)
        bad = 0
        for n in only:
            a, r = allres[n], ref[n]
            if set(a) != set(r):
                print(n, "KEYS DIFFER", sorted(set(a) ^ set(r))[:10])
                bad += 1
                continue
            diffs = [k for k in r if not (a[k].dtype == r[k].dtype and torch.equal(a[k], r[k]))]
            print(n, "IDENTICAL" if not diffs else f"DIFF {len(diffs)}/{len(r)}: {diffs[:6]}")
            bad += bool(diffs)
        sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
