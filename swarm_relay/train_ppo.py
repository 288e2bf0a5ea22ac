"""``swarm-relay train-ppo``: train the parameter-shared PPO baseline from the command line.

Every :class:`~baselines.ppo.PPOConfig` field is an option (``--total-steps``, ``--num-envs``, ...; ``--help`` lists
them with their one-line help). On top of :func:`baselines.ppo.train` this adds a progress bar, optional TensorBoard
logs (``--tensorboard``), a policy-only export (``--export PATH``) and ``--resume CHECKPOINT``, which continues a run
with the configuration stored in the checkpoint (options given on the command line override it, e.g. a larger
``--total-steps``).

    swarm-relay train-ppo --total-steps 2000000 --time-budget-s 1800 --out-dir runs/ppo
    swarm-relay train-ppo --resume runs/ppo/checkpoint.pt
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import signal
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["build_parser", "cli_main"]


def _field_help() -> dict[str, str]:
    """The attribute docstrings of PPOConfig (one line of help per field), read from its source."""
    from baselines.ppo import PPOConfig

    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(PPOConfig)))
    except (OSError, TypeError):  # pragma: no cover - source not shipped
        return {}
    body = tree.body[0].body  # type: ignore[attr-defined]
    out: dict[str, str] = {}
    for node, nxt in itertools.pairwise(body):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            out[node.target.id] = " ".join(nxt.value.value.split())
    return out


def _none_or(kind: type):
    def parse(text: str):
        return None if text.lower() in ("none", "null", "") else kind(text)

    parse.__name__ = kind.__name__
    return parse


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser; options default to SUPPRESS so only what was typed overrides the config."""
    from baselines.ppo import PPOConfig

    p = argparse.ArgumentParser(
        prog="swarm-relay train-ppo", description="Train the parameter-shared PPO baseline on swarm_relay_v0.",
        argument_default=argparse.SUPPRESS,
    )
    helps = _field_help()
    for f in dataclasses.fields(PPOConfig):
        flag = "--" + f.name.replace("_", "-")
        ann = str(f.type).replace(" ", "")
        h = f"{helps.get(f.name, '')} (default: {f.default!r})".strip().replace("%", "%%")
        if ann == "bool":
            p.add_argument(flag, action=argparse.BooleanOptionalAction, help=h)
        elif ann.startswith("tuple[str"):
            p.add_argument(flag, nargs="+", type=str, help=h, metavar="SPEC")
        elif ann.startswith("tuple[int"):
            p.add_argument(flag, nargs="+", type=int, help=h, metavar="N")
        elif ann in ("float|None", "None|float"):
            p.add_argument(flag, type=_none_or(float), help=h + "; 'none' for None")
        elif ann in ("str|None", "None|str"):
            p.add_argument(flag, type=_none_or(str), help=h)
        else:
            kind = {"int": int, "float": float, "str": str}[ann]
            p.add_argument(flag, type=kind, help=h)
    p.add_argument("--tensorboard", action="store_true", default=False,
                   help="also write TensorBoard logs to OUT_DIR/tb (needs the tensorboard package)")
    p.add_argument("--export", default=None, metavar="PATH",
                   help="after training, write a policy-only file (no optimiser state) to PATH")
    p.add_argument("--no-progress", action="store_true", default=False,
                   help="no progress bar: print a status line every 10 updates instead (for logs)")
    return p


def _config_from_args(ns: argparse.Namespace):
    from baselines.ppo import PPOConfig, load_checkpoint

    given = {k: (tuple(v) if isinstance(v, list) else v) for k, v in vars(ns).items()
             if k not in ("tensorboard", "export", "no_progress")}
    resume = given.get("resume")
    if resume is not None:
        ck = load_checkpoint(resume, require_training_state=True)
        stored = dict(ck["config"])
        stored.pop("resume", None)
        return PPOConfig.from_dict(stored, **given)
    return PPOConfig(**given)


