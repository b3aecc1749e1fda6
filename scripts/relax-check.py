#!/usr/bin/env python3
"""Two relaxed states compared: the two-sample KS test of each velocity
component, each state against Maxwell-Boltzmann at its own T (KS D and the
kurtosis), and g(r) from 3000 reference particles (r = 0.9-4, bins of
0.025) with the largest difference in counting errors.

usage: scripts/relax-check.py A.parquet B.parquet   (needs numpy, pyarrow)
"""
import sys, math
import numpy as np, pyarrow.parquet as pq
def load(p):
    t = pq.read_table(p); md = {k.decode(): v.decode() for k, v in t.schema.metadata.items()}
    c = {n: t.column(n).to_numpy() for n in ["x","y","z","vx","vy","vz"]}
    L = float(md.get("box.l", md.get("l", "nan")))
    return np.stack([c["x"],c["y"],c["z"]],1), np.stack([c["vx"],c["vy"],c["vz"]],1), L, md
def ks2(a, b):
    a, b = np.sort(a), np.sort(b); allv = np.concatenate([a, b])
    d = np.max(np.abs(np.searchsorted(a, allv, side="right")/len(a) - np.searchsorted(b, allv, side="right")/len(b)))
    ne = len(a)*len(b)/(len(a)+len(b)); lam = (math.sqrt(ne)+0.12+0.11/math.sqrt(ne))*d
    p = 2*sum((-1)**(k-1)*math.exp(-2*k*k*lam*lam) for k in range(1,101)); return d, min(max(p,0),1)
def gr(x, L, nref=3000, rmax=4.0, nb=160, seed=1):
    rng = np.random.default_rng(seed); ref = rng.choice(len(x), nref, replace=False)
    h = np.zeros(nb)
    for i in ref:
        d = x - x[i]; d -= L*np.round(d/L); r = np.sqrt((d*d).sum(1)); r = r[(r>0)&(r<rmax)]
        h += np.histogram(r, bins=nb, range=(0,rmax))[0]
    e = np.linspace(0, rmax, nb+1); shell = 4/3*np.pi*(e[1:]**3-e[:-1]**3); rho = len(x)/L**3
    return 0.5*(e[1:]+e[:-1]), h/(nref*rho*shell), h
a, b = sys.argv[1], sys.argv[2]
xa, va, La, ma = load(a); xb, vb, Lb, mb = load(b)
print("box", La, Lb, "N", len(xa))
for k, n in enumerate("xyz"):
    d, p = ks2(va[:,k], vb[:,k]); print(f"v{n}: two-sample KS D = {d:.4f}, p = {p:.3f}")
for lab, v in (("A", va), ("B", vb)):
    T = (v*v).sum()/(3*len(v)); kurt = np.mean([np.mean(v[:,k]**4)/np.mean(v[:,k]**2)**2 for k in range(3)])
    s = v.ravel()/math.sqrt(T); s.sort(); cdf = 0.5*(1+np.vectorize(math.erf)(s/math.sqrt(2)))
    dmb = np.max(np.abs(cdf - np.arange(1, len(s)+1)/len(s)))
    print(f"{lab}: T = {T:.5f}, kurtosis = {kurt:.4f} (Maxwell-Boltzmann: 3), KS D against the normal at this T = {dmb:.4f} (n = {len(s)})")
r, ga, ha = gr(xa, La); _, gb, hb = gr(xb, Lb)
sel = r > 0.9
err = np.sqrt(ha + hb)[sel] / np.maximum(ha[sel] + hb[sel], 1) * (ga[sel] + gb[sel]) / 2 * np.sqrt(2)
z = np.abs(ga[sel]-gb[sel]) / np.maximum(err, 1e-12)
print(f"g(r), r = 0.9-4, {sel.sum()} bins of 0.025: first peak A {ga.max():.3f} at r = {r[ga.argmax()]:.3f}, B {gb.max():.3f} at r = {r[gb.argmax()]:.3f}; largest |gA - gB| = {np.max(np.abs(ga[sel]-gb[sel])):.3f}; largest |gA - gB| / counting error = {z.max():.2f}, mean {z.mean():.2f}, bins above 3 errors: {(z>3).sum()}")
