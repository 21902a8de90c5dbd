"""Rewrite a predictions.csv with the translation replaced: mode gt (t = t_gt) or ray (along-ray error removed)."""
import csv, json, sys, numpy as np
data, pred, out, mode = sys.argv[1:5]
G = {}
for sc in (1, 2):
    gt = json.load(open(f'{data}/test/{sc:06d}/scene_gt.json'))
    for im, lst in gt.items():
        for g in lst:
            G[(sc, int(im), g['obj_id'])] = np.array(g['cam_t_m2c'], float)
rows = list(csv.DictReader(open(pred)))
for r in rows:
    k = (int(r['scene_id']), int(r['im_id']), int(r['obj_id']))
    if k not in G: continue
    t = np.array(r['t'].split(), float); tg = G[k]
    if mode == 'gt': t = tg
    else:
        ray = tg / np.linalg.norm(tg); t = t - ((t - tg) @ ray) * ray
    r['t'] = ' '.join(repr(float(x)) for x in t)
w = csv.DictWriter(open(out, 'w', newline=''), fieldnames=rows[0].keys()); w.writeheader(); w.writerows(rows)
