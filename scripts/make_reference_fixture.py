#!/usr/bin/env python
"""Derive the inverse-dynamics fixture ``tests/data/watson_invdyn.npz`` from the author's
trajectories (``../shared/reference-data/watson-trj/*.trj``, 1 kHz, prototype parameters,
columns ``x y phi theta_p v_x v_y phi_dot theta_p_dot tau_1..tau_4``).

For each file: accelerations by central differences at 1 kHz (``np.gradient``), then every
``--stride``-th sample (edges dropped) of ``p, v, v_dot, tau`` is stored. Tests read only this
fixture, never ``../shared``.
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--src", default=str(ROOT.parent / "shared" / "reference-data" / "watson-trj"))
    ap.add_argument("--out", default=str(ROOT / "tests" / "data" / "watson_invdyn.npz"))
    ap.add_argument("--stride", type=int, default=20)
    args = ap.parse_args(argv)
    arrays = {}
    for f in sorted(pathlib.Path(args.src).glob("*.trj")):
        d = np.loadtxt(f, delimiter=",")
        dt = 1e-3
        v_dot = np.gradient(d[:, 4:8], dt, axis=0)
        idx = np.arange(5, len(d) - 5, args.stride)
        arrays[f.stem] = np.hstack([d[idx, 0:8], v_dot[idx], d[idx, 8:12]]).astype(np.float64)
    np.savez_compressed(args.out, **arrays)
    print(f"wrote {args.out}: {', '.join(f'{k} {v.shape}' for k, v in arrays.items())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
