"""How far finetunes moved from their init: a diagnostic of the miniature experiment.

Usage: python scripts/miniature_weight_distance.py INIT CKPT [CKPT ...]

Prints the L2 norm of INIT's parameters and, per checkpoint, the L2 distance of its (EMA) weights
from INIT's over all parameters (the checkpoints must share INIT's architecture) and its final
training loss (the checkpoint's info: the mean of its last 50 steps' losses). Descriptive.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402

from lbmstats_policy.checkpoint import load_checkpoint  # noqa: E402


def l2_distance(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> float:
    """sqrt of the summed squared differences over every parameter of two state dicts with the same keys."""
    if a.keys() != b.keys() or any(a[k].shape != b[k].shape for k in a):
        raise ValueError("the checkpoints do not share an architecture (different parameter names or shapes)")
    return float(sum(((a[k].double() - b[k].double()) ** 2).sum() for k in a) ** 0.5)


def main(init: str, ckpts: list[str]) -> None:
    first = load_checkpoint(init)
    base = first.model_state
    zero = {k: torch.zeros_like(v) for k, v in base.items()}
    print(f"{os.path.basename(init)}: L2 norm {l2_distance(base, zero):.2f}; final loss {first.info['final_loss']:.5f}")
    for path in ckpts:
        ck = load_checkpoint(path)
        print(f"{path}: L2 distance from the init {l2_distance(ck.model_state, base):.2f}; "
              f"final loss {ck.info['final_loss']:.5f}")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        sys.exit(2)
    try:
        main(sys.argv[1], sys.argv[2:])
    except (ValueError, OSError) as exc:  # one line, as the project's CLIs do
        print(f"miniature_weight_distance: error: {exc}", file=sys.stderr)
        sys.exit(2)
