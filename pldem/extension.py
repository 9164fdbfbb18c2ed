"""Extending a run: ``pldem run --resume`` with a longer load history.

Contract
--------
A resumed run may continue with a case whose load history goes further than the
one it started with (more targets, a larger final displacement), provided the
history *up to the checkpoint* is the same in physical terms:

* Only these keys may differ from the output's ``case.toml``
  (:data:`EXTENDABLE`): ``loading.steps``, ``loading.load_factors``,
  ``supports[i].displacement`` (every prescribed value scaled by one factor
  ``c``), ``output.*`` and ``case.title``/``case.description``.  Any other
  difference (material, particles, geometry, potential, fracture, solver,
  ``loading.loaded_set``/``mode``/``control``, ``[[forces]]``, ...) is refused
  with one line naming the first such key.
* The prescribed displacements at load factor 1 of the new case are ``c``
  times the old ones (the same components; ``c > 0``), so a state at old load
  factor ``lam`` is the state at new load factor ``lam / c``.  With
  ``[[forces]]`` (which scale with the load factor too) ``c`` must be 1.
* The first ``K`` targets of the new case, where ``K`` is the number of targets
  the checkpoint has reached, are the old ones divided by ``c`` (to a relative
  1e-12): the run passed through them.  Past ``K`` the new targets are free.
* Runs under ``[loading.control]`` (whose targets are openings) are not extended.

:func:`extend_checkpoint` then returns the checkpoint expressed in the new
case's load factors (the state's load factor set to the new target exactly;
the history, removal and VTU load factors and the solver's load path divided by
``c``) and fingerprinted for the new case, so the session continues it as an
ordinary resume.  Displacements, reactions and energies are physical and stay
as they are.  The continued run computes, from the same state and kept factor,
the steps a straight run of the new case computes; they agree to round-off
(``lam / c`` and the new target can differ in the last bit, and the prescribed
displacement ``lam c v`` with it), and bit for bit when ``c = 1``.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from .checkpoint import Checkpoint, CheckpointError, fingerprint

__all__ = ["EXTENDABLE", "ExtensionError", "changed_keys", "extend_checkpoint", "refused_key"]

EXTENDABLE = (
    re.compile(r"loading\.steps$"),
    re.compile(r"loading\.load_factors$"),
    re.compile(r"supports\[\d+\]\.displacement(\..*)?$"),
    re.compile(r"output(\..*)?$"),
    re.compile(r"case\.(title|description)$"),
)
"""Keys (as :mod:`pldem.overrides` spells them) that an extended resume may change."""

RTOL = 1e-12
"""Relative tolerance of the load-path comparisons (round-off of ``lam / c``)."""


class ExtensionError(CheckpointError):
    """A resumed case that is not an extension of the run (one line, naming the key)."""


def changed_keys(old: dict, new: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two TOML documents (sorted, leaves first found).

    Arrays of tables of the same length are compared element by element
    (``supports[1].displacement.y``); any other difference is the key itself.
    """
    keys: list[str] = []
    for name in sorted(set(old) | set(new)):
        key = f"{prefix}{name}"
        a, b = old.get(name), new.get(name)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            keys += changed_keys(a, b, key + ".")
        elif (
            isinstance(a, list)
            and isinstance(b, list)
            and len(a) == len(b)
            and all(isinstance(x, dict) for x in a + b)
        ):
            for k, (x, y) in enumerate(zip(a, b)):
                if x != y:
                    keys += changed_keys(x, y, f"{key}[{k}].")
        else:
            keys.append(key)
    return keys


def refused_key(keys: list[str]) -> str | None:
    """The first of ``keys`` an extension may not change, or None."""
    for key in keys:
        if not any(p.match(key) for p in EXTENDABLE):
            return key
    return None


def _history_key(document: dict) -> str:
    loading = document.get("loading", {})
    return "loading.load_factors" if "load_factors" in loading else "loading.steps"


