"""The main job as data: the ``ioext`` command lines that produce every part of the report.

``ioext demo`` runs these stages into one output folder (each stage writing into its own
subfolder or file, so that no stage refuses another's results) and the report
(:mod:`ioext_pin.report`) shows each part with the command that regenerates it, both from this
single list. ``{out}`` in an argument stands for the output folder. Every stage that writes a
folder passes ``--force``, so that its line, run again from inside the demo's folder, replaces
its part (``--force`` only empties a folder ioext wrote; a fresh one stays as it is). Stages are
independent unless ``after`` names the stages whose output they read (playback reads Scenario
2's runs, the report every part), so ``ioext demo --jobs N`` runs up to N at once
(:func:`schedule`, the heaviest ready stage first).
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Stage", "STAGES", "DEMO_RUNS", "stage", "prerequisites", "schedule"]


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
    after : keys of the stages whose output this one reads (``"*"``: every earlier stage);
        it starts only once they have finished.
    weight : its share of a demo's time (measured, rounded): when stages run concurrently the
        heaviest ready stage starts first, so the long studies do not start last.
    """

    key: str
    argv: tuple[str, ...]
    quick: tuple[str, ...] = ()
    stdout: str | None = None
    seeded: bool = False
    on_platform: tuple[str, ...] = ()
    after: tuple[str, ...] = ()
    weight: float = 1.0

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


#: Monte-Carlo runs of the demo's studies (``--mc``): Scenario 1 runs per case, Scenario 2 seeds
#: per variant. Sized to show the paper's effects, not more: with 8 runs per case the Scenario 1
#: table matches the full study's (20, the command's default) to about 0.001 in every mean |e|
#: (vz bias without integral action 0.657 vs 0.656 m/s, linear prediction 0.654); with 5 seeds
#: Scenario 2 still shows every Quad run diverging and every Quad-IO run completing. The full
#: studies: ``ioext simulate scenario1 --study`` and ``ioext simulate scenario2 --study``.
DEMO_RUNS = {"scenario1": 8, "scenario2": 5}

STAGES: tuple[Stage, ...] = (
    Stage("platform", ("platform", "--json"), stdout="platform.json", on_platform=("{platform}",)),
    Stage("check", ("check", "--prove", "--json"), quick=("--budget", "10"),
          stdout="check.json", seeded=True, on_platform=("{platform}",)),
    Stage("maps", ("map", "--x", "phi", "--y", "theta", "--out", "{out}/maps", "--force"),
          quick=("--res", "120"), seeded=True, on_platform=("{platform}",), weight=2.0),
    Stage("maps_thrust", ("map", "--x", "phi", "--y", "f3", "--metric", "cond", "--no-worst-case",
                          "--out", "{out}/maps_thrust", "--force"), quick=("--res", "120"),
          seeded=True, on_platform=("{platform}",)),
    Stage("mount", ("map", "--mount", "--out", "{out}/mount", "--force"), quick=("--res", "25"),
          seeded=True, on_platform=("{platform}",), weight=4.0),
    Stage("verify", ("verify", "--out", "{out}/verify", "--force"), quick=("--quick",), seeded=True,
          on_platform=("{platform}",), weight=6.0),
    Stage("scenario1", ("simulate", "scenario1", "--study", "--mc", str(DEMO_RUNS["scenario1"]),
                        "--out", "{out}/scenario1", "--force"),
          quick=("--mc", "2", "--set", "duration=6"),
          seeded=True, on_platform=("--set", "platform={platform}"), weight=8.0),
    Stage("scenario2", ("simulate", "scenario2", "--study", "--mc", str(DEMO_RUNS["scenario2"]),
                        "--out", "{out}/scenario2", "--force"),
          quick=("--set", "duration=12"), seeded=True,
          on_platform=("--set", "platform={platform}", "--plant", "{platform}"), weight=10.0),
    Stage("playback", ("play", "{out}/scenario2/scenario2_quad.npz",
                       "{out}/scenario2/scenario2_quad-io.npz", "--html", "{out}/playback.html"),
          after=("scenario2",)),
    Stage("report", ("report", "{out}"), after=("*",)),
)


def stage(key: str) -> Stage:
    """The stage called ``key``."""
    for s in STAGES:
        if s.key == key:
            return s
    raise KeyError(key)


def prerequisites(key: str) -> tuple[str, ...]:
    """Keys of the stages that must finish before stage ``key`` starts (``after``, with
    ``"*"`` expanded to every earlier stage)."""
    keys = [s.key for s in STAGES]
    mine = stage(key).after
    return tuple(keys[:keys.index(key)]) if "*" in mine else mine


def schedule(done: set[str], started: set[str]) -> list[Stage]:
    """The stages that may start now, in :data:`STAGES` order: not in ``started`` (keys of the
    stages started so far) and every prerequisite in ``done`` (keys of the finished ones)."""
    return [s for s in STAGES if s.key not in started and set(prerequisites(s.key)) <= done]
