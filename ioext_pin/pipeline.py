"""The main job as data: the ``ioext`` command lines that produce every part of the report.

``ioext demo`` runs these stages in order into one output folder (each stage writing into its
own subfolder or file, so that no stage refuses another's results) and the report
(:mod:`ioext_pin.report`) shows each part with the command that regenerates it, both from this
single list. ``{out}`` in an argument stands for the output folder. Every stage that writes a
folder passes ``--force``, so that its line, run again from inside the demo's folder, replaces
its part (``--force`` only empties a folder ioext wrote; a fresh one stays as it is).
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Stage", "STAGES", "stage"]


@dataclass(frozen=True)
class Stage:
    """One ``ioext`` invocation of the main job.

    Attributes
    ----------
    key : name of the stage (and of the report section it feeds).
    argv : arguments after ``ioext``; ``{out}`` is replaced by the output folder.
    quick : extra arguments for ``ioext demo --quick`` (shorter studies, coarser maps).
    stdout : file (relative to the output folder) that receives the command's standard output;
        ``None`` sends it to ``logs/<key>.txt``.
    seeded : the command samples at random and takes ``--seed`` (``ioext demo --seed S``).
    on_platform : the arguments that name a user's platform (``{platform}`` is replaced by it;
        left out for the bundled model): the platform is the model of every stage.
    """

    key: str
    argv: tuple[str, ...]
    quick: tuple[str, ...] = ()
    stdout: str | None = None
    seeded: bool = False
    on_platform: tuple[str, ...] = ()

    def arguments(self, out: str | Path, quick: bool = False, seed: int | None = None,
                  platform: str | Path | None = None) -> list[str]:
        """The argument vector for output folder ``out`` (``seed``: the ``--seed`` of a
        seeded stage, ``None`` keeps the command's default; ``platform``: the user's platform,
        ``None`` the bundled model)."""
        args = (self.argv + (self.on_platform if platform is not None else ())
                + (self.quick if quick else ()))
        if seed is not None and self.seeded:
            args += ("--seed", str(seed))
        return [a.replace("{out}", str(out)).replace("{platform}", str(platform)) for a in args]

    def output_file(self, out: str | Path) -> Path:
        """Where the stage's standard output goes."""
        return Path(out) / (self.stdout or f"logs/{self.key}.txt")

    def command(self, out: str | Path = "{out}", quick: bool = False,
                seed: int | None = None, platform: str | Path | None = None) -> str:
        """The shell command line that regenerates this stage's part."""
        line = "ioext " + shlex.join(self.arguments(out, quick, seed, platform))
        return line + (f" > {Path(out) / self.stdout}" if self.stdout else "")


STAGES: tuple[Stage, ...] = (
    Stage("platform", ("platform", "--json"), stdout="platform.json", on_platform=("{platform}",)),
    Stage("check", ("check", "--json"), stdout="check.json", seeded=True,
          on_platform=("{platform}",)),
    Stage("maps", ("map", "--x", "phi", "--y", "theta", "--out", "{out}/maps", "--force"),
          quick=("--res", "120"), seeded=True, on_platform=("{platform}",)),
    Stage("maps_thrust", ("map", "--x", "phi", "--y", "f3", "--metric", "cond", "--no-worst-case",
                          "--out", "{out}/maps_thrust", "--force"), quick=("--res", "120"), seeded=True,
          on_platform=("{platform}",)),
    Stage("mount", ("map", "--mount", "--out", "{out}/mount", "--force"), quick=("--res", "25"),
          seeded=True, on_platform=("{platform}",)),
    Stage("verify", ("verify", "--out", "{out}/verify", "--force"), quick=("--quick",), seeded=True,
          on_platform=("{platform}",)),
    Stage("scenario1", ("simulate", "scenario1", "--study", "--mc", "20", "--out",
                        "{out}/scenario1", "--force"), quick=("--mc", "2", "--set", "duration=6"),
          seeded=True, on_platform=("--set", "platform={platform}")),
    Stage("scenario2", ("simulate", "scenario2", "--study", "--out", "{out}/scenario2",
                        "--force"),
          quick=("--set", "duration=12"), seeded=True,
          on_platform=("--set", "platform={platform}", "--plant", "{platform}")),
    Stage("playback", ("play", "{out}/scenario2/scenario2_quad.npz",
                       "{out}/scenario2/scenario2_quad-io.npz", "--html", "{out}/playback.html")),
    Stage("report", ("report", "{out}")),
)


def stage(key: str) -> Stage:
    """The stage called ``key``."""
    for s in STAGES:
        if s.key == key:
            return s
    raise KeyError(key)