def extend_checkpoint(
    ck: Checkpoint,
    old_setup: Any,
    new_setup: Any,
    new_document: dict,
    options: str,
    changed: Sequence[str] = (),
) -> Checkpoint:
    """``ck`` (of ``old_setup``'s run) as the checkpoint of ``new_setup``'s longer history.

    Parameters
    ----------
    ck : Checkpoint
        A checkpoint that matches ``old_setup`` (checked by the caller).
    old_setup, new_setup : pldem.case.Setup
        The setups of the saved case and of the extended one; their documents
        differ only in :data:`EXTENDABLE` keys (checked by the caller).
    new_document : dict
        The new case's TOML document (for the key named in errors).
    options : str
        :func:`pldem.session.run_options` of ``new_setup`` (the fingerprint's).
    changed : sequence of str
        The keys that differ (:func:`changed_keys`), for the key named in errors.

    Returns
    -------
    Checkpoint
        In the new load factors, fingerprinted for ``new_setup``; status
        ``"running"`` when the new history has targets left.

    Raises
    ------
    ExtensionError
        The new history does not pass through the targets the run reached.
    """
    old_m, new_m = old_setup.model, new_setup.model
    moved = next((k for k in changed if ".displacement" in k), "supports.displacement")
    if old_setup.control is not None or new_setup.control is not None:
        raise ExtensionError(
            "loading.control: a run under indirect control cannot be extended on resume "
            "(its targets are openings)"
        )
    v0 = np.asarray(old_m.layout.prescribed_values, dtype=float)
    v1 = np.asarray(new_m.layout.prescribed_values, dtype=float)
    same_dofs = np.array_equal(old_m.layout.prescribed, new_m.layout.prescribed)
    scale0, scale1 = float(np.max(np.abs(v0), initial=0.0)), float(np.max(np.abs(v1), initial=0.0))
    c = scale1 / scale0 if scale0 > 0.0 else 1.0
    if not same_dofs or not (c > 0.0) or not np.allclose(v1, c * v0, rtol=RTOL, atol=RTOL * scale1):
        raise ExtensionError(
            f"{moved}: an extended run must scale every prescribed displacement "
            "by one factor (same components, same directions)"
        )
    if old_m.loads is not None and abs(c - 1.0) > RTOL:
        raise ExtensionError(
            f"{moved}: with [[forces]] (which scale with the load factor too) "
            "an extended run cannot change the prescribed displacements"
        )
    t0 = np.asarray(old_setup.load_factors, dtype=float)
    t1 = np.asarray(new_setup.load_factors, dtype=float)
    k = ck.next_target
    reached = t0[:k] / c
    if t1.size < k or not np.allclose(t1[:k], reached, rtol=RTOL, atol=0.0):
        where = f"target {k} (load factor {t0[k - 1]:.6g} of the run)" if k else "the start"
        raise ExtensionError(
            f"{_history_key(new_document)}: the new load history does not pass through the "
            f"targets the run reached, up to {where}; an extended run may only add targets "
            "past them (e.g. twice the steps with twice the displacement)"
        )
    inv = 1.0 / c
    state = ck.state.copy()
    state.load_factor = float(t1[k - 1]) if k else 0.0
    history = [{**row, "load_factor": float(row["load_factor"]) * inv} for row in ck.history]
    removals = [dataclasses.replace(r, load_factor=r.load_factor * inv) for r in ck.removals]
    vtu = [dataclasses.replace(e, load_factor=e.load_factor * inv) for e in ck.vtu]
    solver = dict(ck.solver)
    if "path_load_factor" in solver:
        solver["path_load_factor"] = np.asarray(solver["path_load_factor"], dtype=float) * inv
    status = "running" if t1.size > k and ck.status == "finished" else ck.status
    return dataclasses.replace(
        ck,
        state=state,
        history=history,
        removals=removals,
        vtu=vtu,
        solver=solver,
        status=status,
        fingerprint=fingerprint(new_m, t1, options),
    )
