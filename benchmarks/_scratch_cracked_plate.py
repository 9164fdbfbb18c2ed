import numpy as np, time
from pldem.particles import lattice_box
from pldem.bonds import find_pairs
from pldem.calibration import calibrate
from pldem.pair_laws import LennardJonesLaw
from pldem.constraints import DirichletSet
from pldem.model import build_model
from pldem.loading import LoadHistoryRunner
import sys
W,H,a=40.0,60.0,1.0
nsteps=int(sys.argv[1]) if len(sys.argv)>1 else 100
strategy=sys.argv[2] if len(sys.argv)>2 else 'critical'
P=lattice_box('square',(0,0),(W,H),a)
cal=calibrate(2e4,5.0,'square',a,5.0,axis=1)
law=LennardJonesLaw(cal.K0,2.0,cal.critical_strain)
crack=np.array([[-1.0,27.3],[14.0,32.7]])
pairs=find_pairs(P,5.0,[crack])
y=P.positions[:,1]
bot=np.flatnonzero(y<1e-9); top=np.flatnonzero(y>y.max()-1e-9)
cons=[DirichletSet('bottom',bot,(0,1),(0.0,0.0)),DirichletSet('top',top,(0,1),(0.0,0.1))]
m=build_model(P,pairs,law,cons)
print(P.count, pairs.count, pairs.bonded.sum())
t=time.time()
r=LoadHistoryRunner(m,np.linspace(0,1,nsteps+1)[1:],'cholmod')
peak=0
for rec,st in r.steps():
    peak=max(peak,rec.reaction)
    if rec.broken_now or rec.step%10==0: print(rec.step,'%.4g'%rec.displacement,'%.4g'%rec.reaction,rec.newton_iterations,rec.fracture_rounds,rec.broken_now,rec.broken_bonds,rec.free_fragments,'%.1fs'%(time.time()-t),flush=True)
print('stopped:',r.stopped_reason,'peak',peak,'final',rec.reaction,'time %.1f'%(time.time()-t))
# debug last failing solve
from pldem.fracture import bonds_to_break, find_fragments
st=r.state
resp=st.extra['response']
idx=bonds_to_break(resp.s,m.constants.s_d,st.intact)
print('over', (np.where(st.intact, resp.s/m.constants.s_d,0)>1).sum(), 'idx', idx)
tr=st.copy(); tr.intact[idx]=False; tr.fragment,tr.active=find_fragments(m,tr.intact)
print('inactive',(~tr.active).sum())
from pldem.equilibrium import NewtonOptions
r.equilibrium.options=NewtonOptions(max_iterations=60)
rep=r.equilibrium.solve(tr,st.load_factor)
print(rep.converged, rep.shifts, ['%.1e'%x for x in rep.residuals], ['%.1e'%x for x in rep.increments])
