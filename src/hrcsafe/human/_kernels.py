"""Compiled (numba) kernel behind :func:`hrcsafe.human.bones.correct_bones`.

The tracking chain corrects one skeleton per controller tick.  The NumPy form of the correction
(one pass per tree depth over the bones of that depth) costs about 80 us of call overhead for
17 joints; this kernel walks the joints once, parents first, with the same formulas in the same
order (no fast-math), so it returns the NumPy form's numbers bit for bit (tested).
"""

from __future__ import annotations

import math

import numba as nb
from numba import boolean, float64, int64, types

_R1 = types.Array(float64, 1, "A", readonly=True)
_R3 = types.Array(float64, 3, "A", readonly=True)
_RB2 = types.Array(boolean, 2, "A", readonly=True)
_RI1 = types.Array(int64, 1, "A", readonly=True)


@nb.njit(int64(_R3, _RB2, _RI1, _R1, float64, float64[:, :, :]), cache=True)
def correct_bones_kernel(p, valid, parents, ref, epsilon, out):
    """Skeleton Bones on a batch ``p`` (B, J, 3) [m]; writes ``out`` and returns the number of
    bones corrected.

    ``parents`` must list parents before children (the root, ``-1``, first).  For each bone
    ``parents[j] -> j`` with both joints valid, a finite reference ``ref[j]`` [m] and a finite
    positive length ``l`` differing from it by more than ``epsilon`` [m], the subtree of ``j``
    moves by ``(ref[j] / l - 1) (p[j] - p[parent])``; shifts add up along the path from the root.
    """
    nb_, nj = p.shape[0], p.shape[1]
    fixed = 0
    for b in range(nb_):
        for j in range(nj):
            pj = parents[j]
            if pj < 0:
                for c in range(3):
                    out[b, j, c] = 0.0  # the root's offset
                continue
            dx = p[b, j, 0] - p[b, pj, 0]
            dy = p[b, j, 1] - p[b, pj, 1]
            dz = p[b, j, 2] - p[b, pj, 2]
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
            r = ref[j]
            fix = (
                valid[b, j]
                and valid[b, pj]
                and math.isfinite(r)
                and math.isfinite(length)
                and length > 0.0
                and abs(length - r) > epsilon
            )
            if fix:
                fixed += 1
                scale = r / length - 1.0
                out[b, j, 0] = out[b, pj, 0] + scale * dx
                out[b, j, 1] = out[b, pj, 1] + scale * dy
                out[b, j, 2] = out[b, pj, 2] + scale * dz
            else:
                out[b, j, 0] = out[b, pj, 0] + 0.0
                out[b, j, 1] = out[b, pj, 1] + 0.0
                out[b, j, 2] = out[b, pj, 2] + 0.0
        for j in range(nj):  # offsets -> positions
            for c in range(3):
                out[b, j, c] = p[b, j, c] + out[b, j, c]
    return fixed
