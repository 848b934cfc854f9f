"""The main job as data: the ``ioext`` command lines that produce every part of the report.

``ioext demo`` runs these stages into one output folder (each stage writing into its own
subfolder or file, so that no stage refuses another's results) and the report
(:mod:`ioext_pin.report`) shows each part with the command that regenerates it, both from this
single list. Each stage declares the folder it writes into and the files it writes there
(:attr:`Stage.folder`, :attr:`Stage.files`): the report reads them from there
(:meth:`Stage.path`, :meth:`Stage.where`) and spells no folder or file name of its own.
``{out}`` in an argument stands for the output folder, ``{folder}`` for the stage's folder in
it and ``{file}`` for its main file. Every stage that writes a
folder passes ``--force``, so that its line, run again from inside the demo's folder, replaces
its part (``--force`` only empties a folder ioext wrote; a fresh one stays as it is). Stages are
independent unless ``after`` names the stages whose output they read (playback reads Scenario
2's runs, the report every part), so ``ioext demo --jobs N`` runs up to N at once
(:func:`schedule`, the heaviest ready stage first).
"""

from __future__ import annotations

import fnmatch
import shlex
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Stage", "STAGES", "ARM_STAGES", "DEMO_RUNS", "STAGE_LOG", "stage", "stages_for",
           "joint_axes", "prerequisites", "schedule"]

#: file (relative to the output folder) in which ``ioext demo`` records the stages it ran
STAGE_LOG = "logs/stages.json"


@dataclass(frozen=True)
class Stage:
    """One ``ioext`` invocation of the main job.

    Attributes
    ----------
    key : name of the stage (and of the report section it feeds).
    argv : arguments after ``ioext``; ``{out}`` is replaced by the output folder, ``{folder}``
        by the stage's folder in it, ``{file}`` by its main file.
    folder : the folder, relative to the output folder, that the stage writes into (``""``:
        the output folder itself).
    files : the files it writes there, names or glob patterns (``*.png``); the first is the
        stage's main file. The report reads only these.
    quick : extra arguments for ``ioext demo --quick`` (shorter studies, coarser maps).
    stdout : the command's standard output is its main file (``files[0]``); ``False`` sends it
        to ``logs/<key>.txt``.
    seeded : the command samples at random and takes ``--seed`` (``ioext demo --seed S``).
    on_platform : the arguments that name a user's platform (``{platform}`` is replaced by it;
        left out for the bundled model): the platform is the model of every stage.
    on_plant : the arguments that name a true plant other than the model (``{plant}``,
        ``ioext demo --plant``): the stages that fly one; left out when ``on_platform``
        already names ``{plant}`` (which stands for the platform without ``--plant``).
    after : keys of the stages whose output this one reads (``"*"``: every earlier stage);
        it starts only once they have finished.
    weight : its share of a demo's time (measured, rounded): when stages run concurrently the
        heaviest ready stage starts first, so the long studies do not start last.
    """

    key: str
    argv: tuple[str, ...]
    folder: str = ""
    files: tuple[str, ...] = ()
    quick: tuple[str, ...] = ()
    stdout: bool = False
    seeded: bool = False
    on_platform: tuple[str, ...] = ()
    on_plant: tuple[str, ...] = ()
    after: tuple[str, ...] = ()
    weight: float = 1.0

    def arguments(self, out: str | Path, quick: bool = False, seed: int | None = None,
                  platform: str | Path | None = None,
                  plant: str | Path | None = None) -> list[str]:
        """The argument vector for output folder ``out`` (``seed``: the ``--seed`` of a
        seeded stage, ``None`` keeps the command's default; ``platform``: the user's platform,
        ``None`` the bundled model; ``plant``: the true plant flown, ``None`` the platform;
        ``{q_x}``, ``{q_y}``: an aerial manipulator's map axes, :func:`joint_axes`)."""
        args = self.argv + (self.on_platform if platform is not None else ())
        if plant is not None and not any("{plant}" in a for a in args):
            args += self.on_plant
        args += self.quick if quick else ()
        if seed is not None and self.seeded:
            args += ("--seed", str(seed))
        axes = joint_axes(platform) if any("{q_" in a for a in args) else ("", "")
        return [a.replace("{folder}", f"{out}/{self.folder}")
                .replace("{file}", f"{out}/{self.shown()}").replace("{out}", str(out))
                .replace("{platform}", str(platform))
                .replace("{plant}", str(platform if plant is None else plant))
                .replace("{q_x}", axes[0])
                .replace("{q_y}", axes[1]) for a in args]

    def where(self, out: str | Path) -> Path:
        """The stage's folder in output folder ``out``."""
        return Path(out) / self.folder

    def declares(self, name: str) -> bool:
        """Whether ``name`` (a file name or one of the patterns) is a file the stage writes."""
        return name in self.files or any(fnmatch.fnmatchcase(name, p) for p in self.files)

    def path(self, out: str | Path, name: str | None = None) -> Path:
        """Where the stage writes file ``name`` (default: its main file, ``files[0]``) in
        output folder ``out``.

        Raises
        ------
        KeyError
            The stage does not declare ``name``.
        """
        name = self.files[0] if name is None else name
        if not self.declares(name):
            raise KeyError(f"stage {self.key} writes no file {name!r}")
        return self.where(out) / name

    def shown(self, name: str | None = None) -> str:
        """File ``name`` (default: the main file) as the report names it: relative to the
        output folder."""
        return self.path(".", name).as_posix()

    def output_file(self, out: str | Path) -> Path:
        """Where the stage's standard output goes."""
        return self.path(out) if self.stdout else Path(out) / f"logs/{self.key}.txt"

    def command(self, out: str | Path = "{out}", quick: bool = False,
                seed: int | None = None, platform: str | Path | None = None,
                plant: str | Path | None = None) -> str:
        """The shell command line that regenerates this stage's part."""
        line = "ioext " + shlex.join(self.arguments(out, quick, seed, platform, plant))
        return line + (f" > {self.path(out)}" if self.stdout else "")


