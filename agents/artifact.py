"""Agent artifacts: the part of a finished run that reproduces its evaluation, small enough to commit.

``cmd-bench train ... --export DIR`` (and ``cmd-bench sweep ... --export ROOT``, one artifact per
job in ``ROOT/<run tag>/<Task-vN>/seed<N>``) copies, from the run directory::

    config.yml            the resolved config: algo, env ID, seed, timesteps, dt, the zoo entry as
                          read, env kwargs, residual / constraint settings, commit, package versions
    final/model.zip       the SB3 model (weights; the optimizer state is part of SB3's format)
    final/vecnormalize.pkl  the observation normaliser's statistics (if the run normalised)
    final/meta.json       timesteps done
    eval.json             the training side's quick evaluation (if it ran)

and nothing else (no checkpoints, replay buffer, RNG state or TensorBoard logs). An artifact is
itself a run directory for every reader: ``load_policy(DIR)`` and ``cmd-bench eval --entry
agent:DIR`` (or ``agent:ROOT/<tag>/<Task-vN>`` for all its seeds as one entry) evaluate it
without retraining. The copy is written into a temporary directory and renamed into place. An
artifact larger than :data:`MAX_BYTES` is refused (:class:`~cmd_env.errors.ParameterError`
naming the size): shrink the network (``policy_kwargs``) rather than commit it.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from cmd_env.errors import ParameterError
from cmd_env.provenance import atomic_dir

#: the largest artifact accepted (bytes, all files together)
MAX_BYTES = 1_000_000
#: files copied, relative to the run directory (missing optional ones are skipped)
FILES = ("config.yml", "final/model.zip", "final/vecnormalize.pkl", "final/meta.json", "eval.json")
REQUIRED = ("config.yml", "final/model.zip", "final/meta.json")


def artifact_size(run_dir) -> int:
    """Bytes of the files an artifact of ``run_dir`` would hold."""
    root = Path(run_dir)
    return sum((root / f).stat().st_size for f in FILES if (root / f).is_file())


def export_artifact(run_dir, dest, max_bytes: int = MAX_BYTES) -> Path:
    """Copy the artifact files of the finished run ``run_dir`` to ``dest`` (replacing it)."""
    src, dest = Path(run_dir), Path(dest)
    missing = [f for f in REQUIRED if not (src / f).is_file()]
    if missing:
        raise ParameterError("run_dir", str(src), "a finished cmd-bench train run (config.yml, final/)",
                             f"missing {missing}")
    size = artifact_size(src)
    if size > max_bytes:
        raise ParameterError("artifact size", f"{size} bytes", f"<= {max_bytes} bytes",
                             "use a smaller network (policy_kwargs net_arch) for a committed artifact")
    if dest.resolve() == src.resolve():
        return dest
    with atomic_dir(dest) as tmp:
        for f in FILES:
            if (src / f).is_file():
                (tmp / f).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src / f, tmp / f)
    return dest
