"""Colour fitness at the GT pose vs its geometric twins, GT visible masks (test split)."""
import json, sys, numpy as np, cv2
from scipy.spatial import cKDTree
from sphpose_cli.data.bop import BopDataset
from sphpose_cli.geometry.camera import depth_to_points
from sphpose_cli.model.meta import sample_model_surface, model_colours
from sphpose_cli.model.colour import chromaticity, colour_fitness, geometric_twins
from sphpose_cli.model.hypotheses import depth_fitness
tol = float(sys.argv[2]) if len(sys.argv) > 2 else 0.1
ds = BopDataset(sys.argv[1]); data = sys.argv[1]
pts = {i: sample_model_surface(ds.model(i), 2000, i)[0] for i in ds.obj_ids}
cols = model_colours(ds, pts)
res = {}
for sc in (1, 2):
    d = f'{data}/test/{sc:06d}'
    gt = json.load(open(f'{d}/scene_gt.json')); cam = json.load(open(f'{d}/scene_camera.json'))
    for im, lst in gt.items():
        K = np.array(cam[im]['cam_K']).reshape(3, 3); dsc = cam[im]['depth_scale']
        dep = cv2.imread(f'{d}/depth/{int(im):06d}.png', cv2.IMREAD_UNCHANGED).astype(float) * dsc / 1000
        rgb = cv2.imread(f'{d}/rgb/{int(im):06d}.png')[:, :, ::-1] / 255.0
        for j, g in enumerate(lst):
            o = g['obj_id']
            m = (cv2.imread(f'{d}/mask_visib/{int(im):06d}_{j:06d}.png', 0) > 0) & (dep > 0)
            if m.sum() < 20: continue
            obs, rc = depth_to_points(dep, K, m)
            ys, xs = rc[:, 0], rc[:, 1]
            oc = chromaticity(rgb[ys, xs])
            R = np.array(g['cam_R_m2c']).reshape(3, 3); t = np.array(g['cam_t_m2c']) / 1000
            tree = cKDTree(pts[o]); mc = chromaticity(cols[o])
            f0 = depth_fitness(tree, obs, R, t, 0.01)[0]; c0 = colour_fitness(tree, mc, obs, oc, R, t, 0.01, tol)
            tw = [(depth_fitness(tree, obs, R @ S, t, 0.01)[0], colour_fitness(tree, mc, obs, oc, R @ S, t, 0.01, tol))
                  for S in geometric_twins(pts[o], ds.objects[o].diameter_m)]
            res.setdefault(ds.name(o), []).append((f0, c0, max([c for _, c in tw], default=np.nan),
                                                   max([f for f, _ in tw], default=np.nan)))
for n, v in res.items():
    v = np.array(v)
    print(f"{n:11s} n={len(v):3d} GT: fitness {np.median(v[:,0]):.2f} colour {np.median(v[:,1]):.2f} | best twin: colour {np.nanmedian(v[:,2]):.2f} fitness {np.nanmedian(v[:,3]):.2f}")
