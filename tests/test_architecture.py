"""The house rules that keep the data flow one-way (docs/architecture.md).

* The synthetic test worlds (:mod:`clogkit.artificial`) draw their own truth: none of
  their modules imports :mod:`clogkit.vision`, the analysis they check.
* The command-line layer holds no physics: the model's distinctive defaults (the clog
  criterion, the arch and relaxation speeds, the wall angle) are written only in
  :mod:`clogkit.sim.model`.
* One word per concept: the particle material (emulsion, hydrogel) is ``material``, never
  ``look`` (the detector's look) or ``style``; image sizes are ``shape=(H, W)``; noise is
  ``noise`` and blur ``blur`` (no ``noise_sd``, ``blur_sigma``).
"""

from __future__ import annotations

import ast
from dataclasses import fields
from pathlib import Path

import pytest

from clogkit.sim.model import SimParams
from clogkit.tables import MATERIALS

SRC = Path(__file__).resolve().parents[1] / "src" / "clogkit"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _code_numbers(path: Path) -> list[tuple[int, float]]:
    """Numeric literals of a module outside its docstrings, with line numbers."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docstrings.add(id(body[0].value))
    return [
        (node.lineno, float(node.value))
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and isinstance(node.value, (int, float))
        and not isinstance(node.value, bool)
        and id(node) not in docstrings
    ]


ARTIFICIAL = sorted((SRC / "artificial").glob("*.py"))


@pytest.mark.parametrize("path", ARTIFICIAL, ids=lambda p: p.name)
def test_the_test_worlds_do_not_import_the_analysis(path):
    bad = sorted(
        m for m in _imports(path) if m == "clogkit.vision" or m.startswith("clogkit.vision.")
    )
    assert not bad, f"{path.name} imports {bad}: the truth would share code with the detector"


def test_the_import_check_sees_a_vision_import(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from clogkit.vision.kernels import x\n    return x\n")
    assert "clogkit.vision.kernels" in _imports(probe)


#: SimParams defaults distinctive enough that a copy of one is a copy of the model.
MODEL_DEFAULTS = {
    f.name: float(f.default)
    for f in fields(SimParams)
    if f.name in ("clog_speed", "arch_speed", "wall_angle_deg")
}


def test_model_defaults_are_the_ones_looked_for():
    assert MODEL_DEFAULTS == {"clog_speed": 1e-10, "arch_speed": 1e-6, "wall_angle_deg": 34.0}


@pytest.mark.parametrize("path", sorted((SRC / "cli").glob("*.py")), ids=lambda p: p.name)
def test_the_cli_holds_no_model_constants(path):
    copies = [
        (line, value)
        for line, value in _code_numbers(path)
        for name, default in MODEL_DEFAULTS.items()
        if value == default
    ]
    assert not copies, f"{path.name} restates model defaults at (line, value) {copies}"


def test_the_constant_check_sees_a_copy(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text('"""Uses 1e-10 in prose only."""\nFACTOR = 1e-10\n')
    assert _code_numbers(probe) == [(2, 1e-10)]


#: Names that once meant a concept that now has one other name (see the module doc).
RETIRED_NAMES = ("noise_sd", "blur_sigma")


def _naming_faults(path: Path) -> list[str]:
    """``look=`` / ``style=`` carrying a material, and retired parameter names."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    faults = []

    def is_material(node) -> bool:
        return isinstance(node, ast.Constant) and node.value in MATERIALS

    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            callee = node.func.attr if isinstance(node.func, ast.Attribute) else node.func
            if getattr(callee, "id", callee) == "renamed_keywords":
                continue  # the one place an old name is written: its deprecated alias
            for kw in node.keywords:
                if kw.arg == "style" or (kw.arg == "look" and is_material(kw.value)):
                    faults.append(f"line {node.lineno}: {kw.arg}= (use material=)")
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            args = node.args
            positional = args.posonlyargs + args.args
            pairs = list(zip(positional[len(positional) - len(args.defaults) :], args.defaults))
            pairs += [(a, d) for a, d in zip(args.kwonlyargs, args.kw_defaults) if d is not None]
            for arg, default in pairs:
                if arg.arg in ("look", "style") and is_material(default):
                    faults.append(f"line {node.lineno}: parameter {arg.arg}={default.value!r}")
            for arg in positional + args.kwonlyargs:
                if arg.arg in RETIRED_NAMES:
                    faults.append(f"line {node.lineno}: parameter {arg.arg}")
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if node.target.id in RETIRED_NAMES or (
                node.target.id in ("look", "style") and is_material(node.value)
            ):
                faults.append(f"line {node.lineno}: field {node.target.id}")
    return faults


