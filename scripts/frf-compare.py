#!/usr/bin/env python3
"""Compare DIR/frf.json with DIR/true-frf.json: normwise and elementwise relative error where coherence >= 0.99, by band. Usage: scripts/frf-compare.py DIR"""
import json,sys,numpy as np
def load(p):
    d=json.load(open(p)); r=np.array(d['response']); return np.array(d['frequencies_hz']), r[...,0]+1j*r[...,1], np.array(d['coherence']), np.array(d['noise_std'])
f,P,C,S=load(sys.argv[1]+'/frf.json'); _,T,_,_=load(sys.argv[1]+'/true-frf.json')
nrm=np.array([np.linalg.norm(T[k],2) for k in range(len(f))])
E=np.abs(P-T)/nrm[:,None,None]*100; el=np.abs(P-T)/np.abs(T)*100
m=C>=0.99
print('normwise max over coherent:',E[m].max(), 'at', f[np.where(m&(E==E[m].max()))[0]])
print('elementwise max coherent:', el[m].max())
for lo,hi in [(1,10),(10,40),(40,500)]:
    b=(f>=lo)&(f<hi); mm=m&b[:,None,None]
    if mm.any(): print(lo,hi,'normwise',E[mm].max(),'diag coh>=.99 frac',m[b][:,[0,1,2],[0,1,2]].mean(), 'noise/nrm max', (S/nrm[:,None,None]*100)[mm].max())
# per freq matrix spectral norm err where all entries coherent
ok=m.all(axis=(1,2)); sp=np.array([np.linalg.norm(P[k]-T[k],2)/nrm[k]*100 for k in range(len(f))])
print('spectral rel err where all coherent:', sp[ok].max() if ok.any() else None, ok.sum())
w=np.argsort(-E*m,axis=None)[:8]
for idx in w:
    k,i,j=np.unravel_index(idx,E.shape); print(f[k],i,j,'E%.2f el%.1f coh%.4f noise%.2f'%(E[k,i,j],el[k,i,j],C[k,i,j],S[k,i,j]/nrm[k]*100))
