"""A block under uniaxial stress with the many-body term: Poisson's ratio in its bulk."""

import numpy as np

from pldem.case import build_setup, parse_case


def case_text(arr, n, nu, horizon, plane="stress", seed=None):
    dim = 3 if arr in ("simple_cubic", "fcc") else 2
    up = ", ".join([str(float(n))] * dim)
    lo = ", ".join(["0.0"] * dim)
    corner = "{ xmax = 0.001, ymax = 0.001" + (", zmax = 0.001 }" if dim == 3 else " }")
    fixed_c = '["x", "y"' + (', "z"]' if dim == 3 else "]")
    extra = ""
    if dim == 3:
        extra = f"""
[[supports]]
name = "zline"
region = {{ xmax = 0.001, ymin = {n - 0.001} , zmax = 0.001 }}
fixed = ["x", "z"]
"""
    text = (
        f'''
[material]
E = 10000.0
tensile_strength = 10.0
poisson = {nu}
plane = "{plane}"
[particles]
arrangement = "{arr}"
spacing = 1.0
SEED
[geometry]
dim = DIM
lower = [{lo}]
upper = [{up}]
[potential]
horizon = {horizon}
many_body = true
[[supports]]
name = "left"
region = {{ xmax = 0.001 }}
fixed = ["x"]
[[supports]]
name = "corner"
region = {corner}
fixed = {fixed_c}
{extra}
[[supports]]
name = "pull"
region = {{ xmin = {n - 0.001} }}
displacement = {{ x = {1e-6 * n} }}
[loading]
steps = 1
loaded_set = "pull"
[fracture]
enabled = false
'''
    ).replace("DIM", str(dim))
    text = text.replace("SEED\n", "" if seed is None else f"seed = {seed}\n")
    if seed is not None:  # an irregular set: its faces by name (no row sits at x = 0)
        text = text.replace("{ xmax = 0.001 }", '"left"').replace(corner, '"bottom_left"')
        text = text.replace(f"{{ xmin = {n - 0.001} }}", '"right"')
    return text


def measure(arr, n, nu, horizon, plane="stress", seed=None):
    setup = build_setup(parse_case(case_text(arr, n, nu, horizon, plane, seed)))
    runner = setup.make_runner()
    recs = runner.run()
    assert runner.stopped_reason == "", runner.stopped_reason
    X = setup.model.particles.positions
    u = runner.state.u
    dim = X.shape[1]
    core = np.all((X > 0.3 * n) & (X < 0.7 * n), axis=1)
    A = np.c_[X[core], np.ones(core.sum())]
    grad = np.linalg.lstsq(A, u[core], rcond=None)[0][:dim].T  # du_i/dx_j
    ex, ey = grad[0, 0], grad[1, 1]
    nu_m = -ey / ex
    E_m = recs[-1].reaction / (n ** (dim - 1) * (1.0 if dim == 3 else 1.0)) / ex
    return nu_m, E_m