@pytest.mark.parametrize("path", sorted(SRC.rglob("*.py")), ids=lambda p: str(p.relative_to(SRC)))
def test_the_material_has_one_name(path):
    faults = _naming_faults(path)
    assert not faults, f"{path.relative_to(SRC)}: {faults}"


def test_the_naming_check_sees_each_old_name(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from dataclasses import dataclass\n"
        "def f(x, look='hydrogel'):\n    return draw(x, style='emulsion', look='emulsion')\n"
        "def g(*, noise_sd=3.0):\n    return noise_sd\n"
        "@dataclass\nclass O:\n    style: str = 'emulsion'\n    blur_sigma: float = 1.0\n"
        "def ok(look='ring'):\n    return detect(look='auto')\n"
        "f = renamed_keywords(style='material')(f)\n"
    )
    assert len(_naming_faults(probe)) == 6


def test_no_detector_setting_shares_a_name_with_a_detect_function():
    """A settings field and a function of vision/detect.py with one name read as one thing."""
    from clogkit.vision.detect import DetectorSettings

    tree = ast.parse((SRC / "vision" / "detect.py").read_text(encoding="utf-8"))
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert functions >= {"interior_mean", "calibrate", "locate"}
    shared = sorted(functions & {f.name for f in fields(DetectorSettings)})
    assert not shared, f"DetectorSettings fields named like functions: {shared}"


@pytest.mark.parametrize("name", ["sweep.py", "adaptive.py"])
def test_sweep_specs_take_the_model_defaults(name):
    """SweepSpec / AdaptiveSpec default f0 and n from SimParams, not a copy of them."""
    from clogkit.sim.adaptive import AdaptiveSpec
    from clogkit.sim.sweep import SweepSpec

    n_default = next(f.default for f in fields(SimParams) if f.name == "n")
    copies = [line for line, value in _code_numbers(SRC / "sim" / name) if value == n_default]
    assert not copies, f"sim/{name} restates SimParams' n = {n_default} at lines {copies}"
    for spec in (SweepSpec, AdaptiveSpec):
        defaults = {f.name: f.default for f in fields(spec)}
        model = {f.name: f.default for f in fields(SimParams)}
        assert (defaults["f0"], defaults["n"]) == (model["f0"], model["n"])


def test_the_library_builds_no_command_lines():
    """Text for a command (flags, click, sys.argv) lives in cli/, not in the library."""
    offenders = [
        str(path.relative_to(SRC))
        for path in sorted(SRC.rglob("*.py"))
        if "cli" not in path.relative_to(SRC).parts and "click" in _imports(path)
    ]
    assert not offenders, f"library modules importing click: {offenders}"


#: The one detection scorer, and the one other module allowed an assignment solver: the
#: tracker links detections of consecutive frames to each other, not to any truth.
SCORER = "src/clogkit/artificial/scoring.py"
MATCHING_ALLOWED = {SCORER, "src/clogkit/vision/track.py"}
#: Scorers written before the one scorer, each to be switched to it (issue #19); an entry
#: whose file no longer matches fails below, so the list cannot go stale.
MATCHING_PENDING: dict[str, str] = {}
ROOT = SRC.parents[1]
#: Solvers that pair two point sets.
ASSIGNMENT_CALLS = ("linear_sum_assignment", "min_weight_full_bipartite_matching", "cdist")