#: Monte-Carlo runs of the demo's studies (``--mc``): Scenario 1 runs per case, Scenario 2 seeds
#: per variant. Sized to show the paper's effects, not more: with 8 runs per case the Scenario 1
#: table matches the full study's (20, the command's default) to about 0.001 in every mean |e|
#: (vz bias without integral action 0.657 vs 0.656 m/s, linear prediction 0.654); with 5 seeds
#: Scenario 2 still shows every Quad run diverging and every Quad-IO run completing. The full
#: studies: ``ioext simulate scenario1 --study`` and ``ioext simulate scenario2 --study``.
DEMO_RUNS = {"scenario1": 8, "scenario2": 5}

#: the runs of Scenario 2 that the playback shows (files of the scenario2 stage)
PLAYED = ("scenario2_quad.npz", "scenario2_quad-io.npz")

_SCENARIO2 = Stage(
    "scenario2", ("simulate", "scenario2", "--study", "--mc", str(DEMO_RUNS["scenario2"]),
                  "--out", "{folder}", "--force"), folder="scenario2",
    files=("*.json", "*.png", "*.csv", *PLAYED, "*.npz"), quick=("--set", "duration=12"),
    seeded=True, on_platform=("--set", "platform={platform}", "--plant", "{plant}"),
    on_plant=("--plant", "{plant}"), weight=10.0)

STAGES: tuple[Stage, ...] = (
    Stage("platform", ("platform", "--json"), files=("platform.json",), stdout=True,
          on_platform=("{platform}",)),
    Stage("check", ("check", "--json"), files=("check.json",), stdout=True,
          quick=("--budget", "10"), seeded=True, on_platform=("{platform}",)),
    Stage("maps", ("map", "--x", "phi", "--y", "theta", "--out", "{folder}", "--force"),
          folder="maps", files=("*.png", "closed_form.json", "worst_case.json", "*.json",
                                "*.html", "*.npz"),
          quick=("--res", "120"), seeded=True, on_platform=("{platform}",), weight=2.0),
    Stage("maps_thrust", ("map", "--x", "phi", "--y", "f3", "--metric", "cond", "--no-worst-case",
                          "--out", "{folder}", "--force"),
          folder="maps_thrust", files=("*.png", "closed_form.json", "*.html", "*.npz"),
          quick=("--res", "120"), seeded=True, on_platform=("{platform}",)),
    Stage("mount", ("map", "--mount", "--out", "{folder}", "--force"), folder="mount",
          files=("mount.json", "*.png", "*.html", "*.npz"), quick=("--res", "25"),
          seeded=True, on_platform=("{platform}",), weight=4.0),
    Stage("verify", ("verify", "--out", "{folder}", "--force"), folder="verify",
          files=("verify.json", "*.png", "*.npz"), quick=("--quick",), seeded=True,
          on_platform=("{platform}",), on_plant=("--plant", "{plant}"), weight=6.0),
    Stage("scenario1", ("simulate", "scenario1", "--study", "--mc", str(DEMO_RUNS["scenario1"]),
                        "--out", "{folder}", "--force"), folder="scenario1",
          files=("*.json", "*.png", "*.csv", "*.npz"), quick=("--mc", "2", "--set", "duration=6"),
          seeded=True, on_platform=("--set", "platform={platform}"),
          on_plant=("--plant", "{plant}"), weight=8.0),
    _SCENARIO2,
    Stage("playback", ("play", *("{out}/" + _SCENARIO2.shown(name) for name in PLAYED),
                       "--html", "{file}"), files=("playback.html",),
          after=("scenario2",)),
    Stage("report", ("report", "{out}"), files=("report.html",), after=("*",)),
)


