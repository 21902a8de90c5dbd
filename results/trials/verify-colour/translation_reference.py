"""Lateral (perpendicular to the GT ray) and along-ray error of simple translation references, GT visible masks.
box: the mask box centre's ray at the median depth; cen: the visible points' 3D centroid."""
import json, sys, numpy as np, cv2
from sphpose_cli.geometry.camera import depth_to_points
data = sys.argv[1]
names = {1:'bowl',2:'foam_brick',3:'clamp',4:'print_box',5:'drill',6:'mug'}
info = json.load(open(f'{data}/models/models_info.json'))
res = {}
for sc in (1, 2):
    d = f'{data}/test/{sc:06d}'
    gt = json.load(open(f'{d}/scene_gt.json')); cam = json.load(open(f'{d}/scene_camera.json'))
    for im, lst in gt.items():
        K = np.array(cam[im]['cam_K']).reshape(3, 3); ds = cam[im]['depth_scale']
        dep = cv2.imread(f'{d}/depth/{int(im):06d}.png', cv2.IMREAD_UNCHANGED).astype(float) * ds
        for j, g in enumerate(lst):
            m = cv2.imread(f'{d}/mask_visib/{int(im):06d}_{j:06d}.png', 0) > 0
            v = m & (dep > 0)
            if v.sum() < 10: continue
            P, rc = depth_to_points(dep, K, v)
            ys, xs, z = rc[:, 0], rc[:, 1], P[:, 2]
            tg = np.array(g['cam_t_m2c'], float); ray = tg / np.linalg.norm(tg)
            diam = info[str(g['obj_id'])]['diameter']
            x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
            zc = np.median(z); cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            box = np.array([(cx - K[0, 2]) / K[0, 0] * zc, (cy - K[1, 2]) / K[1, 1] * zc, zc])
            cen = P.mean(0)
            row = []
            for ref in (box, cen):
                e = ref - tg; a = e @ ray; p = np.linalg.norm(e - a * ray)
                row += [a / diam, p / diam, p]
            res.setdefault(g['obj_id'], []).append(row)
allr = np.concatenate([np.array(v) for v in res.values()])
for o, v in sorted(res.items()) + [(0, allr)]:
    v = np.array(v)
    print(f"{names.get(o,'ALL'):11s} n={len(v):3d} box: perp med {np.median(v[:,1]):.3f} diam ({np.median(v[:,2]):5.1f} mm)"
          f"  centroid: perp med {np.median(v[:,4]):.3f} diam ({np.median(v[:,5]):5.1f} mm), along med {np.median(v[:,3]):+.3f}")