def _matching_calls(path: Path) -> list[str]:
    """Calls that pair one point set with another: an assignment solver, a pairwise
    distance matrix, or a nearest-neighbour query cut at a distance."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = node.func.attr if isinstance(node.func, ast.Attribute) else None
        name = name or getattr(node.func, "id", None)
        if name in ASSIGNMENT_CALLS:
            found.append(f"line {node.lineno}: {name}")
        elif name == "query" and any(k.arg == "distance_upper_bound" for k in node.keywords):
            found.append(f"line {node.lineno}: query(distance_upper_bound=...)")
    return found


def _python_files() -> list[Path]:
    return sorted(p for top in ("src", "tests", "benchmarks") for p in (ROOT / top).rglob("*.py"))


def test_detections_are_scored_in_one_place():
    """No module but clogkit.artificial.scoring pairs detections with truth."""
    seen = {str(p.relative_to(ROOT)): _matching_calls(p) for p in _python_files()}
    assert seen[SCORER], "the scorer's own pairing is no longer seen: the check is blind"
    others = {
        path: calls
        for path, calls in seen.items()
        if calls and path not in MATCHING_ALLOWED and path not in MATCHING_PENDING
    }
    assert not others, f"a second detection matcher (use score_detections): {others}"
    stale = sorted(p for p in MATCHING_PENDING if p in seen and not seen[p])
    assert not stale, f"switched to score_detections: drop {stale} from MATCHING_PENDING"


def test_the_matching_check_sees_each_way_of_pairing(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from scipy.optimize import linear_sum_assignment\n"
        "from scipy.spatial import cKDTree, distance\n"
        "def score(found, truth, d):\n"
        "    linear_sum_assignment(distance.cdist(truth, found))\n"
        "    return cKDTree(found).query(truth, distance_upper_bound=0.25 * d)\n"
        "def fine(points):\n"
        "    return cKDTree(points).query(points, k=2)\n"
    )
    assert sorted(_matching_calls(probe)) == [
        "line 4: cdist",
        "line 4: linear_sum_assignment",
        "line 5: query(distance_upper_bound=...)",
    ]


def test_work_items_that_cross_process_boundaries_are_frozen_dataclasses():
    """A sweep run, a validation case and an analysed source reach their workers as
    typed, immutable records, not positional tuples or dicts."""
    import dataclasses
    import pickle

    from clogkit.sim.sweep import SweepTask
    from clogkit.validate import RenderCase
    from clogkit.vision.analyze import SourceTask, analyze_source

    for cls in (SweepTask, RenderCase, SourceTask):
        assert dataclasses.is_dataclass(cls), cls
        assert cls.__dataclass_params__.frozen, cls
    task = SourceTask("a.avi", "out", "a", {"material": "emulsion"})
    assert pickle.loads(pickle.dumps(task)) == task
    with pytest.raises(dataclasses.FrozenInstanceError):
        task.prefix = "b"
    assert analyze_source.__annotations__["task"] in ("SourceTask", SourceTask)


#: The one camera model of the synthetic images (issue #19), and the modules that must
#: use it rather than blur, add noise or compress on their own. The second hopper world
#: (artificial/hopper_world.py) keeps its own camera on purpose (issue #14).
CAMERA = "src/clogkit/artificial/camera.py"
CAMERA_USERS = sorted(
    str(p.relative_to(ROOT))
    for p in [*(SRC / "artificial").glob("*.py"), *(SRC / "sim").glob("render*.py")]
    if p.name not in ("camera.py", "hopper_world.py")
)
#: Calls that are a camera's work on a whole image: optics blur, JPEG, shot noise.
CAMERA_CALLS = ("GaussianBlur", "imencode", "imdecode", "poisson")
#: Random draws that, sized by an array's ``.shape``, are per-pixel sensor noise.
RANDOM_DRAWS = ("normal", "standard_normal", "uniform", "random", "poisson")


def _camera_calls(path: Path) -> list[str]:
    """Blur, JPEG and shot-noise calls, and random draws of an array's shape (per-pixel
    noise), in a module."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = node.func.attr if isinstance(node.func, ast.Attribute) else None
        name = name or getattr(node.func, "id", None)
        sized = [*node.args, *(k.value for k in node.keywords if k.arg in ("size", "shape"))]
        if name in CAMERA_CALLS:
            found.append(f"line {node.lineno}: {name}")
        elif name in RANDOM_DRAWS and any(
            isinstance(a, ast.Attribute) and a.attr == "shape" for a in sized
        ):
            found.append(f"line {node.lineno}: {name}(..., x.shape)")
    return sorted(found, key=lambda text: int(text.split()[1].rstrip(":")))


def test_the_synthetic_images_have_one_camera():
    """artificial's frames and photographs and sim/render.py expose their radiance
    through clogkit.artificial.camera; none blurs, adds noise or compresses itself."""
    assert _camera_calls(ROOT / CAMERA), "the camera's own calls are no longer seen"
    assert {"src/clogkit/sim/render.py", "src/clogkit/artificial/photos.py"} <= set(CAMERA_USERS)
    copies = {p: calls for p in CAMERA_USERS if (calls := _camera_calls(ROOT / p))}
    assert not copies, f"a second camera model (use clogkit.artificial.camera): {copies}"


def test_the_camera_check_sees_a_planted_camera(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(
        "import cv2\n"
        "def finish(img, rng):\n"
        "    img = cv2.GaussianBlur(img, (0, 0), 1.0)\n"
        "    img = img + rng.normal(0.0, 0.01, size=img.shape)\n"
        "    img = rng.poisson(img * 100) / 100\n"
        "    ok, buf = cv2.imencode('.jpg', img)\n"
        "    return cv2.imdecode(buf, 0)\n"
        "def jitter(x, rng):\n"
        "    return x + rng.normal(0.0, 0.1, x.size)\n"
    )
    assert _camera_calls(probe) == [
        "line 3: GaussianBlur",
        "line 4: normal(..., x.shape)",
        "line 5: poisson",
        "line 6: imencode",
        "line 7: imdecode",
    ]
