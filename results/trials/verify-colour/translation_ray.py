"""Decompose translation errors along the viewing ray vs perpendicular, per object."""
import csv, json, sys, numpy as np
data, pred = sys.argv[1], sys.argv[2]
names = {1:'bowl',2:'foam_brick',3:'clamp',4:'print_box',5:'drill',6:'mug'}
P = {}
for r in csv.DictReader(open(pred)):
    P[(int(r['scene_id']), int(r['im_id']), int(r['obj_id']))] = (np.array(r['R'].split(), float).reshape(3,3), np.array(r['t'].split(), float))
out = {}
for sc in (1, 2):
    gt = json.load(open(f'{data}/test/{sc:06d}/scene_gt.json'))
    info = json.load(open(f'{data}/test/{sc:06d}/scene_gt_info.json'))
    for im, lst in gt.items():
        for g, gi in zip(lst, info[im]):
            k = (sc, int(im), g['obj_id'])
            if k not in P: continue
            tg = np.array(g['cam_t_m2c'], float); Rg=np.array(g['cam_R_m2c'],float).reshape(3,3)
            R, t = P[k]
            d = t - tg; ray = tg / np.linalg.norm(tg)
            along = d @ ray; perp = np.linalg.norm(d - along * ray)
            out.setdefault(g['obj_id'], []).append((along, perp, np.linalg.norm(d), gi.get('visib_fract', 1)))
for o, v in sorted(out.items()):
    v = np.array(v)
    print(f"{names[o]:11s} n={len(v):3d} along-ray mean {v[:,0].mean():7.1f} med {np.median(v[:,0]):7.1f} |along| med {np.median(abs(v[:,0])):6.1f}  perp med {np.median(v[:,1]):6.1f}  mm")
