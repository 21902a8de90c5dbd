"""One object's ADD-S split into its rotation's and its translation's parts (session 28).

    .venv/bin/python results/trials/axis-s28/split_err.py OBJ_ID PREDICTIONS.csv ...

Each PREDICTIONS.csv of the mini test split (a path with ``/test/``) or of a held-out render (``.../sN/predictions.csv``,
read against datasets/synthetic-mini-sN). ADD-S over the model mesh's vertices (up to 1,000): of the prediction, of the
predicted rotation with the GT translation, of the GT rotation with the predicted translation; the medians (mm), the
translation error and its part along the ray, and each one's AUC loss share, the mean of min(ADD-S, 10 cm) / 10 cm.
"""
import csv, json, os, sys, numpy as np
from scipy.spatial import cKDTree
import trimesh
obj = int(sys.argv[1]); runs = sys.argv[2:]
pts = np.asarray(trimesh.load(f"datasets/synthetic-mini/models/obj_{obj:06d}.ply").vertices) / 1000.0
pts = pts[np.random.default_rng(0).choice(len(pts), min(len(pts), 1000), replace=False)]
def adds(R1, t1, R2, t2):
    a = pts @ R1.T + t1; b = pts @ R2.T + t2
    return cKDTree(b).query(a)[0].mean()
res = []
for pred_csv in runs:
    ds = "datasets/synthetic-mini" if "/test/" in pred_csv else "datasets/synthetic-mini-" + pred_csv.split("/")[-2]
    gt = {}
    for sc in sorted(os.listdir(f"{ds}/test")):
        for im, lst in json.load(open(f"{ds}/test/{sc}/scene_gt.json")).items():
            for d in lst:
                if d["obj_id"] == obj: gt[(int(sc), int(im))] = (np.array(d["cam_R_m2c"]).reshape(3, 3), np.array(d["cam_t_m2c"]) / 1000)
    for r in csv.DictReader(open(pred_csv)):
        if int(r["obj_id"]) != obj: continue
        k = (int(r["scene_id"]), int(r["im_id"]))
        if k not in gt: continue
        R = np.array([float(x) for x in r["R"].split()]).reshape(3, 3); t = np.array([float(x) for x in r["t"].split()]) / 1000
        Rg, tg = gt[k]
        res.append((adds(R, t, Rg, tg), adds(R, tg, Rg, tg), adds(Rg, t, Rg, tg), np.linalg.norm(t - tg), abs((t - tg) @ tg / np.linalg.norm(tg))))
res = np.array(res) * 1000
print(f"n={len(res)} ADD-S median {np.median(res[:,0]):.1f} mm; pred R + GT t {np.median(res[:,1]):.1f}; GT R + pred t {np.median(res[:,2]):.1f}; te {np.median(res[:,3]):.1f}, along the ray {np.median(res[:,4]):.1f} mm")
print("  AUC-loss share (mean min(adds,100)/100):", np.round(np.mean(np.minimum(res[:, :3], 100) / 100, 0), 3))