#: An aerial manipulator's main job (``ioext demo PLATFORM`` with ``[[joints]]``): the check,
#: a map over its first two joint angles, the hover verification, one noise-free Scenario 1 run
#: (its simulation models no noise, no perturbation, no wall: no studies, no Scenario 2), its
#: playback, the C export with its closed-loop check, the report. The stages shared with
#: :data:`STAGES` are the same objects; the others have keys of their own.
_SHARED = {s.key: s for s in STAGES}
ARM_STAGES: tuple[Stage, ...] = (
    _SHARED["platform"], _SHARED["check"],
    Stage("arm_maps", ("map", "--x", "{q_x}", "--y", "{q_y}", "--out", "{folder}", "--force"),
          folder="arm_maps", files=("*.png", "worst_case.json", "*.json", "*.html", "*.npz"),
          quick=("--res", "60"), seeded=True, on_platform=("{platform}",), weight=2.0),
    _SHARED["verify"],
    Stage("arm_run", ("simulate", "scenario1", "--out", "{folder}", "--force"),
          folder="arm_run", files=("summary.json", "*.png", "*.npz", "*.json"),
          quick=("--set", "duration=6"), seeded=True,
          on_platform=("--set", "platform={platform}", "--set", "noise=false", "--set",
                       "ref_perturbation=false"), weight=8.0),
    Stage("arm_playback", ("play", "{out}/arm_run/scenario1_quad-io.npz", "--html", "{file}"),
          files=("playback.html",), after=("arm_run",)),
    Stage("export", ("export", "--out", "{out}/export", "--force", "--verify", "--json"),
          files=("export.json",), stdout=True,
          quick=("--duration", "1", "--bench-calls", "1000", "--samples", "200"),
          seeded=True, on_platform=("{platform}",), weight=6.0),
    _SHARED["report"],
)


def stages_for(platform: str | Path | None) -> tuple[Stage, ...]:
    """The main job's stages on ``platform`` (None: the bundled Quad-IO): :data:`ARM_STAGES`
    for an aerial manipulator, else :data:`STAGES`."""
    from ioext_pin.platforms.manipulator import is_manipulator

    return ARM_STAGES if platform is not None and is_manipulator(platform) else STAGES


def joint_axes(platform: str | Path | None) -> tuple[str, str]:
    """The map axes of an aerial manipulator's ``arm_maps`` stage: its first two joint angles
    (``q_ALIAS``), or roll and the only joint's angle."""
    from ioext_pin.platforms.manipulator import load_manipulator

    names = [f"q_{j.alias}" for j in load_manipulator(platform).joints]
    return (names[0], names[1]) if len(names) > 1 else ("phi", names[0])


def stage(key: str) -> Stage:
    """The stage called ``key`` (of :data:`STAGES` or :data:`ARM_STAGES`: keys are unique)."""
    for s in STAGES + ARM_STAGES:
        if s.key == key:
            return s
    raise KeyError(key)


def prerequisites(key: str, stages: tuple[Stage, ...] = STAGES) -> tuple[str, ...]:
    """Keys of the stages of ``stages`` that must finish before stage ``key`` starts
    (``after``, with ``"*"`` expanded to every earlier stage)."""
    keys = [s.key for s in stages]
    mine = stage(key).after
    return tuple(keys[:keys.index(key)]) if "*" in mine else mine


def schedule(done: set[str], started: set[str],
             stages: tuple[Stage, ...] = STAGES) -> list[Stage]:
    """The stages of ``stages`` that may start now, in their order: not in ``started`` (keys of
    the stages started so far) and every prerequisite in ``done`` (keys of the finished
    ones)."""
    return [s for s in stages
            if s.key not in started and set(prerequisites(s.key, stages)) <= done]