class _Progress:
    """A tqdm bar over updates; without tqdm (or with --no-progress) a status line every 10 updates."""

    def __init__(self, total: int, initial: int, bar: bool) -> None:
        self.bar = None
        if bar:
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
                self.bar = tqdm(total=total, initial=initial, unit="upd", dynamic_ncols=True)
        self.total = total

    def update(self, row: dict[str, Any]) -> None:
        info = {"step": row["global_step"], "succ": f"{row['success_rate']:.2f}", "ep_t": f"{row['episode_time']:.0f}",
                "sps": f"{row['steps_per_s']:.0f}"}
        if self.bar is not None:
            self.bar.set_postfix(info, refresh=False)
            self.bar.update(1)
        elif row["update"] % 10 == 0 or row["update"] == self.total:
            print(f"update {row['update']}/{self.total} " + " ".join(f"{k}={v}" for k, v in info.items()), flush=True)

    def write(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text)
        else:
            print(text, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def cli_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``swarm-relay train-ppo``; returns the exit code."""
    try:
        from baselines import ppo
    except ImportError as exc:
        print(f"swarm-relay train-ppo: {exc}", file=sys.stderr)
        return 2
    parser = build_parser()
    ns = parser.parse_args(list(argv) if argv is not None else None)
    try:
        cfg = _config_from_args(ns)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        parser.error(str(exc))
    out_dir = Path(cfg.out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        parser.error(f"--out-dir {cfg.out_dir!r} is a file: give a directory (it is created if missing)")
    try:  # before training starts, not at its first checkpoint
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser.error(f"--out-dir {cfg.out_dir!r} cannot be created: {exc.strerror or exc}")
    writer = None
    if ns.tensorboard:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            parser.error('--tensorboard needs the tensorboard package: pip install tensorboard')
        writer = SummaryWriter(str(Path(cfg.out_dir) / "tb"))
    start = 0
    if cfg.resume is not None:
        start = int(ppo.load_checkpoint(cfg.resume, require_training_state=True)["update"])
    progress = _Progress(cfg.num_updates, start, bar=not ns.no_progress)

    def on_update(row: dict[str, Any]) -> None:
        progress.update(row)
        if writer is not None:
            for k, v in row.items():
                if k not in ("update", "global_step"):
                    writer.add_scalar(f"train/{k}", v, row["global_step"])

    def on_eval(rows: list[dict[str, Any]]) -> None:
        text = ", ".join(f"{r['scenario']}: median {r['median_time']:.0f} ({r['connected']}/{r['episodes']})"
                         for r in rows)
        progress.write(f"eval @ update {rows[0]['update']}: time to connectivity {text}")
        if writer is not None:
            for r in rows:
                writer.add_scalar(f"eval/median_time/{r['scenario']}", r["median_time"], r["global_step"])
                writer.add_scalar(f"eval/connected/{r['scenario']}", r["connected"] / r["episodes"],
                                  r["global_step"])

    def on_sigterm(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    old_term = signal.signal(signal.SIGTERM, on_sigterm)  # `kill PID` checkpoints like Ctrl-C
    try:
        result = ppo.train(cfg, on_update=on_update, on_eval=on_eval)
    except KeyboardInterrupt:
        progress.close()
        ck = Path(cfg.out_dir) / "checkpoint.pt"
        print(f"interrupted: checkpoint of the last completed update written to {ck}; continue with "
              f"swarm-relay train-ppo --resume {ck}", file=sys.stderr)
        return 130
    except ppo.CheckpointError as exc:
        progress.close()
        print(f"swarm-relay train-ppo: {exc}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGTERM, old_term)
        if writer is not None:
            writer.close()
    progress.close()
    print(f"trained {result.updates} updates, {result.global_step} env steps in {result.wall_time_s:.0f} s "
          f"(stopped by {result.stopped_by}); checkpoint {result.checkpoint}")
    if ns.export:
        src = result.best_checkpoint or result.checkpoint  # the best periodic evaluation's policy, else the last
        out = ppo.export_policy(src, ns.export, trained_by="swarm-relay train-ppo",
                                argv=list(argv) if argv is not None else sys.argv[1:])
        print(f"policy exported to {out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(cli_main())
